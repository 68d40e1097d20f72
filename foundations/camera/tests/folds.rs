//! Distortions that fold, tangential terms included: the region stops before the fold, every
//! point of a grid inside it round-trips, every point outside is refused with a message that
//! says where the distortion folds, and the fold is real (two points share a distorted point).

use vislink_camera::{
    CalibratedCamera, CameraError, Intrinsics, InvertibleRegion, Lens, MIN_RADIAL_SLOPE,
    NoDistortion, PlumbBob, RegionLimit,
};

/// Calibrations whose distortion folds within 0.6 of the axis: tangential terms alone, and
/// with radial ones.
const FOLDING: [[f64; 5]; 5] = [
    [0.0, 0.0, 0.3, 0.0, 0.0],
    [0.0, 0.0, 0.5, 0.0, 0.0],
    [0.0, 0.0, 0.0, -0.3, 0.0],
    [-0.3, 0.1, 0.2, -0.15, 0.0],
    [0.1, 0.0, 0.3, 0.3, 0.0],
];

fn plumb_bob(k: [f64; 5]) -> PlumbBob {
    PlumbBob::new(k[0], k[1], k[2], k[3], k[4]).unwrap()
}

/// A camera of focal length 500 px, principal point at the origin, no image size.
fn camera_of(lens: Box<dyn Lens>) -> CalibratedCamera {
    CalibratedCamera::new(Intrinsics::new(500.0, 500.0, 0.0, 0.0).unwrap(), lens, None).unwrap()
}

/// The 121 × 121 grid of normalized points on `[-0.6, 0.6]²`, step 0.01.
fn grid() -> impl Iterator<Item = (f64, f64)> {
    (0..=120).flat_map(|i| (0..=120).map(move |j| (-0.6 + 0.01 * i as f64, -0.6 + 0.01 * j as f64)))
}

fn assert_fold_message(error: &CameraError) {
    let message = error.to_string();
    assert!(
        matches!(
            error,
            CameraError::OutsideRegion {
                limit: RegionLimit::Fold { .. },
                ..
            }
        ),
        "{message}"
    );
    assert!(
        message.contains("the fold of the distortion at normalized ("),
        "{message}"
    );
}

#[test]
fn folding_calibrations_round_trip_inside_their_region_and_refuse_outside() {
    for k in FOLDING {
        let lens = plumb_bob(k);
        let region = Lens::<f64>::region(&lens);
        assert!(
            matches!(region.limit, RegionLimit::Fold { .. }),
            "{k:?}: {}",
            region.limit
        );
        let camera = camera_of(Box::new(lens));
        let (mut accepted, mut refused) = (0, 0);
        let mut worst: f64 = 0.0;
        for (x, y) in grid() {
            match camera.normalized_to_raw(x, y) {
                Ok((u, v)) => {
                    let (bx, by) = camera.raw_to_normalized(u, v).unwrap();
                    worst = worst.max((bx - x).abs().max((by - y).abs()));
                    accepted += 1;
                }
                Err(error) => {
                    assert!(!region.contains(x, y), "{k:?} ({x}, {y}): {error}");
                    assert_fold_message(&error);
                    refused += 1;
                }
            }
        }
        println!(
            "{k:?}: region r <= {:.4} ({}); {accepted} grid points round-trip (worst {worst:.1e}), \
             {refused} refused",
            region.radius, region.limit
        );
        assert!(worst <= 1e-9, "{k:?}: {worst:e}");
        assert!(accepted > 1000 && refused > 0, "{k:?}");
    }
}

