//! `keyspace::tracks`: keypoints as 2D pixel tracks in two fixed, calibrated virtual cameras,
//! the motion-tracks representation (Ren et al. 2025, MT-π), and their inverse by two-view DLT
//! triangulation.
//!
//! A 3D point `[3]` becomes `[u_A, v_A, u_B, v_B]` (px): its projection into camera A, then
//! camera B. Cameras are ideal pinholes (no distortion) in the OpenCV convention: x right,
//! y down, z forward along the view axis; `u = f·x/z + c_x`, `v = f·y/z + c_y`.
//!
//! The rig ([`rig`]) looks at the table from the front-left and the front-right of the robot,
//! like a stereo pair on tripods across the table: 640×480 px, f = 500 px (a 65° horizontal
//! field of view), eyes at (1.30, ∓0.60, 0.80) m, both aimed at (0.50, 0.00, 0.10) m, the middle
//! of the tasks' workspace, with world z up. The 1.2 m baseline against ≈ 1.2 m depth keeps the
//! two rays of any workspace point about 50° apart, so triangulation is well conditioned.
//! Points outside the 640×480 frame still project (the cameras are virtual and never lose a
//! track); only points behind a camera are refused.

use nalgebra::{Matrix3, Matrix3x4, Matrix4, Point3, Rotation3, Vector3, Vector4};

use super::KeyspaceError;

/// Closest depth (m) along a camera's view axis that still projects: nearer points are behind
/// the camera or in its plane, where the pinhole model has no image.
pub const MIN_DEPTH: f64 = 1e-3;

/// An ideal pinhole camera.
#[derive(Clone, Debug, PartialEq)]
pub struct Camera {
    /// Focal lengths (px).
    pub fx: f64,
    pub fy: f64,
    /// Principal point (px).
    pub cx: f64,
    pub cy: f64,
    /// Camera centre (m, world frame).
    pub eye: Vector3<f64>,
    /// World → camera rotation (rows: the camera's x, y, z axes in world coordinates).
    pub cam_from_world: Rotation3<f64>,
}

impl Camera {
    /// A camera at `eye` whose view axis passes through `target`, image y pointing down along
    /// world −`up`. `None` if the view axis is parallel to `up` or `eye == target`.
    pub fn look_at(
        eye: Vector3<f64>,
        target: Vector3<f64>,
        up: Vector3<f64>,
        (fx, fy, cx, cy): (f64, f64, f64, f64),
    ) -> Option<Self> {
        let z = (target - eye).try_normalize(1e-12)?;
        let x = z.cross(&up).try_normalize(1e-12)?;
        let y = z.cross(&x);
        let world_from_cam = Matrix3::from_columns(&[x, y, z]);
        Some(Self {
            fx,
            fy,
            cx,
            cy,
            eye,
            cam_from_world: Rotation3::from_matrix_unchecked(world_from_cam.transpose()),
        })
    }

    /// A world point in camera coordinates (m).
    pub fn to_camera(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.cam_from_world * (p - self.eye)
    }

    /// Pixel coordinates `[u, v]` of a world point; [`KeyspaceError::BehindCamera`] if its
    /// depth is below [`MIN_DEPTH`].
    pub fn project(&self, camera: usize, p: &Vector3<f32>) -> Result<[f32; 2], KeyspaceError> {
        let c = self.to_camera(&p.cast::<f64>());
        if c.z.is_nan() || c.z < MIN_DEPTH {
            return Err(KeyspaceError::BehindCamera {
                camera,
                point: [p.x, p.y, p.z],
                depth: c.z,
            });
        }
        Ok([
            (self.fx * c.x / c.z + self.cx) as f32,
            (self.fy * c.y / c.z + self.cy) as f32,
        ])
    }

