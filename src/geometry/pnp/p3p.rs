//! Minimal pose from three correspondences: Grunert's quartic (Haralick et al. 1994).

use nalgebra::{DMatrix, Vector2, Vector3};

use super::absolute_orientation::absolute_orientation;
use super::finite;
use crate::geometry::pose::Pose;

/// Camera distances must reproduce the model's pairwise distances to this relative error;
/// it drops spurious roots that the companion-matrix eigenvalues can produce.
const DISTANCE_CONSISTENCY: f64 = 1e-6;

/// All poses (at most four) that map three model points exactly onto their viewing rays.
///
/// `normalised` are the pixels on the normalised image plane (z = 1). Every returned pose
/// has the three points in front of the camera; degenerate triangles give no pose.
pub fn p3p(model: &[Vector3<f64>; 3], normalised: &[Vector2<f64>; 3]) -> Vec<Pose> {
    // nalgebra's eigen solvers iterate until convergence, which NaN never reaches.
    if !(0..3).all(|i| finite(&model[i], &normalised[i])) {
        return Vec::new();
    }
    let rays = normalised.map(|p| p.push(1.0).normalize());
    // Sides opposite each point, squared, and the cosines of the angles between rays.
    let a2 = (model[1] - model[2]).norm_squared();
    let b2 = (model[0] - model[2]).norm_squared();
    let c2 = (model[0] - model[1]).norm_squared();
    let (cos_a, cos_b, cos_c) = (
        rays[1].dot(&rays[2]),
        rays[0].dot(&rays[2]),
        rays[0].dot(&rays[1]),
    );
    if !(a2 > 0.0 && b2 > 0.0 && c2 > 0.0) {
        return Vec::new();
    }
    // Distances s1, s2 = u s1, s3 = v s1 along the rays. With Q(v) = 1 + v² - 2 v cos_b,
    // u = N(v) / D(v); substituting u into the third law of cosines gives a quartic in v.
    let k = (c2 - a2) / b2;
    let q = [1.0, -2.0 * cos_b, 1.0];
    let n = [k - 1.0, -2.0 * k * cos_b, k + 1.0];
    let d = [-2.0 * cos_c, 2.0 * cos_a];
    let dd = poly_mul(&d, &d);
    let quartic = poly_sum(&[
        dd.clone(),
        poly_mul(&n, &n),
        poly_scale(&poly_mul(&n, &d), -2.0 * cos_c),
        poly_scale(&poly_mul(&q, &dd), -c2 / b2),
    ]);

    let sides = [a2.sqrt(), b2.sqrt(), c2.sqrt()];
    real_roots(&quartic)
        .into_iter()
        .filter_map(|v| {
            let denominator = poly_eval(&d, v);
            if denominator.abs() < 1e-12 {
                return None;
            }
            let u = poly_eval(&n, v) / denominator;
            let s1 = (b2 / poly_eval(&q, v)).sqrt();
            let distances = [s1, u * s1, v * s1];
            if !distances.iter().all(|s| *s > 0.0 && s.is_finite()) {
                return None;
            }
            let camera = [0, 1, 2].map(|i| rays[i] * distances[i]);
            let consistent = [(1, 2, 0), (0, 2, 1), (0, 1, 2)]
                .iter()
                .all(|&(i, j, side)| {
                    ((camera[i] - camera[j]).norm() - sides[side]).abs()
                        <= DISTANCE_CONSISTENCY * sides[side]
                });
            consistent
                .then(|| absolute_orientation(model, &camera))
                .flatten()
        })
        .collect()
}

/// Coefficients are stored lowest degree first.
fn poly_mul(a: &[f64], b: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; a.len() + b.len() - 1];
    for (i, x) in a.iter().enumerate() {
        for (j, y) in b.iter().enumerate() {
            out[i + j] += x * y;
        }
    }
    out
}

fn poly_scale(a: &[f64], s: f64) -> Vec<f64> {
    a.iter().map(|x| x * s).collect()
}

