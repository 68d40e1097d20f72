//! LOG.csv written in the replay format, e.g. from a simulation.

use crate::ReplayError;
use crate::log::write_number;
use std::io::Write;
use vislink_core::Feature;
use vislink_registry::Robot;

/// Writes a LOG.csv in the replay format (architecture, "Replay format"), e.g. from a
/// simulation: header `t`, the robot's input columns, its logged configuration columns, then
/// the feature's columns (`X<i>, Y<i>, Z<i>` for every point); one row per
/// [`write_row`](LogWriter::write_row).
/// Numbers are written as the shortest decimal that reads back to the same `f64`, so a
/// replay sees exactly the values given here.
pub struct LogWriter<W: Write> {
    csv: csv::Writer<W>,
    buf: String,
    name: String,
    inputs: usize,
    configuration: usize,
    cells: usize,
}

impl<W: Write> LogWriter<W> {
    /// A writer of a log for `robot` and `points` points to `out` (named `name` in
    /// messages); writes the header.
    ///
    /// # Errors
    /// [`ReplayError::Output`] if the header cannot be written.
    pub fn new(out: W, name: &str, robot: &Robot, points: usize) -> Result<Self, ReplayError> {
        let columns = (1..=points)
            .flat_map(|i| [format!("X{i}"), format!("Y{i}"), format!("Z{i}")])
            .collect();
        Self::with_columns(out, name, robot, columns)
    }

    /// A writer of a log for `robot` and `feature` (its columns are the feature's component
    /// names, [`Feature::component_name`]) to `out`; writes the header.
    ///
    /// # Errors
    /// [`ReplayError::Output`] if the header cannot be written.
    pub fn for_feature(
        out: W,
        name: &str,
        robot: &Robot,
        feature: &dyn Feature,
    ) -> Result<Self, ReplayError> {
        let columns = (0..feature.dim())
            .map(|c| feature.component_name(c))
            .collect();
        Self::with_columns(out, name, robot, columns)
    }

    fn with_columns(
        out: W,
        name: &str,
        robot: &Robot,
        columns: Vec<String>,
    ) -> Result<Self, ReplayError> {
        let k = robot.kinematics.as_ref();
        let mut header = vec!["t".to_string()];
        header.extend((0..k.input_dim()).map(|i| k.input_name(i)));
        header.extend(robot.logged.iter().map(|&i| k.configuration_name(i)));
        let cells = columns.len();
        header.extend(columns);
        let mut csv = csv::Writer::from_writer(out);
        let fail = |e: csv::Error| ReplayError::Output {
            file: name.into(),
            message: e.to_string(),
        };
        csv.write_record(&header).map_err(fail)?;
        Ok(LogWriter {
            csv,
            buf: String::new(),
            name: name.into(),
            inputs: k.input_dim(),
            configuration: robot.logged.len(),
            cells,
        })
    }

    /// Writes one row: time `t` (s), the inputs held from `t` to the next row's time, the
    /// logged configuration entries at `t` (the robot's `logged` entries, e.g. the pan
    /// angle), and `cells` = the feature's components `(X_1, Y_1, Z_1, ...)` with `None` for
    /// an empty cell.
    ///
    /// # Errors
    /// [`ReplayError::Output`] on wrong lengths or a failed write.
    pub fn write_row(
        &mut self,
        t: f64,
        inputs: &[f64],
        configuration: &[f64],
        cells: &[Option<f64>],
    ) -> Result<(), ReplayError> {
        if inputs.len() != self.inputs
            || configuration.len() != self.configuration
            || cells.len() != self.cells
        {
            return Err(ReplayError::Output {
                file: self.name.clone(),
                message: format!(
                    "row of {} inputs, {} configuration entries and {} point cells; the log \
                     has {}, {} and {}",
                    inputs.len(),
                    configuration.len(),
                    cells.len(),
                    self.inputs,
                    self.configuration,
                    self.cells
                ),
            });
        }
        let result = (|| {
            write_number(&mut self.csv, &mut self.buf, t)?;
            for &v in inputs.iter().chain(configuration) {
                write_number(&mut self.csv, &mut self.buf, v)?;
            }
            for cell in cells {
                match cell {
                    Some(v) => write_number(&mut self.csv, &mut self.buf, *v)?,
                    None => self.csv.write_field(b"")?,
                }
            }
            self.csv.write_record(std::iter::empty::<&[u8]>())
        })();
        result.map_err(|e| ReplayError::Output {
            file: self.name.clone(),
            message: e.to_string(),
        })
    }

    /// Flushes and returns the underlying writer.
    ///
    /// # Errors
    /// [`ReplayError::Output`] if the flush fails.
    pub fn finish(self) -> Result<W, ReplayError> {
        let name = self.name;
        self.csv.into_inner().map_err(|e| ReplayError::Output {
            file: name,
            message: e.error().to_string(),
        })
    }
}
