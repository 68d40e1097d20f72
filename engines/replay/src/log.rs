//! LOG.csv: its header layout, one reusable row buffer, and a writer of logs.

use crate::pixels::{Pixel, RawImage, raw_name, state_name};
use crate::{Column, LogProblem};
use std::collections::HashMap;
use std::fmt::Write as _;
use std::io::Write;
use vislink_core::{ComponentKind, Feature};
use vislink_registry::{Registry, Robot};

/// What a log column holds.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Role {
    Time,
    Input(usize),
    /// The robot's logged configuration entry `robot.logged[i]`.
    Configuration(usize),
    /// The feature's state component.
    Component(usize),
}

/// The header of a log: the role of every column, and where each of the feature's
/// components is.
pub(crate) struct Layout {
    roles: Vec<Role>,
    names: Vec<String>,
    /// 0-based column of every state component.
    component_columns: Vec<usize>,
    /// Whether each component is measured (an image measurement) rather than hidden.
    measured: Vec<bool>,
    /// The feature's groups of components (its Jacobian blocks: a point's `X, Y, Z`), whose
    /// measured components a row gives all or none of.
    groups: Vec<(usize, usize)>,
    inputs: usize,
    configuration: usize,
    /// How each component is logged (all [`Pixel::State`] for a log of `X<i>, Y<i>`).
    pixels: Vec<Pixel>,
    /// The raw image of a log in raw pixels `u<i>, v<i>`.
    raw: Option<RawImage>,
    /// The `(X, Y)` components of every point logged in raw pixels.
    raw_pairs: Vec<(usize, usize)>,
}

/// How each component of `feature` is logged, and the `(X, Y)` components of every point,
/// for a log in raw pixels (`is_raw`); all [`Pixel::State`] otherwise.
fn raw_pairs(
    feature: &dyn Feature,
    components: &HashMap<String, usize>,
    is_raw: bool,
) -> (Vec<Pixel>, Vec<(usize, usize)>) {
    let dim = feature.dim();
    let mut pixels = vec![Pixel::State; dim];
    let mut raw_pairs = Vec::new();
    if is_raw {
        for c in 0..dim {
            let name = feature.component_name(c);
            let Some(y_name) = name.strip_prefix('X').map(|digits| format!("Y{digits}")) else {
                continue;
            };
            if raw_name(&name).is_none() {
                continue;
            }
            let Some(&partner) = components.get(&y_name) else {
                continue;
            };
            pixels[c] = Pixel::U { partner };
            pixels[partner] = Pixel::V { partner: c };
            raw_pairs.push((c, partner));
        }
    }
    (pixels, raw_pairs)
}

/// The columns of `feature`, for messages: `X1, Y1, Z1, ..., Z6` (the first three and the
/// last).
fn feature_columns(feature: &dyn Feature) -> String {
    let n = feature.dim();
    let mut names: Vec<String> = (0..n.min(3)).map(|k| feature.component_name(k)).collect();
    if n > 4 {
        names.push("...".into());
    }
    if n > 3 {
        names.push(feature.component_name(n - 1));
    }
    names.join(", ")
}

/// A problem of the header, with its column if one.
type HeaderProblem = (Option<Column>, LogProblem);

/// What a log's header may hold for a robot and a feature: `t`, the robot's inputs and
/// logged configuration entries (all required), the feature's components by name.
struct Expected<'a> {
    inputs: Vec<String>,
    logged: Vec<String>,
    components: HashMap<String, usize>,
    kind: &'a str,
    registry: &'a Registry,
    feature: &'a dyn Feature,
    feature_kind: &'a str,
}

/// The first column of each form of a point's image position (raw `u<i>` or state
/// `X<i>`), to refuse a mix.
#[derive(Default)]
struct PixelForms {
    raw: Option<Column>,
    state: Option<Column>,
}

impl<'a> Expected<'a> {
    fn new(
        robot: &Robot,
        (kind, registry): (&'a str, &'a Registry),
        (feature, feature_kind): (&'a dyn Feature, &'a str),
    ) -> Self {
        let k = robot.kinematics.as_ref();
        Expected {
            inputs: (0..k.input_dim()).map(|i| k.input_name(i)).collect(),
            logged: robot
                .logged
                .iter()
                .map(|&i| k.configuration_name(i))
                .collect(),
            components: (0..feature.dim())
                .map(|c| (feature.component_name(c), c))
                .collect(),
            kind,
            registry,
            feature,
            feature_kind,
        }
    }

