//! The invertible region: where it ends (measured on `distort` itself, by differences), and
//! what is refused beyond it.

use crate::support::*;
use nalgebra::Point3;
use vislink_camera::{
    CalibratedCamera, CameraError, Equidistant, Intrinsics, Lens, MIN_RADIAL_SLOPE, NoDistortion,
    PlumbBob, RegionLimit,
};

/// The radial map of a lens along the x axis, `ρ(r) = |distort(r, 0)|`.
fn rho(lens: &dyn Lens, r: f64) -> f64 {
    let (xd, yd) = lens.distort(r, 0.0);
    xd.hypot(yd)
}

#[test]
fn the_plumb_bob_region_ends_where_the_radial_slope_reaches_its_floor() {
    let [k1, k2, _, _, k3] = FOLDING_PLUMB_BOB_K;
    // The radial part alone: the region is set by it.
    let lens = PlumbBob::new(k1, k2, 0.0, 0.0, k3).unwrap();
    let region = Lens::<f64>::region(&lens);
    assert_eq!(region.limit, RegionLimit::Monotonicity);
    let h = 1e-6;
    let slope = |r: f64| (rho(&lens, r + h) - rho(&lens, r - h)) / (2.0 * h);
    assert!((slope(region.radius) - MIN_RADIAL_SLOPE).abs() <= 1e-8);
    assert!((rho(&lens, region.radius) - region.distorted_radius).abs() <= 1e-14);
    // Increasing, faster than the floor, all the way there.
    let mut previous = 0.0;
    for i in 1..=10_000 {
        let r = region.radius * f64::from(i) / 10_000.0;
        assert!(rho(&lens, r) > previous);
        assert!(slope(r * (1.0 - 1e-6)) >= MIN_RADIAL_SLOPE, "{r}");
        previous = rho(&lens, r);
    }
    // Beyond the fold the map comes back: two radii share a distorted radius.
    let beyond = 1.9 * region.radius;
    assert!(slope(beyond) < 0.0, "{}", slope(beyond));
}

#[test]
fn the_equidistant_region_ends_where_the_angle_slope_reaches_its_floor() {
    let lens = folding_fisheye();
    let region = Lens::<f64>::region(&lens);
    assert_eq!(region.limit, RegionLimit::Monotonicity);
    let theta_max = region.radius.atan();
    let h = 1e-6;
    let slope = |t: f64| (rho(&lens, (t + h).tan()) - rho(&lens, (t - h).tan())) / (2.0 * h);
    assert!((slope(theta_max) - MIN_RADIAL_SLOPE).abs() <= 1e-8);
    assert!((rho(&lens, region.radius) - region.distorted_radius).abs() <= 1e-14);
    // k1 = −0.3: dθd/dθ = 1 − 0.9 θ², the floor at θ = sqrt(0.95 / 0.9).
    assert!((theta_max - (0.95_f64 / 0.9).sqrt()).abs() <= 1e-12);
    // A lens that increases up to 90°: unbounded, distorted radius θd(π/2).
    let region = Lens::<f64>::region(&fisheye());
    assert_eq!(region.limit, RegionLimit::Unbounded);
    assert!(region.radius.is_infinite());
    assert!(
        (region.distorted_radius - fisheye().theta_d(std::f64::consts::FRAC_PI_2)).abs() < 1e-15
    );
}

/// The region in the error message: what it is and what sets it.
fn assert_outside(error: CameraError, limit: RegionLimit, lens: &str) {
    let message = error.to_string();
    match error {
        CameraError::OutsideRegion {
            limit: got,
            lens: name,
            ..
        } => {
            assert_eq!(got, limit, "{message}");
            assert_eq!(name, lens, "{message}");
        }
        other => panic!("expected OutsideRegion, got {other}"),
    }
    assert!(message.contains("invertible region"), "{message}");
    assert!(message.contains(&limit.to_string()), "{message}");
}

