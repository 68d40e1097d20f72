//! SVG plots of a scenario's runs (plotters, SVG backend only: text is written as SVG
//! `<text>` elements, so no font library or system font is needed).
//!
//! - `path.svg`: the robot's path (base point `M`) per run, the landmarks seen from above,
//!   the start, the goal and the failure instant (the paper's Fig. 4a, 5, 6);
//! - `features-<scheme>.svg`: the features' paths in the image: true (measured while the
//!   image is available) and reconstructed while it is lost, with the goal `s*`; for the
//!   `ekf` schemes, the 1-σ ellipses of the reconstructed points every 5 steps without
//!   image, magnified by the factor in the caption;
//! - `task-error.svg`: `‖s − s*‖` over time per run, log scale;
//! - `reconstruction-error.svg`: `‖s − s̃‖` over the steps without image per run, log scale.

use crate::CliError;
use crate::files::FolderOutputs;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;
use vislink_sim::SimError;
use vislink_sim::scenario::Scenario;
use vislink_sim::simulate::{Method, Run};

const SIZE: (u32, u32) = (900, 650);

pub(crate) fn plot_error(path: &Path, e: impl std::fmt::Display) -> CliError {
    CliError::Write {
        path: path.display().to_string(),
        message: format!("plot: {e}"),
    }
}

pub(crate) fn colour(i: usize) -> RGBColor {
    const COLOURS: [RGBColor; 8] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(127, 127, 127),
    ];
    COLOURS[i % COLOURS.len()]
}

/// The plots [`write_all`] may write for the methods `methods`, file names in the folder.
pub(crate) fn names(methods: &[Method]) -> Vec<String> {
    let mut names: Vec<String> = ["path.svg", "task-error.svg", "reconstruction-error.svg"]
        .map(String::from)
        .to_vec();
    names.extend(
        methods
            .iter()
            .map(|m| format!("features-{}.svg", crate::file_part(m))),
    );
    names
}

/// Writes every plot of the runs that completed into the folder's files.
pub(crate) fn write_all(
    scenario: &Scenario,
    runs: &[(Method, Result<Run, SimError>)],
    files: &mut FolderOutputs,
) -> Result<(), CliError> {
    let done: Vec<&Run> = runs.iter().filter_map(|(_, r)| r.as_ref().ok()).collect();
    let mut plot = |name: String, draw: &dyn Fn(&mut String) -> Result2<()>| {
        let mut svg = String::new();
        draw(&mut svg).map_err(|e| plot_error(&files.path(&name), e))?;
        files.write(&name, svg.as_bytes())
    };
    plot("path.svg".into(), &|svg| robot_path(scenario, &done, svg))?;
    plot("task-error.svg".into(), &|svg| {
        error_over_time(scenario, &done, svg, "task_error_px", false)
    })?;
    plot("reconstruction-error.svg".into(), &|svg| {
        error_over_time(scenario, &done, svg, "s_error_px", true)
    })?;
    for run in &done {
        plot(
            format!("features-{}.svg", crate::file_part(&run.method)),
            &|svg| features(scenario, run, svg),
        )?;
    }
    Ok(())
}

pub(crate) type Result2<T> = Result<T, Box<dyn std::error::Error>>;

/// A drawing area writing its SVG into `svg` (complete when the area is dropped).
pub(crate) fn root(svg: &mut String) -> DrawingArea<SVGBackend<'_>, Shift> {
    SVGBackend::with_string(svg, SIZE).into_drawing_area()
}

fn span(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if lo.is_finite() { (lo, hi) } else { (0.0, 1.0) }
}

fn first_loss_step(scenario: &Scenario) -> Option<usize> {
    scenario.failure.first_loss(scenario.steps)
}

/// A chart of metres on both axes, as the robot's path is drawn.
type PlaneChart<'a, 'b> = ChartContext<
    'a,
    SVGBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// The ranges of the path plot: every run's path, the landmarks, the start and the goal,
