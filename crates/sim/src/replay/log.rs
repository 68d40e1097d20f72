//! LOG.csv: its header layout, one reusable row buffer, and a writer of logs.

use super::robot::{self, ReplayRobot};
use super::{Column, LogProblem, ReplayError};
use std::collections::HashMap;
use std::fmt::Write as _;
use std::io::Write;

/// What a log column holds.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Role {
    Time,
    Input(usize),
    Configuration(usize),
    X(usize),
    Y(usize),
    Z(usize),
}

/// The header of a log: the role of every column, and where each point's columns are.
pub(crate) struct Layout {
    roles: Vec<Role>,
    names: Vec<String>,
    /// 0-based column index of `X<i>`, `Y<i>`, `Z<i>` for every point.
    point_columns: Vec<[usize; 3]>,
    inputs: usize,
    configuration: usize,
}

/// A `(X|Y|Z, i)` point column name: `X1`, `Y12`; no sign, no leading zero, `i >= 1`.
fn point_column(name: &str) -> Option<(usize, usize)> {
    let axis = match name.as_bytes().first()? {
        b'X' => 0,
        b'Y' => 1,
        b'Z' => 2,
        _ => return None,
    };
    let digits = &name[1..];
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) || digits.starts_with('0') {
        return None;
    }
    Some((axis, digits.parse().ok()?))
}

impl Layout {
    /// The layout of `header` for `robot`, or the first problem (line 1 and its column).
    pub(crate) fn new(
        header: &csv::StringRecord,
        robot: &ReplayRobot,
    ) -> Result<Self, (Option<Column>, LogProblem)> {
        if header.is_empty() || (header.len() == 1 && header[0].trim().is_empty()) {
            return Err((None, LogProblem::NoHeader));
        }
        let k = robot.kinematics.as_ref();
        let inputs: Vec<String> = (0..k.input_dim()).map(|i| k.input_name(i)).collect();
        let mut expected = vec!["t".to_string()];
        expected.extend(inputs.iter().cloned());
        expected.extend(robot.configuration_columns.iter().map(|(c, _)| c.clone()));
        let mut seen: HashMap<&str, usize> = HashMap::new();
        let mut roles = Vec::with_capacity(header.len());
        let mut points = 0;
        for (j, name) in header.iter().map(str::trim).enumerate() {
            let column = || Column {
                index: j + 1,
                name: name.to_string(),
            };
            if let Some(first) = seen.insert(name, j + 1) {
                return Err((Some(column()), LogProblem::DuplicateColumn { first }));
            }
            let role = if name == "t" {
                Role::Time
            } else if let Some(i) = inputs.iter().position(|c| c == name) {
                Role::Input(i)
            } else if let Some(i) = robot
                .configuration_columns
                .iter()
                .position(|(c, _)| c == name)
            {
                Role::Configuration(i)
            } else if let Some((axis, i)) = point_column(name) {
                points = points.max(i);
                match axis {
                    0 => Role::X(i - 1),
                    1 => Role::Y(i - 1),
                    _ => Role::Z(i - 1),
                }
            } else if let Some(other) = robot::KINDS
                .iter()
                .find(|kind| kind.name != robot.kind && kind.log_columns.contains(&name))
            {
                return Err((
                    Some(column()),
                    LogProblem::WrongRobotKind {
                        expected: robot.kind.into(),
                        found: other.name.into(),
                        columns: expected.join(", "),
                    },
                ));
            } else {
                return Err((
                    Some(column()),
                    LogProblem::UnknownColumn {
                        expected: expected[1..].join(", "),
                    },
                ));
            };
            roles.push(role);
        }
        for name in &expected {
            if !seen.contains_key(name.as_str()) {
                return Err((None, LogProblem::MissingColumn(name.clone())));
            }
        }
        if points == 0 {
            return Err((None, LogProblem::NoPoints));
        }

        // A point index beyond a third of the columns (`X99999999999`) leaves some
        // `X<i>`, `Y<i>` or `Z<i>` below it missing: name the first one without allocating
        // a buffer per point index (it is bounded by the header's length here).
        if points > header.len() / 3 {
            for i in 1.. {
                for axis in ["X", "Y", "Z"] {
                    let name = format!("{axis}{i}");
                    if !seen.contains_key(name.as_str()) {
                        return Err((None, LogProblem::MissingColumn(name)));
                    }
                }
            }
        }
        if points > MAX_POINTS {
            return Err((
                None,
                LogProblem::TooManyPoints {
                    points,
                    limit: MAX_POINTS,
                },
            ));
        }
        let mut point_columns = vec![[usize::MAX; 3]; points];
        for (j, role) in roles.iter().enumerate() {
            match *role {
                Role::X(i) => point_columns[i][0] = j,
                Role::Y(i) => point_columns[i][1] = j,
                Role::Z(i) => point_columns[i][2] = j,
                _ => {}
            }
        }
        for (i, cols) in point_columns.iter().enumerate() {
            for (axis, &c) in ["X", "Y", "Z"].iter().zip(cols) {
                if c == usize::MAX {
                    return Err((None, LogProblem::MissingColumn(format!("{axis}{}", i + 1))));
                }
            }
        }
        Ok(Layout {
            roles,
            names: header.iter().map(|n| n.trim().to_string()).collect(),
            point_columns,
            inputs: inputs.len(),
            configuration: robot.configuration_columns.len(),
        })
    }

