//! The structured prediction and faer's update against the hand-written reference
//! ([`Algebra::HandWritten`]): the same covariances to rounding, on filters of 50 to 300
//! points over several periods, with a dense covariance, the input noise and the hidden
//! depths (also in inverse depth), full, partial and faulty images.

use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use vislink_core::Camera;
use vislink_features::Points;
use vislink_filter::{Algebra, Ekf, EkfConfig, FilterError, NoiseModel};
use vislink_integrators::Rk4;
use vislink_robots::SuperScout;

const NOISE: NoiseModel = NoiseModel {
    features_px: 0.5,
    inputs_rel: 0.02,
    depth_rel: Some(0.5),
};

/// `points` points on a grid of the image, 3 to 5 m deep.
fn state(points: usize) -> Vec<f64> {
    let cols = (points as f64).sqrt().ceil() as usize;
    (0..points)
        .flat_map(|i| {
            let (r, c) = ((i / cols) as f64, (i % cols) as f64);
            [
                -200.0 + 400.0 * c / cols as f64,
                -150.0 + 300.0 * r / cols as f64,
                3.0 + 2.0 * ((i * 7) % 11) as f64 / 11.0,
            ]
        })
        .collect()
}

fn filter(points: usize, algebra: Algebra, config: EkfConfig, noise: NoiseModel) -> Ekf {
    let mut ekf = Ekf::new(
        Box::new(Points::new(Camera::new(800.0).unwrap(), points)),
        Box::new(SuperScout::new(0.1, 0.05, 0.02, 0.5).unwrap()),
        Box::new(Rk4::new()),
        EkfConfig {
            substeps: 10,
            ..config
        },
        noise,
    )
    .unwrap();
    ekf.set_algebra(algebra);
    ekf
}

/// A dense covariance: the initial diagonal plus a correlated part `Σ_k u_k u_kᵀ` (rank 4),
/// so that every block pair is non-zero.
fn dense_covariance(diagonal: &[f64], seed: u64) -> Vec<f64> {
    let n = (diagonal.len() as f64).sqrt().round() as usize;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut p = vec![0.0; n * n];
    for i in 0..n {
        p[i * n + i] = diagonal[i * n + i];
    }
    for _ in 0..4 {
        let u: Vec<f64> = (0..n)
            .map(|i| rng.random_range(-1.0..1.0) * diagonal[i * n + i].sqrt() * 0.3)
            .collect();
        for i in 0..n {
            for j in 0..n {
                p[i * n + j] += u[i] * u[j];
            }
        }
    }
    p
}

/// The largest `|a_i − b_i|` over the largest `|b_i|`.
fn relative_difference(a: &[f64], b: &[f64]) -> f64 {
    let scale = b.iter().fold(0.0f64, |s, v| s.max(v.abs()));
    a.iter()
        .zip(b)
        .fold(0.0f64, |s, (x, y)| s.max((x - y).abs()))
        / scale
}

/// Inputs that change every period: `v`, `ω`, `ϖ`.
fn inputs(k: usize) -> [f64; 3] {
    let t = k as f64;
    [0.4 + 0.1 * t.sin(), 0.15 * (0.7 * t).cos(), -0.1 + 0.05 * t]
}

/// Both filters started alike, on a dense covariance.
fn pair(points: usize, config: EkfConfig, noise: NoiseModel) -> (Ekf, Ekf) {
    let s = state(points);
    let mut reference = filter(points, Algebra::HandWritten, config, noise);
    let mut fast = filter(points, Algebra::Fast, config, noise);
    reference.initialize(0.0, &s, &[0.0; 4]).unwrap();
    let p = dense_covariance(reference.covariance(), points as u64);
    reference.set_covariance(&p).unwrap();
    fast.initialize(0.0, &s, &[0.0; 4]).unwrap();
    fast.set_covariance(&p).unwrap();
    (reference, fast)
}

