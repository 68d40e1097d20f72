//! TRACKS.csv as a table: read whole with the stream replay's own checks (the same messages,
//! at the same file, line and column), and written back so that it reads again the same.

use super::read::{Images, Table, problem};
use crate::{LogProblem, ReplayError, ReplaySetup};
use std::io::{Read, Write};

/// A TRACKS.csv read whole: its header, its labels and its numbers.
#[derive(Debug, Clone, PartialEq)]
pub struct TracksTable {
    /// The header's names (surrounding blanks removed), in the file's order: `t`, `id`,
    /// `X, Y` (or raw `u, v`), and any of `Z` (`z`), `arrival`, `source`.
    pub columns: Vec<String>,
    /// The cells, row-major (`rows × columns.len()`), as written; an empty cell (no depth)
    /// and the `id` and `source` columns are NaN.
    pub values: Vec<f64>,
    /// Every row's label (empty for an unlabelled detection), surrounding blanks removed.
    pub ids: Vec<String>,
    /// Every row's `source` (`tracked`, `predicted`, `reacquired`), if the file has it.
    pub sources: Option<Vec<String>>,
    /// Each row's line in the file (1-based), for messages.
    pub lines: Vec<u64>,
}

impl TracksTable {
    /// The number of rows.
    pub fn rows(&self) -> usize {
        self.ids.len()
    }
}

/// Reads the tracks `tracks` (named `name` in messages) for `setup`'s camera, with the
/// checks a stream replay makes: the header (`t`, `id`, `X, Y` or `u, v`, optional depth,
/// `arrival`, `source`; nothing else), every number finite, times (or arrivals) in order,
/// an arrival not before its exposure and one per image, raw pixels inside the lens's
/// invertible region, positions within any image. Rows the front end predicted (`source`
/// = `predicted`) are kept, their numbers checked to be numbers only.
///
/// # Errors
/// [`ReplayError::Log`] at the file, line and column of the first problem, as the stream
/// replay reports it.
pub fn read_tracks<R: Read>(
    setup: &ReplaySetup,
    tracks: R,
    name: &str,
) -> Result<TracksTable, ReplayError> {
    let mut images = Images::new(Table::open(tracks, name)?, setup)?;
    let header = &images.table.header;
    let columns: Vec<String> = header.iter().map(|n| n.trim().to_string()).collect();
    let (id, source) = (images.columns.id, images.columns.source);
    let mut table = TracksTable {
        values: Vec::new(),
        ids: Vec::new(),
        sources: source.map(|_| Vec::new()),
        lines: Vec::new(),
        columns,
    };
    // The exposure and arrival of the last measured row: one arrival per image.
    let mut image: Option<(f64, f64)> = None;
    while images.table.next()? {
        if !images.predicted() {
            let row = images.checked_row()?;
            if let Some((t, arrival)) = image
                && row.t == t
                && row.arrival != arrival
            {
                let column = images.columns.arrival.map(|j| images.table.column_at(j));
                let differs = LogProblem::ImageArrivalDiffers {
                    t,
                    first: arrival,
                    arrival: row.arrival,
                };
                return Err(problem(name, row.line, column, differs));
            }
            image = Some((row.t, row.arrival));
        }
        let rows = &images.table;
        for j in 0..table.columns.len() {
            let text = j == id || Some(j) == source;
            let v = if text { None } else { rows.optional(j)? };
            table.values.push(v.unwrap_or(f64::NAN));
        }
        let cell = |j: usize| rows.record.get(j).unwrap_or("").trim().to_string();
        table.ids.push(cell(id));
        if let (Some(j), Some(sources)) = (source, table.sources.as_mut()) {
            sources.push(cell(j));
        }
        table.lines.push(rows.line);
    }
    Ok(table)
}

/// The text of `table` as a TRACKS.csv: its header, then every row, numbers as the
/// shortest decimal that reads back to the same `f64`, NaN as an empty cell.
fn tracks_text(table: &TracksTable, name: &str) -> Result<Vec<u8>, ReplayError> {
    let width = table.columns.len();
    let rows = table.ids.len();
    let sources = table.sources.as_ref().map_or(rows, Vec::len);
    if width == 0 || table.values.len() != rows * width || sources != rows {
        let message = format!(
            "{} values, {rows} labels and {sources} sources are not the rows of the {width} \
             columns",
            table.values.len()
        );
        return Err(ReplayError::Output {
            file: name.into(),
            message,
        });
    }
    let trim = |n: &String| n.trim().to_string();
    let id = table.columns.iter().map(trim).position(|n| n == "id");
    let source = table.columns.iter().map(trim).position(|n| n == "source");
    let mut csv = csv::Writer::from_writer(Vec::new());
    let mut text = String::new();
    let result = (|| {
        csv.write_record(&table.columns)?;
        for (r, values) in table.values.chunks(width).enumerate() {
            for (j, &v) in values.iter().enumerate() {
                match (Some(j) == id, Some(j) == source, &table.sources) {
                    (true, _, _) => csv.write_field(&table.ids[r])?,
                    (_, true, Some(s)) => csv.write_field(&s[r])?,
                    _ if v.is_nan() => csv.write_field(b"")?,
                    _ => crate::log::write_number(&mut csv, &mut text, v)?,
                }
            }
            csv.write_record(std::iter::empty::<&[u8]>())?;
        }
        csv.into_inner().map_err(|e| e.into_error().into())
    })();
    result.map_err(|e: csv::Error| ReplayError::Output {
        file: name.into(),
        message: e.to_string(),
    })
}

/// Writes `table` to `out` (named `name` in messages) as a TRACKS.csv for `setup`: numbers
/// as the shortest decimal that reads back to the same `f64`, NaN as an empty cell. The text
/// is checked as [`read_tracks`] checks it before anything is written, so a table that a
/// stream replay would refuse is refused here, with the line and column it would have.
///
/// # Errors
/// [`ReplayError::Output`] for a table whose parts differ in length or a failed write; any
/// error of [`read_tracks`] on the text.
pub fn write_tracks<W: Write>(
    setup: &ReplaySetup,
    table: &TracksTable,
    mut out: W,
    name: &str,
) -> Result<(), ReplayError> {
    let text = tracks_text(table, name)?;
    read_tracks(setup, text.as_slice(), name)?;
    out.write_all(&text)
        .and_then(|()| out.flush())
        .map_err(|e| ReplayError::Output {
            file: name.into(),
            message: e.to_string(),
        })
}
