//! The frames' image files decoded into reused buffers: 8-bit grey and 16-bit grey (depth)
//! PNG files straight through the `png` crate (the decoder `image` itself uses), every
//! other file (colour, JPEG) through `image`.
//!
//! Why not `image::open` for every file: it reads the file into a new buffer and decodes
//! into a newly allocated image every frame, whose pages the kernel must map and zero.
//! Here the file's bytes, the decoded rows and the frame's image reuse the buffers of the
//! frames before; the pixels are the ones `image::open(..).into_luma8()` (`into_luma16()`)
//! gives.

use crate::VisionError;
use crate::source::DepthImage;
use image::GrayImage;
use png::{BitDepth, ColorType};
use std::path::Path;

/// The PNG file signature.
const PNG_SIGNATURE: &[u8] = b"\x89PNG\r\n\x1a\n";

/// The buffers a frame source reuses from one frame to the next.
#[derive(Debug, Clone, Default)]
pub(crate) struct Decoder {
    /// The file's bytes.
    file: Vec<u8>,
    /// The decoded PNG image, before conversion.
    raw: Vec<u8>,
}

/// The error of an image file that cannot be read or decoded.
pub(crate) fn decode_error(path: &Path, message: impl ToString) -> VisionError {
    VisionError::Io {
        path: path.display().to_string(),
        action: "decode",
        message: message.to_string(),
    }
}

impl Decoder {
    /// Reads `path` into the file buffer; whether it is a PNG file.
    fn read(&mut self, path: &Path) -> Result<bool, VisionError> {
        use std::io::Read;
        self.file.clear();
        std::fs::File::open(path)
            .and_then(|mut f| f.read_to_end(&mut self.file))
            .map_err(|e| VisionError::Io {
                path: path.display().to_string(),
                action: "read",
                message: e.to_string(),
            })?;
        Ok(self.file.starts_with(PNG_SIGNATURE))
    }

    /// Decodes the PNG in the file buffer into `raw`, untransformed, if its header is one
    /// `accept` takes (and it is not interlaced); its header, or `None` untouched.
    fn decode_png(
        &mut self,
        path: &Path,
        accept: fn(PngHeader) -> bool,
    ) -> Result<Option<PngHeader>, VisionError> {
        let mut decoder = png::Decoder::new(std::io::Cursor::new(&self.file[..]));
        decoder.set_transformations(png::Transformations::IDENTITY);
        let mut reader = decoder.read_info().map_err(|e| decode_error(path, e))?;
        let info = reader.info();
        let header = PngHeader {
            width: info.width,
            height: info.height,
            color: info.color_type,
            depth: info.bit_depth,
        };
        if info.interlaced || !accept(header) {
            return Ok(None);
        }
        let size = reader
            .output_buffer_size()
            .ok_or_else(|| decode_error(path, "image too large"))?;
        self.raw.resize(size, 0);
        reader
            .next_frame(&mut self.raw)
            .map_err(|e| decode_error(path, e))?;
        Ok(Some(header))
    }

    /// Reads `path` and, if it is a PNG file whose header `accept` takes, decodes it into
    /// `raw` and gives its header; otherwise `None`, the file's bytes left for
    /// [`Decoder::through_image`].
    fn read_png(
        &mut self,
        path: &Path,
        accept: fn(PngHeader) -> bool,
    ) -> Result<Option<PngHeader>, VisionError> {
        match self.read(path)? {
            true => self.decode_png(path, accept),
            false => Ok(None),
        }
    }

    /// The file buffer decoded by `image`: the files [`Decoder::read_png`] does not take.
    fn through_image(&self, path: &Path) -> Result<image::DynamicImage, VisionError> {
        image::load_from_memory(&self.file).map_err(|e| decode_error(path, e))
    }

