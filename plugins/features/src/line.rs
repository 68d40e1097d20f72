//! Image lines `(ρ, θ)` with the plane that holds the 3D line (the classical form of
//! Espiau, Chaumette & Rives, derived and checked here against geometry; math §11.1).
//!
//! The image line is `X cos θ + Y sin θ = ρ` (pixels relative to the principal point; `ρ` in
//! pixels). The 3D line lies on its interpretation plane (through the optical centre, normal
//! `(cos θ, sin θ, −ρ/f)` in normalized coordinates) and on a second plane
//! `1/z = a x_n + b y_n + c` that does **not** hold the optical centre. Writing every image
//! point of the line as `(x, y) = ρ_n (cos θ, sin θ) + s (−sin θ, cos θ)` (`ρ_n = ρ/f`),
//! differentiating `x cos θ + y sin θ = ρ_n` along the point rows of math §1.2 with
//! `1/z = a x + b y + c`, and matching the terms in `s⁰` and `s¹` gives, with
//! `λ = a ρ_n cos θ + b ρ_n sin θ + c` (1/z at the foot of the normal) and
//! `μ = b cos θ − a sin θ`:
//!
//! ```text
//! L_ρ = [ −f λ cos θ, −f λ sin θ,  λ ρ,    (f + ρ²/f) sin θ,  −(f + ρ²/f) cos θ,   0 ]
//! L_θ = [   μ cos θ,    μ sin θ,  −μ ρ/f,   −(ρ/f) cos θ,       −(ρ/f) sin θ,      −1 ]
//! ```
//!
//! (with `f = 1` this is Chaumette's `L_ρ = [λ_ρ cθ, λ_ρ sθ, −λ_ρ ρ, (1+ρ²) sθ, −(1+ρ²) cθ, 0]`,
//! `L_θ = [λ_θ cθ, λ_θ sθ, −λ_θ ρ, −ρ cθ, −ρ sθ, −1]` for the plane `a x + b y + c z − 1 = 0`,
//! `λ_ρ = −λ`, `λ_θ = μ`).

use crate::{FeatureError, Plane};
use nalgebra::{Isometry3, Point3, Vector3};
use std::f64::consts::PI;
use vislink_core::{Camera, ComponentKind, CoreError, Feature, PartNoun, RigidFeature, Twist};

/// The image `(ρ, θ)` (pixels, radians) of the 3D line through `point` with direction
/// `direction` (camera frame, metres), for a camera of focal length `focal_px`.
///
/// `(ρ, θ)` and `(−ρ, θ + π)` are the same line; the one returned has `θ` within `π/2` of
/// `near_theta` (modulo 2π, then shifted into `(near_theta − π, near_theta + π]`), so that a
/// line followed along a motion keeps a continuous `θ`.
///
/// # Errors
/// [`FeatureError::Degenerate`] if the line passes through the optical centre (its image
/// is a point) or lies in the plane `z = 0` through it (its image is at infinity).
pub fn image_line(
    point: &Point3<f64>,
    direction: &Vector3<f64>,
    focal_px: f64,
    near_theta: f64,
) -> Result<(f64, f64), FeatureError> {
    let m = point.coords.cross(direction);
    let h = m.x.hypot(m.y);
    if !h.is_finite() || h <= 1e-14 * m.norm() {
        return Err(FeatureError::Degenerate {
            what: "image of a 3D line",
            reason: "the line passes through the optical centre or lies in its plane z = 0",
        });
    }
    let (mut theta, mut rho) = (m.y.atan2(m.x), -m.z / h);
    // Bring θ to within π of near_theta, then pick the sign closest to it.
    let wrap = |t: f64| t - 2.0 * PI * ((t - near_theta) / (2.0 * PI)).round();
    theta = wrap(theta);
    if (theta - near_theta).abs() > PI / 2.0 {
        theta = wrap(theta + PI);
        rho = -rho;
    }
    Ok((focal_px * rho, theta))
}