/// with equal scales on both axes and a margin.
fn path_ranges(scenario: &Scenario, runs: &[&Run]) -> (std::ops::Range<f64>, std::ops::Range<f64>) {
    let xs = runs
        .iter()
        .flat_map(|r| r.trace.series("x").unwrap_or_default())
        .chain(scenario.world.landmarks.iter().map(|p| p.x))
        .chain([scenario.start[0], scenario.goal[0]]);
    let ys = runs
        .iter()
        .flat_map(|r| r.trace.series("y").unwrap_or_default())
        .chain(scenario.world.landmarks.iter().map(|p| p.y))
        .chain([scenario.start[1], scenario.goal[1]]);
    let ((x0, x1), (y0, y1)) = (span(xs), span(ys));
    // Equal scales on both axes, with a margin.
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    let half = ((x1 - x0).max((y1 - y0) * SIZE.0 as f64 / SIZE.1 as f64) / 2.0 + 0.3).max(0.5);
    let half_y = half * SIZE.1 as f64 / SIZE.0 as f64;
    ((cx - half)..(cx + half), (cy - half_y)..(cy + half_y))
}

/// `path.svg`: the robot's path (base point `M`) per run, the image loss marked, with the
/// landmarks, the start and the goal.
fn robot_path(scenario: &Scenario, runs: &[&Run], svg: &mut String) -> Result2<()> {
    let area = root(svg);
    area.fill(&WHITE)?;
    let (x_range, y_range) = path_ranges(scenario, runs);
    let caption = match first_loss_step(scenario) {
        Some(k) => format!(
            "Robot path (base point M): {}; image lost at t = {} s (marked)",
            scenario.name,
            k as f64 * scenario.period
        ),
        None => format!("Robot path (base point M): {}", scenario.name),
    };
    let mut chart = ChartBuilder::on(&area)
        .caption(caption, ("sans-serif", 18))
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(x_range, y_range)?;
    chart
        .configure_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .draw()?;
    for (i, run) in runs.iter().enumerate() {
        let (x, y) = (
            run.trace.series("x").unwrap_or_default(),
            run.trace.series("y").unwrap_or_default(),
        );
        let c = colour(i);
        chart
            .draw_series(LineSeries::new(
                x.iter().copied().zip(y.iter().copied()),
                c.stroke_width(2),
            ))?
            .label(run.method.name().to_string())
            .legend(move |(a, b)| PathElement::new(vec![(a, b), (a + 20, b)], c.stroke_width(2)));
        if let Some(k) = first_loss_step(scenario)
            && k < x.len()
        {
            chart.draw_series(std::iter::once(Cross::new(
                (x[k], y[k]),
                7,
                c.stroke_width(2),
            )))?;
        }
    }
    draw_landmarks_start_goal(&mut chart, scenario)?;
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    area.present()?;
    Ok(())
}

/// The landmarks (dots), the start (triangle) and the goal (circle) on the path plot, each
/// with its legend entry.
fn draw_landmarks_start_goal(chart: &mut PlaneChart<'_, '_>, scenario: &Scenario) -> Result2<()> {
    chart
        .draw_series(
            scenario
                .world
                .landmarks
                .iter()
                .map(|p| Circle::new((p.x, p.y), 3, BLACK.filled())),
        )?
        .label("landmarks")
        .legend(|(a, b)| Circle::new((a + 10, b), 3, BLACK.filled()));
    chart
        .draw_series(std::iter::once(TriangleMarker::new(
            (scenario.start[0], scenario.start[1]),
            7,
            BLACK.filled(),
        )))?
        .label("start")
        .legend(|(a, b)| TriangleMarker::new((a + 10, b), 6, BLACK.filled()));
    chart
        .draw_series(std::iter::once(Circle::new(
            (scenario.goal[0], scenario.goal[1]),
            6,
            BLACK.stroke_width(2),
        )))?
        .label("goal")
        .legend(|(a, b)| Circle::new((a + 10, b), 5, BLACK.stroke_width(2)));
    Ok(())
}

/// The smallest error drawn on the log scale (an exact reconstruction's zero sits there).
const ERROR_FLOOR: f64 = 1e-14;

