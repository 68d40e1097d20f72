//! Round trips of exact points through the lenses, Jacobians, f32, a user's lens.

use crate::support::*;
use nalgebra::Point3;
use vislink_camera::{
    CalibratedCamera, CameraError, Intrinsics, InvertibleRegion, Lens, NoDistortion, PlumbBob,
    RegionLimit, newton_undistort_counted,
};

/// Projects exact camera-frame points to raw pixels and back to normalized coordinates over the
/// camera's whole region (at most 85° off the axis); returns the largest error in normalized
/// units, relative to `max(1, r)`.
fn round_trip_error(camera: &CalibratedCamera, seed: u64, count: usize) -> f64 {
    let mut rng = Rng::seed_from_u64(seed);
    let radius = sampling_radius(camera.region().radius);
    let mut worst: f64 = 0.0;
    for i in 0..count {
        // The first point is on the axis, the second at the region's edge.
        let (x, y) = match i {
            0 => (0.0, 0.0),
            1 => (radius * 0.6, -radius * 0.8),
            _ => normalized_in_disc(&mut rng, radius),
        };
        let p = point_at(&mut rng, (x, y));
        let (u, v) = camera.project(&p).unwrap();
        let (bx, by) = camera.raw_to_normalized(u, v).unwrap();
        let error = (bx - p.x / p.z).abs().max((by - p.y / p.z).abs());
        worst = worst.max(error / x.hypot(y).max(1.0));
    }
    worst
}

#[test]
fn projected_points_undistort_to_1e_12_over_the_image() {
    for (name, camera, limit) in [
        ("plumb_bob", plumb_bob_camera(), RegionLimit::ImageCorners),
        ("equidistant", fisheye_camera(), RegionLimit::Unbounded),
    ] {
        let region = camera.region();
        assert_eq!(region.limit, limit, "{name}");
        let worst = round_trip_error(&camera, 7, 20_000);
        println!(
            "{name}: region r <= {:.4} ({}), worst round-trip error {worst:.2e}",
            region.radius, region.limit
        );
        assert!(worst <= 1e-12, "{name}: {worst:e}");
    }
    // Every image corner of the plumb-bob camera is inside its region, and the farthest one
    // is on its edge.
    let camera = plumb_bob_camera();
    let (w, h) = camera.image_size().unwrap();
    let mut farthest: f64 = 0.0;
    for (u, v) in [(0.0, 0.0), (w, 0.0), (0.0, h), (w, h)] {
        let (x, y) = camera.raw_to_normalized(u, v).unwrap();
        farthest = farthest.max(x.hypot(y));
    }
    assert_eq!(farthest, camera.region().radius);
}

#[test]
fn newton_iterations_stay_few_over_the_image() {
    let camera = plumb_bob_camera();
    let mut rng = Rng::seed_from_u64(11);
    let (mut total, mut most) = (0, 0);
    let count = 10_000;
    for _ in 0..count {
        let (x, y) = normalized_in_disc(&mut rng, sampling_radius(camera.region().radius));
        let (xd, yd) = camera.lens().distort(x, y);
        let ((bx, by), iterations) = newton_undistort_counted(camera.lens(), xd, yd).unwrap();
        assert!((bx - x).abs() <= 1e-12 && (by - y).abs() <= 1e-12);
        total += iterations;
        most = most.max(iterations);
    }
    println!(
        "plumb_bob Newton iterations over the image: mean {:.2}, most {most}",
        total as f64 / count as f64
    );
    assert!(most <= 8, "{most}");
}