    /// Number of points.
    pub(crate) fn points(&self) -> usize {
        self.point_columns.len()
    }

    /// The column at 0-based index `j`.
    pub(crate) fn column(&self, j: usize) -> Column {
        Column {
            index: j + 1,
            name: self.names[j].clone(),
        }
    }

    /// The column of point `i`'s `axis` (0 = X, 1 = Y, 2 = Z).
    pub(crate) fn point_column(&self, i: usize, axis: usize) -> Column {
        self.column(self.point_columns[i][axis])
    }

    /// The 0-based index of column `t`.
    pub(crate) fn time_column(&self) -> usize {
        self.roles
            .iter()
            .position(|r| *r == Role::Time)
            .unwrap_or(0)
    }
}

/// One row of the log, parsed into buffers allocated once and reused for every row.
pub(crate) struct Row {
    /// `t`, seconds.
    pub t: f64,
    /// The robot's inputs, held from this row's `t` to the next row's.
    pub inputs: Vec<f64>,
    /// The logged configuration entries (in the robot's `configuration_columns` order).
    pub configuration: Vec<f64>,
    /// `(X_i, Y_i, Z_i)` interleaved, where measured.
    pub values: Vec<f64>,
    /// Which entries of `values` were in the row.
    pub mask: Vec<bool>,
}

/// A cell (surrounding blanks ignored): empty, a finite number, or a problem.
fn number(cell: &str) -> Result<Option<f64>, LogProblem> {
    let cell = cell.trim();
    if cell.is_empty() {
        return Ok(None);
    }
    match cell.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(Some(v)),
        Ok(v) => Err(LogProblem::NonFinite(v)),
        Err(_) => Err(LogProblem::NotANumber(cell.to_string())),
    }
}

impl Row {
    pub(crate) fn new(layout: &Layout) -> Self {
        let n = 3 * layout.points();
        Row {
            t: 0.0,
            inputs: vec![0.0; layout.inputs],
            configuration: vec![0.0; layout.configuration],
            values: vec![0.0; n],
            mask: vec![false; n],
        }
    }