    /// The 8-bit grey image of the file `path`, decoded into `reuse`'s buffer if given: the
    /// pixels of `image::open(path)?.into_luma8()`.
    ///
    /// # Errors
    /// The file cannot be read or decoded (the error names it).
    pub(crate) fn gray(
        &mut self,
        path: &Path,
        reuse: Option<GrayImage>,
    ) -> Result<GrayImage, VisionError> {
        let Some(h) = self.read_png(path, PngHeader::gray8)? else {
            return Ok(self.through_image(path)?.into_luma8());
        };
        let n = h.width as usize * h.height as usize;
        let mut pixels = reuse.map(GrayImage::into_raw).unwrap_or_default();
        pixels.clear();
        pixels.extend_from_slice(&self.raw[..n]);
        GrayImage::from_raw(h.width, h.height, pixels)
            .ok_or_else(|| decode_error(path, "image size does not match its pixels"))
    }

    /// The 16-bit grey (depth) image of the file `path`, decoded into `reuse`'s buffer if
    /// given: the pixels of `image::open(path)?.into_luma16()`.
    ///
    /// # Errors
    /// The file cannot be read or decoded (the error names it).
    pub(crate) fn depth(
        &mut self,
        path: &Path,
        reuse: Option<DepthImage>,
    ) -> Result<DepthImage, VisionError> {
        let Some(h) = self.read_png(path, PngHeader::gray16)? else {
            return Ok(self.through_image(path)?.into_luma16());
        };
        let mut pixels = reuse.map(DepthImage::into_raw).unwrap_or_default();
        pixels.clear();
        pixels.extend(
            self.raw
                .chunks_exact(2)
                .map(|b| u16::from_be_bytes([b[0], b[1]])),
        );
        DepthImage::from_raw(h.width, h.height, pixels)
            .ok_or_else(|| decode_error(path, "image size does not match its pixels"))
    }
}

/// What a PNG's header says of its pixels.
#[derive(Debug, Clone, Copy)]
struct PngHeader {
    width: u32,
    height: u32,
    color: ColorType,
    depth: BitDepth,
}

impl PngHeader {
    /// An 8-bit grey image.
    fn gray8(self) -> bool {
        self.depth == BitDepth::Eight && self.color == ColorType::Grayscale
    }

    /// A 16-bit grey image.
    fn gray16(self) -> bool {
        self.depth == BitDepth::Sixteen && self.color == ColorType::Grayscale
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::{ImageBuffer, Luma, Rgb};

    fn pattern(x: u32, y: u32, k: u32) -> u8 {
        ((x * 7 + y * 13 + k * 31 + x * y) % 256) as u8
    }

    #[test]
    fn decodes_as_image_does() {
        let dir = tempfile::tempdir().unwrap();
        let (w, h) = (37, 23);
        let gray = ImageBuffer::from_fn(w, h, |x, y| Luma([pattern(x, y, 0)]));
        let rgb = ImageBuffer::from_fn(w, h, |x, y| {
            Rgb([pattern(x, y, 1), pattern(x, y, 2), pattern(x, y, 3)])
        });
        let depth: DepthImage =
            ImageBuffer::from_fn(w, h, |x, y| Luma([(x * 1000 + y * 17) as u16]));
        let files = ["g.png", "rgb.png", "d.png", "rgb.jpg"].map(|f| dir.path().join(f));
        gray.save(&files[0]).unwrap();
        rgb.save(&files[1]).unwrap();
        depth.save(&files[2]).unwrap();
        rgb.save(&files[3]).unwrap();
        let mut d = Decoder::default();
        let mut reuse = None;
        for f in [&files[0], &files[1], &files[3], &files[0]] {
            let want = image::open(f).unwrap().into_luma8();
            let got = d.gray(f, reuse.take()).unwrap();
            assert_eq!(got, want, "{}", f.display());
            reuse = Some(got);
        }
        let want = image::open(&files[2]).unwrap().into_luma16();
        assert_eq!(d.depth(&files[2], None).unwrap(), want);
        let err = d.gray(&dir.path().join("none.png"), None).unwrap_err();
        assert!(err.to_string().contains("none.png"), "{err}");
        std::fs::write(&files[0], b"\x89PNG\r\n\x1a\nbroken").unwrap();
        let err = d.gray(&files[0], None).unwrap_err();
        assert!(err.to_string().contains("g.png"), "{err}");
    }
}