/// Lens-only round trips up to the lens's own region (no image to cut it).
#[test]
fn lenses_round_trip_to_1e_12_up_to_their_fold() {
    let lenses: [(&str, Box<dyn Lens>); 2] = [
        ("folding plumb_bob", Box::new(folding_plumb_bob())),
        ("folding equidistant", Box::new(folding_fisheye())),
    ];
    for (name, lens) in lenses {
        let region = lens.region();
        // The folding plumb bob's small tangential terms move its fold a little inside the
        // radial one: the limit is then the fold of the whole map.
        assert!(
            matches!(
                region.limit,
                RegionLimit::Monotonicity | RegionLimit::Fold { .. }
            ),
            "{name}: {}",
            region.limit
        );
        let mut rng = Rng::seed_from_u64(3);
        let mut worst: f64 = 0.0;
        for i in 0..20_000 {
            let (x, y) = if i == 0 {
                (region.radius, 0.0)
            } else {
                normalized_in_disc(&mut rng, region.radius)
            };
            let (xd, yd) = lens.distort(x, y);
            let (bx, by) = lens.undistort(xd, yd).unwrap();
            worst = worst.max((bx - x).abs().max((by - y).abs()));
        }
        println!(
            "{name}: region r <= {:.6}, worst error {worst:.2e}",
            region.radius
        );
        assert!(worst <= 1e-12, "{name}: {worst:e}");
    }
}

/// The unbounded fisheye, up to 89.9° off the axis: relative to `max(1, r)`, since `r = tan θ`
/// grows without bound.
#[test]
fn the_fisheye_inverts_up_to_nearly_90_degrees() {
    let lens = fisheye();
    assert_eq!(lens.region().limit, RegionLimit::Unbounded);
    let mut rng = Rng::seed_from_u64(5);
    let mut worst: f64 = 0.0;
    for _ in 0..20_000 {
        let theta = rng.random_range(0.0..89.9_f64.to_radians());
        let a = rng.random_range(0.0..std::f64::consts::TAU);
        let r = theta.tan();
        let (x, y) = (r * a.cos(), r * a.sin());
        let (xd, yd) = lens.distort(x, y);
        let (bx, by) = lens.undistort(xd, yd).unwrap();
        worst = worst.max((bx - x).abs().max((by - y).abs()) / r.max(1.0));
    }
    println!("equidistant to 89.9 degrees: worst relative error {worst:.2e}");
    assert!(worst <= 1e-12, "{worst:e}");
}

/// The analytic Jacobians against central differences of `distort`.
#[test]
fn lens_jacobians_match_central_differences() {
    let lenses: [(&str, Box<dyn Lens>); 4] = [
        ("plumb_bob", Box::new(plumb_bob())),
        ("folding plumb_bob", Box::new(folding_plumb_bob())),
        ("equidistant", Box::new(fisheye())),
        ("folding equidistant", Box::new(folding_fisheye())),
    ];
    let step = 1e-6;
    for (name, lens) in lenses {
        let radius = lens.region().radius.min(2.0);
        let mut rng = Rng::seed_from_u64(9);
        let mut worst: f64 = 0.0;
        for i in 0..2000 {
            let (x, y) = match i {
                0 => (0.0, 0.0),
                1 => (1e-9, -2e-9),
                _ => normalized_in_disc(&mut rng, radius),
            };
            let jacobian = lens.jacobian(x, y);
            for (column, (dx, dy)) in [(step, 0.0), (0.0, step)].into_iter().enumerate() {
                let plus = lens.distort(x + dx, y + dy);
                let minus = lens.distort(x - dx, y - dy);
                let numeric = [
                    (plus.0 - minus.0) / (2.0 * step),
                    (plus.1 - minus.1) / (2.0 * step),
                ];
                for row in 0..2 {
                    worst = worst.max((jacobian[row][column] - numeric[row]).abs());
                }
            }
        }
        println!("{name}: worst Jacobian difference {worst:.2e}");
        assert!(worst <= 1e-7, "{name}: {worst:e}");
    }
}