    /// The required columns: `t`, the inputs, the logged configuration entries.
    fn required(&self) -> Vec<String> {
        let mut expected = vec!["t".to_string()];
        expected.extend(self.inputs.iter().cloned());
        expected.extend(self.logged.iter().cloned());
        expected
    }

    /// The role of the column `name` (`column()` for messages), noting the pixel forms.
    fn role(
        &self,
        name: &str,
        column: impl Fn() -> Column,
        forms: &mut PixelForms,
    ) -> Result<Role, HeaderProblem> {
        if name == "t" {
            Ok(Role::Time)
        } else if let Some(i) = self.inputs.iter().position(|c| c == name) {
            Ok(Role::Input(i))
        } else if let Some(i) = self.logged.iter().position(|c| c == name) {
            Ok(Role::Configuration(i))
        } else if let Some(&c) = self.components.get(name) {
            if raw_name(name).is_some() && forms.state.is_none() {
                forms.state = Some(column());
            }
            Ok(Role::Component(c))
        } else if let Some(&c) = state_name(name).and_then(|n| self.components.get(&n)) {
            forms.raw.get_or_insert_with(&column);
            Ok(Role::Component(c))
        } else if let Some(other) = self.registry.kind_with_log_column(self.kind, name) {
            let problem = LogProblem::WrongRobotKind {
                expected: self.kind.into(),
                found: other.into(),
                columns: self.required().join(", "),
            };
            Err((Some(column()), problem))
        } else {
            let expected = format!(
                "{}, and the columns of the feature `{}`: {}",
                self.required()[1..].join(", "),
                self.feature_kind,
                feature_columns(self.feature)
            );
            Err((Some(column()), LogProblem::UnknownColumn { expected }))
        }
    }

    /// The role of every column of `header`, and the pixel forms seen: no column twice,
    /// none unknown, every required one present.
    fn roles(&self, header: &csv::StringRecord) -> Result<(Vec<Role>, PixelForms), HeaderProblem> {
        let mut seen: HashMap<&str, usize> = HashMap::new();
        let mut roles = Vec::with_capacity(header.len());
        let mut forms = PixelForms::default();
        for (j, name) in header.iter().map(str::trim).enumerate() {
            let column = || Column {
                index: j + 1,
                name: name.to_string(),
            };
            if let Some(first) = seen.insert(name, j + 1) {
                return Err((Some(column()), LogProblem::DuplicateColumn { first }));
            }
            roles.push(self.role(name, column, &mut forms)?);
        }
        for name in self.required() {
            if !seen.contains_key(name.as_str()) {
                return Err((None, LogProblem::MissingColumn(name)));
            }
        }
        Ok((roles, forms))
    }
}

impl PixelForms {
    /// Whether the points are logged in raw pixels; a mix of both forms refused at the later
    /// one's first column.
    fn into_is_raw(self) -> Result<bool, HeaderProblem> {
        if let (Some(raw), Some(state)) = (&self.raw, &self.state) {
            let later = if raw.index > state.index { raw } else { state };
            let problem = LogProblem::MixedPixelColumns {
                raw: raw.name.clone(),
                state: state.name.clone(),
            };
            return Err((Some(later.clone()), problem));
        }
        Ok(self.raw.is_some())
    }
}

/// Refuses a feature of no component, or of more than [`MAX_COMPONENTS`].
fn check_dim(dim: usize, feature_kind: &str) -> Result<(), HeaderProblem> {
    if dim == 0 {
        let feature = feature_kind.into();
        return Err((None, LogProblem::NoFeatureColumns { feature }));
    }
    if dim > MAX_COMPONENTS {
        let limit = MAX_COMPONENTS;
        let problem = LogProblem::TooManyComponents {
            components: dim,
            limit,
        };
        return Err((None, problem));
    }
    Ok(())
}

/// The 0-based column of every state component of `feature`; a component without one
/// refused, named in the log's form (`u<i>` in a raw-pixel log).
fn component_columns(
    roles: &[Role],
    feature: &dyn Feature,
    is_raw: bool,
) -> Result<Vec<usize>, HeaderProblem> {
    let mut columns = vec![usize::MAX; feature.dim()];
    for (j, role) in roles.iter().enumerate() {
        if let Role::Component(c) = *role {
            columns[c] = j;
        }
    }
    if let Some(c) = columns.iter().position(|&j| j == usize::MAX) {
        let name = feature.component_name(c);
        let name = match raw_name(&name) {
            Some(raw) if is_raw => raw,
            _ => name,
        };
        return Err((None, LogProblem::MissingColumn(name)));
    }
    Ok(columns)
}

