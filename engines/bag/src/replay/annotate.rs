//! The output bag of `--out-bag`: at every image stamp of the input bag, the estimates of
//! EST.csv at that stamp drawn as `foxglove_msgs/msg/ImageAnnotations` on `/vislink/annotations`
//! and given as the `sensor_msgs/msg/PointCloud2` of the reconstructed 3D points on
//! `/vislink/points`, both in the image's frame; the input images copied on their own topic
//! if asked.
//!
//! # What the annotations draw
//! Each image gets three `PointsAnnotation`s (`type` 1, points of 6 px), always in this
//! order: the **tracked** points (measured by that image; green), the **predicted** ones (not
//! measured: the reconstruction bridging the blackout; orange) and the **re-acquired** ones
//! (measured by an unlabelled detection given to the track; blue); a `TextAnnotation` with
//! the track's id beside each point; and with the filter a `CircleAnnotation` of radius the
//! 1-σ of every predicted point (the larger of its `sigma_u`, `sigma_v`), in orange. A
//! TRACKS.csv with a `source` column (`tracked`, `predicted`, `reacquired`) gives the
//! category of the points it lists at that stamp; the others are classified from EST.csv's
//! `measured` and `associated`. Foxglove's pixel coordinates start at the top-left corner
//! of the top-left pixel, vislink's at its centre: the drawn positions are `(u + ½, v + ½)`.

use crate::msgs::{
    self, CircleAnnotation, Color, Header, ImageAnnotations, Point2, PointCloud2, PointField,
    PointsAnnotation, TextAnnotation, Time,
};
use crate::reader::Bag;
use crate::writer::{BagWriter, schemas};
use crate::{BagError, BagTable};
use std::collections::HashMap;
use std::fs::File;
use std::path::Path;
use vislink_replay::ReplaySetup;

/// The topic of the annotations.
pub(crate) const ANNOTATIONS_TOPIC: &str = "/vislink/annotations";
/// The topic of the point clouds.
pub(crate) const POINTS_TOPIC: &str = "/vislink/points";

/// The colour of tracked points.
pub const TRACKED: Color = Color {
    r: 0.1,
    g: 0.9,
    b: 0.2,
    a: 1.0,
};
/// The colour of predicted points and their 1-σ circles.
pub(crate) const PREDICTED: Color = Color {
    r: 1.0,
    g: 0.6,
    b: 0.0,
    a: 1.0,
};
/// The colour of re-acquired points.
pub(crate) const REACQUIRED: Color = Color {
    r: 0.2,
    g: 0.5,
    b: 1.0,
    a: 1.0,
};

/// Two stamps closer than this (s) are the same (the EST.csv times round-trip the image
/// stamps to far better).
const SAME_TIME: f64 = 1e-6;

/// A point's category in the annotations.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Category {
    /// Measured by the image.
    Tracked,
    /// Reconstructed, not measured.
    Predicted,
    /// Measured by a re-acquired detection.
    Reacquired,
}

/// One EST.csv row.
#[derive(Debug, Clone)]
struct Row {
    t: f64,
    id: String,
    a: f64,
    b: f64,
    z: f64,
    measured: bool,
    associated: bool,
    sigma: Option<(f64, f64)>,
}

/// A CSV file read row by row in time order, with its named columns.
struct Sheet {
    name: String,
    csv: csv::Reader<File>,
    record: csv::StringRecord,
    columns: HashMap<String, usize>,
    line: u64,
}

impl Sheet {
    fn open(path: &Path) -> Result<Sheet, BagError> {
        let name = path.display().to_string();
        let file = File::open(path).map_err(|source| BagError::Io {
            path: name.clone(),
            action: "open",
            source,
        })?;
        let mut csv = csv::ReaderBuilder::new().flexible(true).from_reader(file);
        let headers = csv.headers().map_err(|e| csv_error(&name, 1, e))?.clone();
        let columns = headers
            .iter()
            .enumerate()
            .map(|(i, h)| (h.trim().to_string(), i))
            .collect();
        Ok(Sheet {
            name,
            csv,
            record: csv::StringRecord::new(),
            columns,
            line: 1,
        })
    }

    /// Reads the next record; `false` at the end.
    fn advance(&mut self) -> Result<bool, BagError> {
        self.line += 1;
        self.csv
            .read_record(&mut self.record)
            .map_err(|e| csv_error(&self.name, self.line, e))
    }

    fn text(&self, column: &str) -> Option<&str> {
        self.columns
            .get(column)
            .and_then(|&i| self.record.get(i))
            .map(str::trim)
    }

    fn number(&self, column: &str) -> Result<f64, BagError> {
        let text = self.text(column).unwrap_or("");
        text.parse::<f64>().map_err(|_| BagError::Topic {
            path: self.name.clone(),
            message: format!(
                "line {}, column {column}: `{text}` is not a number",
                self.line
            ),
        })
    }
}

fn csv_error(name: &str, line: u64, e: csv::Error) -> BagError {
    BagError::Topic {
        path: name.to_string(),
        message: format!("line {line}: {e}"),
    }
}

