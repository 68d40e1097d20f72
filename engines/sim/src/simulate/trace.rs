//! The per-step record of a closed-loop run, [`Trace`], and its CSV form.

use std::io::Write;
use vislink_core::{Feature, Kinematics};

/// The per-step record of a run: one row per control instant `t_0 .. t_K`, columns named
/// by [`columns`](Trace::columns).
///
/// Columns: `t` (s), `step`, `image` (1 when a frame was available), `sigma`, `saturated`
/// (1 when the inputs were scaled down), the true configuration (the robot's configuration
/// names: the Super-Scout's `x, y, theta, pan`), the inputs applied over `[t_k, t_k+1)` (its
/// input names: `v, omega, varpi`; NaN on the last row),
/// `task_error_px` (`‖s − s*‖`), `s_error_px` (`‖s − s̃‖`), `z_error_mm` (`‖z − z̃‖`), the
/// true state `X<i>, Y<i>, Z<i>` (pixels, metres) and the estimate `X<i>_est, Y<i>_est,
/// Z<i>_est` (before re-anchoring to the frame, if any; for `ekf`, the prediction before
/// the image is fused).
///
/// An `ekf` run adds `fault` (1 when the innovation test flagged a point in this step's
/// image), `flagged` (how many points), `nis` (the largest point's normalized innovation
/// squared, empty without image), and per point `sigmaX<i>, sigmaY<i>` (px), `sigmaZ<i>`
/// (m) and `covXY<i>` (px²): the 1-σ uncertainty of the estimate after this step's image,
/// if any, was fused.
#[derive(Debug, Clone)]
pub struct Trace {
    columns: Vec<String>,
    data: Vec<f64>,
}

/// A trace's columns before the robot's configuration and inputs.
pub(super) const LEAD: [&str; 5] = ["t", "step", "image", "sigma", "saturated"];

/// A trace's columns after the robot's configuration and inputs.
pub(super) const ERRORS: [&str; 3] = ["task_error_px", "s_error_px", "z_error_mm"];

/// The number of columns of a closed-loop trace of `points` points for a robot of
/// `configuration` configuration variables and `inputs` inputs: the fixed columns, the true
/// and the estimated `X, Y, Z` of every point, and with a filter its `fault, flagged, nis`
/// and every point's `sigmaX, sigmaY, sigmaZ, covXY`.
pub fn trace_width(points: usize, filter: bool, configuration: usize, inputs: usize) -> usize {
    LEAD.len()
        + configuration
        + inputs
        + ERRORS.len()
        + 6 * points
        + if filter { 3 + 4 * points } else { 0 }
}

impl Trace {
    /// An empty trace with the columns of `feature` and `kinematics` (and of a filter if
    /// `filter`), with room for `rows` rows.
    pub(super) fn new(
        feature: &dyn Feature,
        kinematics: &dyn Kinematics,
        rows: usize,
        filter: bool,
    ) -> Trace {
        let mut columns: Vec<String> = LEAD.iter().map(|c| c.to_string()).collect();
        columns
            .extend((0..kinematics.configuration_dim()).map(|i| kinematics.configuration_name(i)));
        columns.extend((0..kinematics.input_dim()).map(|i| kinematics.input_name(i)));
        columns.extend(ERRORS.iter().map(|c| c.to_string()));
        let dim = feature.dim();
        columns.extend((0..dim).map(|i| feature.component_name(i)));
        columns.extend((0..dim).map(|i| format!("{}_est", feature.component_name(i))));
        if filter {
            columns.extend(["fault", "flagged", "nis"].map(String::from));
            for i in 1..=dim / 3 {
                columns.extend(["sigmaX", "sigmaY", "sigmaZ", "covXY"].map(|c| format!("{c}{i}")));
            }
        }
        let width = columns.len();
        debug_assert_eq!(
            width,
            trace_width(
                dim / 3,
                filter,
                kinematics.configuration_dim(),
                kinematics.input_dim()
            )
        );
        Trace {
            columns,
            data: Vec::with_capacity(width * rows),
        }
    }

    /// The column names.
    pub fn columns(&self) -> &[String] {
        &self.columns
    }

    /// The index of column `name`.
    pub fn column(&self, name: &str) -> Option<usize> {
        self.columns.iter().position(|c| c == name)
    }

    /// The rows, in time order.
    pub fn rows(&self) -> std::slice::ChunksExact<'_, f64> {
        self.data.chunks_exact(self.columns.len())
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.data.len() / self.columns.len()
    }

    /// Whether there is no row.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// The values of column `name` over time, if it exists.
    pub fn series(&self, name: &str) -> Option<Vec<f64>> {
        let c = self.column(name)?;
        Some(self.rows().map(|r| r[c]).collect())
    }

    /// Row `k`, if there is one.
    pub fn row(&self, k: usize) -> Option<&[f64]> {
        let width = self.columns.len();
        self.data.get(k * width..(k + 1) * width)
    }

    /// A new last row, every cell NaN.
    pub(super) fn push(&mut self) -> &mut [f64] {
        let width = self.columns.len();
        let start = self.data.len();
        self.data.resize(start + width, f64::NAN);
        &mut self.data[start..]
    }

    /// The last row.
    pub(super) fn last_mut(&mut self) -> &mut [f64] {
        let width = self.columns.len();
        let start = self.data.len() - width;
        &mut self.data[start..]
    }

    /// Writes the trace as CSV (header row; NaN written as an empty cell).
    ///
    /// # Errors
    /// Any error of `out`.
    pub fn write_csv(&self, out: &mut dyn Write) -> std::io::Result<()> {
        writeln!(out, "{}", self.columns.join(","))?;
        for row in self.rows() {
            let mut first = true;
            for v in row {
                if !first {
                    out.write_all(b",")?;
                }
                first = false;
                if v.is_finite() {
                    write!(out, "{v}")?;
                }
            }
            out.write_all(b"\n")?;
        }
        Ok(())
    }
}
