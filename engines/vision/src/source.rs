//! Where frames and the camera's inputs come from: the [`FrameSource`] trait, and its TUM
//! RGB-D ([`TumSource`]) and image-folder ([`ImageDirSource`]) implementations.

use crate::VisionError;
use crate::decode::Decoder;
use image::{GrayImage, ImageBuffer, Luma};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use std::path::{Path, PathBuf};
use vislink_core::twist_between;

/// A 16-bit depth image (the sensor's raw unit; 0 where it has no depth).
pub type DepthImage = ImageBuffer<Luma<u16>, Vec<u16>>;

/// One frame: its exposure time, its grey image and, if the source has one, its
/// registered depth image (same size, pixel for pixel).
#[derive(Debug, Clone)]
pub struct Frame {
    /// Exposure time, s, in the source's time base.
    pub t: f64,
    /// The image, 8-bit grey, raw (distorted) pixels.
    pub gray: GrayImage,
    /// The registered depth, if any, decoded when first asked for.
    pub depth: FrameDepth,
    /// Where the frame came from (a file), for messages.
    pub name: String,
}

/// A frame's registered depth image: none, an image already in memory, or a file decoded
/// the first time [`get`](FrameDepth::get) asks for it and kept for the frame's later
/// calls. The front end reads a depth only where a track is born or found again, so most
/// frames of a recording never decode their depth file.
#[derive(Debug, Clone, Default)]
pub struct FrameDepth(DepthState);

#[derive(Debug, Clone, Default)]
enum DepthState {
    #[default]
    None,
    Image(DepthImage),
    File {
        path: PathBuf,
        size: (u32, u32),
        decoded: std::cell::OnceCell<DepthImage>,
        buffers: std::cell::RefCell<DepthBuffers>,
    },
}

/// What a depth file is decoded with: the reader's buffers and, if an earlier frame left
/// one, an image to decode into.
#[derive(Debug, Clone, Default)]
pub(crate) struct DepthBuffers {
    decoder: Decoder,
    spare: Option<DepthImage>,
}

impl FrameDepth {
    /// No depth.
    pub fn none() -> Self {
        FrameDepth(DepthState::None)
    }

    /// The depth file `path`, to be decoded when first asked for; it must hold a depth
    /// image of `size` (the grey image's).
    pub fn file(path: PathBuf, size: (u32, u32)) -> Self {
        Self::file_with(path, size, DepthBuffers::default())
    }

    /// [`file`](FrameDepth::file), decoded with `buffers` (those of an earlier frame).
    pub(crate) fn file_with(path: PathBuf, size: (u32, u32), buffers: DepthBuffers) -> Self {
        FrameDepth(DepthState::File {
            path,
            size,
            decoded: std::cell::OnceCell::new(),
            buffers: std::cell::RefCell::new(buffers),
        })
    }

    /// The buffers of a depth file, its decoded image as the spare, to decode the next
    /// frame's depth with; `None` for a depth that is no file.
    pub(crate) fn into_buffers(self) -> Option<DepthBuffers> {
        match self.0 {
            DepthState::File {
                decoded, buffers, ..
            } => {
                let mut b = buffers.into_inner();
                if let Some(d) = decoded.into_inner() {
                    b.spare = Some(d);
                }
                Some(b)
            }
            _ => None,
        }
    }

    /// Whether the frame has a depth (decoded or not).
    pub fn is_some(&self) -> bool {
        !matches!(self.0, DepthState::None)
    }

    /// Whether the depth is in memory (given decoded, or decoded by an earlier
    /// [`get`](FrameDepth::get)).
    pub fn is_decoded(&self) -> bool {
        match &self.0 {
            DepthState::None => false,
            DepthState::Image(_) => true,
            DepthState::File { decoded, .. } => decoded.get().is_some(),
        }
    }