    /// Parses `record` into the buffers (no allocation unless there is a problem).
    pub(crate) fn read(
        &mut self,
        record: &csv::StringRecord,
        layout: &Layout,
    ) -> Result<(), (Option<Column>, LogProblem)> {
        self.mask.fill(false);
        for (j, (cell, role)) in record.iter().zip(&layout.roles).enumerate() {
            let at = |p: LogProblem| (Some(layout.column(j)), p);
            let value = number(cell).map_err(at)?;
            let required = || value.ok_or_else(|| at(LogProblem::EmptyCell));
            match *role {
                Role::Time => self.t = required()?,
                Role::Input(i) => self.inputs[i] = required()?,
                Role::Configuration(i) => self.configuration[i] = required()?,
                Role::X(i) | Role::Y(i) | Role::Z(i) => {
                    let Some(v) = value else { continue };
                    let k = 3 * i
                        + match *role {
                            Role::X(_) => 0,
                            Role::Y(_) => 1,
                            _ => 2,
                        };
                    if k % 3 == 2 && v <= 0.0 {
                        return Err(at(LogProblem::BehindCamera(v)));
                    }
                    self.values[k] = v;
                    self.mask[k] = true;
                }
            }
        }
        for i in 0..layout.points() {
            let (x, y) = (self.mask[3 * i], self.mask[3 * i + 1]);
            if x != y {
                let missing = if x { 1 } else { 0 };
                return Err((
                    Some(layout.point_column(i, missing)),
                    LogProblem::HalfMeasured { point: i + 1 },
                ));
            }
        }
        Ok(())
    }

    /// Whether every point's `X`, `Y` was measured.
    pub(crate) fn fully_measured(&self) -> bool {
        self.mask.chunks_exact(3).all(|m| m[0] && m[1])
    }
}

/// Writes one `f64` as a CSV field through a reused text buffer: the shortest decimal that
/// reads back to the same `f64`.
pub(crate) fn write_number<W: Write>(
    csv: &mut csv::Writer<W>,
    buf: &mut String,
    v: f64,
) -> csv::Result<()> {
    buf.clear();
    // Writing to a String cannot fail.
    let _ = write!(buf, "{v}");
    csv.write_field(buf.as_bytes())
}

/// Writes a LOG.csv in the replay format (architecture, "Replay format"), e.g. from a
/// simulation: header `t`, the robot's input columns, its logged configuration columns, then
/// `X<i>, Y<i>, Z<i>` for every point; one row per [`write_row`](LogWriter::write_row).
/// Numbers are written as the shortest decimal that reads back to the same `f64`, so a
/// replay sees exactly the values given here.
pub struct LogWriter<W: Write> {
    csv: csv::Writer<W>,
    buf: String,
    name: String,
    inputs: usize,
    configuration: usize,
    points: usize,
}

impl<W: Write> LogWriter<W> {
    /// A writer of a log for `robot` and `points` points to `out` (named `name` in
    /// messages); writes the header.
    ///
    /// # Errors
    /// [`ReplayError::Output`] if the header cannot be written.
    pub fn new(
        out: W,
        name: &str,
        robot: &ReplayRobot,
        points: usize,
    ) -> Result<Self, ReplayError> {
        let k = robot.kinematics.as_ref();
        let mut header = vec!["t".to_string()];
        header.extend((0..k.input_dim()).map(|i| k.input_name(i)));
        header.extend(robot.configuration_columns.iter().map(|(c, _)| c.clone()));
        for i in 1..=points {
            header.extend([format!("X{i}"), format!("Y{i}"), format!("Z{i}")]);
        }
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
            configuration: robot.configuration_columns.len(),
            points,
        })
    }

    /// Writes one row: time `t` (s), the inputs held from `t` to the next row's time, the
    /// logged configuration entries at `t` (the robot's `configuration_columns`, e.g. the
    /// pan angle), and `cells` = `(X_1, Y_1, Z_1, ...)` with `None` for an empty cell.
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
            || cells.len() != 3 * self.points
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
                    3 * self.points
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

/// The CSV reader's buffer, bytes (set explicitly: [`Recent`] must hold more than it).
pub(crate) const CSV_BUFFER: usize = 8 * 1024;

/// The longest row (or header) of a log, bytes: 16 MiB, about 280,000 points of three
/// 20-character numbers. A longer row is refused as it is read, before the CSV reader has
/// buffered it whole.
pub const MAX_ROW_BYTES: u64 = 16 << 20;

/// The most points a log may carry (its header's `X<i>, Y<i>, Z<i>`).
pub const MAX_POINTS: usize = 100_000;

/// The most cells of the header before it is parsed: the point columns of [`MAX_POINTS`]
/// points and room for any robot's columns.
const MAX_HEADER_CELLS: u64 = 3 * MAX_POINTS as u64 + 1024;

