//! `vislink replay --plot FILE.svg`: every track of a replay's EST.csv drawn over the image
//! plane (measured and reconstructed, the reconstructed stretches dashed), and with the
//! filter its 1-σ bands over time.

use crate::CliError;
use crate::plots::{Result2, colour, plot_error};
use plotters::prelude::*;
use std::collections::HashMap;
use std::io::Write;
use std::path::Path;
use vislink_io::Output;

/// The most points drawn per track: a longer replay is thinned evenly (every k-th row).
const MOST_POINTS: usize = 4000;

/// One sample of one track.
#[derive(Debug, Clone, Copy)]
struct Sample {
    t: f64,
    x: f64,
    y: f64,
    measured: bool,
    /// `(σ_x, σ_y)`, with the filter.
    sigma: Option<(f64, f64)>,
}

/// A track's samples, in time order.
#[derive(Debug, Default)]
struct Track {
    name: String,
    samples: Vec<Sample>,
}

/// What the estimates hold.
struct Estimates {
    tracks: Vec<Track>,
    /// Raw pixels (`u, v` columns) rather than states (`X, Y`).
    raw: bool,
}

/// One point of a one-table EST.csv: its name, its `X`/`u` and `Y`/`v` columns and, with the
/// filter, its `sigmaX`, `sigmaY` columns.
type PointColumns = (String, usize, usize, Option<(usize, usize)>);

/// The columns of a one-table EST.csv.
struct WideColumns {
    t: usize,
    measured: usize,
    points: Vec<PointColumns>,
}

/// A reader of EST.csv's records, after its header.
type Reader = csv::Reader<std::fs::File>;

/// The number in cell `j` of `record`, NaN where it is empty or not a number.
fn number(record: &csv::StringRecord, j: usize) -> f64 {
    record
        .get(j)
        .and_then(|c| c.trim().parse().ok())
        .unwrap_or(f64::NAN)
}

/// Reads EST.csv at `path` (one-table or long form), keeping at most [`MOST_POINTS`] samples
/// per track.
fn read(path: &Path) -> Result<Estimates, String> {
    let open = || {
        csv::ReaderBuilder::new()
            .has_headers(true)
            .from_path(path)
            .map_err(|e| e.to_string())
    };
    let mut reader = open()?;
    let header: Vec<String> = reader
        .headers()
        .map_err(|e| e.to_string())?
        .iter()
        .map(str::to_string)
        .collect();
    let find = |name: &str| header.iter().position(|h| h == name);
    let raw = find("u").is_some() || header.iter().any(|h| h == "u1");
    let counts = rows_per_track(&mut reader, find("id"))?;
    // Every how many rows of a track one is kept, to thin evenly.
    let stride = |id: &str| counts.get(id).map_or(1, |n| n.div_ceil(MOST_POINTS).max(1));
    let tracks = match find("id") {
        Some(_) => read_long(&mut open()?, &header, raw, &stride)?,
        None => read_wide(&mut open()?, &header, raw, stride(""))?,
    };
    Ok(Estimates { tracks, raw })
}

/// The number of rows of every track (by its `id` cell; one track `""` without the column).
fn rows_per_track(
    reader: &mut Reader,
    id_column: Option<usize>,
) -> Result<HashMap<String, usize>, String> {
    let mut counts: HashMap<String, usize> = HashMap::new();
    let mut record = csv::StringRecord::new();
    while reader.read_record(&mut record).map_err(|e| e.to_string())? {
        let id = id_column.map_or("", |j| record.get(j).unwrap_or(""));
        *counts.entry(id.to_string()).or_default() += 1;
    }
    Ok(counts)
}

/// The tracks of a long-form EST.csv (one row per track and time, an `id` column), every
/// `stride(id)`-th row of each kept.
fn read_long(
    reader: &mut Reader,
    header: &[String],
    raw: bool,
    stride: &dyn Fn(&str) -> usize,
) -> Result<Vec<Track>, String> {
    let find = |name: &str| header.iter().position(|h| h == name);
    let column = |name: &str| find(name).ok_or_else(|| format!("no column `{name}`"));
    let (x, y) = if raw { ("u", "v") } else { ("X", "Y") };
    let (t, id, x, y, measured) = (
        column("t")?,
        column("id")?,
        column(x)?,
        column(y)?,
        column("measured")?,
    );
    let (su, sv) = if raw {
        ("sigma_u", "sigma_v")
    } else {
        ("sigma_X", "sigma_Y")
    };
    let sigma = find(su).zip(find(sv));
    let mut tracks: Vec<Track> = Vec::new();
    let mut index: HashMap<String, (usize, usize)> = HashMap::new();
    let mut record = csv::StringRecord::new();
    while reader.read_record(&mut record).map_err(|e| e.to_string())? {
        let name = record.get(id).unwrap_or("").to_string();
        let next = tracks.len();
        let (k, seen) = index.entry(name.clone()).or_insert((next, 0));
        if *k == tracks.len() {
            tracks.push(Track {
                name: name.clone(),
                samples: Vec::new(),
            });
        }
        if (*seen).is_multiple_of(stride(&name)) {
            tracks[*k].samples.push(Sample {
                t: number(&record, t),
                x: number(&record, x),
                y: number(&record, y),
                measured: record.get(measured) == Some("1"),
                sigma: sigma.map(|(sx, sy)| (number(&record, sx), number(&record, sy))),
            });
        }
        *seen += 1;
    }
    Ok(tracks)
}