/// The 2 × 6 interaction matrix of the image line `(ρ, θ)` (ρ in pixels) whose 3D line lies on
/// `plane` (normalized `1/z = a x_n + b y_n + c`, not through the optical centre); see the
/// module documentation for the derivation. Rows `ρ, θ`; columns `Vx, Vy, Vz, Ωx, Ωy, Ωz`.
pub fn line_interaction(rho_px: f64, theta: f64, plane: &Plane, focal_px: f64) -> [[f64; 6]; 2] {
    let f = focal_px;
    let (s, c) = theta.sin_cos();
    let rho_n = rho_px / f;
    let lambda = plane.a * rho_n * c + plane.b * rho_n * s + plane.c;
    let mu = plane.b * c - plane.a * s;
    let k = f + rho_px * rho_px / f;
    [
        [
            -f * lambda * c,
            -f * lambda * s,
            lambda * rho_px,
            k * s,
            -k * c,
            0.0,
        ],
        [mu * c, mu * s, -mu * rho_n, -rho_n * c, -rho_n * s, -1.0],
    ]
}

/// An image line with the plane that holds its 3D line: state `(ρ, θ, a, b, c)`, `ρ` in
/// pixels, `θ` in radians (measured), the plane `1/z = a x_n + b y_n + c` (m⁻¹, hidden)
/// propagated by its dynamics (math eq. 4.3). This makes the system closed: `(ρ̇, θ̇)`
/// need only `(ρ, θ)` and the plane ([`line_interaction`]).
///
/// ```
/// use nalgebra::{Point3, Vector3};
/// use vislink_core::{Camera, Feature};
/// use vislink_features::{Plane, PlanarLine};
///
/// let line = PlanarLine::new(Camera::new(800.0)?);
/// // A horizontal 3D line 0.5 m below the optical axis, 4 m ahead, on the ground plane
/// // y = 0.5 (camera y down): 1/z = 2 y_n.
/// let state = line.state(
///     &Point3::new(0.0, 0.5, 4.0), &Vector3::x(), &Plane::new(0.0, 2.0, 0.0), 0.0)?;
/// assert!((state[0] - 100.0).abs() < 1e-12); // Y = 800 · 0.5 / 4
/// assert!((state[1] - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
/// # Ok::<(), vislink_features::FeatureError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanarLine {
    focal_px: f64,
}

impl PlanarLine {
    /// A line seen by `camera`.
    pub fn new(camera: Camera) -> Self {
        PlanarLine {
            focal_px: camera.focal_px(),
        }
    }

    /// The state `(ρ, θ, a, b, c)` of the 3D line through `point` with `direction` lying on
    /// `plane` (camera frame), `θ` chosen near `near_theta` ([`image_line`]).
    ///
    /// # Errors
    /// A degenerate image line, or a plane that does not hold the line (relative mismatch
    /// above 1e-9).
    pub fn state(
        &self,
        point: &Point3<f64>,
        direction: &Vector3<f64>,
        plane: &Plane,
        near_theta: f64,
    ) -> Result<[f64; 5], FeatureError> {
        let p = plane.vector();
        let on_plane = (p.dot(&point.coords) - 1.0).abs()
            + p.dot(direction).abs() * point.coords.norm() / direction.norm();
        if on_plane.is_nan() || on_plane > 1e-9 {
            return Err(FeatureError::Degenerate {
                what: "planar line state",
                reason: "the plane does not hold the 3D line",
            });
        }
        let (rho, theta) = image_line(point, direction, self.focal_px, near_theta)?;
        Ok([rho, theta, plane.a, plane.b, plane.c])
    }

