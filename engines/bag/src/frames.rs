//! Decoded images: `sensor_msgs/msg/Image` and `sensor_msgs/msg/CompressedImage` as grey
//! 8-bit images and depth maps, with their stamp and optical frame.

use crate::msgs::{CompressedImage, Image, Time};

/// A grey 8-bit image, row-major, `width · height` bytes, with its header.
#[derive(Debug, Clone, PartialEq)]
pub struct GreyFrame {
    /// The header stamp.
    pub stamp: Time,
    /// The optical frame.
    pub frame_id: String,
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// The pixels, row after row, no padding.
    pub pixels: Vec<u8>,
}

impl GreyFrame {
    /// The stamp in seconds.
    pub fn t(&self) -> f64 {
        self.stamp.seconds()
    }
}

/// The values of a depth image as the sensor wrote them.
#[derive(Debug, Clone, PartialEq)]
pub enum DepthValues {
    /// Integers of `1 / per_metre` metres each (`16UC1`: millimetres, `per_metre = 1000`);
    /// 0 is no depth.
    Integer {
        /// The values, row-major.
        values: Vec<u16>,
        /// Units per metre: a value `k` is `k / per_metre` metres, the correctly rounded
        /// quotient (so that `k` mm and `5k` TUM units of 1/5000 m give the same `f64`).
        per_metre: f64,
    },
    /// Metres (`32FC1`); NaN, infinities and 0 are no depth.
    Metres(Vec<f32>),
}

/// A depth image with its header.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthFrame {
    /// The header stamp.
    pub stamp: Time,
    /// The optical frame.
    pub frame_id: String,
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// The values.
    pub values: DepthValues,
}

impl DepthFrame {
    /// The stamp in seconds.
    pub fn t(&self) -> f64 {
        self.stamp.seconds()
    }

    /// The depth at column `x`, row `y`, metres; `None` where the sensor gave none or outside
    /// the image.
    pub fn metres(&self, x: u32, y: u32) -> Option<f64> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let i = y as usize * self.width as usize + x as usize;
        match &self.values {
            DepthValues::Integer { values, per_metre } => {
                let v = values[i];
                (v != 0).then(|| f64::from(v) / per_metre)
            }
            DepthValues::Metres(values) => {
                let v = f64::from(values[i]);
                (v.is_finite() && v > 0.0).then_some(v)
            }
        }
    }
}

/// What an image message holds once decoded.
#[derive(Debug, Clone, PartialEq)]
pub enum Decoded {
    /// An intensity image (`mono8`, `mono16`, `rgb8`, `bgr8`, `rgba8`, `bgra8`; png, jpeg).
    Grey(GreyFrame),
    /// A depth image (`16UC1` in mm, `32FC1` in m; `compressedDepth` png).
    Depth(DepthFrame),
}

/// The grey value of an RGB pixel: ITU-R BT.601 luma `0.299 R + 0.587 G + 0.114 B`
/// rounded, in the fixed-point form OpenCV's `cvtColor` uses (14 fractional bits), so
/// that a colour bag gives the same grey image as the colour files converted by OpenCV.
pub fn luma(r: u8, g: u8, b: u8) -> u8 {
    ((u32::from(r) * 4899 + u32::from(g) * 9617 + u32::from(b) * 1868 + 8192) >> 14) as u8
}

/// Decodes a `sensor_msgs/msg/Image`: `step` padding skipped, `is_bigendian` honoured.
///
/// # Errors
/// An encoding not read (its name in the message), a `step` shorter than a row, data
/// shorter than `step · height`.
pub fn decode_image(m: &Image<'_>) -> Result<Decoded, String> {
    let (w, h) = (m.width as usize, m.height as usize);
    let bytes_per_pixel = match m.encoding.as_str() {
        "mono8" | "8UC1" => 1,
        "mono16" | "16UC1" => 2,
        "rgb8" | "bgr8" | "8UC3" => 3,
        "rgba8" | "bgra8" | "8UC4" => 4,
        "32FC1" => 4,
        other => {
            return Err(format!(
                "image encoding `{other}` is not read (mono8, mono16, rgb8, bgr8, rgba8, bgra8, \
                 16UC1 depth in mm, 32FC1 depth in m)"
            ));
        }
    };
    let row = w * bytes_per_pixel;
    if (m.step as usize) < row {
        return Err(format!(
            "step {} is shorter than a row of {w} {} pixels ({row} bytes)",
            m.step, m.encoding
        ));
    }
    let needed = m.step as usize * h;
    if m.data.len() < needed {
        return Err(format!(
            "{} data bytes for {h} rows of step {}: {needed} needed",
            m.data.len(),
            m.step
        ));
    }
    let rows = (0..h).map(|r| &m.data[r * m.step as usize..r * m.step as usize + row]);
    Ok(convert(m, rows, w * h))
}