/// EST.csv read in time order.
struct Estimates {
    sheet: Sheet,
    raw: bool,
    pending: Option<Row>,
    done: bool,
}

impl Estimates {
    fn open(path: &Path) -> Result<Estimates, BagError> {
        let sheet = Sheet::open(path)?;
        let raw = sheet.columns.contains_key("u");
        Ok(Estimates {
            sheet,
            raw,
            pending: None,
            done: false,
        })
    }

    fn read(&mut self) -> Result<Option<Row>, BagError> {
        if self.done || !self.sheet.advance()? {
            self.done = true;
            return Ok(None);
        }
        let s = &self.sheet;
        let (a, b, z) = if self.raw {
            ("u", "v", "z")
        } else {
            ("X", "Y", "Z")
        };
        let (sa, sb) = if self.raw {
            ("sigma_u", "sigma_v")
        } else {
            ("sigma_X", "sigma_Y")
        };
        let sigma = match (s.columns.contains_key(sa), s.columns.contains_key(sb)) {
            (true, true) => Some((s.number(sa)?, s.number(sb)?)),
            _ => None,
        };
        Ok(Some(Row {
            t: s.number("t")?,
            id: s.text("id").unwrap_or("").to_string(),
            a: s.number(a)?,
            b: s.number(b)?,
            z: s.number(z)?,
            measured: s.text("measured") == Some("1"),
            associated: s.text("associated") == Some("1"),
            sigma,
        }))
    }

    /// The rows at `t`, into `out`; rows before it are skipped.
    fn rows_at(&mut self, t: f64, out: &mut Vec<Row>) -> Result<(), BagError> {
        out.clear();
        loop {
            let row = match self.pending.take() {
                Some(r) => r,
                None => match self.read()? {
                    Some(r) => r,
                    None => return Ok(()),
                },
            };
            if row.t < t - SAME_TIME {
                continue;
            }
            if row.t > t + SAME_TIME {
                self.pending = Some(row);
                return Ok(());
            }
            out.push(row);
        }
    }
}

/// TRACKS.csv's `source` column read in time order (absent: no categories from it).
struct Sources {
    sheet: Option<Sheet>,
    pending: Option<(f64, String, String)>,
}

impl Sources {
    fn open(path: &Path) -> Result<Sources, BagError> {
        let sheet = Sheet::open(path)?;
        let has = sheet.columns.contains_key("source");
        Ok(Sources {
            sheet: has.then_some(sheet),
            pending: None,
        })
    }

    /// The categories TRACKS.csv gives at `t`, by track id.
    fn at(&mut self, t: f64, out: &mut HashMap<String, Category>) -> Result<(), BagError> {
        out.clear();
        let Some(sheet) = self.sheet.as_mut() else {
            return Ok(());
        };
        loop {
            let (rt, id, source) = match self.pending.take() {
                Some(p) => p,
                None => {
                    if !sheet.advance()? {
                        return Ok(());
                    }
                    let id = sheet.text("id").unwrap_or("").to_string();
                    let source = sheet.text("source").unwrap_or("").to_string();
                    (sheet.number("t")?, id, source)
                }
            };
            if rt < t - SAME_TIME {
                continue;
            }
            if rt > t + SAME_TIME {
                self.pending = Some((rt, id, source));
                return Ok(());
            }
            let c = match source.as_str() {
                "tracked" => Category::Tracked,
                "predicted" => Category::Predicted,
                "reacquired" => Category::Reacquired,
                _ => continue,
            };
            out.insert(id, c);
        }
    }
}

/// A row's image position (raw pixels) and camera-frame point.
fn place(setup: &ReplaySetup, raw: bool, r: &Row) -> ((f64, f64), [f64; 3]) {
    let (u0, v0) = setup.camera.principal_point();
    let f = setup.camera.focal_px();
    if raw {
        let (x, y) = match &setup.calibrated {
            Some(c) => c
                .raw_to_normalized(r.a, r.b)
                .unwrap_or(((r.a - u0) / f, (r.b - v0) / f)),
            None => ((r.a - u0) / f, (r.b - v0) / f),
        };
        ((r.a, r.b), [x * r.z, y * r.z, r.z])
    } else {
        let p = setup.camera.back_project(r.a, r.b, r.z);
        let uv = match &setup.calibrated {
            Some(c) => c.state_to_raw(r.a, r.b).unwrap_or((r.a + u0, r.b + v0)),
            None => (r.a + u0, r.b + v0),
        };
        (uv, [p.x, p.y, p.z])
    }
}