    /// The depth image, decoding its file on the first call (once per frame: later calls
    /// return the same image); `None` if the frame has no depth.
    ///
    /// # Errors
    /// The file cannot be read or decoded, or its size is not the grey image's (the error
    /// names the file).
    pub fn get(&self) -> Result<Option<&DepthImage>, VisionError> {
        match &self.0 {
            DepthState::None => Ok(None),
            DepthState::Image(d) => Ok(Some(d)),
            DepthState::File {
                path,
                size,
                decoded,
                buffers,
            } => {
                if let Some(d) = decoded.get() {
                    return Ok(Some(d));
                }
                let d = decode_depth(&mut buffers.borrow_mut(), path, *size)?;
                Ok(Some(decoded.get_or_init(|| d)))
            }
        }
    }
}

impl From<DepthImage> for FrameDepth {
    fn from(image: DepthImage) -> Self {
        FrameDepth(DepthState::Image(image))
    }
}

impl From<Option<DepthImage>> for FrameDepth {
    fn from(image: Option<DepthImage>) -> Self {
        image.map_or_else(FrameDepth::none, FrameDepth::from)
    }
}

/// The camera's inputs from `t` on: its body twist `[vx, vy, vz, wx, wy, wz]` (m/s, rad/s,
/// camera optical frame: x right, y down, z forward), held until the next sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InputSample {
    /// From when, s, in the source's time base.
    pub t: f64,
    /// The twist.
    pub twist: [f64; 6],
}

/// A recording the front end reads: frames in time order, and the camera's inputs.
///
/// Contract: [`inputs`](FrameSource::inputs) is every input sample of the recording, in
/// increasing time, known when the source is opened (a reader that streams them may
/// return those it has read so far, as long as every sample up to a frame's time is there
/// when the frame is returned); [`next_frame`](FrameSource::next_frame) returns the frames
/// in non-decreasing time, `None` at the end; each frame's depth image, if any, has the
/// grey image's size (a depth decoded when asked for checks it then). Times are seconds in
/// one time base shared by frames and inputs.
pub trait FrameSource {
    /// A short description for messages (the folder or file).
    fn name(&self) -> String;
    /// The input samples known so far, in increasing time.
    fn inputs(&self) -> &[InputSample];
    /// The next frame, or `None` at the end.
    ///
    /// # Errors
    /// A file that cannot be read or decoded, a depth image of another size (or, for a
    /// depth decoded when asked for, from [`FrameDepth::get`]).
    fn next_frame(&mut self) -> Result<Option<Frame>, VisionError>;
    /// The number of frames, if known (for progress and studies).
    fn len_hint(&self) -> Option<usize> {
        None
    }
    /// Gives back a frame the caller is done with, so that the source can decode the next
    /// frames into its buffers (the default drops it).
    fn recycle(&mut self, frame: Frame) {
        drop(frame);
    }
}

/// One frame of a list: time, image file, depth file.
#[derive(Debug, Clone)]
struct Listed {
    t: f64,
    image: PathBuf,
    depth: Option<PathBuf>,
}

/// Reads `path`'s text.
fn read_text(path: &Path) -> Result<String, VisionError> {
    std::fs::read_to_string(path).map_err(|e| VisionError::Io {
        path: path.display().to_string(),
        action: "read",
        message: e.to_string(),
    })
}

/// The whitespace-separated lines of a TUM list (`#` comments and blank lines skipped),
/// each with its 1-based line number; a line with fewer than `fields` fields is an error.
fn fields(
    path: &Path,
    text: &str,
    fields: usize,
) -> Result<Vec<(usize, Vec<String>)>, VisionError> {
    let file = path.display().to_string();
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let f: Vec<String> = line.split_whitespace().map(String::from).collect();
        if f.len() < fields {
            return Err(VisionError::line(
                &file,
                i + 1,
                1,
                format!("{} fields, expected at least {fields}", f.len()),
            ));
        }
        out.push((i + 1, f));
    }
    Ok(out)
}

