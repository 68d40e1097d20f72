//! Ellipses: the paper's quadric form `E = (E1..E5)` with its rates given the plane
//! (math §5.1–5.2; the paper's eqs. 26–27), the centre + normalized centred moments form
//! `(xc, yc, n20, n11, n02)` used by ViSP (math §5.3), and the paper's Algorithm 1 as a
//! feature ([`PlanarEllipse`]).

use crate::lstsq::{Condition, StreamingQr};
use crate::{FeatureError, Plane, PlaneFit, Points};
use nalgebra::{Isometry3, Matrix2, Matrix3, Vector2, Vector3};
use vislink_core::{Camera, ComponentKind, CoreError, Feature, PartNoun, RigidFeature, Twist};

/// An image ellipse in the paper's quadric form (math §5.1):
/// `X² + E1 Y² + E2 X Y + E3 X + 2 E4 Y + E5 = 0`, i.e. `s̄ᵀ Q s̄ = 0` with `s̄ = (X, Y, 1)`,
///
/// ```text
/// Q = [[ 1,     E2/2,  E3/2 ],
///      [ E2/2,  E1,    E4   ],
///      [ E3/2,  E4,    E5   ]]
/// ```
///
/// In pixels (relative to the principal point) unless stated otherwise; the coefficients
/// change units as `E1, E2` (none), `E3, E4` (px), `E5` (px²) ([`EllipseQuadric::rescaled`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EllipseQuadric {
    /// `(E1, E2, E3, E4, E5)`.
    pub e: [f64; 5],
}

impl EllipseQuadric {
    /// The ellipse of coefficients `e = (E1..E5)`.
    pub fn new(e: [f64; 5]) -> Self {
        EllipseQuadric { e }
    }

    /// The symmetric conic matrix `Q` (with `Q11 = 1`).
    pub fn matrix(&self) -> Matrix3<f64> {
        let [e1, e2, e3, e4, e5] = self.e;
        Matrix3::new(1.0, e2 / 2.0, e3 / 2.0, e2 / 2.0, e1, e4, e3 / 2.0, e4, e5)
    }

    /// The quadric form of a conic matrix (any scale, symmetrized): `E = (Q22, 2 Q12, 2 Q13,
    /// Q23, Q33) / Q11`.
    ///
    /// # Errors
    /// [`FeatureError::NotAnEllipse`] if `Q11` is zero or the matrix is not finite (no real
    /// ellipse has `Q11 = 0`, math §5.1).
    pub fn from_matrix(q: &Matrix3<f64>) -> Result<Self, FeatureError> {
        let q = (q + q.transpose()) / 2.0;
        let s = q[(0, 0)];
        let e = [
            q[(1, 1)] / s,
            2.0 * q[(0, 1)] / s,
            2.0 * q[(0, 2)] / s,
            q[(1, 2)] / s,
            q[(2, 2)] / s,
        ];
        if s == 0.0 || !e.iter().all(|v| v.is_finite()) {
            return Err(FeatureError::NotAnEllipse {
                what: "conic matrix",
                reason: "Q11 is zero or the matrix is not finite",
            });
        }
        Ok(EllipseQuadric { e })
    }

    /// The same ellipse in coordinates scaled by `s` (`X' = s X`; `s = 1/f` maps pixels to
    /// normalized coordinates): `(E1, E2, s E3, s E4, s² E5)`.
    pub fn rescaled(&self, s: f64) -> Self {
        let [e1, e2, e3, e4, e5] = self.e;
        EllipseQuadric {
            e: [e1, e2, s * e3, s * e4, s * s * e5],
        }
    }

    /// The algebraic residual `X² + E1 Y² + E2 X Y + E3 X + 2 E4 Y + E5` at `(X, Y)`
    /// (px²; the paper's ε_E of eq. 28 is its largest absolute value over the points).
    pub fn residual(&self, x: f64, y: f64) -> f64 {
        let [e1, e2, e3, e4, e5] = self.e;
        x * x + e1 * y * y + e2 * x * y + e3 * x + 2.0 * e4 * y + e5
    }