/// The annotations of one image.
fn annotations(
    stamp: Time,
    rows: &[Row],
    sources: &HashMap<String, Category>,
    setup: &ReplaySetup,
    raw: bool,
) -> (ImageAnnotations, Vec<[f64; 3]>) {
    let mut groups: [Vec<Point2>; 3] = Default::default();
    let mut out = ImageAnnotations::default();
    let mut cloud = Vec::with_capacity(rows.len());
    for r in rows {
        let ((u, v), p) = place(setup, raw, r);
        cloud.push(p);
        let category = sources
            .get(&r.id)
            .copied()
            .unwrap_or(match (r.measured, r.associated) {
                (true, true) => Category::Reacquired,
                (true, false) => Category::Tracked,
                (false, _) => Category::Predicted,
            });
        let (group, color) = match category {
            Category::Tracked => (0, TRACKED),
            Category::Predicted => (1, PREDICTED),
            Category::Reacquired => (2, REACQUIRED),
        };
        let position = Point2 {
            x: u + 0.5,
            y: v + 0.5,
        };
        groups[group].push(position);
        if let (Category::Predicted, Some((su, sv))) = (category, r.sigma) {
            out.circles.push(CircleAnnotation {
                timestamp: stamp,
                position,
                diameter: 2.0 * su.max(sv),
                thickness: 1.5,
                fill_color: Color { a: 0.0, ..color },
                outline_color: color,
            });
        }
        out.texts.push(TextAnnotation {
            timestamp: stamp,
            position: Point2 {
                x: position.x + 6.0,
                y: position.y - 6.0,
            },
            text: r.id.clone(),
            font_size: 12.0,
            text_color: color,
            background_color: Color::default(),
        });
    }
    for (points, color) in groups.into_iter().zip([TRACKED, PREDICTED, REACQUIRED]) {
        out.points.push(PointsAnnotation {
            timestamp: stamp,
            kind: 1,
            points,
            outline_color: color,
            outline_colors: Vec::new(),
            fill_color: color,
            thickness: 6.0,
        });
    }
    (out, cloud)
}

/// The `PointCloud2` of `points` (x, y, z as little-endian `float32`).
pub fn point_cloud(header: Header, points: &[[f64; 3]]) -> PointCloud2 {
    let field = |name: &str, offset| PointField {
        name: name.into(),
        offset,
        datatype: 7,
        count: 1,
    };
    let mut data = Vec::with_capacity(points.len() * 12);
    for p in points {
        for c in p {
            data.extend_from_slice(&(*c as f32).to_le_bytes());
        }
    }
    PointCloud2 {
        header,
        height: 1,
        width: points.len() as u32,
        fields: vec![field("x", 0), field("y", 4), field("z", 8)],
        is_bigendian: false,
        point_step: 12,
        row_step: 12 * points.len() as u32,
        data,
        is_dense: true,
    }
}

/// Writes the output bag: for every image of `table.image`, its copy (if `copy`), its
/// annotations and its point cloud, at the image's log time. Returns the images written.
///
/// # Errors
/// A bad EST.csv or TRACKS.csv row; a damaged bag; a failed write (the bag is then not
/// created).
pub fn write(
    bag: &Bag,
    table: &BagTable,
    setup: &ReplaySetup,
    (est, tracks): (&Path, &Path),
    mut writer: BagWriter,
    copy: bool,
) -> Result<u64, BagError> {
    let mut estimates = Estimates::open(est)?;
    let mut sources = Sources::open(tracks)?;
    let image_channel = match (copy, bag.schema(&table.image)) {
        (true, Some((name, _, schema))) => Some(writer.add_topic(&table.image, &name, &schema)?),
        _ => None,
    };
    let annotations_channel = writer.add_topic(
        ANNOTATIONS_TOPIC,
        "foxglove_msgs/msg/ImageAnnotations",
        schemas::image_annotations().as_bytes(),
    )?;
    let points_channel = writer.add_topic(
        POINTS_TOPIC,
        "sensor_msgs/msg/PointCloud2",
        schemas::point_cloud2().as_bytes(),
    )?;
    let mut images = bag.messages(&[table.image.as_str()])?;
    let (mut rows, mut categories) = (Vec::new(), HashMap::new());
    let mut count = 0;
    let encode_error = |message| BagError::Topic {
        path: bag.path().display().to_string(),
        message,
    };
    while let Some(raw) = images.next_message()? {
        let header =
            super::image_header(raw.type_name, raw.data).map_err(|message| BagError::Message {
                path: bag.path().display().to_string(),
                topic: raw.topic.to_string(),
                log_time: raw.log_time,
                message,
            })?;
        let log_time = Time::from_nanoseconds(raw.log_time as i64).unwrap_or(header.stamp);
        let t = header.stamp.seconds();
        estimates.rows_at(t, &mut rows)?;
        sources.at(t, &mut categories)?;
        if let Some(c) = image_channel {
            writer.write(c, log_time, raw.data)?;
        }
        let (a, cloud) = annotations(header.stamp, &rows, &categories, setup, estimates.raw);
        writer.write(
            annotations_channel,
            log_time,
            &msgs::encode(&a).map_err(encode_error)?,
        )?;
        let pc = point_cloud(header, &cloud);
        writer.write(
            points_channel,
            log_time,
            &msgs::encode(&pc).map_err(encode_error)?,
        )?;
        count += 1;
    }
    writer.finish()?;
    Ok(count)
}