/// Field `j` (0-based) of a line as a finite number.
fn number(file: &Path, line: usize, f: &[String], j: usize) -> Result<f64, VisionError> {
    match f[j].parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(VisionError::line(
            &file.display().to_string(),
            line,
            j + 1,
            format!(
                "`{}` is not a finite number",
                vislink_core::text::quote(&f[j])
            ),
        )),
    }
}

/// Pairs two time-stamped lists as the TUM benchmark's `associate.py` does: every pair
/// closer than `max_difference` seconds, taken greedily from the closest, each stamp used
/// once; the pairs in the first list's order.
pub fn associate(a: &[f64], b: &[f64], max_difference: f64) -> Vec<(usize, usize)> {
    let mut candidates: Vec<(f64, usize, usize)> = Vec::new();
    let mut j0 = 0;
    for (i, &ta) in a.iter().enumerate() {
        while j0 < b.len() && b[j0] < ta - max_difference {
            j0 += 1;
        }
        let mut j = j0;
        while j < b.len() && b[j] < ta + max_difference {
            candidates.push(((ta - b[j]).abs(), i, j));
            j += 1;
        }
    }
    candidates.sort_by(|x, y| x.0.total_cmp(&y.0));
    let (mut used_a, mut used_b) = (vec![false; a.len()], vec![false; b.len()]);
    let mut pairs = Vec::new();
    for (_, i, j) in candidates {
        if !used_a[i] && !used_b[j] {
            used_a[i] = true;
            used_b[j] = true;
            pairs.push((i, j));
        }
    }
    pairs.sort_unstable();
    pairs
}

/// The camera's inputs from a trajectory of poses `T_wc` (time, pose): over each interval
/// the constant body twist that takes one pose exactly to the next
/// ([`twist_between`], the SE(3) logarithm, math §3.5), held from the interval's start; a
/// zero twist from the last pose on.
pub fn inputs_from_poses(poses: &[(f64, Isometry3<f64>)]) -> Vec<InputSample> {
    let mut out = Vec::with_capacity(poses.len());
    for w in poses.windows(2) {
        let (t0, p0) = &w[0];
        let (t1, p1) = &w[1];
        let xi = twist_between(p0, p1, t1 - t0);
        let (v, o) = (xi.linear, xi.angular);
        out.push(InputSample {
            t: *t0,
            twist: [v.x, v.y, v.z, o.x, o.y, o.z],
        });
    }
    if let Some((t, _)) = poses.last() {
        out.push(InputSample {
            t: *t,
            twist: [0.0; 6],
        });
    }
    out
}

/// Reads a TUM `groundtruth.txt` (`t tx ty tz qx qy qz qw`, quaternions normalized): the
/// poses in increasing time (repeated or backward stamps are errors).
pub fn read_groundtruth(path: &Path) -> Result<Vec<(f64, Isometry3<f64>)>, VisionError> {
    let text = read_text(path)?;
    let mut poses: Vec<(f64, Isometry3<f64>)> = Vec::new();
    for (line, f) in fields(path, &text, 8)? {
        let v: Vec<f64> = (0..8)
            .map(|j| number(path, line, &f, j))
            .collect::<Result<_, _>>()?;
        let q = Quaternion::new(v[7], v[4], v[5], v[6]);
        if q.norm() < 1e-6 {
            return Err(VisionError::line(
                &path.display().to_string(),
                line,
                5,
                "the quaternion is zero",
            ));
        }
        if let Some((before, _)) = poses.last()
            && v[0] <= *before
        {
            return Err(VisionError::line(
                &path.display().to_string(),
                line,
                1,
                format!("time {} is not after the previous line's {before}", v[0]),
            ));
        }
        let pose = Isometry3::from_parts(
            Translation3::new(v[1], v[2], v[3]),
            UnitQuaternion::from_quaternion(q),
        );
        poses.push((v[0], pose));
    }
    Ok(poses)
}