/// Where the scanner of [`Recent`] is in the CSV grammar (as the `csv` crate reads it: a
/// quote opens a quoted cell only as a cell's first byte; `""` inside one is a quote).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Scan {
    CellStart,
    InCell,
    Quoted,
    QuoteInQuoted,
}

/// The log's bytes as the CSV reader reads them, remembering the last bytes delivered (a
/// fixed window, larger than the reader's buffer) so that the byte where a record ended
/// can be looked at: the CSV reader reports a record at the line where it *started
/// looking* for it, before the empty lines it skips, so the line of a record is found
/// from where it ended ([`record_line`]).
///
/// It also follows the records as they stream by, so that a row longer than
/// [`MAX_ROW_BYTES`], a row with more cells than the header (or a header with more than
/// room for [`MAX_POINTS`] points) and a quote left open at the end are refused with their
/// line as they are read ([`Recent::problem`]), before the CSV reader buffers them.
pub(crate) struct Recent<R> {
    inner: R,
    window: Vec<u8>,
    delivered: u64,
    /// Whether the input's end was reached (a read of no byte) and everything delivered.
    ended: bool,
    /// A `\r` read last and held back until the next byte tells whether it ends a line on
    /// its own (classic Mac line ends) or starts a `\r\n`.
    held_cr: bool,
    scan: Scan,
    /// Lines delivered so far (`\n` seen), the line and length (bytes) of the current
    /// record and its cells so far.
    lines: u64,
    record_line: u64,
    record_bytes: u64,
    cells: u64,
    /// The most cells a record may have: the header's count once it is read.
    max_cells: u64,
    /// The line and cell where the quoted cell now open started.
    quote: (u64, u64),
    /// What was refused, if anything; the read that found it failed.
    problem: Option<(u64, LogProblem)>,
}

impl<R> Recent<R> {
    pub(crate) fn new(inner: R) -> Self {
        Recent {
            inner,
            window: vec![0; 2 * CSV_BUFFER],
            delivered: 0,
            ended: false,
            held_cr: false,
            scan: Scan::CellStart,
            lines: 0,
            record_line: 1,
            record_bytes: 0,
            cells: 1,
            max_cells: MAX_HEADER_CELLS,
            quote: (0, 0),
            problem: None,
        }
    }

    /// The byte at `offset` of the input, if it is still in the window.
    fn byte_at(&self, offset: u64) -> Option<u8> {
        let w = self.window.len() as u64;
        (offset < self.delivered && self.delivered - offset <= w)
            .then(|| self.window[(offset % w) as usize])
    }

    /// Rows after the header may have as many cells as it has.
    pub(crate) fn set_max_cells(&mut self, cells: usize) {
        self.max_cells = cells as u64;
    }

    /// The line and the problem of a record refused while it was read, if any.
    pub(crate) fn problem(&self) -> Option<&(u64, LogProblem)> {
        self.problem.as_ref()
    }

    /// Follows `bytes` through the CSV grammar; the first row over a bound is refused, with
    /// the index of the byte that went over it.
    fn scan(&mut self, bytes: &[u8]) -> Result<(), (usize, LogProblem)> {
        for (i, &b) in bytes.iter().enumerate() {
            self.record_bytes += 1;
            let end_of_record = match (self.scan, b) {
                (Scan::Quoted, b'"') => {
                    self.scan = Scan::QuoteInQuoted;
                    false
                }
                (Scan::Quoted, _) => false,
                (Scan::QuoteInQuoted, b'"') => {
                    self.scan = Scan::Quoted;
                    false
                }
                (Scan::CellStart, b'"') => {
                    self.scan = Scan::Quoted;
                    self.quote = (self.lines + 1, self.cells);
                    false
                }
                (_, b',') => {
                    self.scan = Scan::CellStart;
                    self.cells += 1;
                    if self.cells > self.max_cells {
                        return Err((
                            i,
                            LogProblem::TooManyCells {
                                limit: self.max_cells,
                                header: self.max_cells == MAX_HEADER_CELLS,
                            },
                        ));
                    }
                    false
                }
                (_, b'\n') => true,
                _ => {
                    self.scan = Scan::InCell;
                    false
                }
            };
            if b == b'\n' {
                self.lines += 1;
            }
            if end_of_record {
                self.scan = Scan::CellStart;
                self.record_line = self.lines + 1;
                self.record_bytes = 0;
                self.cells = 1;
            } else if self.record_bytes > MAX_ROW_BYTES {
                return Err((
                    i,
                    LogProblem::RowTooLong {
                        limit: MAX_ROW_BYTES,
                    },
                ));
            }
        }
        Ok(())
    }
}

