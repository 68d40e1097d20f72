//! The stream replay at scale: INPUTS.csv at 1 kHz and TRACKS.csv of 50 tracks per image at
//! 200 Hz, generated row by row as the replay reads them (no file on disk), EST.csv to a sink.
//! Printed per size: the time, the rows and observations per second, and the process's peak
//! resident memory after the run, to show that it stays flat as the recording grows.
//!
//! `cargo bench -p vislink-benches --bench streams` (the full size takes about a minute; `VISLINK_BENCH_QUICK=1`
//! runs the two small sizes only).

use std::io::Read;
use std::time::Instant;
use vislink_replay::{ReplayOverrides, ReplaySetup, replay_streams};

/// A CSV text made row by row on demand: `header`, then `row(k, &mut text)` for
/// `k = 0..rows`.
struct Generated<F: FnMut(u64, &mut String)> {
    rows: u64,
    next: u64,
    row: F,
    text: String,
    pos: usize,
}

impl<F: FnMut(u64, &mut String)> Generated<F> {
    fn new(header: &str, rows: u64, row: F) -> Self {
        Generated {
            rows,
            next: 0,
            row,
            text: format!("{header}\n"),
            pos: 0,
        }
    }
}

impl<F: FnMut(u64, &mut String)> Read for Generated<F> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        while self.pos == self.text.len() {
            if self.next == self.rows {
                return Ok(0);
            }
            self.text.clear();
            self.pos = 0;
            (self.row)(self.next, &mut self.text);
            self.next += 1;
        }
        let n = (self.text.len() - self.pos).min(buf.len());
        buf[..n].copy_from_slice(&self.text.as_bytes()[self.pos..self.pos + n]);
        self.pos += n;
        Ok(n)
    }
}

/// The process's peak resident memory, bytes (Linux: `VmHWM` of /proc/self/status).
fn peak_rss() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

const TRACKS: u64 = 50;
/// Input rows per image (1 kHz inputs, 200 Hz images).
const ROWS_PER_IMAGE: u64 = 5;

fn run(input_rows: u64) {
    let setup = ReplaySetup::from_toml_str(
        "[robot]\nkind = \"camera\"\n[camera]\nf = 800.0\n[estimator]\nscheme = \"rk4\"\n\
         substeps = 1\n",
        "setup.toml",
    )
    .expect("setup");
    let dt = 1e-3;
    let inputs = Generated::new("t,vx,vy,vz,wx,wy,wz", input_rows, |k, text| {
        use std::fmt::Write;
        let s = k as f64 * dt;
        let _ = writeln!(
            text,
            "{},{},{},0.2,{},{},{}",
            s,
            0.05 * (0.3 * s).sin(),
            0.02 * (0.2 * s).cos(),
            0.01 * (0.1 * s).sin(),
            -0.01 * (0.15 * s).cos(),
            0.02 * (0.05 * s).sin()
        );
    });
    // Images taken 0.3 ms after every fifth input row, 50 tracks each, depth every time.
    let images = input_rows / ROWS_PER_IMAGE;
    let tracks = Generated::new("t,id,X,Y,Z", images * TRACKS, |k, text| {
        use std::fmt::Write;
        let (image, track) = (k / TRACKS, k % TRACKS);
        let t = (image * ROWS_PER_IMAGE) as f64 * dt + 3e-4;
        let a = track as f64 * 0.4 + t * 0.01;
        let _ = writeln!(
            text,
            "{t},p{track},{},{},{}",
            200.0 * a.cos(),
            150.0 * a.sin(),
            3.0 + (track % 5) as f64 * 0.2
        );
    });
    let started = Instant::now();
    let summary = replay_streams(
        &setup,
        &ReplayOverrides::default(),
        (inputs, "INPUTS.csv"),
        (tracks, "TRACKS.csv"),
        (std::io::sink(), "EST.csv"),
        None,
    )
    .expect("replay");
    let seconds = started.elapsed().as_secs_f64();
    println!(
        "| {} | {} | {} | {:.1} s | {:.2e} | {:.2e} | {} MiB |",
        summary.input_rows,
        summary.observations,
        summary.estimate_rows,
        seconds,
        summary.input_rows as f64 / seconds,
        summary.observations as f64 / seconds,
        peak_rss().map_or("?".to_string(), |b| format!("{:.0}", b as f64 / 1048576.0))
    );
}

fn main() {
    // `cargo bench` passes `--bench`; nothing else is taken.
    let quick = std::env::var_os("VISLINK_BENCH_QUICK").is_some();
    println!(
        "stream replay, free camera, {TRACKS} tracks per image, inputs 1 kHz, images 200 Hz, \
         rk4 N = 1, EST.csv to a sink"
    );
    println!(
        "| input rows | observations | EST rows | time | input rows/s | observations/s | peak \
         RSS after |"
    );
    println!("|---|---|---|---|---|---|---|");
    let sizes: &[u64] = if quick {
        &[10_000, 100_000]
    } else {
        &[10_000, 100_000, 1_000_000]
    };
    for &rows in sizes {
        run(rows);
    }
}
