//! `vislink reacquire [--lengths 0.5,1,2,...] [--schemes rk4,...] [--out DIR]`: how well
//! re-acquisition gives the features their labels back after blackouts of growing length on
//! biased odometry, with clutter.
//!
//! The world: a free camera sways in front of eight landmarks 4 to 5 m away (its twist a sum
//! of slow sines); the odometry it logs at 100 Hz is biased (a gyro bias of 0.05 rad/s about
//! the camera's vertical axis, the forward speed read 10 % high). Images come at 30 Hz,
//! labelled by the tracker until the blackout starts at t = 0.8 s; after the blackout, for
//! 1.2 s, every image lists the eight landmarks **without labels**, in a shuffled order, plus
//! 3 clutter detections spread over the image. The stream replay ([`vislink_replay`], its
//! `[association]` at the defaults) gives each detection a label or none; the study counts,
//! per scheme and blackout length, the detections given their right label and the clutter
//! left unassigned.

use crate::{CliError, Context, write_error};
use nalgebra::Point3;
use std::io::Write;
use std::path::{Path, PathBuf};
use vislink_core::text::ShortNumber;
use vislink_replay::{ReplayOverrides, ReplaySetup};
use vislink_sim::noise::Rng;

// `vislink reacquire`'s arguments; a plain comment, since a doc comment would become clap's
// help text.
#[derive(clap::Args, Debug)]
pub(crate) struct ReacquireArgs {
    /// Blackout lengths, s (comma-separated).
    #[arg(long, value_delimiter = ',', default_value = "0.5,1,2,4,8,12,16")]
    lengths: Vec<f64>,
    /// Schemes to compare (comma-separated): plain schemes, or the filter `ekf`,
    /// `ekf:<scheme>` (its noise model: 0.5 px images, odometry uncertain by 100 %, depths
    /// by 30 %).
    #[arg(long, value_delimiter = ',', default_value = "euler,rk4,exact,ekf")]
    schemes: Vec<String>,
    /// The common-motion model of the association (homography, similarity, translation,
    /// none); default: the `[association]` default, homography.
    #[arg(long, value_name = "MODEL")]
    motion: Option<String>,
    /// Writes reacquire.svg (the fraction of right labels against the blackout's length)
    /// into this folder.
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
}

/// The blackout's start, s, and how long unlabelled images come after it.
const START: f64 = 0.8;
const AFTER: f64 = 1.2;
const CLUTTER: usize = 3;
const POINTS: usize = 8;

/// One cell of the study.
#[derive(Debug, Clone, Copy)]
struct Cell {
    /// Fraction of the landmarks' detections given their right label.
    right: f64,
    /// Fraction of the clutter left unassigned.
    rejected: f64,
    /// The drift of the reconstruction at the end of the blackout (its smallest over the
    /// points), pixels.
    drift: f64,
}

/// The camera's true twist at `s` (camera frame): slow sines, no net forward motion.
fn twist(s: f64) -> [f64; 6] {
    [
        0.15 * (0.9 * s).sin(),
        0.05 * (0.7 * s).cos(),
        0.15 * (0.5 * s).sin(),
        0.02 * (0.6 * s).sin(),
        0.04 * (0.45 * s).cos(),
        0.05 * (0.35 * s).sin(),
    ]
}

/// An error of the simulated world (the robot's motion), as the command's.
fn world(e: vislink_core::CoreError) -> CliError {
    CliError::Sim(e.into())
}

/// The control period of the simulated odometry (100 Hz), s.
const DT: f64 = 0.01;

/// The eight landmarks: a ring 0.9 m by 0.6 m, 4 to 4.45 m ahead.
fn ring_landmarks() -> Vec<Point3<f64>> {
    (0..POINTS)
        .map(|i| {
            let a = i as f64 * std::f64::consts::TAU / POINTS as f64;
            Point3::new(0.9 * a.cos(), 0.6 * a.sin(), 4.0 + 0.15 * (i % 4) as f64)
        })
        .collect()
}