/// The tracks of a one-table EST.csv (one row per time, columns per point), every
/// `every`-th row kept.
fn read_wide(
    reader: &mut Reader,
    header: &[String],
    raw: bool,
    every: usize,
) -> Result<Vec<Track>, String> {
    let columns = wide_columns(header, raw)?;
    let mut tracks: Vec<Track> = columns
        .points
        .iter()
        .map(|(name, ..)| Track {
            name: name.clone(),
            samples: Vec::new(),
        })
        .collect();
    let mut row = 0usize;
    let mut record = csv::StringRecord::new();
    while reader.read_record(&mut record).map_err(|e| e.to_string())? {
        if row.is_multiple_of(every) {
            let t = number(&record, columns.t);
            let measured = record.get(columns.measured) == Some("1");
            for (track, (_, x, y, sigma)) in tracks.iter_mut().zip(&columns.points) {
                track.samples.push(Sample {
                    t,
                    x: number(&record, *x),
                    y: number(&record, *y),
                    measured,
                    sigma: sigma.map(|(sx, sy)| (number(&record, sx), number(&record, sy))),
                });
            }
        }
        row += 1;
    }
    Ok(tracks)
}

/// The point columns of a one-table EST.csv: `X<i>, Y<i>` (or `u<i>, v<i>`) and, with the
/// filter, `sigmaX<i>, sigmaY<i>`.
fn wide_columns(header: &[String], raw: bool) -> Result<WideColumns, String> {
    let find = |name: &str| header.iter().position(|h| h == name);
    let (ax, ay) = if raw { ("u", "v") } else { ("X", "Y") };
    let mut points = Vec::new();
    for (j, name) in header.iter().enumerate() {
        let Some(digits) = name.strip_prefix(ax) else {
            continue;
        };
        if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
            continue;
        }
        let Some(y) = find(&format!("{ay}{digits}")) else {
            continue;
        };
        let sigma = find(&format!("sigmaX{digits}")).zip(find(&format!("sigmaY{digits}")));
        points.push((format!("point {digits}"), j, y, sigma));
    }
    if points.is_empty() {
        return Err(format!(
            "no point columns ({ax}<i>, {ay}<i>) to draw: --plot draws point features"
        ));
    }
    Ok(WideColumns {
        t: find("t").ok_or("no column `t`")?,
        measured: find("measured").ok_or("no column `measured`")?,
        points,
    })
}

/// Draws EST.csv read from `est` (the estimates' file as written so far) into `plot`, the
/// SVG output named `name`: the image plane of width × height pixels when known.
pub(crate) fn write(
    est: &Path,
    plot: &mut Output,
    image: Option<(f64, f64)>,
) -> Result<(), CliError> {
    let path = Path::new(plot.name()).to_path_buf();
    let estimates = read(est).map_err(|e| plot_error(&path, e))?;
    let mut svg = String::new();
    draw(&estimates, image, &mut svg).map_err(|e| plot_error(&path, e))?;
    plot.write_all(svg.as_bytes())
        .map_err(|e| crate::write_error(&path, e))
}

fn span(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    match (lo.is_finite(), hi > lo) {
        (true, true) => (lo, hi),
        (true, false) => (lo - 1.0, lo + 1.0),
        _ => (0.0, 1.0),
    }
}

