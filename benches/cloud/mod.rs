//! A synthetic tracker's cloud at the scale of a real hand-held recording, for the stream
//! filter's benchmark (`benches/filter.rs`): 24 s of a camera rolling at about 1.5 rad/s
//! (the TUM fr1/rpy sequence's scale, ~86°/s median), its twist logged at 100 Hz, images at
//! 30 Hz of a KLT-like tracker that keeps about 300 tracks, each followed for an exponential
//! lifetime (mean 1.4 s) or until it leaves the image, and replaced by new ones at random
//! places and depths (1.5 to 4.5 m; one in ten without a depth). Tracks the tracker drops stay
//! live in the estimator, predicted, until their point leaves the image, as with a real
//! tracker. The poses are exact (the SE(3) exponential of the held twist), the pixels exact
//! reprojections plus 0.5 px noise, the logged twist 2 % off.

use vislink::FreeCamera;
use vislink::core::Kinematics;
use vislink_sim::noise::Rng;

/// The camera: focal length and image (px), principal point at the centre.
pub const FOCAL: f64 = 525.0;
pub const WIDTH: f64 = 640.0;
pub const HEIGHT: f64 = 480.0;

/// One event of the cloud, in time order.
pub enum Event {
    /// The logged twist from `t` on.
    Input { t: f64, twist: [f64; 6] },
    /// An image at `t`: its observations `(label index, X, Y, z, z at birth)`: the depth
    /// image's `z` (1 % noise) at every observation, and at the tracker's birth of the
    /// track unless the depth image had a hole there.
    Image {
        t: f64,
        observations: Vec<(usize, f64, f64, f64, Option<f64>)>,
    },
}

/// The cloud: its events and the labels they index.
pub struct Cloud {
    pub events: Vec<Event>,
    pub labels: Vec<String>,
}

/// The true body twist at `t`: a roll, pitch and yaw back and forth, a slow sway.
fn twist(t: f64) -> [f64; 6] {
    let w = |amplitude: f64, period: f64, phase: f64| {
        amplitude * (std::f64::consts::TAU * t / period + phase).sin()
    };
    [
        w(0.15, 3.1, 0.0),
        w(0.1, 2.7, 1.0),
        w(0.08, 3.7, 2.0),
        w(1.1, 1.9, 0.3),
        w(1.0, 2.3, 1.7),
        w(1.3, 1.7, 2.9),
    ]
}

/// `R_wc` of the pose `q = (t, qw, qx, qy, qz)`.
fn rotation(q: &[f64]) -> [[f64; 3]; 3] {
    let (w, x, y, z) = (q[3], q[4], q[5], q[6]);
    [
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
    ]
}

/// World point `p` seen from the pose `q`: `(X, Y, z)`.
fn observe(q: &[f64], p: [f64; 3]) -> [f64; 3] {
    let r = rotation(q);
    let d = [p[0] - q[0], p[1] - q[1], p[2] - q[2]];
    let c: [f64; 3] = std::array::from_fn(|j| (0..3).map(|i| r[i][j] * d[i]).sum());
    [FOCAL * c[0] / c[2], FOCAL * c[1] / c[2], c[2]]
}

/// The world point seen at `(X, Y)` and depth `z` from the pose `q`.
fn back_project(q: &[f64], x: f64, y: f64, z: f64) -> [f64; 3] {
    let r = rotation(q);
    let c = [x * z / FOCAL, y * z / FOCAL, z];
    std::array::from_fn(|i| q[i] + (0..3).map(|j| r[i][j] * c[j]).sum::<f64>())
}

fn in_image(x: f64, y: f64, z: f64) -> bool {
    z > 0.1 && x.abs() < WIDTH / 2.0 && y.abs() < HEIGHT / 2.0
}

/// The cloud over `duration` seconds.
pub fn cloud(duration: f64) -> Cloud {
    const INPUT_RATE: f64 = 100.0;
    const IMAGE_RATE: f64 = 30.0;
    const TRACKED: usize = 300;
    const LIFETIME: f64 = 1.4;
    let camera = FreeCamera;
    let mut rng = Rng::new(0x5EED_C10D);
    let mut pose = vec![0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
    let (mut events, mut labels) = (Vec::new(), Vec::new());
    // The tracker's tracks: label, world point, when the tracker drops it.
    let mut tracked: Vec<(usize, [f64; 3], f64)> = Vec::new();
    let inputs = (duration * INPUT_RATE).round() as usize;
    let mut next_image = 0usize;
    for k in 0..inputs {
        let t = k as f64 / INPUT_RATE;
        let held = twist(t);
        let logged = held.map(|u| u * (1.0 + 0.02 * rng.normal()));
        events.push(Event::Input { t, twist: logged });
        let end = (k + 1) as f64 / INPUT_RATE;
        while (next_image as f64) / IMAGE_RATE < end {
            let ti = next_image as f64 / IMAGE_RATE;
            let mut q = vec![0.0; 7];
            camera.advance(&pose, &held, ti - t, &mut q).expect("pose");
            let mut observations = Vec::with_capacity(TRACKED);
            tracked.retain(|&(label, p, until)| {
                let [x, y, z] = observe(&q, p);
                let kept = ti < until && in_image(x, y, z);
                if kept {
                    let (nx, ny, nz) = (0.5 * rng.normal(), 0.5 * rng.normal(), rng.normal());
                    observations.push((label, x + nx, y + ny, z * (1.0 + 0.01 * nz), None));
                }
                kept
            });
            while tracked.len() < TRACKED {
                let x = (rng.uniform() - 0.5) * (WIDTH - 20.0);
                let y = (rng.uniform() - 0.5) * (HEIGHT - 20.0);
                let z = 1.5 + 3.0 * rng.uniform();
                let label = labels.len();
                labels.push(format!("k{label}"));
                let until = ti - LIFETIME * rng.uniform().ln();
                tracked.push((label, back_project(&q, x, y, z), until));
                let measured = z * (1.0 + 0.01 * rng.normal());
                let depth = (rng.uniform() >= 0.1).then_some(measured);
                observations.push((label, x, y, measured, depth));
            }
            events.push(Event::Image {
                t: ti,
                observations,
            });
            next_image += 1;
        }
        let mut q = vec![0.0; 7];
        camera
            .advance(&pose, &held, 1.0 / INPUT_RATE, &mut q)
            .expect("pose");
        pose = q;
    }
    Cloud { events, labels }
}