/// The simulated world of one blackout: the robot's configuration at every odometry row and
/// the landmarks, seen by a camera of focal length `focal` pixels.
struct World<'a> {
    kinematics: &'a dyn vislink_core::Kinematics,
    configurations: Vec<Vec<f64>>,
    landmarks: Vec<Point3<f64>>,
    focal: f64,
}

impl World<'_> {
    /// The true image point `(X, Y)` and depth of landmark `i` at time `t`: the robot moved
    /// exactly from its last odometry row by the true twist.
    fn truth(&self, i: usize, t: f64) -> Result<(f64, f64, f64), CliError> {
        let k = self.kinematics;
        let r = ((t / DT).floor() as usize).min(self.configurations.len() - 1);
        let mut q = vec![0.0; self.configurations[r].len()];
        k.advance(
            &self.configurations[r],
            &twist(r as f64 * DT),
            t - r as f64 * DT,
            &mut q,
        )
        .map_err(world)?;
        let p = k.camera_pose(&q).map_err(world)?.inverse() * self.landmarks[i];
        Ok((self.focal * p.x / p.z, self.focal * p.y / p.z, p.z))
    }
}

/// Drives the robot by the true twist until `end` and logs its biased odometry (the third
/// speed 10 % high, a gyro bias of 0.05 rad/s): the world and INPUTS.csv.
fn drive<'a>(setup: &'a ReplaySetup, end: f64) -> Result<(World<'a>, String), CliError> {
    let k = setup.robot.kinematics.as_ref();
    let rows = (end / DT).ceil() as usize + 1;
    let mut q = setup.robot.start.clone();
    let mut configurations = Vec::with_capacity(rows);
    let mut inputs = String::from("t,vx,vy,vz,wx,wy,wz\n");
    for r in 0..rows {
        let t = r as f64 * DT;
        let u = twist(t);
        configurations.push(q.clone());
        inputs += &format!(
            "{t},{},{},{},{},{},{}\n",
            u[0],
            u[1],
            1.1 * u[2],
            u[3],
            u[4] + 0.05,
            u[5]
        );
        let mut next = vec![0.0; q.len()];
        k.advance(&q, &u, DT, &mut next).map_err(world)?;
        q = next;
    }
    let world = World {
        kinematics: k,
        configurations,
        landmarks: ring_landmarks(),
        focal: setup.camera.focal_px(),
    };
    Ok((world, inputs))
}

/// TRACKS.csv of the images at 30 Hz until `end`: labelled before the blackout (the depth
/// in the first image only), none during it, unlabelled and shuffled after it with
/// [`CLUTTER`] clutter detections each; and per unlabelled row, the landmark it is (`None`:
/// clutter).
fn detections(
    world: &World<'_>,
    length: f64,
    end: f64,
) -> Result<(String, Vec<Option<usize>>), CliError> {
    let mut tracks = String::from("t,id,X,Y,Z\n");
    let mut expected: Vec<Option<usize>> = Vec::new();
    // The clutter's positions, seeded: the same on every run.
    let mut rng = Rng::new(0x2545_F491_4F6C_DD1D);
    let mut uniform = || rng.uniform();
    let mut image = 0;
    loop {
        let t = 0.004 + image as f64 / 30.0;
        image += 1;
        if t > end - DT {
            break;
        }
        if (START..START + length).contains(&t) {
            continue;
        }
        let labelled = t < START;
        for j in 0..POINTS {
            let i = (j * 5 + image * 3) % POINTS;
            let (x, y, z) = world.truth(i, t)?;
            if labelled {
                let z = if image == 1 {
                    format!("{z}")
                } else {
                    String::new()
                };
                tracks += &format!("{t},p{i},{x},{y},{z}\n");
            } else {
                tracks += &format!("{t},,{x},{y},\n");
                expected.push(Some(i));
            }
        }
        if !labelled {
            for _ in 0..CLUTTER {
                let (x, y) = (-320.0 + 640.0 * uniform(), -240.0 + 480.0 * uniform());
                tracks += &format!("{t},,{x},{y},\n");
                expected.push(None);
            }
        }
    }
    Ok((tracks, expected))
}