    /// The conic through image points `(X_i, Y_i)` (pixels, at least 5), by linear least
    /// squares on the algebraic residual in normalized coordinates `X/f` (Givens QR), and the
    /// condition number of that fit.
    ///
    /// # Errors
    /// Fewer than 5 points, or a condition number above `max_condition` (points on a line,
    /// or too close together).
    pub fn through_points(
        points: impl Iterator<Item = (f64, f64)>,
        focal_px: f64,
        max_condition: f64,
    ) -> Result<(Self, f64), FeatureError> {
        let mut qr = StreamingQr::<5>::new();
        let s = 1.0 / focal_px;
        for (x, y) in points {
            let (x, y) = (x * s, y * s);
            qr.push([y * y, x * y, x, 2.0 * y, 1.0], -x * x);
        }
        if qr.rows() < 5 {
            return Err(FeatureError::TooFewPoints {
                what: "conic fit",
                needed: 5,
                got: qr.rows(),
            });
        }
        let condition = qr.condition();
        if condition.is_nan() || condition > max_condition {
            return Err(FeatureError::IllConditioned {
                what: "conic fit",
                condition,
                threshold: max_condition,
            });
        }
        Ok((
            EllipseQuadric { e: qr.solve() }.rescaled(focal_px),
            condition,
        ))
    }

    /// `Ė` along the camera twist for an ellipse whose 3D contour lies on `plane`, camera of
    /// focal length `focal_px` (math eq. 5.2): with `π̄ = (A, B, C)` the pixel plane,
    /// `H = K V π̄ᵀ + K [Ω]× K⁻¹`, `S = Hᵀ Q + Q H`, `Q̇ = S − S11 Q`,
    /// `Ė = (Q̇22, 2 Q̇12, 2 Q̇13, Q̇23, Q̇33)`. Equals `L_E v_c` with the table of §5.2.
    pub fn rate(&self, plane: &Plane, focal_px: f64, twist: &Twist) -> [f64; 5] {
        let f = focal_px;
        let [a, b, c] = plane.pixel(f);
        let [vx, vy, vz, wx, wy, wz] = twist.to_array();
        let h = Matrix3::new(
            f * vx * a,
            f * vx * b - wz,
            f * vx * c + f * wy,
            f * vy * a + wz,
            f * vy * b,
            f * vy * c - f * wx,
            vz * a - wy / f,
            vz * b + wx / f,
            vz * c,
        );
        let q = self.matrix();
        let s = h.transpose() * q + q * h;
        let dq = s - q * s[(0, 0)];
        [
            dq[(1, 1)],
            2.0 * dq[(0, 1)],
            2.0 * dq[(0, 2)],
            dq[(1, 2)],
            dq[(2, 2)],
        ]
    }

    /// The 5 × 6 interaction matrix `L_E` (pixels; math §5.2 table), rows `E1..E5`,
    /// columns `Vx, Vy, Vz, Ωx, Ωy, Ωz`: the rate (5.2) under each unit twist (the rate is
    /// linear in the twist).
    pub fn interaction(&self, plane: &Plane, focal_px: f64) -> [[f64; 6]; 5] {
        let mut out = [[0.0; 6]; 5];
        for j in 0..6 {
            let mut unit = [0.0; 6];
            unit[j] = 1.0;
            let column = self.rate(plane, focal_px, &Twist::from_array(unit));
            for (row, v) in out.iter_mut().zip(column) {
                row[j] = v;
            }
        }
        out
    }

    /// The image of the same 3D ellipse after the camera moves by `motion` (new pose in the
    /// old camera frame), its contour lying on `plane` (old camera frame): exact, through the
    /// plane-induced homography `G = K (R + t π'ᵀ) K⁻¹` (new pixel → old pixel, `π'` the
    /// displaced plane), `Q' = Gᵀ Q G`, renormalized to `Q'11 = 1`.
    ///
    /// # Errors
    /// The displaced optical centre on the plane, or a degenerate image conic.
    pub fn displaced(
        &self,
        plane: &Plane,
        focal_px: f64,
        motion: &Isometry3<f64>,
    ) -> Result<Self, FeatureError> {
        let moved_plane = plane.displaced(motion)?;
        let r = motion.rotation.to_rotation_matrix().into_inner();
        let t = motion.translation.vector;
        let k = Matrix3::from_diagonal(&Vector3::new(focal_px, focal_px, 1.0));
        let k_inv = Matrix3::from_diagonal(&Vector3::new(1.0 / focal_px, 1.0 / focal_px, 1.0));
        let g = k * (r + t * moved_plane.vector().transpose()) * k_inv;
        EllipseQuadric::from_matrix(&(g.transpose() * self.matrix() * g))
    }