/// Per run, its name and the points `(t, error)` of the trace's `column` (only the steps
/// without image if `only_without_image`), each at least [`ERROR_FLOOR`].
fn error_series(
    runs: &[&Run],
    column: &str,
    only_without_image: bool,
) -> Vec<(String, Vec<(f64, f64)>)> {
    runs.iter()
        .map(|r| {
            let t = r.trace.series("t").unwrap_or_default();
            let e = r.trace.series(column).unwrap_or_default();
            let image = r.trace.series("image").unwrap_or_default();
            let points = t
                .into_iter()
                .zip(e)
                .zip(image)
                .filter(|(_, im)| !only_without_image || *im == 0.0)
                .map(|((t, e), _)| (t, e.max(ERROR_FLOOR)))
                .collect();
            (r.method.name().to_string(), points)
        })
        .collect()
}

/// `task-error.svg` (the trace's `column` over the whole run) or, if `only_without_image`,
/// `reconstruction-error.svg` (over the steps without image), log scale, one series per run.
fn error_over_time(
    scenario: &Scenario,
    runs: &[&Run],
    svg: &mut String,
    column: &str,
    only_without_image: bool,
) -> Result2<()> {
    let area = root(svg);
    area.fill(&WHITE)?;
    let series = error_series(runs, column, only_without_image);
    let (lo, hi) = span(series.iter().flat_map(|(_, p)| p.iter().map(|q| q.1)));
    // Room below the data for the legend (about 4 decades).
    let (lo, hi) = (lo.max(ERROR_FLOOR) / 1e4, hi.max(lo * 10.0) * 3.0);
    let (title, y_desc) = if only_without_image {
        (
            format!(
                "Reconstruction error while the image is lost: {}",
                scenario.name
            ),
            "‖s − s̃‖ (px)",
        )
    } else {
        (
            format!("Task error ‖s − s*‖ (true features): {}", scenario.name),
            "‖s − s*‖ (px)",
        )
    };
    let mut chart = ChartBuilder::on(&area)
        .caption(title, ("sans-serif", 18))
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..scenario.duration(), (lo..hi).log_scale())?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc(y_desc)
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .draw()?;
    if let Some(k) = first_loss_step(scenario) {
        let t = k as f64 * scenario.period;
        chart
            .draw_series(DashedLineSeries::new(
                [(t, lo), (t, hi)],
                6,
                4,
                BLACK.stroke_width(1),
            ))?
            .label(format!("first image loss, t = {t} s"))
            .legend(|(a, b)| PathElement::new(vec![(a, b), (a + 20, b)], BLACK));
    }
    for (i, (name, points)) in series.into_iter().enumerate() {
        let c = colour(i);
        if only_without_image {
            chart
                .draw_series(points.iter().map(|&p| Circle::new(p, 2, c.filled())))?
                .label(name)
                .legend(move |(a, b)| Circle::new((a + 10, b), 3, c.filled()));
        } else {
            chart
                .draw_series(LineSeries::new(points, c.stroke_width(2)))?
                .label(name)
                .legend(move |(a, b)| {
                    PathElement::new(vec![(a, b), (a + 20, b)], c.stroke_width(2))
                });
        }
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    area.present()?;
    Ok(())
}

