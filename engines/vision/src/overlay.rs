//! `--overlay DIR`: every frame as a PNG with its tracks drawn (tracked points green,
//! predictions yellow with their 1-σ circle, re-acquired ones magenta), and a contact sheet
//! of each blackout (the frame before it, its reconstructed frames, the frames after it).

use crate::run::FrameObserver;
use crate::{RowSource, TrackRow, VisionError};
use image::{GrayImage, Rgb, RgbImage, imageops};
use std::path::{Path, PathBuf};

const GREEN: Rgb<u8> = Rgb([40, 230, 40]);
const YELLOW: Rgb<u8> = Rgb([250, 220, 0]);
const MAGENTA: Rgb<u8> = Rgb([240, 40, 240]);

/// Writes the overlays into a folder (see the module documentation).
#[derive(Debug)]
pub struct Overlay {
    dir: PathBuf,
    index: usize,
    /// The last good frame drawn (what a blackout's frames are drawn on, dimmed).
    last: Option<RgbImage>,
    /// The frames of the current contact sheet and how many frames after the blackout
    /// are still to come.
    sheet: Vec<RgbImage>,
    after: usize,
    sheets: usize,
}

impl Overlay {
    /// Overlays into `dir` (created if missing).
    ///
    /// # Errors
    /// A folder that cannot be created.
    pub fn new(dir: &Path) -> Result<Self, VisionError> {
        std::fs::create_dir_all(dir).map_err(|e| VisionError::Write {
            path: dir.display().to_string(),
            message: e.to_string(),
        })?;
        Ok(Overlay {
            dir: dir.to_path_buf(),
            index: 0,
            last: None,
            sheet: Vec::new(),
            after: 0,
            sheets: 0,
        })
    }

    fn save(&self, image: &RgbImage, name: &str) -> Result<(), VisionError> {
        let path = self.dir.join(name);
        image.save(&path).map_err(|e| VisionError::Write {
            path: path.display().to_string(),
            message: e.to_string(),
        })
    }

    /// Writes the contact sheet gathered so far: its frames at half size, 4 a row.
    fn flush_sheet(&mut self) -> Result<(), VisionError> {
        if self.sheet.is_empty() {
            return Ok(());
        }
        let (w, h) = (self.sheet[0].width() / 2, self.sheet[0].height() / 2);
        let cols = 4.min(self.sheet.len()) as u32;
        let rows = (self.sheet.len() as u32).div_ceil(cols);
        let mut out = RgbImage::from_pixel(cols * w, rows * h, Rgb([0, 0, 0]));
        for (k, f) in self.sheet.iter().enumerate() {
            let small = imageops::resize(f, w, h, imageops::FilterType::Triangle);
            let (c, r) = (k as u32 % cols, k as u32 / cols);
            imageops::replace(&mut out, &small, i64::from(c * w), i64::from(r * h));
        }
        self.sheets += 1;
        let name = format!("blackout-{:02}.png", self.sheets);
        self.save(&out, &name)?;
        self.sheet.clear();
        Ok(())
    }
}

fn put(image: &mut RgbImage, x: i64, y: i64, c: Rgb<u8>) {
    if x >= 0 && y >= 0 && (x as u32) < image.width() && (y as u32) < image.height() {
        image.put_pixel(x as u32, y as u32, c);
    }
}

fn cross(image: &mut RgbImage, (u, v): (f64, f64), c: Rgb<u8>) {
    let (x, y) = (u.round() as i64, v.round() as i64);
    for d in -3..=3 {
        put(image, x + d, y, c);
        put(image, x, y + d, c);
    }
}

fn circle(image: &mut RgbImage, (u, v): (f64, f64), r: f64, c: Rgb<u8>) {
    let steps = (r * 8.0).clamp(16.0, 720.0) as usize;
    for k in 0..steps {
        let a = k as f64 / steps as f64 * std::f64::consts::TAU;
        put(
            image,
            (u + r * a.cos()).round() as i64,
            (v + r * a.sin()).round() as i64,
            c,
        );
    }
}

fn square(image: &mut RgbImage, (u, v): (f64, f64), c: Rgb<u8>) {
    let (x, y) = (u.round() as i64, v.round() as i64);
    for d in -4..=4 {
        put(image, x + d, y - 4, c);
        put(image, x + d, y + 4, c);
        put(image, x - 4, y + d, c);
        put(image, x + 4, y + d, c);
    }
}

/// Draws `rows` on `base`.
pub fn draw(base: &mut RgbImage, rows: &[TrackRow]) {
    for r in rows {
        let p = (r.u, r.v);
        match r.source {
            RowSource::Tracked => cross(base, p, GREEN),
            RowSource::Reacquired => square(base, p, MAGENTA),
            RowSource::Predicted => {
                let s = r.sigma.map_or(3.0, |(a, b)| a.max(b).max(1.0));
                cross(base, p, YELLOW);
                circle(base, p, s, YELLOW);
            }
        }
    }
}

impl FrameObserver for Overlay {
    fn frame(
        &mut self,
        t: f64,
        image: Option<&GrayImage>,
        rows: &[TrackRow],
    ) -> Result<(), VisionError> {
        let blackout = image.is_none() || rows.iter().all(|r| r.source == RowSource::Predicted);
        let mut canvas = match (image, &self.last) {
            (Some(g), _) if !blackout => image::DynamicImage::ImageLuma8(g.clone()).to_rgb8(),
            (_, Some(last)) => {
                let mut dim = last.clone();
                dim.pixels_mut()
                    .for_each(|p| p.0.iter_mut().for_each(|c| *c /= 3));
                dim
            }
            (Some(g), None) => image::DynamicImage::ImageLuma8(g.clone()).to_rgb8(),
            (None, None) => return Ok(()),
        };
        draw(&mut canvas, rows);
        if blackout {
            if self.sheet.is_empty()
                && let Some(last) = &self.last
            {
                self.sheet.push(last.clone());
            }
            self.sheet.push(canvas.clone());
            self.after = 2;
        } else {
            if self.after > 0 {
                self.sheet.push(canvas.clone());
                self.after -= 1;
                if self.after == 0 {
                    self.flush_sheet()?;
                }
            }
            self.last = Some(canvas.clone());
        }
        self.index += 1;
        self.save(&canvas, &format!("frame-{:05}-{t:.3}.png", self.index))
    }
}

impl Overlay {
    /// Writes a contact sheet still open at the end of the run.
    ///
    /// # Errors
    /// A file that cannot be written.
    pub fn finish(&mut self) -> Result<(), VisionError> {
        self.flush_sheet()
    }
}