    /// The centre + normalized centred moments form, in the same units as `self` (math
    /// §5.3): `c = −Qa⁻¹ q`, `k = cᵀ Qa c − Q33`, `N = k Qa⁻¹ / 4`.
    ///
    /// # Errors
    /// [`FeatureError::NotAnEllipse`] if the conic is not a real ellipse (`Qa` not positive
    /// definite, or `k ≤ 0`: imaginary or degenerate).
    pub fn to_centred(&self) -> Result<EllipseCentred, FeatureError> {
        let [e1, e2, e3, e4, e5] = self.e;
        let qa = Matrix2::new(1.0, e2 / 2.0, e2 / 2.0, e1);
        let det = qa.determinant();
        if det.is_nan() || det <= 0.0 {
            return Err(FeatureError::NotAnEllipse {
                what: "quadric to centred moments",
                reason: "the quadratic part is not positive definite (hyperbola or parabola)",
            });
        }
        let qa_inv = Matrix2::new(e1, -e2 / 2.0, -e2 / 2.0, 1.0) / det;
        let c = -(qa_inv * Vector2::new(e3 / 2.0, e4));
        let k = c.dot(&(qa * c)) - e5;
        if k.is_nan() || k <= 0.0 {
            return Err(FeatureError::NotAnEllipse {
                what: "quadric to centred moments",
                reason: "imaginary or degenerate ellipse (k <= 0)",
            });
        }
        let n = qa_inv * (k / 4.0);
        Ok(EllipseCentred {
            xc: c.x,
            yc: c.y,
            n20: n[(0, 0)],
            n11: n[(0, 1)],
            n02: n[(1, 1)],
        })
    }
}

/// An ellipse as its centre and normalized centred moments `(xc, yc, n20, n11, n02)`,
/// `n_ij = μ_ij / m00` (the parametrization of ViSP's `vpFeatureEllipse`, math §5.3): the
/// region `{(p − c)ᵀ (4N)⁻¹ (p − c) ≤ 1}`, `N = [[n20, n11], [n11, n02]]`.
///
/// Units are those of the coordinates (normalized for [`interaction`](Self::interaction);
/// [`rescaled`](Self::rescaled) converts: `Xc = f xc`, `N_ij = f² n_ij`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EllipseCentred {
    /// Centre abscissa.
    pub xc: f64,
    /// Centre ordinate.
    pub yc: f64,
    /// `μ20 / m00`.
    pub n20: f64,
    /// `μ11 / m00`.
    pub n11: f64,
    /// `μ02 / m00`.
    pub n02: f64,
}

impl EllipseCentred {
    /// `[xc, yc, n20, n11, n02]`.
    pub fn to_array(&self) -> [f64; 5] {
        [self.xc, self.yc, self.n20, self.n11, self.n02]
    }

    /// The same ellipse in coordinates scaled by `s`: centre × s, moments × s².
    pub fn rescaled(&self, s: f64) -> Self {
        EllipseCentred {
            xc: s * self.xc,
            yc: s * self.yc,
            n20: s * s * self.n20,
            n11: s * s * self.n11,
            n02: s * s * self.n02,
        }
    }

    /// The area `m00 = 4π sqrt(n20 n02 − n11²)`.
    pub fn area(&self) -> f64 {
        4.0 * std::f64::consts::PI * (self.n20 * self.n02 - self.n11 * self.n11).sqrt()
    }

    /// The paper's quadric form, same units (math §5.3): `E1 = n20/n02`,
    /// `E2 = −2 n11/n02`, `E3 = −2 xc + 2 (n11/n02) yc`, `E4 = (n11 xc − n20 yc)/n02`,
    /// `E5 = (n02 xc² − 2 n11 xc yc + n20 yc² − 4 (n20 n02 − n11²))/n02`.
    ///
    /// # Errors
    /// [`FeatureError::NotAnEllipse`] unless `N` is positive definite.
    pub fn to_quadric(&self) -> Result<EllipseQuadric, FeatureError> {
        let EllipseCentred {
            xc,
            yc,
            n20,
            n11,
            n02,
        } = *self;
        let det = n20 * n02 - n11 * n11;
        if n02.is_nan() || det.is_nan() || n02 <= 0.0 || det <= 0.0 {
            return Err(FeatureError::NotAnEllipse {
                what: "centred moments to quadric",
                reason: "the moment matrix N is not positive definite",
            });
        }
        Ok(EllipseQuadric {
            e: [
                n20 / n02,
                -2.0 * n11 / n02,
                -2.0 * xc + 2.0 * (n11 / n02) * yc,
                (n11 * xc - n20 * yc) / n02,
                (n02 * xc * xc - 2.0 * n11 * xc * yc + n20 * yc * yc - 4.0 * det) / n02,
            ],
        })
    }