fn draw(estimates: &Estimates, image: Option<(f64, f64)>, svg: &mut String) -> Result2<()> {
    let with_sigma = estimates
        .tracks
        .iter()
        .any(|t| t.samples.iter().any(|s| s.sigma.is_some()));
    let size = if with_sigma { (900, 1000) } else { (900, 650) };
    let area = SVGBackend::with_string(svg, size).into_drawing_area();
    area.fill(&WHITE)?;
    let (top, bottom) = if with_sigma {
        let (a, b) = area.split_vertically(620);
        (a, Some(b))
    } else {
        (area.clone(), None)
    };
    let all = || estimates.tracks.iter().flat_map(|t| t.samples.iter());
    let ((x0, x1), (y0, y1)) = match (image, estimates.raw) {
        (Some((w, h)), true) => ((0.0, w), (0.0, h)),
        _ => (span(all().map(|s| s.x)), span(all().map(|s| s.y))),
    };
    let (ax, ay) = if estimates.raw {
        ("u (px)", "v (px)")
    } else {
        ("X (px, from the principal point)", "Y (px)")
    };
    let mut chart = ChartBuilder::on(&top)
        .caption(
            "Tracks in the image: measured (dots), reconstructed while not seen (dashed)",
            ("sans-serif", 16),
        )
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(55)
        // Image rows grow downwards.
        .build_cartesian_2d(x0..x1, y1..y0)?;
    chart.configure_mesh().x_desc(ax).y_desc(ay).draw()?;
    for (i, track) in estimates.tracks.iter().enumerate() {
        draw_track(&mut chart, track, colour(i))?;
    }
    if estimates.tracks.len() <= 12 {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()?;
    }
    if let Some(bottom) = bottom {
        draw_sigma_bands(&bottom, estimates)?;
    }
    area.present()?;
    Ok(())
}

/// The image chart of the tracks.
type ImageChart<'a, 'b> = ChartContext<
    'a,
    SVGBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// One track on the image chart in colour `c`: its measured samples as dots (with its
/// legend entry), each stretch without measurement dashed from the last measured sample.
fn draw_track(chart: &mut ImageChart<'_, '_>, track: &Track, c: RGBColor) -> Result2<()> {
    let finite = |s: &&Sample| s.x.is_finite() && s.y.is_finite();
    chart
        .draw_series(
            track
                .samples
                .iter()
                .filter(|s| s.measured)
                .filter(finite)
                .map(|s| Circle::new((s.x, s.y), 2, c.filled())),
        )?
        .label(track.name.clone())
        .legend(move |(x, y)| Circle::new((x + 10, y), 3, c.filled()));
    // Each stretch without measurement, dashed, from the last measured sample.
    let mut stretch: Vec<(f64, f64)> = Vec::new();
    let mut last_measured: Option<(f64, f64)> = None;
    for s in track.samples.iter().filter(finite) {
        if s.measured {
            if stretch.len() > 1 {
                chart.draw_series(DashedLineSeries::new(
                    std::mem::take(&mut stretch),
                    5,
                    4,
                    c.stroke_width(1),
                ))?;
            }
            stretch.clear();
            last_measured = Some((s.x, s.y));
        } else {
            if stretch.is_empty()
                && let Some(p) = last_measured
            {
                stretch.push(p);
            }
            stretch.push((s.x, s.y));
        }
    }
    if stretch.len() > 1 {
        chart.draw_series(DashedLineSeries::new(stretch, 5, 4, c.stroke_width(1)))?;
    }
    Ok(())
}

/// The lower panel with the filter: every track's 1-σ (the larger of σ_X, σ_Y) over time.
fn draw_sigma_bands(
    bottom: &DrawingArea<SVGBackend<'_>, plotters::coord::Shift>,
    estimates: &Estimates,
) -> Result2<()> {
    let all = || estimates.tracks.iter().flat_map(|t| t.samples.iter());
    let (t0, t1) = span(all().map(|s| s.t));
    let (lo, hi) = span(all().filter_map(|s| s.sigma.map(|(sx, sy)| sx.max(sy))));
    let mut chart = ChartBuilder::on(bottom)
        .caption(
            "The filter's 1-σ of every point (max of σ_X, σ_Y)",
            ("sans-serif", 16),
        )
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(55)
        .build_cartesian_2d(t0..t1, (lo.min(0.0))..hi * 1.05)?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc("σ (px)")
        .draw()?;
    for (i, track) in estimates.tracks.iter().enumerate() {
        let band: Vec<(f64, f64)> = track
            .samples
            .iter()
            .filter_map(|s| s.sigma.map(|(sx, sy)| (s.t, sx.max(sy))))
            .filter(|(_, v)| v.is_finite())
            .collect();
        chart.draw_series(AreaSeries::new(band.clone(), 0.0, colour(i).mix(0.08)))?;
        chart.draw_series(LineSeries::new(band, colour(i).stroke_width(1)))?;
    }
    Ok(())
}
