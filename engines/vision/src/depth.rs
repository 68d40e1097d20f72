//! A feature's depth at its birth from the registered depth image, and the tests that tell
//! a frame that carries nothing (blank, frozen).

use crate::source::DepthImage;
use image::GrayImage;

/// The median of the valid (non-zero) depths in the `window × window` square centred on the
/// raw pixel `(u, v)` (rounded), in metres (`raw / scale`): robust to the holes and the
/// flying pixels at depth edges. `None` if fewer than half the window's pixels are valid
/// or the window leaves the image.
pub fn depth_at(depth: &DepthImage, (u, v): (f64, f64), window: usize, scale: f64) -> Option<f64> {
    let r = (window / 2) as i64;
    let (cu, cv) = (u.round() as i64, v.round() as i64);
    let (w, h) = (depth.width() as i64, depth.height() as i64);
    if cu - r < 0 || cv - r < 0 || cu + r >= w || cv + r >= h {
        return None;
    }
    let mut values: Vec<u16> = Vec::with_capacity(window * window);
    for y in cv - r..=cv + r {
        for x in cu - r..=cu + r {
            let d = depth.get_pixel(x as u32, y as u32).0[0];
            if d > 0 {
                values.push(d);
            }
        }
    }
    if 2 * values.len() < window * window {
        return None;
    }
    let mid = values.len() / 2;
    let (_, m, _) = values.select_nth_unstable(mid);
    Some(f64::from(*m) / scale)
}

/// The standard deviation of an image's grey levels (on every 4th pixel of every 4th row).
pub fn grey_std(image: &GrayImage) -> f64 {
    let (mut n, mut s, mut s2) = (0.0, 0.0, 0.0);
    for y in (0..image.height()).step_by(4) {
        for x in (0..image.width()).step_by(4) {
            let g = f64::from(image.get_pixel(x, y).0[0]);
            n += 1.0;
            s += g;
            s2 += g * g;
        }
    }
    if n == 0.0 {
        return 0.0;
    }
    let mean = s / n;
    (s2 / n - mean * mean).max(0.0).sqrt()
}

/// The mean absolute difference of two images of one size (on every 4th pixel of every 4th
/// row), grey levels; infinite for images of different sizes.
pub fn mean_abs_difference(a: &GrayImage, b: &GrayImage) -> f64 {
    if a.dimensions() != b.dimensions() {
        return f64::INFINITY;
    }
    let (mut n, mut s) = (0.0, 0.0);
    for y in (0..a.height()).step_by(4) {
        for x in (0..a.width()).step_by(4) {
            let d = i32::from(a.get_pixel(x, y).0[0]) - i32::from(b.get_pixel(x, y).0[0]);
            n += 1.0;
            s += f64::from(d.abs());
        }
    }
    if n == 0.0 { 0.0 } else { s / n }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_depth_ignores_holes_and_outliers() {
        let mut d = DepthImage::new(20, 20);
        for (x, y, p) in d.enumerate_pixels_mut() {
            p.0[0] = if (x + y) % 5 == 0 { 0 } else { 10_000 };
        }
        d.put_pixel(10, 10, image::Luma([60_000]));
        assert_eq!(depth_at(&d, (10.2, 9.8), 5, 5000.0), Some(2.0));
        assert_eq!(depth_at(&d, (1.0, 1.0), 5, 5000.0), None);
        let holes = DepthImage::new(20, 20);
        assert_eq!(depth_at(&holes, (10.0, 10.0), 5, 5000.0), None);
    }
}
