//! EPnP (Lepetit, Moreno-Noguer, Fua 2009), following OpenCV's `epnp.cpp`.

use nalgebra::{
    DMatrix, DVector, Matrix3, SMatrix, SVector, SymmetricEigen, Vector2, Vector3, Vector4,
};

use super::absolute_orientation::absolute_orientation;
use super::{finite, normalised_error, PnpError};
use crate::geometry::pose::Pose;

type Matrix6x10 = SMatrix<f64, 6, 10>;
type Vector6 = SVector<f64, 6>;
type Matrix12 = SMatrix<f64, 12, 12>;
type Vector12 = SVector<f64, 12>;

/// Relative convergence tolerance of the 12x12 eigen solve. nalgebra's default (machine
/// epsilon) costs half again as much, a third of a RANSAC hypothesis, and buys nothing:
/// deflation is relative, so the small eigenvalues keep their accuracy, and the Gauss-Newton
/// on the betas and the final Levenberg-Marquardt polish the rest.
const NULL_SPACE_TOLERANCE: f64 = 1e-10;

/// The six control-point pairs, in the order of the rows of L and rho.
const PAIRS: [(usize, usize); 6] = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)];

/// Below this ratio of the smallest to the largest principal variance (a thickness of 1e-3
/// of the extent) the points count as planar: EPnP's barycentric coordinates would blow up
/// along the normal, and P3P takes over.
const PLANAR_SPREAD: f64 = 1e-6;

/// Pose from at least 4 non-coplanar correspondences; `normalised` are pixels on z = 1.
///
/// Of the three EPnP hypotheses (1, 2 or 3 null-space vectors, each polished by
/// Gauss-Newton on the betas) the one with the smallest reprojection error is returned.
pub fn epnp(model: &[Vector3<f64>], normalised: &[Vector2<f64>]) -> Result<Pose, PnpError> {
    if model.len() != normalised.len() {
        return Err(PnpError::LengthMismatch {
            object: model.len(),
            image: normalised.len(),
        });
    }
    if model.len() < 4 {
        return Err(PnpError::TooFewPoints(model.len()));
    }
    // nalgebra's eigen solvers iterate until convergence, which NaN never reaches.
    if let Some(bad) = (0..model.len()).find(|&i| !finite(&model[i], &normalised[i])) {
        return Err(PnpError::NonFinite(bad));
    }
    let control = control_points(model)?;
    let alphas = barycentric(model, &control)?;

    let mut mtm = Matrix12::zeros();
    for (alpha, p) in alphas.iter().zip(normalised) {
        let mut row_u = Vector12::zeros();
        let mut row_v = Vector12::zeros();
        for j in 0..4 {
            row_u[3 * j] = alpha[j];
            row_u[3 * j + 2] = -alpha[j] * p.x;
            row_v[3 * j + 1] = alpha[j];
            row_v[3 * j + 2] = -alpha[j] * p.y;
        }
        mtm += row_u * row_u.transpose() + row_v * row_v.transpose();
    }
    let eigen =
        SymmetricEigen::try_new(mtm, NULL_SPACE_TOLERANCE, 0).ok_or(PnpError::NoSolution)?;
    let mut order: Vec<usize> = (0..12).collect();
    order.sort_by(|&a, &b| eigen.eigenvalues[a].total_cmp(&eigen.eigenvalues[b]));
    let null_space: [Vector12; 4] =
        [0, 1, 2, 3].map(|k| eigen.eigenvectors.column(order[k]).into());

    let l = l_6x10(&null_space);
    let rho = Vector6::from_fn(|i, _| {
        let (a, b) = PAIRS[i];
        (control[a] - control[b]).norm_squared()
    });

    let candidates = [
        betas_one(&l, &rho),
        betas_two(&l, &rho),
        betas_three(&l, &rho),
    ];
    candidates
        .into_iter()
        .flatten()
        .filter_map(|betas| {
            let betas = gauss_newton(&l, &rho, betas);
            camera_pose(model, &alphas, &null_space, &betas)
        })
        .map(|pose| (normalised_error(model, normalised, &pose), pose))
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, pose)| pose)
        .ok_or(PnpError::NoSolution)
}

/// The centroid plus one point along each principal axis, at the RMS spread along it.
fn control_points(model: &[Vector3<f64>]) -> Result<[Vector3<f64>; 4], PnpError> {
    let n = model.len() as f64;
    let centroid = model.iter().sum::<Vector3<f64>>() / n;
    let scatter: Matrix3<f64> = model
        .iter()
        .map(|p| (p - centroid) * (p - centroid).transpose())
        .sum();
    let eigen = scatter.symmetric_eigen();
    let largest = eigen.eigenvalues.max();
    if eigen.eigenvalues.min() <= PLANAR_SPREAD * largest {
        return Err(PnpError::Degenerate(
            "EPnP needs model points that are not coplanar",
        ));
    }
    Ok([
        centroid,
        centroid + eigen.eigenvectors.column(0) * (eigen.eigenvalues[0] / n).sqrt(),
        centroid + eigen.eigenvectors.column(1) * (eigen.eigenvalues[1] / n).sqrt(),
        centroid + eigen.eigenvectors.column(2) * (eigen.eigenvalues[2] / n).sqrt(),
    ])
}