    /// The 3D line of a state: a point on it and its direction (camera frame), as the
    /// intersection of the interpretation plane `m·p = 0`, `m = (cos θ, sin θ, −ρ/f)`, with
    /// `π·p = 1`: direction `u = m × π`, point `(u × m)/|u|²`.
    ///
    /// # Errors
    /// [`FeatureError::Degenerate`] if the two planes are parallel.
    pub fn line(&self, state: &[f64]) -> Result<(Point3<f64>, Vector3<f64>), FeatureError> {
        CoreError::check_len("state", 5, state)?;
        let (s, c) = state[1].sin_cos();
        let m = Vector3::new(c, s, -state[0] / self.focal_px);
        let p = Vector3::new(state[2], state[3], state[4]);
        let u = m.cross(&p);
        let n2 = u.norm_squared();
        if !n2.is_finite() || n2 <= 0.0 {
            return Err(FeatureError::Degenerate {
                what: "3D line of a planar line state",
                reason: "the plane is parallel to the interpretation plane",
            });
        }
        Ok((Point3::from(u.cross(&m) / n2), u))
    }
}

impl Feature for PlanarLine {
    fn part_noun(&self) -> PartNoun {
        PartNoun::new("line", "lines")
    }

    /// None: the measured components are the line's parameters, not image positions.
    fn image_points(&self, _state: &[f64], _visit: &mut dyn FnMut(usize, f64, f64)) {}

    fn name(&self) -> String {
        "planar-line".into()
    }

    fn dim(&self) -> usize {
        5
    }

    fn component_kind(&self, index: usize) -> ComponentKind {
        if index < 2 {
            ComponentKind::Measured
        } else {
            ComponentKind::Hidden
        }
    }

    fn component_name(&self, index: usize) -> String {
        ["rho", "theta", "a", "b", "c"][index % 5].into()
    }

    fn check_state(&self, state: &[f64]) -> Result<(), CoreError> {
        CoreError::check_len("state", 5, state)?;
        CoreError::check_finite("state", state)?;
        self.line(state)?;
        Ok(())
    }

    fn rate(&self, state: &[f64], twist: &Twist, out: &mut [f64]) -> Result<(), CoreError> {
        CoreError::check_len("state", 5, state)?;
        CoreError::check_len("rate output", 5, out)?;
        let plane = Plane::new(state[2], state[3], state[4]);
        let rows = line_interaction(state[0], state[1], &plane, self.focal_px);
        let v = twist.to_array();
        for (o, row) in out.iter_mut().zip(rows.iter()) {
            *o = row.iter().zip(&v).map(|(l, v)| l * v).sum();
        }
        let r = plane.rate(twist);
        out[2..].copy_from_slice(&[r.a, r.b, r.c]);
        Ok(())
    }

    fn interaction(&self, state: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
        CoreError::check_len("state", 5, state)?;
        CoreError::check_len("interaction output", 30, out)?;
        let plane = Plane::new(state[2], state[3], state[4]);
        let rows = line_interaction(state[0], state[1], &plane, self.focal_px);
        out[..6].copy_from_slice(&rows[0]);
        out[6..12].copy_from_slice(&rows[1]);
        for (o, row) in out[12..]
            .chunks_exact_mut(6)
            .zip(plane.interaction().iter())
        {
            o.copy_from_slice(row);
        }
        Ok(())
    }

    fn rigid(&self) -> Option<&dyn RigidFeature> {
        Some(self)
    }
}

impl RigidFeature for PlanarLine {
    /// Exact: the 3D line (intersection of the interpretation plane and the plane) and the
    /// plane are moved rigidly, then reprojected, `θ` kept continuous.
    fn displace(&self, state: &mut [f64], motion: &Isometry3<f64>) -> Result<(), CoreError> {
        let (point, direction) = self.line(state)?;
        let plane = Plane::new(state[2], state[3], state[4]).displaced(motion)?;
        let inverse = motion.inverse();
        let (rho, theta) = image_line(
            &(inverse * point),
            &(inverse * direction),
            self.focal_px,
            state[1],
        )?;
        state.copy_from_slice(&[rho, theta, plane.a, plane.b, plane.c]);
        Ok(())
    }
}