/// The study of one scheme and blackout length.
fn cell(setup: &ReplaySetup, scheme: &str, length: f64) -> Result<Cell, CliError> {
    let end = START + length + AFTER;
    let (world, inputs) = drive(setup, end)?;
    let (tracks, expected) = detections(&world, length, end)?;
    let overrides = ReplayOverrides {
        scheme: Some(scheme.to_string()),
        ..ReplayOverrides::default()
    };
    let mut est = Vec::new();
    let mut audit = Vec::new();
    vislink_replay::replay_streams(
        setup,
        &overrides,
        (inputs.as_bytes(), "INPUTS.csv"),
        (tracks.as_bytes(), "TRACKS.csv"),
        (&mut est, "EST.csv"),
        Some((&mut audit, "associations.csv")),
    )?;
    let (right, rejected) = label_scores(&expected, &String::from_utf8_lossy(&audit));
    // The drift at the last INPUTS row before the blackout ends.
    let last_dark = ((START + length) / DT).floor() * DT;
    let drift = drift_at(&world, &String::from_utf8_lossy(&est), last_dark)?;
    Ok(Cell {
        right,
        rejected,
        drift,
    })
}

/// From associations.csv: the fraction of the landmarks' detections given their right label
/// and the fraction of the clutter left unassigned (`expected` per unlabelled row).
fn label_scores(expected: &[Option<usize>], audit: &str) -> (f64, f64) {
    let given: Vec<&str> = audit
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(2).unwrap_or(""))
        .collect();
    let (mut right, mut landmarks_seen, mut rejected, mut clutter) = (0, 0, 0, 0);
    for (e, g) in expected.iter().zip(&given) {
        match e {
            Some(i) => {
                landmarks_seen += 1;
                right += usize::from(*g == format!("p{i}"));
            }
            None => {
                clutter += 1;
                rejected += usize::from(g.is_empty());
            }
        }
    }
    (
        right as f64 / landmarks_seen.max(1) as f64,
        rejected as f64 / clutter.max(1) as f64,
    )
}

/// The smallest distance, pixels, between a point's estimate in EST.csv (`est`, long form)
/// at time `t` and its true image position.
fn drift_at(world: &World<'_>, est: &str, t: f64) -> Result<f64, CliError> {
    let mut drift = f64::INFINITY;
    for line in est.lines().skip(1) {
        let c: Vec<&str> = line.split(',').collect();
        let row_t: f64 = c[0].parse().unwrap_or(f64::NAN);
        if (row_t - t).abs() > 1e-9 {
            continue;
        }
        let i: usize = c[1][1..].parse().unwrap_or(0);
        let (x, y, _) = world.truth(i, row_t)?;
        let (ex, ey): (f64, f64) = (
            c[2].parse().unwrap_or(f64::NAN),
            c[3].parse().unwrap_or(f64::NAN),
        );
        drift = drift.min((ex - x).hypot(ey - y));
    }
    Ok(drift)
}

/// Runs `vislink reacquire`: the table, and the plot with `--out`.
pub(crate) fn command(
    args: &ReacquireArgs,
    out: &mut dyn Write,
    context: &Context<'_>,
) -> Result<(), CliError> {
    if args.lengths.is_empty()
        || args
            .lengths
            .iter()
            .any(|l| !(l.is_finite() && (0.05..=60.0).contains(l)))
    {
        return Err(CliError::Arguments(
            "error: --lengths takes blackout lengths in [0.05, 60] s\n".into(),
        ));
    }
    let mut text = String::from(
        "[robot]\nkind = \"camera\"\n[camera]\nf = 800.0\n[estimator]\nsubsteps = 10\n\
         [noise]\nfeatures_px = 0.5\ninputs_rel = 1.0\ndepth_rel = 0.3\n",
    );
    if let Some(model) = &args.motion {
        text += &format!("[association]\nmotion = \"{}\"\n", model.replace('"', ""));
    }
    let setup = ReplaySetup::from_toml_str_with(&text, "<reacquire setup>", context.registry)?;
    let mut rows: Vec<(String, Vec<Cell>)> = Vec::new();
    for scheme in &args.schemes {
        let cells = args
            .lengths
            .iter()
            .map(|&l| cell(&setup, scheme, l))
            .collect::<Result<Vec<_>, _>>()?;
        rows.push((scheme.clone(), cells));
    }
    write_report(args, &rows, out)?;
    if let Some(dir) = &args.out {
        crate::create_folder(dir)?;
        let path = dir.join("reacquire.svg");
        let mut svg = String::new();
        plot(&args.lengths, &rows, &mut svg).map_err(|e| crate::plots::plot_error(&path, e))?;
        crate::write_file(&path, &[], svg.as_bytes())?;
    }
    Ok(())
}

