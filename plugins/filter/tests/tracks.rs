//! The per-track filter (one covariance block per point, [`TrackLinearization`] and
//! [`update_track`]) against the dense filter ([`Ekf`]): the same numbers where the dense
//! covariance has no cross-covariance to drop (one point; no input noise), and, where it
//! has, the approximation measured on the exact world: a free camera rolling and moving past
//! fixed points (moved exactly by the SE(3) exponential, reprojected), noisy images, noisy
//! odometry and depths unknown at the start, then a blackout.

use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_xoshiro::Xoshiro256PlusPlus;
use vislink_core::{Camera, Estimator, EstimatorConfig, Kinematics, Reconstructor};
use vislink_features::Points;
use vislink_filter::{
    Ekf, EkfConfig, NoiseModel, TRACK_BLOCK, TrackLinearization, birth_block, update_track,
};
use vislink_integrators::Rk4;
use vislink_robots::FreeCamera;

const F: f64 = 500.0;
const PERIOD: f64 = 1.0 / 30.0;

/// A standard normal draw of the seeded generator.
fn normal(rng: &mut Xoshiro256PlusPlus) -> f64 {
    rng.sample(StandardNormal)
}

/// The camera's body twist `(V, Ω)` held over period `k` (m/s, rad/s): a hand-held roll.
fn twist(k: usize) -> [f64; 6] {
    let t = k as f64 * PERIOD;
    [
        0.15 * (1.3 * t).sin(),
        0.08 * (0.9 * t).cos(),
        0.1,
        0.25 * (1.1 * t).cos(),
        -0.2 * (0.7 * t).sin(),
        0.6 * (0.8 * t).sin(),
    ]
}

/// World point `p` seen from the pose `q = (t, qw, qx, qy, qz)` (`T_wc`): `(X, Y, z)`.
fn observe(q: &[f64], p: [f64; 3]) -> [f64; 3] {
    let (w, x, y, z) = (q[3], q[4], q[5], q[6]);
    // R_wc from the unit quaternion; the camera frame's point is R_wcᵀ (p − t).
    let r = [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ];
    let d = [p[0] - q[0], p[1] - q[1], p[2] - q[2]];
    let c: [f64; 3] = std::array::from_fn(|j| (0..3).map(|i| r[i][j] * d[i]).sum());
    [F * c[0] / c[2], F * c[1] / c[2], c[2]]
}

/// `count` world points 2.5 to 6 m ahead, spread over the image.
fn world(count: usize) -> Vec<[f64; 3]> {
    (0..count)
        .map(|i| {
            let z = 2.5 + 3.5 * ((i * 7) % 13) as f64 / 13.0;
            let (u, v) = (
                -180.0 + 360.0 * ((i * 5) % 9) as f64 / 8.0,
                -130.0 + 260.0 * ((i * 3) % 7) as f64 / 6.0,
            );
            [u * z / F, v * z / F, z]
        })
        .collect()
}