/// Each model point as a weighted sum (weights summing to 1) of the control points.
fn barycentric(
    model: &[Vector3<f64>],
    control: &[Vector3<f64>; 4],
) -> Result<Vec<Vector4<f64>>, PnpError> {
    let axes = Matrix3::from_columns(&[
        control[1] - control[0],
        control[2] - control[0],
        control[3] - control[0],
    ]);
    let inverse = axes
        .try_inverse()
        .ok_or(PnpError::Degenerate("EPnP control points"))?;
    Ok(model
        .iter()
        .map(|p| {
            let a = inverse * (p - control[0]);
            Vector4::new(1.0 - a.sum(), a.x, a.y, a.z)
        })
        .collect())
}

/// Row i expresses |c_a - c_b|² (pair i) as a linear form in the ten products beta_j beta_k,
/// ordered b11, b12, b22, b13, b23, b33, b14, b24, b34, b44.
fn l_6x10(null_space: &[Vector12; 4]) -> Matrix6x10 {
    let mut l = Matrix6x10::zeros();
    for (row, &(a, b)) in PAIRS.iter().enumerate() {
        let dv = null_space.map(|v| {
            Vector3::new(
                v[3 * a] - v[3 * b],
                v[3 * a + 1] - v[3 * b + 1],
                v[3 * a + 2] - v[3 * b + 2],
            )
        });
        for (col, &(j, k)) in BETA_PRODUCTS.iter().enumerate() {
            let factor = if j == k { 1.0 } else { 2.0 };
            l[(row, col)] = factor * dv[j].dot(&dv[k]);
        }
    }
    l
}

/// Which beta product each column of L holds.
const BETA_PRODUCTS: [(usize, usize); 10] = [
    (0, 0),
    (0, 1),
    (1, 1),
    (0, 2),
    (1, 2),
    (2, 2),
    (0, 3),
    (1, 3),
    (2, 3),
    (3, 3),
];

/// Least squares `L[:, columns] x = rho` by normal equations (a few unknowns, well
/// conditioned; SVDs here would dominate a RANSAC hypothesis).
fn solve_columns(l: &Matrix6x10, rho: &Vector6, columns: &[usize]) -> Option<DVector<f64>> {
    let sub = DMatrix::from_fn(6, columns.len(), |r, c| l[(r, columns[c])]);
    let rhs = DVector::from_column_slice(rho.as_slice());
    sub.tr_mul(&sub)
        .cholesky()
        .map(|c| c.solve(&sub.tr_mul(&rhs)))
}

/// N = 1, OpenCV's way: b11, b12, b13, b14 solved as if independent.
fn betas_one(l: &Matrix6x10, rho: &Vector6) -> Option<Vector4<f64>> {
    let b = solve_columns(l, rho, &[0, 1, 3, 6])?;
    let b0 = b[0].abs().sqrt();
    let sign = if b[0] < 0.0 { -1.0 } else { 1.0 };
    (b0 > 0.0).then(|| Vector4::new(b0, sign * b[1] / b0, sign * b[2] / b0, sign * b[3] / b0))
}

/// N = 2 from (b11, b12, b22).
fn betas_two(l: &Matrix6x10, rho: &Vector6) -> Option<Vector4<f64>> {
    let b = solve_columns(l, rho, &[0, 1, 2])?;
    let (b0, b1) = first_two_betas(b[0], b[1], b[2]);
    Some(Vector4::new(b0, b1, 0.0, 0.0))
}

/// N = 3 from (b11, b12, b22, b13, b23).
fn betas_three(l: &Matrix6x10, rho: &Vector6) -> Option<Vector4<f64>> {
    let b = solve_columns(l, rho, &[0, 1, 2, 3, 4])?;
    let (b0, b1) = first_two_betas(b[0], b[1], b[2]);
    (b0 != 0.0).then(|| Vector4::new(b0, b1, b[3] / b0, 0.0))
}

/// beta1, beta2 from b11, b12, b22, taking the signs OpenCV takes.
fn first_two_betas(b11: f64, b12: f64, b22: f64) -> (f64, f64) {
    let (b0, b1) = if b11 < 0.0 {
        ((-b11).sqrt(), if b22 < 0.0 { (-b22).sqrt() } else { 0.0 })
    } else {
        (b11.sqrt(), if b22 > 0.0 { b22.sqrt() } else { 0.0 })
    };
    if b12 < 0.0 {
        (-b0, b1)
    } else {
        (b0, b1)
    }
}

