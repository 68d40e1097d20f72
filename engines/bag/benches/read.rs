//! Reading a large bag: a 2 GB rosbag2/MCAP bag generated here (in a temporary directory,
//! never committed: 640 × 480 `mono8` images at 30 Hz and a `TwistStamped` at 100 Hz, as a
//! camera records them) read through in log-time order with every message decoded; the read
//! throughput (MB/s of the bag's size) and the resident memory the reading adds (the peak,
//! `VmHWM` of `/proc/self/status`, after resetting it), then the same bag read by the Python
//! `rosbags` package (`scripts/read_bag.py`) for comparison, when it is installed.
//!
//! `VISLINK_BAG_BENCH_MB` sets the bag's size in MB (default 2048).

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use std::path::Path;
use vislink_bag::frames::decode_image;
use vislink_bag::msgs::{self, Header, Image, Time, TwistStamped};
use vislink_bag::{Bag, BagWriter, Decoded};

/// The image width, height and rate of the generated bag.
const WIDTH: u32 = 640;
const HEIGHT: u32 = 480;
const IMAGE_NS: i64 = 33_333_333;
const TWIST_NS: i64 = 10_000_000;

/// Writes a bag of about `mb` MB at `path`; returns its size in bytes.
fn generate(path: &Path, mb: u64) -> u64 {
    let mut w = BagWriter::create(path).expect("create the bench bag");
    let image_schema = "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\n\
                        uint8 is_bigendian\nuint32 step\nuint8[] data\n";
    let image = w
        .add_topic(
            "/camera/image",
            "sensor_msgs/msg/Image",
            image_schema.as_bytes(),
        )
        .expect("topic");
    let twist = w
        .add_topic(
            "/camera/twist",
            "geometry_msgs/msg/TwistStamped",
            b"std_msgs/Header header\ngeometry_msgs/Twist twist\n",
        )
        .expect("topic");
    let images = mb * 1_000_000 / u64::from(WIDTH * HEIGHT);
    let mut pixels = vec![0u8; (WIDTH * HEIGHT) as usize];
    let t0: i64 = 1_700_000_000_000_000_000;
    let mut next_twist = t0;
    for k in 0..images as i64 {
        let t = t0 + k * IMAGE_NS;
        while next_twist <= t {
            let m = TwistStamped {
                header: Header {
                    stamp: Time::from_nanoseconds(next_twist).expect("stamp"),
                    frame_id: "camera".into(),
                },
                twist: Default::default(),
            };
            let stamp = m.header.stamp;
            w.write(twist, stamp, &msgs::encode(&m).expect("encode"))
                .expect("write");
            next_twist += TWIST_NS;
        }
        for (i, p) in pixels.iter_mut().enumerate() {
            *p = (i as i64 + k) as u8;
        }
        let m = Image {
            header: Header {
                stamp: Time::from_nanoseconds(t).expect("stamp"),
                frame_id: "camera".into(),
            },
            height: HEIGHT,
            width: WIDTH,
            encoding: "mono8".into(),
            is_bigendian: 0,
            step: WIDTH,
            data: &pixels,
        };
        w.write(image, m.header.stamp, &msgs::encode(&m).expect("encode"))
            .expect("write");
    }
    w.finish().expect("finish");
    std::fs::read_dir(path)
        .expect("bag")
        .filter_map(|e| e.ok()?.metadata().ok())
        .map(|m| m.len())
        .sum()
}

/// Reads every message in one log-time pass, as `rosbags` does, each decoded (the images to
/// grey pixels, the twists to their struct); returns a sum of pixels and stamps (so that
/// nothing is optimized away).
fn read_all(path: &Path) -> u64 {
    let bag = Bag::open(path).expect("open");
    let mut messages = bag.messages(&[]).expect("messages");
    let mut sum = 0u64;
    while let Some(m) = messages.next_message().expect("message") {
        if m.type_name == "sensor_msgs/msg/Image" {
            let image: Image<'_> = msgs::decode(m.data).expect("decode");
            let Decoded::Grey(f) = decode_image(&image).expect("mono8") else {
                panic!("a grey image");
            };
            sum += u64::from(f.pixels[f.pixels.len() / 2]);
        } else {
            let t: TwistStamped = msgs::decode(m.data).expect("decode");
            sum += t.header.stamp.nanosec as u64 % 2;
        }
    }
    sum
}

/// The CPU time this thread has run, seconds (`/proc/thread-self/schedstat`, ns): the
/// machine may be shared, and the wall time then counts the others' turns too.
fn cpu_seconds() -> f64 {
    let text = std::fs::read_to_string("/proc/thread-self/schedstat").unwrap_or_default();
    let ns: f64 = text
        .split_whitespace()
        .next()
        .and_then(|v| v.parse().ok())
        .unwrap_or(f64::NAN);
    ns * 1e-9
}

/// A `/proc/self/status` entry in kB.
fn status_kb(key: &str) -> Option<u64> {
    let text = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = text.lines().find(|l| l.starts_with(key))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

fn bench(c: &mut Criterion) {
    let mb = std::env::var("VISLINK_BAG_BENCH_MB")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2048);
    let dir = tempfile::tempdir().expect("temporary directory");
    let path = dir.path().join("large");
    let bytes = generate(&path, mb);
    println!(
        "generated a bag of {:.1} MB at {}",
        bytes as f64 / 1e6,
        path.display()
    );

    // The peak resident memory of one read, from a reset peak (clear_refs 5).
    let _ = std::fs::write("/proc/self/clear_refs", "5");
    let before = status_kb("VmRSS:").unwrap_or(0);
    let started = std::time::Instant::now();
    let cpu = cpu_seconds();
    black_box(read_all(&path));
    let cpu = cpu_seconds() - cpu;
    let seconds = started.elapsed().as_secs_f64();
    let peak = status_kb("VmHWM:").unwrap_or(0);
    println!(
        "one read: {:.1} MB/s ({:.2} s), {:.1} MB per CPU second ({:.2} s of CPU); resident \
         memory {:.1} MB before, peak {:.1} MB while reading (goal: under 100 MB)",
        bytes as f64 / 1e6 / seconds,
        seconds,
        bytes as f64 / 1e6 / cpu,
        cpu,
        before as f64 / 1024.0,
        peak as f64 / 1024.0
    );

    let mut g = c.benchmark_group("bag");
    g.throughput(Throughput::Bytes(bytes));
    g.sample_size(10);
    g.bench_function("read_2gb", |b| b.iter(|| black_box(read_all(&path))));
    g.finish();

    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/read_bag.py");
    match std::process::Command::new("python3")
        .arg(&script)
        .arg(&path)
        .output()
    {
        Ok(o) if o.status.success() => {
            print!("rosbags: {}", String::from_utf8_lossy(&o.stdout));
        }
        Ok(o) => println!(
            "rosbags comparison skipped: {}",
            String::from_utf8_lossy(&o.stderr).trim()
        ),
        Err(e) => println!("rosbags comparison skipped: python3 not run: {e}"),
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