fn poly_sum(terms: &[Vec<f64>]) -> Vec<f64> {
    let len = terms.iter().map(Vec::len).max().unwrap_or(0);
    (0..len)
        .map(|i| terms.iter().filter_map(|t| t.get(i)).sum())
        .collect()
}

fn poly_eval(a: &[f64], x: f64) -> f64 {
    a.iter().rev().fold(0.0, |acc, c| acc * x + c)
}

/// Real roots from the companion matrix's eigenvalues, polished by Newton steps.
fn real_roots(coefficients: &[f64]) -> Vec<f64> {
    let scale = coefficients.iter().fold(0.0f64, |m, c| m.max(c.abs()));
    let Some(degree) = coefficients
        .iter()
        .rposition(|c| c.abs() > 1e-12 * scale)
        .filter(|&d| d > 0)
    else {
        return Vec::new();
    };
    let lead = coefficients[degree];
    let companion = DMatrix::from_fn(degree, degree, |row, col| {
        if row == 0 {
            -coefficients[degree - 1 - col] / lead
        } else if row == col + 1 {
            1.0
        } else {
            0.0
        }
    });
    let derivative: Vec<f64> = (1..=degree).map(|i| i as f64 * coefficients[i]).collect();
    companion
        .complex_eigenvalues()
        .iter()
        .filter(|z| z.im.abs() <= 1e-6 * (1.0 + z.re.abs()))
        .map(|z| {
            (0..3).fold(z.re, |x, _| {
                let slope = poly_eval(&derivative, x);
                if slope == 0.0 {
                    x
                } else {
                    x - poly_eval(&coefficients[..=degree], x) / slope
                }
            })
        })
        .filter(|x| x.is_finite())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::camera::Intrinsics;

    fn view(truth: &Pose, model: &[Vector3<f64>; 3]) -> [Vector2<f64>; 3] {
        model.map(|p| {
            let c = truth.transform(&p);
            c.xy() / c.z
        })
    }

    #[test]
    fn one_of_the_solutions_is_exact() {
        let model = [
            Vector3::new(-80.0, 10.0, 30.0),
            Vector3::new(60.0, -40.0, 0.0),
            Vector3::new(10.0, 90.0, -50.0),
        ];
        let truth = Pose::from_rotation_vector(
            &Vector3::new(0.2, -1.0, 0.4),
            Vector3::new(30.0, -20.0, 700.0),
        );
        let solutions = p3p(&model, &view(&truth, &model));
        assert!(!solutions.is_empty() && solutions.len() <= 4);
        let best = solutions
            .iter()
            .map(|s| s.rotation_error_deg(&truth))
            .fold(f64::INFINITY, f64::min);
        assert!(best < 1e-7, "best rotation error {best} deg");
        let camera = Intrinsics::linemod();
        for s in &solutions {
            for p in &model {
                assert!(s.transform(p).z > 0.0);
                let err = camera.project(s, p).unwrap() - camera.project(&truth, p).unwrap();
                assert!(err.norm() < 1e-6);
            }
        }
    }

    #[test]
    fn degenerate_triangles_give_nothing() {
        let p = Vector3::new(1.0, 2.0, 3.0);
        let rays = [
            Vector2::new(0.1, 0.0),
            Vector2::new(0.0, 0.1),
            Vector2::new(0.0, 0.0),
        ];
        assert!(p3p(&[p, p, Vector3::zeros()], &rays).is_empty());
    }

    #[test]
    fn real_roots_of_a_known_quartic() {
        // (x - 1)(x + 2)(x² + 1) = x⁴ + x³ - x² + x - 2
        let mut roots = real_roots(&[-2.0, 1.0, -1.0, 1.0, 1.0]);
        roots.sort_by(f64::total_cmp);
        assert_eq!(roots.len(), 2);
        assert!((roots[0] + 2.0).abs() < 1e-12 && (roots[1] - 1.0).abs() < 1e-12);
        assert_eq!(real_roots(&[0.0, 2.0, 0.0, 1e-20]), vec![0.0]);
    }
}
