//! Camera conventions (OpenCV / BOP): K row-major, millimetres, pixel i
//! centred at coordinate i, a model point projects as s [u v 1] = K (R p + t).

/// A row-major 3x3 matrix.
pub type Mat3 = [[f64; 3]; 3];

/// The model-to-camera transform of the geometry layer (BOP's cam_R_m2c, cam_t_m2c in mm).
pub use crate::geometry::Pose;

/// Flattens K row-major, as BOP's cam_K.
pub fn k_flat(k: &Mat3) -> [f64; 9] {
    [
        k[0][0], k[0][1], k[0][2], k[1][0], k[1][1], k[1][2], k[2][0], k[2][1], k[2][2],
    ]
}

/// K from BOP's row-major cam_K.
pub fn k_from_flat(k: [f64; 9]) -> Mat3 {
    [[k[0], k[1], k[2]], [k[3], k[4], k[5]], [k[6], k[7], k[8]]]
}

/// Projects a model point under `pose` to pixel coordinates.
pub fn project(k: &Mat3, pose: &Pose, model_point: [f64; 3]) -> [f64; 2] {
    let p: [f64; 3] = pose.transform(&model_point.into()).into();
    let [x, y, z] = [0, 1, 2].map(|i| k[i][0] * p[0] + k[i][1] * p[1] + k[i][2] * p[2]);
    [x / z, y / z]
}

/// The LINEMOD camera (640x480), the default for synthetic data.
pub const LINEMOD_K: Mat3 = [
    [572.4114, 0.0, 325.2611],
    [0.0, 573.57043, 242.04899],
    [0.0, 0.0, 1.0],
];