/// A TUM RGB-D recording as the dataset ships it: `rgb.txt`, `depth.txt` (paired by nearest
/// stamp within 20 ms, as `associate.py`), or an `associations.txt`
/// (`t_rgb rgb/FILE t_depth depth/FILE`); `groundtruth.txt` gives the camera's inputs
/// ([`inputs_from_poses`]). Frames outside the ground truth's time span are skipped (no
/// inputs there).
#[derive(Debug)]
pub struct TumSource {
    listing: Listing,
}

/// What both folder sources are: a frame list read in order, and the inputs known at
/// opening.
#[derive(Debug)]
struct Listing {
    dir: PathBuf,
    frames: Vec<Listed>,
    next: usize,
    inputs: Vec<InputSample>,
    buffers: FrameBuffers,
}

/// The buffers a folder source decodes its frames with, reused from frame to frame.
#[derive(Debug, Default)]
struct FrameBuffers {
    gray: Decoder,
    spare_gray: Option<GrayImage>,
    depth: Option<DepthBuffers>,
}

impl Listing {
    /// The listing of `frames` in `dir`, with `inputs`.
    fn new(dir: &Path, frames: Vec<Listed>, inputs: Vec<InputSample>) -> Self {
        Listing {
            dir: dir.to_path_buf(),
            frames,
            next: 0,
            inputs,
            buffers: FrameBuffers::default(),
        }
    }
}

impl FrameSource for Listing {
    fn name(&self) -> String {
        self.dir.display().to_string()
    }

    fn inputs(&self) -> &[InputSample] {
        &self.inputs
    }

    fn next_frame(&mut self) -> Result<Option<Frame>, VisionError> {
        let Some(listed) = self.frames.get(self.next) else {
            return Ok(None);
        };
        self.next += 1;
        load(listed, &mut self.buffers).map(Some)
    }

    fn len_hint(&self) -> Option<usize> {
        Some(self.frames.len())
    }

    fn recycle(&mut self, frame: Frame) {
        self.buffers.spare_gray = Some(frame.gray);
        if let Some(b) = frame.depth.into_buffers() {
            self.buffers.depth = Some(b);
        }
    }
}

/// A [`FrameSource`] that is its `listing`'s.
macro_rules! listing_source {
    ($source:ty) => {
        impl FrameSource for $source {
            fn name(&self) -> String {
                self.listing.name()
            }

            fn inputs(&self) -> &[InputSample] {
                self.listing.inputs()
            }

            fn next_frame(&mut self) -> Result<Option<Frame>, VisionError> {
                self.listing.next_frame()
            }

            fn len_hint(&self) -> Option<usize> {
                self.listing.len_hint()
            }

            fn recycle(&mut self, frame: Frame) {
                self.listing.recycle(frame)
            }
        }
    };
}

listing_source!(TumSource);
listing_source!(ImageDirSource);

impl TumSource {
    /// Opens the recording in `dir`.
    ///
    /// # Errors
    /// A missing or invalid list (file, line, field).
    pub fn open(dir: &Path) -> Result<Self, VisionError> {
        let poses = read_groundtruth(&dir.join("groundtruth.txt"))?;
        let listed = Self::list(dir)?;
        let (t0, t1) = match (poses.first(), poses.last()) {
            (Some(a), Some(b)) => (a.0, b.0),
            _ => {
                return Err(VisionError::setting(
                    dir.join("groundtruth.txt").display().to_string(),
                    "no pose: the camera's inputs come from the ground truth",
                ));
            }
        };
        let frames = listed
            .into_iter()
            .filter(|f| f.t >= t0 && f.t <= t1)
            .collect();
        Ok(TumSource {
            listing: Listing::new(dir, frames, inputs_from_poses(&poses)),
        })
    }