#[test]
fn the_structured_prediction_equals_the_hand_written_one_to_rounding() {
    for (points, inverse_depth) in [(50, false), (50, true), (120, false), (300, false)] {
        let config = EkfConfig {
            inverse_depth,
            ..EkfConfig::default()
        };
        let (mut reference, mut fast) = pair(points, config, NOISE);
        for k in 0..5 {
            reference.predict(&inputs(k), 0.05).unwrap();
            fast.predict(&inputs(k), 0.05).unwrap();
            // The mean does not depend on the covariance's algebra.
            assert_eq!(reference.state(), fast.state());
            let d = relative_difference(fast.covariance(), reference.covariance());
            assert!(
                d < 1e-12,
                "{points} points, inverse depth {inverse_depth}, period {k}: {d:e}"
            );
            // The input noise and the depths are in it: the depth variance grew.
            let n = 3 * points;
            assert!(fast.covariance()[2 * n + 2] > 0.0);
            let sym = (0..n)
                .flat_map(|i| (0..n).map(move |j| (i, j)))
                .all(|(i, j)| fast.covariance()[i * n + j] == fast.covariance()[j * n + i]);
            assert!(sym, "the structured prediction is symmetric");
        }
    }
}

#[test]
fn faer_update_equals_the_hand_written_one_to_rounding() {
    for (points, inverse_depth) in [(60, true), (100, false)] {
        let config = EkfConfig {
            inverse_depth,
            ..EkfConfig::default()
        };
        let (mut reference, mut fast) = pair(points, config, NOISE);
        let n = 3 * points;
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
        for k in 0..4 {
            reference.predict(&inputs(k), 0.05).unwrap();
            fast.predict(&inputs(k), 0.05).unwrap();
            let mut image: Vec<f64> = reference
                .state()
                .iter()
                .map(|x| x + 0.5 * rng.random_range(-1.0..1.0))
                .collect();
            // A swapped point in period 2 (flagged), a partial image in period 3.
            if k == 2 {
                image[3] += 40.0;
            }
            let mask: Vec<bool> = (0..n).map(|i| k != 3 || i % 6 < 3).collect();
            let a = reference.update(&image, Some(&mask)).unwrap();
            let b = fast.update(&image, Some(&mask)).unwrap();
            assert_eq!((a.dof, a.fault, a.flagged), (b.dof, b.fault, b.flagged));
            assert!(
                (a.nis - b.nis).abs() <= 1e-9 * a.nis,
                "{} vs {}",
                a.nis,
                b.nis
            );
            let d = relative_difference(fast.covariance(), reference.covariance());
            assert!(d < 1e-11, "{points} points, period {k}: covariance {d:e}");
            let d = relative_difference(fast.state(), reference.state());
            assert!(d < 1e-12, "{points} points, period {k}: state {d:e}");
        }
    }
}

#[test]
fn a_singular_innovation_is_the_same_error_on_both_paths() {
    // Zero image noise, and X of points 0 and 1 one random variable: each point alone is
    // fine, the two together are singular at point 1's X (component 3).
    let noise = NoiseModel {
        features_px: 0.0,
        ..NOISE
    };
    let points = 30;
    let n = 3 * points;
    let s = state(points);
    let mut errors = Vec::new();
    for algebra in [Algebra::HandWritten, Algebra::Fast] {
        let mut ekf = filter(points, algebra, EkfConfig::default(), noise);
        ekf.initialize(0.0, &s, &[0.0; 4]).unwrap();
        let mut p = vec![0.0; n * n];
        for i in 0..n {
            p[i * n + i] = 1.0;
        }
        p[3] = 1.0;
        p[3 * n] = 1.0;
        ekf.set_covariance(&p).unwrap();
        let err = ekf.update(&s, None).unwrap_err();
        assert!(matches!(
            err,
            FilterError::SingularInnovation { component: 3, .. }
        ));
        errors.push(err);
    }
    assert_eq!(errors[0], errors[1]);
}