    /// The 5 × 6 interaction matrix of `(xc, yc, n20, n11, n02)` in **normalized**
    /// coordinates, for an ellipse whose 3D contour lies on `plane` (math §5.3, the form of
    /// ViSP's `vpFeatureEllipse`), `ζ = a xc + b yc + c`.
    pub fn interaction(&self, plane: &Plane) -> [[f64; 6]; 5] {
        let EllipseCentred {
            xc,
            yc,
            n20,
            n11,
            n02,
        } = *self;
        let Plane { a, b, c } = *plane;
        let z = a * xc + b * yc + c;
        let [centre_x, centre_y] = crate::moments::centre_rows([xc, yc], [n20, n11, n02], plane);
        [
            centre_x,
            centre_y,
            [
                -2.0 * (a * n20 + b * n11),
                0.0,
                2.0 * ((z + a * xc) * n20 + b * xc * n11),
                2.0 * (yc * n20 + xc * n11),
                -4.0 * xc * n20,
                2.0 * n11,
            ],
            [
                -(a * n11 + b * n02),
                -(a * n20 + b * n11),
                a * yc * n20 + (3.0 * z - c) * n11 + b * xc * n02,
                3.0 * yc * n11 + xc * n02,
                -yc * n20 - 3.0 * xc * n11,
                n02 - n20,
            ],
            [
                0.0,
                -2.0 * (a * n11 + b * n02),
                2.0 * ((z + b * yc) * n02 + a * yc * n11),
                4.0 * yc * n02,
                -2.0 * (yc * n11 + xc * n02),
                -2.0 * n11,
            ],
        ]
    }
}

/// Where a [`PlanarEllipse`] takes the plane of its 3D contour from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EllipsePlane {
    /// The paper's Algorithm 1: the state carries `count` points with depth of the object's
    /// plane, and the plane is re-identified from them ([`PlaneFit`]) at every evaluation.
    FromPoints {
        /// Number of points `l` (at least 3, not collinear in the image).
        count: usize,
        /// The identification and its conditioning threshold.
        fit: PlaneFit,
    },
    /// The state carries the plane `(a, b, c)` itself, propagated by its dynamics (math
    /// eq. 4.3).
    Propagated,
}

/// The paper's Algorithm 1: an image ellipse in the quadric form `(E1..E5)` (pixels)
/// integrated with its rates (math eq. 5.2), the plane of its 3D contour known from the
/// rest of the state.
///
/// State layout:
/// - [`EllipsePlane::FromPoints`]: `(E1, .., E5, X_1, Y_1, z_1, .., X_l, Y_l, z_l)`; the
///   points part evolves as [`Points`]; `(A, B, C)` is re-identified from the current points
///   at every evaluation of the rate (so the plane seen by RK4's stages is that of the
///   stage's points).
/// - [`EllipsePlane::Propagated`]: `(E1, .., E5, a, b, c)`; the plane evolves by (4.3).
///
/// `E` and the points' `X, Y` are measured; depths and the plane are hidden.
///
/// [`displace`](RigidFeature::displace) is exact: the points (or the plane) move rigidly and the
/// ellipse moves **through its conic**, `Q' = Gᵀ Q G` with the homography induced by the
/// plane (fitted from the points before the motion) — no re-fit of the ellipse from points,
/// so the closed-form solvers propagate an ellipse that is exact whenever the plane is.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanarEllipse {
    focal_px: f64,
    plane: EllipsePlane,
    points: Points,
}

impl PlanarEllipse {
    /// Algorithm 1: the ellipse plus `count` points with depth that carry its plane.
    pub fn with_points(camera: Camera, count: usize, fit: PlaneFit) -> Self {
        PlanarEllipse {
            focal_px: camera.focal_px(),
            plane: EllipsePlane::FromPoints { count, fit },
            points: Points::new(camera, count),
        }
    }

    /// The ellipse plus its plane `(a, b, c)` propagated by (4.3).
    pub fn with_propagated_plane(camera: Camera) -> Self {
        PlanarEllipse {
            focal_px: camera.focal_px(),
            plane: EllipsePlane::Propagated,
            points: Points::new(camera, 0),
        }
    }

    /// Where the plane comes from.
    pub fn plane_source(&self) -> EllipsePlane {
        self.plane
    }

    /// The ellipse part of `state`.
    pub fn ellipse(&self, state: &[f64]) -> EllipseQuadric {
        EllipseQuadric::new([state[0], state[1], state[2], state[3], state[4]])
    }