    /// The frame list: associations.txt, or rgb.txt and depth.txt associated.
    fn list(dir: &Path) -> Result<Vec<Listed>, VisionError> {
        let assoc = dir.join("associations.txt");
        if assoc.exists() {
            let text = read_text(&assoc)?;
            let mut out = Vec::new();
            for (line, f) in fields(&assoc, &text, 4)? {
                out.push(Listed {
                    t: number(&assoc, line, &f, 0)?,
                    image: dir.join(&f[1]),
                    depth: Some(dir.join(&f[3])),
                });
            }
            return Ok(out);
        }
        let read_list = |name: &str| -> Result<Vec<(f64, PathBuf)>, VisionError> {
            let path = dir.join(name);
            let text = read_text(&path)?;
            fields(&path, &text, 2)?
                .into_iter()
                .map(|(line, f)| Ok((number(&path, line, &f, 0)?, dir.join(&f[1]))))
                .collect()
        };
        let rgb = read_list("rgb.txt")?;
        let depth = read_list("depth.txt")?;
        let ta: Vec<f64> = rgb.iter().map(|r| r.0).collect();
        let tb: Vec<f64> = depth.iter().map(|r| r.0).collect();
        Ok(associate(&ta, &tb, 0.02)
            .into_iter()
            .map(|(i, j)| Listed {
                t: rgb[i].0,
                image: rgb[i].1.clone(),
                depth: Some(depth[j].1.clone()),
            })
            .collect())
    }
}

/// Decodes the depth file `path` with `buffers`; it must hold an image of `size`.
fn decode_depth(
    buffers: &mut DepthBuffers,
    path: &Path,
    size: (u32, u32),
) -> Result<DepthImage, VisionError> {
    let d = buffers.decoder.depth(path, buffers.spare.take())?;
    if d.dimensions() != size {
        return Err(VisionError::Image {
            path: path.display().to_string(),
            message: format!(
                "depth image {}x{} does not match its image {}x{}",
                d.width(),
                d.height(),
                size.0,
                size.1
            ),
        });
    }
    Ok(d)
}

/// Loads a listed frame with `buffers`: its grey image now, its depth when first asked
/// for.
fn load(listed: &Listed, buffers: &mut FrameBuffers) -> Result<Frame, VisionError> {
    let gray = buffers
        .gray
        .gray(&listed.image, buffers.spare_gray.take())?;
    let depth = match &listed.depth {
        Some(p) => FrameDepth::file_with(
            p.clone(),
            gray.dimensions(),
            buffers.depth.take().unwrap_or_default(),
        ),
        None => FrameDepth::none(),
    };
    Ok(Frame {
        t: listed.t,
        gray,
        depth,
        name: listed.image.display().to_string(),
    })
}

/// Any camera: a folder of images, a timestamps CSV `t,image[,depth]` (paths relative to
/// the folder, times increasing) and an inputs CSV `t,vx,vy,vz,wx,wy,wz` (the camera's body
/// twist in its optical frame, held from each row's time).
#[derive(Debug)]
pub struct ImageDirSource {
    listing: Listing,
}

impl ImageDirSource {
    /// Opens the folder `dir` with its `timestamps` and `inputs` files.
    ///
    /// # Errors
    /// A file that cannot be read; a missing column, a bad number or a time that does not
    /// increase (file, line, column).
    pub fn open(dir: &Path, timestamps: &Path, inputs: &Path) -> Result<Self, VisionError> {
        let (header, rows) = read_csv(timestamps)?;
        let column = |name: &str| header.iter().position(|h| h == name);
        let file = timestamps.display().to_string();
        let (Some(jt), Some(ji)) = (column("t"), column("image")) else {
            return Err(VisionError::line(
                &file,
                1,
                1,
                "the header needs `t` and `image`",
            ));
        };
        let jd = column("depth");
        let mut frames: Vec<Listed> = Vec::new();
        for (line, r) in &rows {
            let t = csv_number(&file, *line, r, jt)?;
            if let Some(before) = frames.last()
                && t < before.t
            {
                return Err(VisionError::line(
                    &file,
                    *line,
                    jt + 1,
                    "time goes backwards",
                ));
            }
            frames.push(Listed {
                t,
                image: dir.join(r.get(ji).map_or("", |s| s.trim())),
                depth: jd
                    .and_then(|j| r.get(j))
                    .map(str::trim)
                    .filter(|s| !s.is_empty())
                    .map(|s| dir.join(s)),
            });
        }
        Ok(ImageDirSource {
            listing: Listing::new(dir, frames, read_inputs(inputs)?),
        })
    }
}