/// The feature's groups of components (its Jacobian blocks), or one group of all if its
/// blocks do not cover the state.
fn groups(feature: &dyn Feature) -> Vec<(usize, usize)> {
    let dim = feature.dim();
    let mut groups = Vec::new();
    feature
        .jacobian_layout()
        .for_each_block(dim, |offset, size| groups.push((offset, size)));
    if groups.iter().map(|g| g.1).sum::<usize>() != dim {
        groups = vec![(0, dim)];
    }
    groups
}

impl Layout {
    /// The layout of `header` for `robot` (of kind `kind`, looked up among `registry`'s for
    /// a column of another kind) and `feature` (of kind `feature_kind`), or the first problem
    /// (with its column, if one). A feature's point columns `X<i>, Y<i>` may be logged as
    /// raw pixels `u<i>, v<i>` of `image` instead (all of them, never both forms).
    pub(crate) fn new(
        header: &csv::StringRecord,
        robot: &Robot,
        kind: &str,
        registry: &Registry,
        feature: (&dyn Feature, &str),
        image: RawImage,
    ) -> Result<Self, HeaderProblem> {
        if header.is_empty() || (header.len() == 1 && header[0].trim().is_empty()) {
            return Err((None, LogProblem::NoHeader));
        }
        let expected = Expected::new(robot, (kind, registry), feature);
        let (roles, forms) = expected.roles(header)?;
        let is_raw = forms.into_is_raw()?;
        let (feature, feature_kind) = feature;
        let dim = feature.dim();
        check_dim(dim, feature_kind)?;
        let component_columns = component_columns(&roles, feature, is_raw)?;
        let (pixels, raw_pairs) = raw_pairs(feature, &expected.components, is_raw);
        Ok(Layout {
            roles,
            names: header.iter().map(|n| n.trim().to_string()).collect(),
            component_columns,
            measured: (0..dim)
                .map(|c| feature.component_kind(c) == ComponentKind::Measured)
                .collect(),
            groups: groups(feature),
            inputs: expected.inputs.len(),
            configuration: expected.logged.len(),
            pixels,
            raw: is_raw.then_some(image),
            raw_pairs,
        })
    }

    /// The header's names, trimmed.
    pub(crate) fn names(&self) -> &[String] {
        &self.names
    }

    /// The first component a first row must give and `row` does not: a measured one
    /// ([`LogProblem::NoStartFeature`]) or a hidden one ([`LogProblem::NoStartDepth`]).
    pub(crate) fn missing_at_start(&self, row: &Row) -> Option<HeaderProblem> {
        let c = (0..self.dim()).find(|&c| !row.mask[c])?;
        let problem = if self.is_measured(c) {
            LogProblem::NoStartFeature
        } else {
            LogProblem::NoStartDepth
        };
        Some((Some(self.component_column(c)), problem))
    }

    /// How component `c` is logged.
    pub(crate) fn pixel(&self, c: usize) -> Pixel {
        self.pixels[c]
    }

    /// The raw image, for a log in raw pixels.
    pub(crate) fn raw_image(&self) -> Option<&RawImage> {
        self.raw.as_ref()
    }

    /// Component `c`'s column name in EST.csv: the log's form (`u<i>` for `X<i>` in a
    /// raw-pixel log).
    pub(crate) fn estimate_name(&self, feature: &dyn Feature, c: usize) -> String {
        let name = feature.component_name(c);
        match self.pixels[c] {
            Pixel::State => name,
            Pixel::U { .. } | Pixel::V { .. } => raw_name(&name).unwrap_or(name),
        }
    }

    /// The feature's state dimension.
    pub(crate) fn dim(&self) -> usize {
        self.component_columns.len()
    }

    /// Whether component `c` is measured (not hidden).
    pub(crate) fn is_measured(&self, c: usize) -> bool {
        self.measured[c]
    }

    /// The column at 0-based index `j`.
    pub(crate) fn column(&self, j: usize) -> Column {
        Column {
            index: j + 1,
            name: self.names[j].clone(),
        }
    }

    /// The column of component `c`.
    pub(crate) fn component_column(&self, c: usize) -> Column {
        self.column(self.component_columns[c])
    }

    /// The groups, in state order.
    pub(crate) fn groups(&self) -> &[(usize, usize)] {
        &self.groups
    }

    /// The 0-based index of column `t`.
    pub(crate) fn time_column(&self) -> usize {
        self.roles
            .iter()
            .position(|r| *r == Role::Time)
            .unwrap_or(0)
    }
}

/// The most state components a log may carry: three per point of [`MAX_POINTS`] points.
pub const MAX_COMPONENTS: usize = 3 * MAX_POINTS;