/// Five Gauss-Newton steps on `|L b(beta) - rho|²`, as OpenCV.
fn gauss_newton(l: &Matrix6x10, rho: &Vector6, mut betas: Vector4<f64>) -> Vector4<f64> {
    for _ in 0..5 {
        let [b0, b1, b2, b3] = [betas[0], betas[1], betas[2], betas[3]];
        let products = SVector::<f64, 10>::from([
            b0 * b0,
            b0 * b1,
            b1 * b1,
            b0 * b2,
            b1 * b2,
            b2 * b2,
            b0 * b3,
            b1 * b3,
            b2 * b3,
            b3 * b3,
        ]);
        let residual = rho - l * products;
        // d(L b)/d beta, row by row, in the column order of BETA_PRODUCTS.
        let jacobian = SMatrix::<f64, 6, 4>::from_fn(|i, unknown| {
            let row = |c: usize| l[(i, c)];
            match unknown {
                0 => 2.0 * row(0) * b0 + row(1) * b1 + row(3) * b2 + row(6) * b3,
                1 => row(1) * b0 + 2.0 * row(2) * b1 + row(4) * b2 + row(7) * b3,
                2 => row(3) * b0 + row(4) * b1 + 2.0 * row(5) * b2 + row(8) * b3,
                _ => row(6) * b0 + row(7) * b1 + row(8) * b2 + 2.0 * row(9) * b3,
            }
        });
        // nalgebra inverts a 4x4 in closed form: cheaper than a factorisation here.
        let normal = jacobian.tr_mul(&jacobian);
        match normal
            .try_inverse()
            .map(|inv| inv * jacobian.tr_mul(&residual))
        {
            Some(step) if step.iter().all(|s| s.is_finite()) => betas += step,
            _ => break,
        }
    }
    betas
}

/// The pose whose camera-frame control points are `sum beta_k v_k`, with depths made positive.
fn camera_pose(
    model: &[Vector3<f64>],
    alphas: &[Vector4<f64>],
    null_space: &[Vector12; 4],
    betas: &Vector4<f64>,
) -> Option<Pose> {
    let stacked: Vector12 = (0..4).map(|k| null_space[k] * betas[k]).sum();
    let control: [Vector3<f64>; 4] = [0, 1, 2, 3].map(|j| stacked.fixed_rows::<3>(3 * j).into());
    let mut camera: Vec<Vector3<f64>> = alphas
        .iter()
        .map(|a| (0..4).map(|j| control[j] * a[j]).sum())
        .collect();
    // The null space fixes the points only up to sign; OpenCV looks at the first point's
    // depth, the sum of all depths is steadier.
    if camera.iter().map(|p| p.z).sum::<f64>() < 0.0 {
        camera.iter_mut().for_each(|p| *p = -*p);
    }
    if !camera.iter().all(|p| p.z > 0.0) {
        return None;
    }
    absolute_orientation(model, &camera)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene(n: usize) -> (Vec<Vector3<f64>>, Pose) {
        let model = (0..n)
            .map(|i| {
                let t = i as f64;
                Vector3::new(
                    (t * 1.3).sin() * 90.0,
                    (t * 2.1).cos() * 70.0,
                    (t * 0.7).sin() * 50.0,
                )
            })
            .collect();
        let truth = Pose::from_rotation_vector(
            &Vector3::new(2.0, 0.3, -0.6),
            Vector3::new(-40.0, 25.0, 900.0),
        );
        (model, truth)
    }

    fn view(model: &[Vector3<f64>], pose: &Pose) -> Vec<Vector2<f64>> {
        model
            .iter()
            .map(|p| {
                let c = pose.transform(p);
                c.xy() / c.z
            })
            .collect()
    }

    #[test]
    fn exact_data_gives_exact_pose() {
        // Not 4: with 4 points the null space is four-dimensional, which EPnP's 1-, 2- and
        // 3-vector hypotheses do not cover (solve_pnp takes P3P there).
        for n in [5, 11, 50] {
            let (model, truth) = scene(n);
            let pose = epnp(&model, &view(&model, &truth)).unwrap();
            assert!(pose.rotation_error_deg(&truth) < 1e-6, "n = {n}");
            assert!(pose.translation_error(&truth) < 1e-5, "n = {n}");
        }
    }

    #[test]
    fn planar_and_short_input_are_refused() {
        let (mut model, truth) = scene(8);
        let image = view(&model, &truth);
        assert_eq!(
            epnp(&model[..3], &image[..3]),
            Err(PnpError::TooFewPoints(3))
        );
        model.iter_mut().for_each(|p| p.z = 0.0);
        assert!(matches!(epnp(&model, &image), Err(PnpError::Degenerate(_))));
    }
}
