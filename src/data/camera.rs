//! Camera conventions (OpenCV / BOP): K row-major, millimetres, pixel i
//! centred at coordinate i, a model point projects as s [u v 1] = K (R p + t).

/// A row-major 3x3 matrix.
pub type Mat3 = [[f64; 3]; 3];

/// A rigid model-to-camera transform (BOP's cam_R_m2c, cam_t_m2c in mm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Rotation, row-major.
    pub r: Mat3,
    /// Translation in millimetres.
    pub t: [f64; 3],
}

impl Pose {
    /// Rotation and translation from BOP's flat row-major lists.
    pub fn from_bop(r: [f64; 9], t: [f64; 3]) -> Self {
        Self {
            r: [[r[0], r[1], r[2]], [r[3], r[4], r[5]], [r[6], r[7], r[8]]],
            t,
        }
    }

    /// The rotation as BOP's flat row-major list.
    pub fn r_flat(&self) -> [f64; 9] {
        let r = self.r;
        [
            r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1], r[2][2],
        ]
    }

    /// A model point in camera coordinates.
    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        let r = self.r;
        [0, 1, 2].map(|i| r[i][0] * p[0] + r[i][1] * p[1] + r[i][2] * p[2] + self.t[i])
    }
}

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

/// Projects a camera-frame point to pixel coordinates.
pub fn project(k: &Mat3, p: [f64; 3]) -> [f64; 2] {
    let [x, y, z] = [0, 1, 2].map(|i| k[i][0] * p[0] + k[i][1] * p[1] + k[i][2] * p[2]);
    [x / z, y / z]
}

/// The LINEMOD camera (640x480), the default for synthetic data.
pub const LINEMOD_K: Mat3 = [
    [572.4114, 0.0, 325.2611],
    [0.0, 573.57043, 242.04899],
    [0.0, 0.0, 1.0],
];
