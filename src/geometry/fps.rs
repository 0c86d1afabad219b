//! Farthest point sampling of landmarks on a model (ROPE-SPEC section 5).

use nalgebra::Vector3;
use thiserror::Error;

/// ROPE's landmark count.
pub const DEFAULT_LANDMARK_COUNT: usize = 11;

/// Why landmarks could not be sampled.
#[derive(Debug, Error, PartialEq)]
pub enum FpsError {
    /// A vertex has a NaN or infinite coordinate.
    #[error("farthest point sampling: vertex {0} is not finite")]
    NonFinite(usize),
    /// The model has fewer distinct vertices (other than the centre) than landmarks asked for.
    #[error("farthest point sampling: {requested} landmarks asked for, only {available} distinct vertices")]
    TooFewPoints {
        /// Landmarks asked for.
        requested: usize,
        /// Distinct vertices found before the sampling ran dry.
        available: usize,
    },
}

/// Indices of `count` vertices chosen greedily, each the farthest from those chosen before.
///
/// The sampling is seeded with the vertex mean (PVNet's `init_center`, which ROPE uses): the
/// centre counts as already chosen but is not returned. Ties go to the lowest index, so the result is deterministic.
pub fn farthest_point_sampling(
    vertices: &[Vector3<f64>],
    count: usize,
) -> Result<Vec<usize>, FpsError> {
    if let Some(bad) = vertices
        .iter()
        .position(|v| !v.iter().all(|c| c.is_finite()))
    {
        return Err(FpsError::NonFinite(bad));
    }
    if vertices.is_empty() {
        return Err(FpsError::TooFewPoints {
            requested: count,
            available: 0,
        });
    }
    let centre = vertices.iter().sum::<Vector3<f64>>() / vertices.len() as f64;
    let mut nearest: Vec<f64> = vertices
        .iter()
        .map(|v| (v - centre).norm_squared())
        .collect();
    let mut chosen = Vec::with_capacity(count);
    while chosen.len() < count {
        let (best, &distance) =
            nearest
                .iter()
                .enumerate()
                .fold((0, &f64::NEG_INFINITY), |acc, item| {
                    if item.1 > acc.1 {
                        item
                    } else {
                        acc
                    }
                });
        if distance <= 0.0 {
            return Err(FpsError::TooFewPoints {
                requested: count,
                available: chosen.len(),
            });
        }
        chosen.push(best);
        let picked = vertices[best];
        for (d, v) in nearest.iter_mut().zip(vertices) {
            *d = d.min((v - picked).norm_squared());
        }
    }
    Ok(chosen)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cube_corners_and_centre() -> Vec<Vector3<f64>> {
        let mut v = vec![Vector3::zeros()];
        for i in 0..8 {
            v.push(Vector3::new(
                (i & 1) as f64 * 2.0 - 1.0,
                ((i >> 1) & 1) as f64 * 2.0 - 1.0,
                ((i >> 2) & 1) as f64 * 2.0 - 1.0,
            ));
        }
        v
    }

    #[test]
    fn centre_counts_as_already_chosen() {
        let mut v = cube_corners_and_centre();
        v.push(Vector3::new(0.0, 0.0, 3.0));
        let picks = farthest_point_sampling(&v, 2).unwrap();
        assert_eq!(picks[0], 9);
        // The centre (0, 0, 0.3) still counts as chosen: the bottom corners are farthest from both.
        assert!(v[picks[1]].z < 0.0);
    }

    #[test]
    fn deterministic_ties_and_centre_not_kept() {
        let v = cube_corners_and_centre();
        let a = farthest_point_sampling(&v, 8).unwrap();
        assert_eq!(a, farthest_point_sampling(&v, 8).unwrap());
        // Every corner is sqrt(3) from the centre, which caps the distances: ties, lowest index.
        assert_eq!(a[..2], [1, 2]);
        assert!(!a.contains(&0));
        let mut sorted = a.clone();
        sorted.sort();
        assert_eq!(sorted, (1..=8).collect::<Vec<_>>());
    }

    #[test]
    fn refuses_bad_models() {
        let v = cube_corners_and_centre();
        assert_eq!(
            farthest_point_sampling(&v, 9),
            Err(FpsError::TooFewPoints {
                requested: 9,
                available: 8
            })
        );
        assert!(farthest_point_sampling(&[], 1).is_err());
        assert_eq!(
            farthest_point_sampling(&[Vector3::new(f64::NAN, 0.0, 0.0)], 1),
            Err(FpsError::NonFinite(0))
        );
        assert_eq!(farthest_point_sampling(&v, 0), Ok(vec![]));
    }
}