/// The exact poses at `t_0 .. t_steps` under the held twists.
fn poses(steps: usize) -> Vec<Vec<f64>> {
    let camera = FreeCamera;
    let mut q = vec![0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
    let mut out = vec![q.clone()];
    for k in 0..steps {
        let mut next = vec![0.0; 7];
        camera.advance(&q, &twist(k), PERIOD, &mut next).unwrap();
        q = next;
        out.push(q.clone());
    }
    out
}

fn config(inverse_depth: bool) -> EkfConfig {
    EkfConfig {
        inverse_depth,
        ..EkfConfig::default()
    }
}

/// The per-track filter: the mean by the plain estimator, one block per point.
struct PerTrack {
    mean: Estimator,
    linearization: TrackLinearization,
    covariance: Vec<f64>,
    noise: NoiseModel,
    config: EkfConfig,
}

impl PerTrack {
    fn new(points: usize, noise: NoiseModel, config: EkfConfig, state: &[f64]) -> PerTrack {
        let mut mean = Estimator::new(
            Box::new(Points::new(Camera::new(F).unwrap(), points)),
            Box::new(FreeCamera),
            Box::new(Rk4::new()),
            EstimatorConfig {
                substeps: config.substeps,
                twist_mode: config.twist_mode,
            },
        )
        .unwrap();
        mean.initialize(0.0, state, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
            .unwrap();
        let covariance = state
            .chunks_exact(3)
            .flat_map(|p| birth_block(&noise, p[2]))
            .collect();
        PerTrack {
            mean,
            linearization: TrackLinearization::new(6, 7, points),
            covariance,
            noise,
            config,
        }
    }

    fn predict(&mut self, inputs: &[f64]) {
        self.linearization
            .begin(self.covariance.len() / TRACK_BLOCK);
        self.mean
            .predict_sub_steps(inputs, PERIOD, &mut self.linearization)
            .unwrap();
        self.linearization
            .predict(&mut self.covariance, inputs, &self.noise, &self.config)
            .unwrap();
    }

    /// Fuses an image; returns the number of points flagged.
    fn update(&mut self, image: &[f64]) -> usize {
        let mut state = self.mean.state().to_vec();
        let mut flagged = 0;
        for (i, (s, p)) in state
            .chunks_exact_mut(3)
            .zip(self.covariance.chunks_exact_mut(TRACK_BLOCK))
            .enumerate()
        {
            let xy = (image[3 * i], image[3 * i + 1]);
            let report = update_track(s, p, xy, &self.noise, &self.config).unwrap();
            flagged += usize::from(!report.fused);
        }
        self.mean
            .reanchor(&state, &vec![true; state.len()])
            .unwrap();
        flagged
    }
}

fn dense(points: usize, noise: NoiseModel, config: EkfConfig, state: &[f64]) -> Ekf {
    let mut ekf = Ekf::new(
        Box::new(Points::new(Camera::new(F).unwrap(), points)),
        Box::new(FreeCamera),
        Box::new(Rk4::new()),
        config,
        noise,
    )
    .unwrap();
    ekf.initialize(0.0, state, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
        .unwrap();
    ekf
}

/// The dense covariance's diagonal blocks, one per point.
fn diagonal_blocks(p: &[f64], points: usize) -> Vec<f64> {
    let n = 3 * points;
    (0..points)
        .flat_map(|i| (0..9).map(move |k| p[(3 * i + k / 3) * n + 3 * i + k % 3]))
        .collect()
}

fn assert_close(a: &[f64], b: &[f64], tolerance: f64, what: &str) {
    for (k, (x, y)) in a.iter().zip(b).enumerate() {
        assert!(
            (x - y).abs() <= tolerance * x.abs().max(y.abs()).max(1e-12),
            "{what}[{k}]: {x} vs {y}"
        );
    }
}

/// Where the dense covariance has no cross-covariance (one point, or exact odometry with no
/// input floor), the per-track filter is the dense filter: the same states and blocks after
/// every prediction and update, in `z` and in inverse depth.
#[test]
fn without_cross_covariance_the_per_track_filter_is_the_dense_filter() {
    let points = world(6);
    let truth = poses(30);
    for inverse_depth in [false, true] {
        for (count, inputs_rel, floor) in [(1, 0.05, 1e-3), (6, 0.0, 0.0)] {
            let noise = NoiseModel {
                features_px: 0.7,
                inputs_rel,
                depth_rel: Some(0.4),
            };
            let config = EkfConfig {
                input_floor: floor,
                ..config(inverse_depth)
            };
            // The depths start 30 % too far.
            let start: Vec<f64> = points[..count]
                .iter()
                .flat_map(|&p| {
                    let [x, y, z] = observe(&truth[0], p);
                    [x, y, 1.3 * z]
                })
                .collect();
            let mut blocks = PerTrack::new(count, noise, config, &start);
            let mut ekf = dense(count, noise, config, &start);
            for (k, q) in truth.iter().enumerate().skip(1) {
                let u = twist(k - 1);
                blocks.predict(&u);
                ekf.predict(&u, PERIOD).unwrap();
                assert_close(blocks.mean.state(), ekf.state(), 1e-12, "predicted state");
                let dense_blocks = diagonal_blocks(ekf.covariance(), count);
                assert_close(&blocks.covariance, &dense_blocks, 1e-9, "predicted P");
                let image: Vec<f64> = points[..count]
                    .iter()
                    .flat_map(|&p| observe(q, p))
                    .collect();
                assert_eq!(blocks.update(&image), 0);
                let report = ekf.update(&image, None).unwrap();
                assert!(!report.fault);
                assert_close(blocks.mean.state(), ekf.state(), 1e-9, "updated state");
                let dense_blocks = diagonal_blocks(ekf.covariance(), count);
                assert_close(&blocks.covariance, &dense_blocks, 1e-7, "updated P");
            }
        }
    }
}

/// The figures of one filter over one run: the RMS image error at the end of the blackout
/// (px), the RMS relative depth error just before it, and the mean normalized estimation
/// error squared of `(X, Y, z)` over the points at both instants (3 for a consistent filter).
#[derive(Debug, Default, Clone, Copy)]
struct Figures {
    blackout_px: f64,
    depth_rel: f64,
    nees_before: f64,
    nees_after: f64,
}

/// `eᵀ P⁻¹ e` of a 3-vector and a symmetric `3 × 3` block.
fn nees(e: [f64; 3], p: &[f64]) -> f64 {
    let m = |r: usize, c: usize| p[3 * r + c];
    let cof = [
        m(1, 1) * m(2, 2) - m(1, 2) * m(2, 1),
        m(0, 2) * m(2, 1) - m(0, 1) * m(2, 2),
        m(0, 1) * m(1, 2) - m(0, 2) * m(1, 1),
        m(1, 2) * m(2, 0) - m(1, 0) * m(2, 2),
        m(0, 0) * m(2, 2) - m(0, 2) * m(2, 0),
        m(0, 2) * m(1, 0) - m(0, 0) * m(1, 2),
        m(1, 0) * m(2, 1) - m(1, 1) * m(2, 0),
        m(0, 1) * m(2, 0) - m(0, 0) * m(2, 1),
        m(0, 0) * m(1, 1) - m(0, 1) * m(1, 0),
    ];
    let det = m(0, 0) * cof[0] + m(0, 1) * cof[3] + m(0, 2) * cof[6];
    (0..3)
        .map(|r| (0..3).map(|c| e[r] * cof[3 * r + c] * e[c]).sum::<f64>())
        .sum::<f64>()
        / det
}

/// Mean NEES and RMS errors of `state` with blocks `p` against the truth.
fn score(state: &[f64], p: &[f64], truth: &[f64]) -> (f64, f64, f64) {
    let count = truth.len() / 3;
    let (mut nees_sum, mut image, mut depth) = (0.0, 0.0, 0.0);
    for i in 0..count {
        let e: [f64; 3] = std::array::from_fn(|k| state[3 * i + k] - truth[3 * i + k]);
        nees_sum += nees(e, &p[TRACK_BLOCK * i..TRACK_BLOCK * (i + 1)]);
        image += e[0] * e[0] + e[1] * e[1];
        depth += (e[2] / truth[3 * i + 2]).powi(2);
    }
    let c = count as f64;
    (nees_sum / c, (image / c).sqrt(), (depth / c).sqrt())
}

/// One run of both filters from the same noisy images and odometry: `seen` periods of
/// images, then `blackout` periods without.
fn run(seed: u64, noise: NoiseModel, seen: usize, blackout: usize) -> [Figures; 2] {
    let count = 40;
    let points = world(count);
    let truth = poses(seen + blackout);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let exact =
        |k: usize| -> Vec<f64> { points.iter().flat_map(|&p| observe(&truth[k], p)).collect() };
    // Noisy first image, every depth 40 % off (either way).
    let mut start = exact(0);
    for p in start.chunks_exact_mut(3) {
        p[0] += noise.features_px * normal(&mut rng);
        p[1] += noise.features_px * normal(&mut rng);
        p[2] *= if rng.random_bool(0.5) { 0.6 } else { 1.4 };
    }
    let config = config(true);
    let mut blocks = PerTrack::new(count, noise, config, &start);
    let mut ekf = dense(count, noise, config, &start);
    let mut figures = [Figures::default(); 2];
    for k in 1..=seen + blackout {
        let u: Vec<f64> = twist(k - 1)
            .iter()
            .map(|u| u * (1.0 + noise.inputs_rel * normal(&mut rng)))
            .collect();
        blocks.predict(&u);
        ekf.predict(&u, PERIOD).unwrap();
        let mut image = exact(k);
        if k <= seen {
            for p in image.chunks_exact_mut(3) {
                p[0] += noise.features_px * normal(&mut rng);
                p[1] += noise.features_px * normal(&mut rng);
            }
            blocks.update(&image);
            ekf.update(&image, None).unwrap();
        }
        if k == seen || k == seen + blackout {
            let truth = exact(k);
            let dense_blocks = diagonal_blocks(ekf.covariance(), count);
            let scores = [
                score(blocks.mean.state(), &blocks.covariance, &truth),
                score(ekf.state(), &dense_blocks, &truth),
            ];
            for (f, (nees, image, depth)) in figures.iter_mut().zip(scores) {
                if k == seen {
                    f.nees_before = nees;
                    f.depth_rel = depth;
                } else {
                    f.nees_after = nees;
                    f.blackout_px = image;
                }
            }
        }
    }
    figures
}

/// The approximation measured: over 12 runs of 40 points (2 s of images at 30 Hz, a 0.5 s
/// blackout, 0.5 px images, 5 % odometry, depths 40 % off), the per-track filter's image
/// error at the end of the blackout stays within 25 % of the dense filter's, its NEES stays
/// consistent (between 1 and 6 for 3 dof, where dropping the cross-covariances could make it
/// overconfident), and its depths converge more slowly: the dense filter tells a common
/// odometry error from a depth error by the other points, a track alone only by its own
/// parallax (below 8 % RMS after 2 s, where the dense filter reaches about 1 %). Run with
/// `--nocapture` for the figures (the book quotes them).
#[test]
fn the_per_track_approximation_against_the_dense_filter_on_the_exact_world() {
    let noise = NoiseModel {
        features_px: 0.5,
        inputs_rel: 0.05,
        depth_rel: Some(0.5),
    };
    let runs = 12;
    let mut mean = [Figures::default(); 2];
    for seed in 1..=runs {
        for (m, f) in mean.iter_mut().zip(run(seed, noise, 60, 15)) {
            m.blackout_px += f.blackout_px / runs as f64;
            m.depth_rel += f.depth_rel / runs as f64;
            m.nees_before += f.nees_before / runs as f64;
            m.nees_after += f.nees_after / runs as f64;
        }
    }
    let [blocks, dense] = mean;
    println!("per-track: {blocks:?}");
    println!("dense:     {dense:?}");
    assert!(
        blocks.blackout_px <= 1.2 * dense.blackout_px,
        "{blocks:?} {dense:?}"
    );
    // The approximation's cost is the depth: without the cross-covariances the shared
    // odometry noise no longer ties the tracks' depths together, so they converge more
    // slowly (4.1 % against 0.97 % here); bounded, not hidden.
    assert!(
        blocks.depth_rel <= 5.0 * dense.depth_rel,
        "{blocks:?} {dense:?}"
    );
    for nees in [blocks.nees_before, blocks.nees_after] {
        assert!((1.0..6.0).contains(&nees), "{blocks:?}");
    }
}