fn features(scenario: &Scenario, run: &Run, svg: &mut String) -> Result2<()> {
    let area = root(svg);
    area.fill(&WHITE)?;
    let camera = scenario.world.camera;
    let (width, height) = camera.image_size().unwrap_or((640.0, 480.0));
    let (u0, v0) = camera.principal_point();
    let magnify = ellipse_magnification(run, scenario.world.landmarks.len());
    let mut chart = ChartBuilder::on(&area)
        .caption(features_caption(run, magnify), ("sans-serif", 16))
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(50)
        // Image rows grow downwards.
        .build_cartesian_2d(0.0..width, height..0.0)?;
    chart
        .configure_mesh()
        .x_desc("u (px)")
        .y_desc("v (px)")
        .draw()?;
    let image = run.trace.series("image").unwrap_or_default();
    let n = scenario.world.landmarks.len();
    let goal = scenario.goal_state()?;
    for i in 0..n {
        let c = colour(i);
        let get = |name: String| run.trace.series(&name).unwrap_or_default();
        let (x, y) = (get(format!("X{}", i + 1)), get(format!("Y{}", i + 1)));
        let (xe, ye) = (
            get(format!("X{}_est", i + 1)),
            get(format!("Y{}_est", i + 1)),
        );
        chart.draw_series(LineSeries::new(
            x.iter().zip(&y).map(|(a, b)| (a + u0, b + v0)),
            c.stroke_width(1),
        ))?;
        let lost: Vec<(f64, f64)> = xe
            .iter()
            .zip(&ye)
            .zip(&image)
            .filter(|(_, im)| **im == 0.0)
            .map(|((a, b), _)| (a + u0, b + v0))
            .collect();
        if !lost.is_empty() {
            chart.draw_series(DashedLineSeries::new(lost, 5, 4, BLACK.stroke_width(1)))?;
        }
        chart.draw_series(std::iter::once(Cross::new(
            (goal[3 * i] + u0, goal[3 * i + 1] + v0),
            5,
            c.stroke_width(2),
        )))?;
    }
    if let Some(magnify) = magnify {
        draw_sigma_ellipses(&mut chart, run, n, (u0, v0), magnify)?;
    }
    area.present()?;
    Ok(())
}

/// The caption of `features-<scheme>.svg`.
fn features_caption(run: &Run, magnify: Option<f64>) -> String {
    format!(
        "Features in the image ({}): true (solid), {} while lost (dashed), goal (x){}",
        run.method.name(),
        match run.method {
            Method::Scheme(_) => "reconstructed",
            Method::Baseline(_) => "used by the controller",
        },
        match magnify {
            Some(m) => format!(", 1-σ ellipses ×{m}"),
            None => String::new(),
        }
    )
}

/// A filter's 1-σ ellipses of every reconstructed point, every [`ELLIPSE_EVERY`] steps
/// without image, magnified `magnify` times, on the image chart (principal point `(u0, v0)`),
/// for the run's first `points` points.
fn draw_sigma_ellipses(
    chart: &mut PlaneChart<'_, '_>,
    run: &Run,
    points: usize,
    (u0, v0): (f64, f64),
    magnify: f64,
) -> Result2<()> {
    let image = run.trace.series("image").unwrap_or_default();
    for i in 0..points {
        let get = |name: String| run.trace.series(&name).unwrap_or_default();
        let columns = [
            get(format!("X{}_est", i + 1)),
            get(format!("Y{}_est", i + 1)),
            get(format!("sigmaX{}", i + 1)),
            get(format!("sigmaY{}", i + 1)),
            get(format!("covXY{}", i + 1)),
        ];
        let lost_steps = image.iter().enumerate().filter(|(_, im)| **im == 0.0);
        for (k, _) in lost_steps.step_by(ELLIPSE_EVERY) {
            let [x, y, sx, sy, cxy] = columns.each_ref().map(|c| c[k]);
            let outline = vislink_sim::noise::sigma_ellipse(
                (x + u0, y + v0),
                [sx * sx, cxy, sy * sy],
                magnify,
            );
            chart.draw_series(std::iter::once(PathElement::new(
                outline,
                colour(i).stroke_width(1),
            )))?;
        }
    }
    Ok(())
}

/// Every how many steps without image a 1-σ ellipse is drawn.
const ELLIPSE_EVERY: usize = 5;

/// For a filter's run (its trace has `sigmaX<i>` columns): the factor that makes the largest
/// 1-σ ellipse drawn about 12 px across its semi-major axis (at least 1: never shrunk);
/// `None` for a run without covariance or without image loss.
fn ellipse_magnification(run: &Run, points: usize) -> Option<f64> {
    let image = run.trace.series("image")?;
    let mut largest = 0.0f64;
    for i in 0..points {
        let sx = run.trace.series(&format!("sigmaX{}", i + 1))?;
        let sy = run.trace.series(&format!("sigmaY{}", i + 1))?;
        for ((a, b), im) in sx.iter().zip(&sy).zip(&image) {
            if *im == 0.0 && a.is_finite() && b.is_finite() {
                largest = largest.max(a.max(*b));
            }
        }
    }
    (largest > 0.0).then(|| (12.0 / largest).max(1.0).round())
}