/// The pixels of `m`'s rows (padding cut off) as a grey or depth image of `n` pixels.
fn convert<'d>(m: &Image<'_>, rows: impl Iterator<Item = &'d [u8]>, n: usize) -> Decoded {
    let big = m.is_bigendian != 0;
    let u16_of = |p: &[u8]| {
        let b = [p[0], p[1]];
        if big {
            u16::from_be_bytes(b)
        } else {
            u16::from_le_bytes(b)
        }
    };
    let grey = |pixels: Vec<u8>| {
        Decoded::Grey(GreyFrame {
            stamp: m.header.stamp,
            frame_id: m.header.frame_id.clone(),
            width: m.width,
            height: m.height,
            pixels,
        })
    };
    let depth = |values: DepthValues| {
        Decoded::Depth(DepthFrame {
            stamp: m.header.stamp,
            frame_id: m.header.frame_id.clone(),
            width: m.width,
            height: m.height,
            values,
        })
    };
    let mut out = Vec::with_capacity(n);
    match m.encoding.as_str() {
        "mono8" | "8UC1" => {
            rows.for_each(|r| out.extend_from_slice(r));
            grey(out)
        }
        "mono16" => {
            rows.for_each(|r| out.extend(r.chunks_exact(2).map(|p| (u16_of(p) >> 8) as u8)));
            grey(out)
        }
        "rgb8" | "8UC3" => {
            rows.for_each(|r| out.extend(r.chunks_exact(3).map(|p| luma(p[0], p[1], p[2]))));
            grey(out)
        }
        "bgr8" => {
            rows.for_each(|r| out.extend(r.chunks_exact(3).map(|p| luma(p[2], p[1], p[0]))));
            grey(out)
        }
        "rgba8" | "8UC4" => {
            rows.for_each(|r| out.extend(r.chunks_exact(4).map(|p| luma(p[0], p[1], p[2]))));
            grey(out)
        }
        "bgra8" => {
            rows.for_each(|r| out.extend(r.chunks_exact(4).map(|p| luma(p[2], p[1], p[0]))));
            grey(out)
        }
        "16UC1" => {
            let mut values = Vec::with_capacity(n);
            rows.for_each(|r| values.extend(r.chunks_exact(2).map(u16_of)));
            depth(DepthValues::Integer {
                values,
                per_metre: 1000.0,
            })
        }
        _ => {
            let mut values = Vec::with_capacity(n);
            rows.for_each(|r| {
                values.extend(r.chunks_exact(4).map(|p| {
                    let b = [p[0], p[1], p[2], p[3]];
                    if big {
                        f32::from_be_bytes(b)
                    } else {
                        f32::from_le_bytes(b)
                    }
                }))
            });
            depth(DepthValues::Metres(values))
        }
    }
}

/// Decodes a `sensor_msgs/msg/CompressedImage` (`format` naming `png` or `jpeg`/`jpg`, as
/// image_transport writes it, e.g. `bgr8; jpeg compressed bgr8`) by the `image` crate; a
/// `compressedDepth` PNG (its 12-byte configuration header first) as depth in mm, and a
/// 16-bit grey PNG whose format names `16UC1` as depth in mm too.
///
/// # Errors
/// A format naming neither png nor jpeg; data that does not decode.
pub(crate) fn decode_compressed(m: &CompressedImage<'_>) -> Result<Decoded, String> {
    let format = m.format.to_ascii_lowercase();
    let depth_header = format.contains("compresseddepth");
    let data = if depth_header {
        m.data
            .get(12..)
            .ok_or("a compressedDepth image shorter than its header")?
    } else {
        m.data
    };
    let kind = if format.contains("png") {
        image::ImageFormat::Png
    } else if format.contains("jpeg") || format.contains("jpg") {
        image::ImageFormat::Jpeg
    } else {
        return Err(format!(
            "compressed image format `{}` is not read (png, jpeg)",
            m.format
        ));
    };
    let img = image::load_from_memory_with_format(data, kind)
        .map_err(|e| format!("the {kind:?} data does not decode: {e}"))?;
    let (width, height) = (img.width(), img.height());
    let is_depth = depth_header || format.contains("16uc1");
    if is_depth {
        let values = img.into_luma16().into_raw();
        return Ok(Decoded::Depth(DepthFrame {
            stamp: m.header.stamp,
            frame_id: m.header.frame_id.clone(),
            width,
            height,
            values: DepthValues::Integer {
                values,
                per_metre: 1000.0,
            },
        }));
    }
    let pixels = match img {
        image::DynamicImage::ImageLuma8(g) => g.into_raw(),
        image::DynamicImage::ImageLuma16(g) => {
            g.into_raw().iter().map(|v| (v >> 8) as u8).collect()
        }
        other => other
            .into_rgb8()
            .pixels()
            .map(|p| luma(p[0], p[1], p[2]))
            .collect(),
    };
    Ok(Decoded::Grey(GreyFrame {
        stamp: m.header.stamp,
        frame_id: m.header.frame_id.clone(),
        width,
        height,
        pixels,
    }))
}