/// The study's table on `out`, one row per scheme and one column per blackout length, and
/// per scheme the first length where labelling fails.
fn write_report(
    args: &ReacquireArgs,
    rows: &[(String, Vec<Cell>)],
    out: &mut dyn Write,
) -> Result<(), CliError> {
    let io = |e: std::io::Error| write_error(Path::new("standard output"), e);
    writeln!(
        out,
        "Re-acquisition after a blackout on biased odometry (gyro bias 0.05 rad/s, speed 10 % \
         high): {POINTS} landmarks, then {AFTER} s of unlabelled images at 30 Hz with \
         {CLUTTER} clutter detections each; [association] motion = {}.\n\
         Per cell: right labels / clutter rejected (%), and the drift at the end of the \
         blackout (px, the smallest over the points).\n",
        args.motion.as_deref().unwrap_or("homography (the default)")
    )
    .map_err(io)?;
    let mut header = String::from("| scheme |");
    let mut rule = String::from("|---|");
    for l in &args.lengths {
        header += &format!(" {} s |", ShortNumber(*l));
        rule += "---|";
    }
    writeln!(out, "{header}\n{rule}").map_err(io)?;
    for (scheme, cells) in rows {
        let mut line = format!("| {scheme} |");
        for c in cells {
            line += &format!(
                " {:.0} / {:.0} ({:.0} px) |",
                100.0 * c.right,
                100.0 * c.rejected,
                c.drift
            );
        }
        writeln!(out, "{line}").map_err(io)?;
    }
    for (scheme, cells) in rows {
        let fails = args
            .lengths
            .iter()
            .zip(cells)
            .find(|(_, c)| c.right < 1.0 || c.rejected < 1.0);
        let text = match fails {
            Some((l, _)) => format!("labelling starts to fail at {} s", ShortNumber(*l)),
            None => "every label right at every length".into(),
        };
        writeln!(out, "\n{scheme}: {text}").map_err(io)?;
    }
    Ok(())
}

fn plot(
    lengths: &[f64],
    rows: &[(String, Vec<Cell>)],
    svg: &mut String,
) -> crate::plots::Result2<()> {
    use plotters::prelude::*;
    let area = crate::plots::root(svg);
    area.fill(&WHITE)?;
    let longest = lengths.iter().copied().fold(0.0, f64::max);
    let mut chart = ChartBuilder::on(&area)
        .caption(
            "Re-acquisition: detections given their right label against the blackout's length",
            ("sans-serif", 16),
        )
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(55)
        .build_cartesian_2d(0.0..longest * 1.05, 0.0..105.0)?;
    chart
        .configure_mesh()
        .x_desc("blackout (s)")
        .y_desc("right labels (%)")
        .draw()?;
    for (k, (scheme, cells)) in rows.iter().enumerate() {
        let c = crate::plots::colour(k);
        let points: Vec<(f64, f64)> = lengths
            .iter()
            .zip(cells)
            .map(|(l, cell)| (*l, 100.0 * cell.right))
            .collect();
        chart
            .draw_series(LineSeries::new(points.clone(), c.stroke_width(2)))?
            .label(scheme.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
        chart.draw_series(points.iter().map(|&p| Circle::new(p, 3, c.filled())))?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    area.present()?;
    Ok(())
}