/// One row of the log, parsed into buffers allocated once and reused for every row.
pub(crate) struct Row {
    /// `t`, seconds.
    pub t: f64,
    /// The robot's inputs, held from this row's `t` to the next row's.
    pub inputs: Vec<f64>,
    /// The logged configuration entries (in the robot's `logged` order).
    pub configuration: Vec<f64>,
    /// The feature's state components, where given.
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
        let n = layout.dim();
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
                Role::Component(c) => {
                    if let Some(v) = value {
                        self.values[c] = v;
                        self.mask[c] = true;
                    }
                }
            }
        }
        // A group's measured components (a point's X and Y) are one image measurement.
        for &(offset, size) in layout.groups() {
            let measured = || (offset..offset + size).filter(|&c| layout.is_measured(c));
            let given = measured().filter(|&c| self.mask[c]).count();
            if given > 0 && given < measured().count() {
                let missing = measured().find(|&c| !self.mask[c]).unwrap_or(offset);
                let names: Vec<String> = measured()
                    .map(|c| layout.names[layout.component_columns[c]].clone())
                    .collect();
                return Err((
                    Some(layout.component_column(missing)),
                    LogProblem::HalfMeasured { columns: names },
                ));
            }
        }
        if let Some(image) = &layout.raw {
            for &(cx, cy) in &layout.raw_pairs {
                if self.mask[cx] && self.mask[cy] {
                    let (x, y) = image
                        .to_state(self.values[cx], self.values[cy])
                        .map_err(|p| (Some(layout.component_column(cx)), p))?;
                    self.values[cx] = x;
                    self.values[cy] = y;
                }
            }
        }
        Ok(())
    }

    /// Whether every measured component was given.
    pub(crate) fn fully_measured(&self, layout: &Layout) -> bool {
        self.mask
            .iter()
            .enumerate()
            .all(|(c, &given)| given || !layout.is_measured(c))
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

/// A log's records read one at a time through [`Recent`], each with its line: the header
/// first (the first non-empty line), then the rows.
pub(crate) struct LogRecords<R> {
    reader: csv::Reader<Recent<R>>,
    file: String,
    header: csv::StringRecord,
    header_line: u64,
    record: csv::StringRecord,
}

impl<R: std::io::Read> LogRecords<R> {
    /// The log `log` (named `file` in messages), its header read.
    pub(crate) fn open(log: R, file: &str) -> Result<Self, crate::ReplayError> {
        let mut reader = csv::ReaderBuilder::new()
            .has_headers(true)
            .buffer_capacity(CSV_BUFFER)
            .from_reader(Recent::new(log));
        let header = reader
            .headers()
            .cloned()
            .map_err(|e| crate::read_failed(&reader, &e, file, None))?;
        reader.get_mut().set_max_cells(header.len());
        // Empty lines before the header are skipped.
        let header_line = record_line(&reader, embedded_newlines(&header));
        Ok(LogRecords {
            reader,
            file: file.to_string(),
            header,
            header_line,
            record: csv::StringRecord::new(),
        })
    }

    /// The header's line.
    pub(crate) fn header_line(&self) -> u64 {
        self.header_line
    }

    /// The header's names as the feature sizes itself from them: raw pixels `u<i>, v<i>`
    /// counted as the `X<i>, Y<i>` they stand for.
    pub(crate) fn state_names(&self) -> Vec<String> {
        self.header
            .iter()
            .map(|n| {
                let n = n.trim();
                state_name(n).unwrap_or_else(|| n.to_string())
            })
            .collect()
    }

    /// The header's layout for `setup`'s robot and `feature`, refused at the header's line.
    pub(crate) fn layout(
        &self,
        setup: &crate::ReplaySetup,
        feature: &dyn Feature,
    ) -> Result<Layout, crate::ReplayError> {
        Layout::new(
            &self.header,
            &setup.robot,
            &setup.robot_kind,
            &setup.registry,
            (feature, &setup.feature_kind),
            setup.raw_image(),
        )
        .map_err(|p| crate::log_error(&self.file, self.header_line, p))
    }

    /// Reads the next row: its line, or `None` at the end.
    pub(crate) fn next_record(&mut self) -> Result<Option<u64>, crate::ReplayError> {
        let more = self
            .reader
            .read_record(&mut self.record)
            .map_err(|e| crate::read_failed(&self.reader, &e, &self.file, Some(&self.header)))?;
        Ok(more.then(|| record_line(&self.reader, embedded_newlines(&self.record))))
    }

    /// The row just read.
    pub(crate) fn record(&self) -> &csv::StringRecord {
        &self.record
    }
}