#[test]
fn f32_cameras_round_trip_at_f32_precision() {
    let [k1, k2, p1, p2, k3] = PLUMB_BOB_K.map(|k| k as f32);
    let [fx, fy, u0, v0] = PLUMB_BOB_INTRINSICS.map(|k| k as f32);
    let plumb = CalibratedCamera::<f32>::new(
        Intrinsics::new(fx, fy, u0, v0).unwrap(),
        Box::new(PlumbBob::new(k1, k2, p1, p2, k3).unwrap()),
        Some((640.0, 480.0)),
    )
    .unwrap();
    let [k1, k2, k3, k4] = FISHEYE_K.map(|k| k as f32);
    let [fx, fy, u0, v0] = FISHEYE_INTRINSICS.map(|k| k as f32);
    let fish = CalibratedCamera::<f32>::new(
        Intrinsics::new(fx, fy, u0, v0).unwrap(),
        Box::new(vislink_camera::Equidistant::new(k1, k2, k3, k4).unwrap()),
        Some((848.0, 800.0)),
    )
    .unwrap();
    for (name, camera) in [("plumb_bob", plumb), ("equidistant", fish)] {
        let mut rng = Rng::seed_from_u64(13);
        let radius = sampling_radius(f64::from(camera.region().radius));
        let mut worst: f64 = 0.0;
        for _ in 0..10_000 {
            let (x, y) = normalized_in_disc(&mut rng, radius * 0.999);
            let z = rng.random_range(0.3..8.0) as f32;
            let p = Point3::new(x as f32 * z, y as f32 * z, z);
            let (u, v) = camera.project(&p).unwrap();
            let (bx, by) = camera.raw_to_normalized(u, v).unwrap();
            let (ex, ey) = (p.x / p.z, p.y / p.z);
            let error = f64::from((bx - ex).abs().max((by - ey).abs()));
            // The inverse's condition: an error ε in θ = atan r is (1 + r²) ε in r.
            let r2 = x * x + y * y;
            worst = worst.max(error / (f64::from(f32::EPSILON) * (1.0 + r2)));
        }
        println!("{name} in f32: worst round-trip error {worst:.2} ε (1 + r²)");
        assert!(worst <= 16.0, "{name}: {worst}");
    }
}

/// A lens of the user's own, with only the required methods: the division model
/// `(xd, yd) = (x, y) / (1 + λ r²)`, inverted by the default Newton iteration.
#[derive(Debug)]
struct Division {
    lambda: f64,
}

impl Lens for Division {
    fn name(&self) -> &'static str {
        "division"
    }

    fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        let s = 1.0 / (1.0 + self.lambda * (x * x + y * y));
        (s * x, s * y)
    }

    fn jacobian(&self, x: f64, y: f64) -> [[f64; 2]; 2] {
        let d = 1.0 + self.lambda * (x * x + y * y);
        let (s, q) = (1.0 / d, -2.0 * self.lambda / (d * d));
        [[s + q * x * x, q * x * y], [q * x * y, s + q * y * y]]
    }

    /// `ρ(r) = r / (1 + λ r²)` increases up to `r = 1 / sqrt(λ)`; keep to half of it.
    fn region(&self) -> InvertibleRegion {
        let radius = 0.5 / self.lambda.sqrt();
        InvertibleRegion {
            radius,
            distorted_radius: radius / (1.0 + self.lambda * radius * radius),
            limit: RegionLimit::Monotonicity,
        }
    }
}

#[test]
fn a_users_lens_inverts_with_the_default_newton() {
    let lens: Box<dyn Lens> = Box::new(Division { lambda: 0.2 });
    let camera = camera([500.0, 500.0, 320.0, 240.0], lens, (640.0, 480.0));
    let worst = round_trip_error(&camera, 17, 5000);
    assert!(worst <= 1e-12, "{worst:e}");
    // Shared between threads.
    std::thread::scope(|scope| {
        scope.spawn(|| camera.raw_to_normalized(10.0, 20.0).unwrap());
    });
}

