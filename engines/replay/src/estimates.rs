//! EST.csv, the replay's estimates: its header, then one row per log row.

use crate::log::{Layout, write_number};
use crate::pixels::Pixel;
use crate::{Fusion, OutOfView, ReplayError, ReplaySetup, Run};
use std::io::Write;
use vislink_core::{Feature, ImageView, first_outside};

/// EST.csv as the replay writes it, one row per log row, through reused buffers.
pub(crate) struct EstimateWriter<W: Write> {
    csv: csv::Writer<W>,
    name: String,
    text: String,
    /// The image size `(width, height)` when the setup gives one (the `out_of_view` column).
    image: Option<(f64, f64)>,
    filter: bool,
    /// The feature's elements (a point's `X, Y, Z`), as `(offset, size)` in the state: one
    /// `measured<i>` column each.
    groups: Vec<(usize, usize)>,
}

impl<W: Write> EstimateWriter<W> {
    /// Writes the header: `t`, the feature's columns, `measured`, the filter's columns,
    /// `out_of_view` with an image size, and `measured1 … measuredn`, one per element of the
    /// feature (a point): 1 when the row measured all of its measured components.
    pub(crate) fn new(
        out: W,
        name: &str,
        layout: &Layout,
        feature: &dyn Feature,
        filter: bool,
        setup: &ReplaySetup,
    ) -> Result<Self, ReplayError> {
        let image = match &setup.calibrated {
            Some(camera) => camera.image_size(),
            None => setup.camera.image_size(),
        };
        let mut w = EstimateWriter {
            csv: csv::Writer::from_writer(out),
            name: name.into(),
            text: String::new(),
            image,
            filter,
            groups: layout.groups().to_vec(),
        };
        let dim = layout.dim();
        let mut header = vec!["t".to_string()];
        header.extend((0..dim).map(|c| layout.estimate_name(feature, c)));
        header.push("measured".into());
        if filter {
            header.extend((0..dim).map(|c| format!("sigma{}", feature.component_name(c))));
            header.extend(["fault", "nis", "flagged"].map(String::from));
        }
        if image.is_some() {
            header.push("out_of_view".into());
        }
        header.extend((1..=w.groups.len()).map(|i| format!("measured{i}")));
        w.csv.write_record(&header).map_err(|e| w.failed(e))?;
        Ok(w)
    }

    /// A write error of EST.csv.
    fn failed(&self, e: csv::Error) -> ReplayError {
        ReplayError::Output {
            file: self.name.clone(),
            message: e.to_string(),
        }
    }

    /// One row of estimates after `run`'s row at `line`.
    pub(crate) fn write_row(
        &mut self,
        run: &mut Run<'_>,
        line: u64,
        measured: bool,
        fusion: &Fusion,
    ) -> Result<(), ReplayError> {
        let result = (|| {
            let state = run.reconstructor.state();
            write_number(&mut self.csv, &mut self.text, run.row.t)?;
            for (c, &v) in state.iter().enumerate() {
                // A raw-pixel log's points are answered in raw pixels: the state distorted
                // back, or empty cells where the lens gives no pixel (out of view).
                let value = match (run.layout.pixel(c), run.layout.raw_image()) {
                    (Pixel::U { partner }, Some(image)) => {
                        image.to_raw(v, state[partner]).map(|p| p.0)
                    }
                    (Pixel::V { partner }, Some(image)) => {
                        image.to_raw(state[partner], v).map(|p| p.1)
                    }
                    _ => Some(v),
                };
                match value {
                    Some(v) => write_number(&mut self.csv, &mut self.text, v)?,
                    None => self.csv.write_field("")?,
                }
            }
            self.csv.write_field(if measured { "1" } else { "0" })?;
            if self.filter {
                for k in 0..state.len() {
                    let sigma = run.reconstructor.std_dev(k).unwrap_or(f64::NAN);
                    write_number(&mut self.csv, &mut self.text, sigma)?;
                }
                self.csv
                    .write_field(if fusion.flagged > 0 { "1" } else { "0" })?;
                match fusion.nis {
                    Some(v) => write_number(&mut self.csv, &mut self.text, v)?,
                    None => self.csv.write_field("")?,
                }
                write_number(&mut self.csv, &mut self.text, fusion.flagged as f64)?;
            }
            if self.image.is_some() {
                let outside = out_of_view(run, line);
                write_number(&mut self.csv, &mut self.text, f64::from(u8::from(outside)))?;
            }
            for &(offset, size) in &self.groups {
                let given =
                    (offset..offset + size).all(|c| run.row.mask[c] || !run.layout.is_measured(c));
                self.csv.write_field(if given { "1" } else { "0" })?;
            }
            self.csv.write_record(std::iter::empty::<&[u8]>())
        })();
        result.map_err(|e| self.failed(e))
    }

    /// Flushes the rows written.
    pub(crate) fn finish(mut self) -> Result<(), ReplayError> {
        self.csv.flush().map_err(|e| ReplayError::Output {
            file: self.name.clone(),
            message: e.to_string(),
        })
    }
}

/// Whether the feature, reconstructed where the row did not measure it, has left the image:
/// [`Feature::out_of_view`] (a built-in feature given the setup's image), else its
/// [image points](Feature::image_points) against the setup's image. The first such row is
/// kept in the summary, naming the part by the feature's noun (`point 3`, `segment 1`).
fn out_of_view(run: &mut Run<'_>, line: u64) -> bool {
    let Some((part, component)) = outside(run) else {
        return false;
    };
    run.summary.out_of_view_rows += 1;
    if run.summary.first_out_of_view.is_none() {
        let state = run.reconstructor.state();
        let feature = run.reconstructor.feature();
        // A raw-pixel log's point is named and valued as EST.csv gives it.
        let value = match (run.layout.pixel(component), run.layout.raw_image()) {
            (Pixel::U { partner }, Some(image)) => image
                .to_raw(state[component], state[partner])
                .map_or(f64::NAN, |p| p.0),
            (Pixel::V { partner }, Some(image)) => image
                .to_raw(state[partner], state[component])
                .map_or(f64::NAN, |p| p.1),
            _ => state[component],
        };
        run.summary.first_out_of_view = Some(OutOfView {
            line,
            t: run.row.t,
            part: feature.part_noun().nth(part),
            column: run.layout.estimate_name(feature, component),
            value,
        });
    }
    true
}

/// The part (block of the layout) out of the image that the row did not measure, and the
/// component that tells it (the one outside, or the part's first measured component).
fn outside(run: &Run<'_>) -> Option<(usize, usize)> {
    let state = run.reconstructor.state();
    let feature = run.reconstructor.feature();
    let groups = run.layout.groups();
    let part_of = |c: usize| groups.iter().position(|&(o, n)| (o..o + n).contains(&c));
    let (part, component) = match feature.out_of_view(state) {
        Some(component) => (part_of(component).unwrap_or(0), component),
        None => {
            let calibrated = run.setup.view();
            let view: &dyn ImageView = match &calibrated {
                Some(view) => view.as_ref(),
                None => &run.setup.camera,
            };
            let (part, _, _) = first_outside(feature, state, |x, y| view.leaves(x, y).is_some())?;
            let &(offset, size) = groups.get(part)?;
            let first = (offset..offset + size).find(|&c| run.layout.is_measured(c));
            (part, first.unwrap_or(offset))
        }
    };
    let (offset, size) = groups.get(part).copied().unwrap_or((component, 1));
    let measured = (offset..offset + size)
        .filter(|&c| run.layout.is_measured(c))
        .any(|c| run.row.mask.get(c).copied().unwrap_or(false));
    (!measured).then_some((part, component))
}