/// A CSV file's trimmed header and its rows with their line numbers.
type CsvRows = (Vec<String>, Vec<(usize, csv::StringRecord)>);

fn read_csv(path: &Path) -> Result<CsvRows, VisionError> {
    let file = path.display().to_string();
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .from_path(path)
        .map_err(|e| VisionError::Io {
            path: file.clone(),
            action: "open",
            message: e.to_string(),
        })?;
    let header = reader
        .headers()
        .map_err(|e| VisionError::line(&file, 1, 1, e.to_string()))?
        .iter()
        .map(|h| h.trim().to_string())
        .collect();
    let mut rows = Vec::new();
    for record in reader.records() {
        let record = record.map_err(|e| {
            let line = e.position().map_or(0, |p| p.line() as usize);
            VisionError::line(&file, line, 1, e.to_string())
        })?;
        let line = record.position().map_or(0, |p| p.line() as usize);
        rows.push((line, record));
    }
    Ok((header, rows))
}

fn csv_number(
    file: &str,
    line: usize,
    r: &csv::StringRecord,
    j: usize,
) -> Result<f64, VisionError> {
    let cell = r.get(j).unwrap_or("").trim();
    match cell.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(VisionError::line(
            file,
            line,
            j + 1,
            format!(
                "`{}` is not a finite number",
                vislink_core::text::quote(cell)
            ),
        )),
    }
}

/// Reads an inputs CSV `t,vx,vy,vz,wx,wy,wz` (times increasing).
pub fn read_inputs(path: &Path) -> Result<Vec<InputSample>, VisionError> {
    let (header, rows) = read_csv(path)?;
    let file = path.display().to_string();
    let names = ["t", "vx", "vy", "vz", "wx", "wy", "wz"];
    let mut js = [0usize; 7];
    for (k, name) in names.iter().enumerate() {
        js[k] = header.iter().position(|h| h == name).ok_or_else(|| {
            VisionError::line(&file, 1, 1, format!("the header has no column `{name}`"))
        })?;
    }
    let mut out: Vec<InputSample> = Vec::with_capacity(rows.len());
    for (line, r) in &rows {
        let t = csv_number(&file, *line, r, js[0])?;
        if let Some(before) = out.last()
            && t <= before.t
        {
            return Err(VisionError::line(
                &file,
                *line,
                js[0] + 1,
                "time does not increase",
            ));
        }
        let mut twist = [0.0; 6];
        for k in 0..6 {
            twist[k] = csv_number(&file, *line, r, js[k + 1])?;
        }
        out.push(InputSample { t, twist });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// associate.py's pairing: the closest pairs first, each stamp once, none beyond the
    /// limit.
    #[test]
    fn association_is_greedy_by_distance() {
        let a = [0.0, 0.033, 0.066, 0.2];
        let b = [0.001, 0.030, 0.036, 0.5];
        let pairs = associate(&a, &b, 0.02);
        // 0.0 pairs with 0.001; 0.033 with 0.030 or 0.036 (3 ms both); 0.066 and 0.2 have
        // nothing within 20 ms.
        assert_eq!(pairs[0], (0, 0));
        assert_eq!(pairs.len(), 2);
        assert!(pairs.iter().all(|&(i, j)| (a[i] - b[j]).abs() < 0.02));
    }
}