    /// The plane of the 3D contour at `state`: fitted from the points, or read from the state.
    ///
    /// # Errors
    /// A wrong state length, or a refused plane fit (too few or collinear points, with the
    /// condition number).
    pub fn plane(&self, state: &[f64]) -> Result<Plane, FeatureError> {
        CoreError::check_len("state", self.dim(), state)?;
        match self.plane {
            EllipsePlane::FromPoints { fit, .. } => fit.plane_of_state(self.focal_px, &state[5..]),
            EllipsePlane::Propagated => Ok(Plane::new(state[5], state[6], state[7])),
        }
    }
}

impl Feature for PlanarEllipse {
    fn part_noun(&self) -> PartNoun {
        PartNoun::new("ellipse", "ellipses")
    }

    /// None: the measured components are the ellipse's moments, not image positions.
    fn image_points(&self, _state: &[f64], _visit: &mut dyn FnMut(usize, f64, f64)) {}

    fn name(&self) -> String {
        match self.plane {
            EllipsePlane::FromPoints { count, .. } => format!("planar-ellipse(points {count})"),
            EllipsePlane::Propagated => "planar-ellipse(plane)".into(),
        }
    }

    fn dim(&self) -> usize {
        match self.plane {
            EllipsePlane::FromPoints { count, .. } => 5 + 3 * count,
            EllipsePlane::Propagated => 8,
        }
    }

    fn component_kind(&self, index: usize) -> ComponentKind {
        match (index, self.plane) {
            (0..5, _) => ComponentKind::Measured,
            (_, EllipsePlane::FromPoints { .. }) => self.points.component_kind(index - 5),
            (_, EllipsePlane::Propagated) => ComponentKind::Hidden,
        }
    }

    fn component_name(&self, index: usize) -> String {
        match (index, self.plane) {
            (0..5, _) => format!("E{}", index + 1),
            (_, EllipsePlane::FromPoints { .. }) => self.points.component_name(index - 5),
            (_, EllipsePlane::Propagated) => ["a", "b", "c"][(index - 5) % 3].into(),
        }
    }

    fn check_state(&self, state: &[f64]) -> Result<(), CoreError> {
        CoreError::check_len("state", self.dim(), state)?;
        CoreError::check_finite("state", state)?;
        if let EllipsePlane::FromPoints { .. } = self.plane {
            self.points.check_state(&state[5..])?;
        }
        self.plane(state)?;
        self.ellipse(state).to_centred()?;
        Ok(())
    }

    fn rate(&self, state: &[f64], twist: &Twist, out: &mut [f64]) -> Result<(), CoreError> {
        CoreError::check_len("rate output", self.dim(), out)?;
        let plane = self.plane(state)?;
        out[..5].copy_from_slice(&self.ellipse(state).rate(&plane, self.focal_px, twist));
        match self.plane {
            EllipsePlane::FromPoints { .. } => {
                self.points.rate(&state[5..], twist, &mut out[5..])?
            }
            EllipsePlane::Propagated => {
                let r = plane.rate(twist);
                out[5..].copy_from_slice(&[r.a, r.b, r.c]);
            }
        }
        Ok(())
    }

    fn interaction(&self, state: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
        CoreError::check_len("interaction output", 6 * self.dim(), out)?;
        let plane = self.plane(state)?;
        let rows = self.ellipse(state).interaction(&plane, self.focal_px);
        for (o, row) in out[..30].chunks_exact_mut(6).zip(rows.iter()) {
            o.copy_from_slice(row);
        }
        match self.plane {
            EllipsePlane::FromPoints { .. } => {
                self.points.interaction(&state[5..], &mut out[30..])?
            }
            EllipsePlane::Propagated => {
                for (o, row) in out[30..]
                    .chunks_exact_mut(6)
                    .zip(plane.interaction().iter())
                {
                    o.copy_from_slice(row);
                }
            }
        }
        Ok(())
    }

    fn rigid(&self) -> Option<&dyn RigidFeature> {
        Some(self)
    }
}

impl RigidFeature for PlanarEllipse {
    /// Exact: points (or plane) moved rigidly, the ellipse through its conic
    /// ([`EllipseQuadric::displaced`]) with the plane before the motion.
    fn displace(&self, state: &mut [f64], motion: &Isometry3<f64>) -> Result<(), CoreError> {
        let plane = self.plane(state)?;
        let moved = self
            .ellipse(state)
            .displaced(&plane, self.focal_px, motion)?;
        match self.plane {
            EllipsePlane::FromPoints { .. } => self.points.displace(&mut state[5..], motion)?,
            EllipsePlane::Propagated => {
                let p = plane.displaced(motion)?;
                state[5..].copy_from_slice(&[p.a, p.b, p.c]);
            }
        }
        state[..5].copy_from_slice(&moved.e);
        Ok(())
    }
}
