//! Shared test fixtures: a seeded generator, realistic calibrations, the points to test on.

use nalgebra::Point3;
use vislink_camera::{CalibratedCamera, Equidistant, Intrinsics, Lens, PlumbBob};

/// The seeded generator (every run draws the same points): the workspace's one generator,
/// xoshiro256++, called directly.
pub use rand::{RngExt, SeedableRng};
pub use rand_xoshiro::Xoshiro256PlusPlus as Rng;

/// The plumb-bob calibration of the design example: a 640×480 camera with barrel distortion.
pub const PLUMB_BOB_K: [f64; 5] = [-0.28, 0.09, 0.001, -0.0005, -0.01];
/// Its intrinsics `fx, fy, u0, v0`.
pub const PLUMB_BOB_INTRINSICS: [f64; 4] = [812.4, 809.1, 331.7, 244.2];

/// A strong wide-angle plumb bob whose radial map folds at a finite radius.
pub const FOLDING_PLUMB_BOB_K: [f64; 5] = [-0.45, 0.05, 0.0008, -0.0004, 0.0];

/// A fisheye calibration (of the kind of a 848×800 tracking camera, whose image corners lie
/// beyond 90° off the axis, outside the fisheye circle): `k1..k4`.
pub const FISHEYE_K: [f64; 4] = [-0.0075, 0.043, -0.041, 0.0078];
/// Its intrinsics.
pub const FISHEYE_INTRINSICS: [f64; 4] = [286.2, 286.4, 421.3, 398.9];

/// An equidistant lens whose `θd(θ)` folds before 90°.
pub const FOLDING_FISHEYE_K: [f64; 4] = [-0.3, 0.0, 0.0, 0.0];

pub fn plumb_bob() -> PlumbBob {
    let [k1, k2, p1, p2, k3] = PLUMB_BOB_K;
    PlumbBob::new(k1, k2, p1, p2, k3).unwrap()
}

pub fn folding_plumb_bob() -> PlumbBob {
    let [k1, k2, p1, p2, k3] = FOLDING_PLUMB_BOB_K;
    PlumbBob::new(k1, k2, p1, p2, k3).unwrap()
}

pub fn fisheye() -> Equidistant {
    let [k1, k2, k3, k4] = FISHEYE_K;
    Equidistant::new(k1, k2, k3, k4).unwrap()
}

pub fn folding_fisheye() -> Equidistant {
    let [k1, k2, k3, k4] = FOLDING_FISHEYE_K;
    Equidistant::new(k1, k2, k3, k4).unwrap()
}

pub fn camera(intrinsics: [f64; 4], lens: Box<dyn Lens>, size: (f64, f64)) -> CalibratedCamera {
    let [fx, fy, u0, v0] = intrinsics;
    CalibratedCamera::new(Intrinsics::new(fx, fy, u0, v0).unwrap(), lens, Some(size)).unwrap()
}

/// The design example's camera.
pub fn plumb_bob_camera() -> CalibratedCamera {
    camera(PLUMB_BOB_INTRINSICS, Box::new(plumb_bob()), (640.0, 480.0))
}

/// The fisheye camera.
pub fn fisheye_camera() -> CalibratedCamera {
    camera(FISHEYE_INTRINSICS, Box::new(fisheye()), (848.0, 800.0))
}

/// A normalized point drawn uniformly in the disc of radius `radius` (its centre included:
/// the first point is the optical axis).
pub fn normalized_in_disc(rng: &mut Rng, radius: f64) -> (f64, f64) {
    let r = radius * rng.random::<f64>().sqrt();
    let a = rng.random_range(0.0..std::f64::consts::TAU);
    (r * a.cos(), r * a.sin())
}

/// A camera-frame point at depth `z` in `[0.3, 8)` m seen at the normalized point `(x, y)`.
pub fn point_at(rng: &mut Rng, (x, y): (f64, f64)) -> Point3<f64> {
    let z = rng.random_range(0.3..8.0);
    Point3::new(x * z, y * z, z)
}

/// The radius to draw test points in: the camera's region, at most 85° off the axis.
pub fn sampling_radius(region_radius: f64) -> f64 {
    region_radius.min(85.0_f64.to_radians().tan())
}