/// Delivers the log with every lone `\r` (a line end of its own, not followed by `\n`) turned
/// into `\n`, so that the CSV reader counts the lines of a CR-only log as it counts those of
/// an LF or CRLF one (it splits records on all three alike, and the cells of a valid log
/// hold no `\r`).
impl<R: std::io::Read> std::io::Read for Recent<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        if buf.is_empty() {
            return Ok(0);
        }
        if let Some((_, problem)) = &self.problem {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                problem.to_string(),
            ));
        }
        let mut len = 0;
        if self.held_cr {
            buf[0] = b'\r';
            len = 1;
            self.held_cr = false;
        }
        let at_end = loop {
            if len == buf.len() {
                break false;
            }
            let n = self.inner.read(&mut buf[len..])?;
            len += n;
            // Read on while all there is is one `\r` whose successor is unknown.
            if n == 0 || !(len == 1 && buf[0] == b'\r') {
                break n == 0;
            }
        };
        for i in 0..len.saturating_sub(1) {
            if buf[i] == b'\r' && buf[i + 1] != b'\n' {
                buf[i] = b'\n';
            }
        }
        if len > 0 && buf[len - 1] == b'\r' {
            if at_end {
                buf[len - 1] = b'\n';
            } else if len > 1 {
                self.held_cr = true;
                len -= 1;
            }
        }
        self.ended |= at_end && !self.held_cr && len == 0;
        // A refused record: the bytes before it are delivered (the records before it are
        // read as usual), the next read fails.
        if let Err((at, problem)) = self.scan(&buf[..len]) {
            self.problem = Some((self.record_line, problem));
            self.held_cr = false;
            len = at;
        }
        if self.ended && matches!(self.scan, Scan::Quoted) && self.problem.is_none() {
            let (line, cell) = self.quote;
            self.problem = Some((line, LogProblem::UnterminatedQuote { cell }));
        }
        if len == 0
            && let Some((_, problem)) = &self.problem
        {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                problem.to_string(),
            ));
        }
        let w = self.window.len();
        let mut rest = &buf[..len];
        while !rest.is_empty() {
            let at = (self.delivered % w as u64) as usize;
            let take = rest.len().min(w - at);
            self.window[at..at + take].copy_from_slice(&rest[..take]);
            self.delivered += take as u64;
            rest = &rest[take..];
        }
        Ok(len)
    }
}

/// The 1-based line where the record just read by `reader` starts (`embedded`: the
/// newlines inside its quoted cells): the line where it ends, from the reader's position
/// after it — one less if its terminator `\n` was consumed (a `\r` or the end of the input
/// leaves the line count on the record's last line).
pub(crate) fn record_line<R: std::io::Read>(reader: &csv::Reader<Recent<R>>, embedded: u64) -> u64 {
    let end = reader.position();
    let mut line = end.line();
    // At the end of the input the record was ended by it, not by a `\n` (a quoted cell left
    // open runs to the end, and its last `\n` is one of the embedded ones).
    let recent = reader.get_ref();
    if !recent.ended && end.byte() > 0 && recent.byte_at(end.byte() - 1) == Some(b'\n') {
        line -= 1;
    }
    line.saturating_sub(embedded).max(1)
}

/// The newlines inside the cells of `record` (quoted cells may hold some).
pub(crate) fn embedded_newlines(record: &csv::StringRecord) -> u64 {
    record
        .iter()
        .map(|cell| cell.bytes().filter(|&b| b == b'\n').count() as u64)
        .sum()
}