/// At the lens level too: a point inside the region comes back, and whatever `undistort`
/// answers is inside the region with the same distortion (the one point of the region that
/// has it).
#[test]
fn the_lens_inverse_never_answers_outside_its_region() {
    for k in FOLDING {
        let lens = plumb_bob(k);
        let region = Lens::<f64>::region(&lens);
        for (x, y) in grid() {
            let (xd, yd) = lens.distort(x, y);
            match lens.undistort(xd, yd) {
                Ok((bx, by)) => {
                    assert!(region.contains(bx, by), "{k:?} ({x}, {y})");
                    let (cx, cy) = lens.distort(bx, by);
                    assert!((cx - xd).abs().max((cy - yd).abs()) <= 1e-12);
                    if region.contains(x, y) {
                        assert!(
                            (bx - x).abs().max((by - y).abs()) <= 1e-9,
                            "{k:?} ({x}, {y})"
                        );
                    }
                }
                Err(error) => assert!(!region.contains(x, y), "{k:?} ({x}, {y}): {error}"),
            }
        }
    }
}

#[test]
fn the_tangential_fold_is_real_and_the_region_stops_at_it() {
    // p1 = 0.5: the point (-0.6, -0.6) shares its distorted point with one near the axis.
    let lens = plumb_bob([0.0, 0.0, 0.5, 0.0, 0.0]);
    let (xd, yd) = lens.distort(-0.6, -0.6);
    let (qx, qy) = lens.undistort(xd, yd).unwrap();
    let (cx, cy) = lens.distort(qx, qy);
    assert!((cx - xd).abs().max((cy - yd).abs()) <= 1e-12);
    assert!((qx + 0.6).hypot(qy + 0.6) > 0.5, "({qx}, {qy})");
    // The fold named by the region, measured on `distort` by central differences: the
    // Jacobian's least singular value there is at the floor, and above it just inside.
    for k in FOLDING {
        let lens = plumb_bob(k);
        let region = Lens::<f64>::region(&lens);
        let RegionLimit::Fold { x, y } = region.limit else {
            panic!("{k:?}: {}", region.limit);
        };
        let least = |s: f64| {
            let (px, py) = (s * x, s * y);
            let h = 1e-6;
            let column = |dx: f64, dy: f64| {
                let plus = lens.distort(px + dx, py + dy);
                let minus = lens.distort(px - dx, py - dy);
                (
                    (plus.0 - minus.0) / (2.0 * h),
                    (plus.1 - minus.1) / (2.0 * h),
                )
            };
            let ((a, c), (b, d)) = (column(h, 0.0), column(0.0, h));
            let det = a * d - b * c;
            let sum = a * a + b * b + c * c + d * d;
            ((sum - (sum * sum - 4.0 * det * det).max(0.0).sqrt()) / 2.0).sqrt()
        };
        assert!((x.hypot(y) - region.radius).abs() <= 1e-9 * region.radius);
        assert!(
            (least(1.0) - MIN_RADIAL_SLOPE).abs() <= 1e-6,
            "{k:?}: {}",
            least(1.0)
        );
        assert!(least(0.99) > MIN_RADIAL_SLOPE, "{k:?}");
    }
}

#[test]
fn the_reproductions_are_refused_naming_the_fold() {
    // p1 = 0.3, no image size: (-0.6, -0.6) is beyond the fold, refused both ways.
    let lens = plumb_bob([0.0, 0.0, 0.3, 0.0, 0.0]);
    let (xd, yd) = lens.distort(-0.6, -0.6);
    assert_fold_message(&lens.undistort(xd, yd).unwrap_err());
    let camera = camera_of(Box::new(lens));
    assert_fold_message(&camera.normalized_to_raw(-0.6, -0.6).unwrap_err());
    // With an image size whose corners are beyond the fold, the calibration is refused.
    for k in [[0.0, 0.0, 0.3, 0.0, 0.0], [0.0, 0.0, 0.5, 0.0, 0.0]] {
        let error = CalibratedCamera::new(
            Intrinsics::new(500.0, 500.0, 320.0, 240.0).unwrap(),
            Box::new(plumb_bob(k)),
            Some((640.0, 480.0)),
        )
        .unwrap_err();
        let message = error.to_string();
        println!("{k:?}: {message}");
        assert!(
            matches!(error, CameraError::FoldsInImage { .. }),
            "{message}"
        );
        assert!(message.contains("folds inside the image"), "{message}");
        assert!(
            message.contains("fold of the distortion at normalized ("),
            "{message}"
        );
        assert!(!message.contains("converge"), "{message}");
    }
    // The same lenses on a narrow image, whose corners are inside the fold: accepted.
    let camera = CalibratedCamera::new(
        Intrinsics::new(2000.0, 2000.0, 320.0, 240.0).unwrap(),
        Box::new(plumb_bob([0.0, 0.0, 0.3, 0.0, 0.0])),
        Some((640.0, 480.0)),
    )
    .unwrap();
    assert_eq!(camera.region().limit, RegionLimit::ImageCorners);
}