/// Without distortion and with `fx = fy = f`, the feature state is the paper's
/// `X = f x/z, Y = f y/z`, relative to the principal point.
#[test]
fn the_ideal_camera_gives_the_pinhole_state() {
    let f = 800.0;
    let camera = camera([f, f, 320.0, 240.0], Box::new(NoDistortion), (640.0, 480.0));
    assert_eq!(camera.region().limit, RegionLimit::ImageCorners);
    let mut rng = Rng::seed_from_u64(23);
    for _ in 0..1000 {
        let n = normalized_in_disc(&mut rng, 0.4);
        let p = point_at(&mut rng, n);
        let (u, v) = camera.project(&p).unwrap();
        let (x_px, y_px) = camera.raw_to_state(u, v).unwrap();
        assert!((x_px - f * p.x / p.z).abs() <= 1e-9 && (y_px - f * p.y / p.z).abs() <= 1e-9);
        assert!((u - x_px - 320.0).abs() <= 1e-9 && (v - y_px - 240.0).abs() <= 1e-9);
        let (bu, bv) = camera.state_to_raw(x_px, y_px).unwrap();
        assert!((bu - u).abs() <= 1e-9 && (bv - v).abs() <= 1e-9);
    }
}

#[test]
fn the_state_is_the_normalized_point_scaled_by_fx() {
    let camera = plumb_bob_camera();
    let [fx, ..] = PLUMB_BOB_INTRINSICS;
    let p = Point3::new(0.12, -0.07, 1.3);
    let (u, v) = camera.project(&p).unwrap();
    let (x_px, y_px) = camera.raw_to_state(u, v).unwrap();
    assert!((x_px - fx * p.x / p.z).abs() <= 1e-9);
    assert!((y_px - fx * p.y / p.z).abs() <= 1e-9);
    let (bu, bv) = camera.state_to_raw(x_px, y_px).unwrap();
    assert!((bu - u).abs() <= 1e-9 && (bv - v).abs() <= 1e-9);
}

#[test]
fn visibility_is_the_image_rectangle() {
    let camera = plumb_bob_camera();
    assert!(camera.is_visible(0.0, 0.0));
    assert!(camera.is_visible(639.9, 479.9));
    assert!(!camera.is_visible(640.0, 100.0));
    assert!(!camera.is_visible(100.0, -0.1));
    assert!(!camera.is_visible(f64::NAN, 100.0));
}

#[test]
fn invalid_input_is_refused_with_typed_errors() {
    for (fx, fy) in [
        (0.0, 800.0),
        (800.0, -1.0),
        (f64::NAN, 800.0),
        (f64::INFINITY, 800.0),
    ] {
        let error = Intrinsics::new(fx, fy, 320.0, 240.0).unwrap_err();
        assert!(
            matches!(error, CameraError::InvalidParameter { .. }),
            "{error}"
        );
        assert!(error.to_string().contains("focal length"), "{error}");
    }
    assert!(Intrinsics::new(800.0, 800.0, f64::NAN, 240.0).is_err());
    assert!(PlumbBob::new(f64::NAN, 0.0, 0.0, 0.0, 0.0).is_err());
    let camera = plumb_bob_camera();
    for p in [
        Point3::new(0.0, 0.0, 0.0),
        Point3::new(0.1, 0.0, -1.0),
        Point3::new(f64::NAN, 0.0, 1.0),
    ] {
        let error = camera.project(&p).unwrap_err();
        assert!(matches!(error, CameraError::NotInFront { .. }), "{error}");
    }
    for (u, v) in [(f64::NAN, 0.0), (0.0, f64::INFINITY)] {
        let error = camera.raw_to_normalized(u, v).unwrap_err();
        assert!(
            matches!(error, CameraError::InvalidParameter { .. }),
            "{error}"
        );
    }
    let size = CalibratedCamera::new(
        Intrinsics::new(800.0, 800.0, 320.0, 240.0).unwrap(),
        Box::new(NoDistortion),
        Some((0.0, 480.0)),
    );
    assert!(matches!(size, Err(CameraError::InvalidParameter { .. })));
}