#[test]
fn pixels_and_points_beyond_the_fold_are_refused() {
    for lens in [
        Box::new(folding_plumb_bob()) as Box<dyn Lens>,
        Box::new(folding_fisheye()),
    ] {
        let name = lens.name();
        let region = lens.region();
        let camera = CalibratedCamera::new(
            Intrinsics::new(300.0, 300.0, 320.0, 240.0).unwrap(),
            lens,
            None,
        )
        .unwrap();
        assert_eq!(camera.region(), region);
        // A point beyond the fold cannot be projected: its pixel would also be that of a
        // point inside.
        let p = Point3::new(1.05 * region.radius, 0.0, 1.0);
        assert_outside(camera.project(&p).unwrap_err(), region.limit, name);
        // A pixel whose distorted radius no point of the region reaches.
        let u = 320.0 + 300.0 * region.distorted_radius * 1.01;
        assert_outside(
            camera.raw_to_normalized(u, 240.0).unwrap_err(),
            region.limit,
            name,
        );
        assert_outside(
            camera
                .lens()
                .undistort(0.0, -1.01 * region.distorted_radius)
                .unwrap_err(),
            region.limit,
            name,
        );
        // Just inside, both ways.
        let p = Point3::new(0.0, 0.999 * region.radius, 1.0);
        let (u, v) = camera.project(&p).unwrap();
        let (x, y) = camera.raw_to_normalized(u, v).unwrap();
        assert!(x.abs() <= 1e-12 && (y - 0.999 * region.radius).abs() <= 1e-12);
    }
}

#[test]
fn a_fold_inside_the_image_is_refused() {
    // Wide pixels: the image corners lie beyond the fold of the lens, so two points of the
    // image would share a pixel.
    for lens in [
        Box::new(folding_plumb_bob()) as Box<dyn Lens>,
        Box::new(folding_fisheye()),
    ] {
        let name = lens.name();
        let error = CalibratedCamera::new(
            Intrinsics::new(300.0, 300.0, 320.0, 240.0).unwrap(),
            lens,
            Some((640.0, 480.0)),
        )
        .unwrap_err();
        let message = error.to_string();
        assert!(
            matches!(error, CameraError::FoldsInImage { lens, .. } if lens == name),
            "{message}"
        );
        assert!(message.contains("folds inside the image"), "{message}");
        assert!(message.contains("fold of the"), "{message}");
    }
}

#[test]
fn beyond_the_image_corners_nothing_is_trusted() {
    let camera = plumb_bob_camera();
    let region = camera.region();
    assert_eq!(region.limit, RegionLimit::ImageCorners);
    assert!(region.radius < Lens::<f64>::region(&plumb_bob()).radius);
    assert_outside(
        camera.raw_to_normalized(-300.0, -300.0).unwrap_err(),
        RegionLimit::ImageCorners,
        "plumb_bob",
    );
    let p = Point3::new(1.02 * region.radius, 0.0, 1.0);
    assert_outside(
        camera.project(&p).unwrap_err(),
        RegionLimit::ImageCorners,
        "plumb_bob",
    );
    // Outside the image but inside the corners' disc: projected, not visible.
    let p = Point3::new(0.45, 0.0, 1.0);
    let (u, v) = camera.project(&p).unwrap();
    assert!(!camera.is_visible(u, v), "{u} {v}");
}

#[test]
fn the_ideal_lens_and_unbounded_lenses_refuse_nothing_finite() {
    let camera = CalibratedCamera::new(
        Intrinsics::new(800.0, 800.0, 0.0, 0.0).unwrap(),
        Box::new(NoDistortion),
        None,
    )
    .unwrap();
    assert_eq!(camera.region().limit, RegionLimit::Unbounded);
    let (x, y) = camera.raw_to_normalized(1e9, -1e9).unwrap();
    assert_eq!((x, y), (1.25e6, -1.25e6));
    let lens = Equidistant::new(0.0, 0.0, 0.0, 0.0).unwrap();
    let (x, _) = lens.undistort(1.5, 0.0).unwrap();
    assert!((x - 1.5_f64.tan()).abs() <= 1e-12 * x);
    assert_outside(
        lens.undistort(1.6, 0.0).unwrap_err(),
        RegionLimit::Unbounded,
        "equidistant",
    );
}