/// A user's lens whose region claims more than its distortion gives: the division model
/// `(x, y) / (1 + λ r²)` folds at `r = 1 / sqrt(λ)`.
#[derive(Debug)]
struct Division {
    lambda: f64,
    claimed: f64,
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

    fn region(&self) -> InvertibleRegion {
        InvertibleRegion {
            radius: self.claimed,
            distorted_radius: self.claimed / (1.0 + self.lambda * self.claimed * self.claimed),
            limit: RegionLimit::Monotonicity,
        }
    }
}

#[test]
fn a_users_lens_that_folds_inside_its_claimed_region_is_refused() {
    let intrinsics = Intrinsics::new(500.0, 500.0, 0.0, 0.0).unwrap();
    let fold = 1.0 / 0.2_f64.sqrt();
    let error = CalibratedCamera::new(
        intrinsics,
        Box::new(Division {
            lambda: 0.2,
            claimed: 1.5 * fold,
        }),
        None,
    )
    .unwrap_err();
    let message = error.to_string();
    let CameraError::NotOneToOne { x, y, .. } = error else {
        panic!("{message}");
    };
    assert!((x.hypot(y) - fold).abs() <= 1e-6 * fold, "{message}");
    assert!(
        message.contains("division distortion folds at normalized"),
        "{message}"
    );
    assert!(
        CalibratedCamera::new(
            intrinsics,
            Box::new(Division {
                lambda: 0.2,
                claimed: 0.9 * fold,
            }),
            None,
        )
        .is_ok()
    );
}

#[test]
fn no_lens_function_gives_a_non_finite_result() {
    let ideal = CalibratedCamera::new(
        Intrinsics::new(800.0, 800.0, 0.0, 0.0).unwrap(),
        Box::new(NoDistortion),
        None,
    )
    .unwrap();
    let refused = [
        ideal.normalized_to_raw(1e306, 1e306).unwrap_err(),
        ideal.state_to_raw(f64::INFINITY, 0.0).unwrap_err(),
        ideal.raw_to_normalized(f64::NAN, 0.0).unwrap_err(),
    ];
    for error in refused {
        let message = error.to_string();
        assert!(
            matches!(
                error,
                CameraError::NotFinite { .. } | CameraError::InvalidParameter { .. }
            ),
            "{message}"
        );
        assert!(
            message.contains("non-finite") || message.contains("must be finite"),
            "{message}"
        );
    }
    let message = ideal
        .normalized_to_raw(1e306, 1e306)
        .unwrap_err()
        .to_string();
    assert!(
        message.contains("(1e306, 1e306)") && message.contains("inf"),
        "{message}"
    );
    // A tiny focal length: the raw pixel's normalized point overflows.
    let tiny = CalibratedCamera::new(
        Intrinsics::new(1e-10, 1e-10, 0.0, 0.0).unwrap(),
        Box::new(NoDistortion),
        None,
    )
    .unwrap();
    let error = tiny.raw_to_normalized(1e300, 0.0).unwrap_err();
    assert!(matches!(error, CameraError::NotFinite { .. }), "{error}");
    let bent = camera_of(Box::new(plumb_bob([0.0, 0.0, 0.001, 0.0, 0.0])));
    let error = bent.normalized_to_raw(1e200, 1e200).unwrap_err();
    assert!(
        matches!(error, CameraError::OutsideRegion { .. }),
        "{error}"
    );
}