    /// The 3×4 projection matrix `[R | −R·eye]` in normalized image coordinates (K⁻¹ applied),
    /// which keeps the DLT system well conditioned.
    fn normalized_projection(&self) -> Matrix3x4<f64> {
        let r = self.cam_from_world.matrix();
        let t = -(r * self.eye);
        let mut m = Matrix3x4::zeros();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(r);
        m.set_column(3, &t);
        m
    }

    /// Pixels → normalized image coordinates `[(u − c_x)/f_x, (v − c_y)/f_y]`.
    fn normalize(&self, uv: [f32; 2]) -> [f64; 2] {
        [
            (f64::from(uv[0]) - self.cx) / self.fx,
            (f64::from(uv[1]) - self.cy) / self.fy,
        ]
    }
}

/// Image size of the rig's cameras (px), for drawing; projection does not clip to it.
pub const IMAGE_SIZE: [u32; 2] = [640, 480];

/// The two calibrated cameras every track is expressed in (see the module doc).
pub fn rig() -> [Camera; 2] {
    let k = (500.0, 500.0, 320.0, 240.0);
    let target = Vector3::new(0.5, 0.0, 0.1);
    let up = Vector3::z();
    let cam = |y: f64| {
        Camera::look_at(Vector3::new(1.3, y, 0.8), target, up, k)
            .expect("rig axes are not parallel")
    };
    [cam(-0.6), cam(0.6)]
}

/// `[4]`: a point's pixels in both cameras, `[u_A, v_A, u_B, v_B]`.
pub fn project(cams: &[Camera; 2], p: &Vector3<f32>) -> Result<[f32; 4], KeyspaceError> {
    let [ua, va] = cams[0].project(0, p)?;
    let [ub, vb] = cams[1].project(1, p)?;
    Ok([ua, va, ub, vb])
}

/// Two-view DLT triangulation (Hartley & Zisserman §12.2): the point whose projections best
/// match `track = [u_A, v_A, u_B, v_B]` in the algebraic least-squares sense, from the right
/// singular vector of the smallest singular value of the 4×4 system. Errors if the solution
/// lies at infinity (parallel rays) or behind either camera.
pub fn triangulate(cams: &[Camera; 2], track: &[f32; 4]) -> Result<Vector3<f32>, KeyspaceError> {
    if let Some(i) = track.iter().position(|v| !v.is_finite()) {
        return Err(KeyspaceError::Triangulation {
            track: *track,
            reason: format!("pixel coordinate {i} is not finite"),
        });
    }
    let mut a = Matrix4::<f64>::zeros();
    for (c, cam) in cams.iter().enumerate() {
        let p = cam.normalized_projection();
        let [x, y] = cam.normalize([track[2 * c], track[2 * c + 1]]);
        a.set_row(2 * c, &(p.row(2) * x - p.row(0)));
        a.set_row(2 * c + 1, &(p.row(2) * y - p.row(1)));
    }
    let svd = a.svd(false, true);
    let v_t = svd.v_t.ok_or_else(|| KeyspaceError::Triangulation {
        track: *track,
        reason: "SVD did not converge".into(),
    })?;
    let (imin, _) =
        svd.singular_values
            .iter()
            .enumerate()
            .fold(
                (0, f64::INFINITY),
                |(bi, bv), (i, &v)| {
                    if v < bv { (i, v) } else { (bi, bv) }
                },
            );
    let h: Vector4<f64> = v_t.row(imin).transpose();
    if h.w.abs() < 1e-12 * h.norm() {
        return Err(KeyspaceError::Triangulation {
            track: *track,
            reason: "the two rays are parallel (point at infinity)".into(),
        });
    }
    let p = Point3::new(h.x / h.w, h.y / h.w, h.z / h.w).coords;
    for (c, cam) in cams.iter().enumerate() {
        let depth = cam.to_camera(&p).z;
        if depth.is_nan() || depth < MIN_DEPTH {
            return Err(KeyspaceError::BehindCamera {
                camera: c,
                point: [p.x as f32, p.y as f32, p.z as f32],
                depth,
            });
        }
    }
    Ok(p.cast::<f32>())
}
