//! Re-acquisition by appearance: the template of a track at its last sight warped by the
//! homography of the predicted camera motion for the point's depth, scored by normalized
//! cross-correlation over a search window, refined by a translational Lucas–Kanade.

use crate::lens::RawCamera;
use image::GrayImage;
use nalgebra::{Isometry3, Matrix3, Vector3};

/// The bilinear grey level of `image` at the raw pixel `(x, y)` (pixel centres at integer
/// coordinates), `None` outside.
pub fn bilinear(image: &GrayImage, x: f64, y: f64) -> Option<f32> {
    let (w, h) = (image.width() as i64, image.height() as i64);
    let (x0, y0) = (x.floor() as i64, y.floor() as i64);
    if x0 < 0 || y0 < 0 || x0 + 1 >= w || y0 + 1 >= h {
        return None;
    }
    let (ax, ay) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
    let raw = image.as_raw();
    let at = |xx: i64, yy: i64| f32::from(raw[(yy * w + xx) as usize]);
    let top = at(x0, y0) * (1.0 - ax) + at(x0 + 1, y0) * ax;
    let bottom = at(x0, y0 + 1) * (1.0 - ax) + at(x0 + 1, y0 + 1) * ax;
    Some(top * (1.0 - ay) + bottom * ay)
}

/// The homography, on undistorted normalized coordinates, that the camera motion
/// `motion` (the new camera pose in the old camera's frame, `D = T_old⁻¹ T_new`) induces on
/// the plane through a point at depth `depth` facing the old camera (`n = e_z`, `nᵀX = d`):
/// with `X_new = R X_old + t`, `R = R_Dᵀ`, `t = −R_Dᵀ t_D`, every point of the plane has
/// `X_new = R X_old + t (nᵀX_old)/d`, so `H = R + t nᵀ / d` (the plane-induced homography,
/// written `R − t nᵀ/d` for a plane `nᵀX + d = 0`; in pixels `K H K⁻¹`).
pub fn plane_homography(motion: &Isometry3<f64>, depth: f64) -> Matrix3<f64> {
    let rd = motion.rotation.to_rotation_matrix().into_inner();
    let r = rd.transpose();
    let t = -(r * motion.translation.vector);
    r + t * Vector3::z().transpose() / depth
}

/// The normalized point `H (x, y, 1)ᵀ`, dehomogenized; `None` behind the camera.
fn apply(h: &Matrix3<f64>, (x, y): (f64, f64)) -> Option<(f64, f64)> {
    let p = h * Vector3::new(x, y, 1.0);
    (p.z > 1e-9).then(|| (p.x / p.z, p.y / p.z))
}

/// A track's appearance predicted in the new image: the template of side `side` on the
/// integer pixel grid around `centre` (the rounded predicted position), with the point's
/// predicted position at `centre + offset` (sub-pixel), zero-mean and of unit norm.
#[derive(Debug, Clone)]
pub struct Template {
    /// The integer pixel the template is centred on.
    pub centre: (i64, i64),
    /// The predicted point relative to `centre`, px.
    pub offset: (f64, f64),
    /// Side, px (odd).
    pub side: usize,
    /// Zero-mean, unit-norm grey levels, row-major.
    pub values: Vec<f32>,
}

/// Warps the old image's neighbourhood of a point (raw pixel `old_uv`, depth `depth` at the
/// last sight) into the new image by the plane homography of `motion`, placed so that the
/// point falls at the predicted raw pixel `predicted`: each template pixel `p` of the new
/// image is taken from the old image at `H⁻¹` of `p − predicted + H(old point)` through the
/// lens. `None` if the warped neighbourhood leaves the old image or is flat.
pub fn warp_template(
    old: &GrayImage,
    camera: &RawCamera,
    (old_uv, depth): ((f64, f64), f64),
    motion: &Isometry3<f64>,
    predicted: (f64, f64),
    side: usize,
) -> Option<Template> {
    let h = plane_homography(motion, depth);
    let h_inv = h.try_inverse()?;
    let n_old = camera.raw_to_normalized(old_uv.0, old_uv.1)?;
    let mapped = camera.normalized_to_raw_checked(apply(&h, n_old)?)?;
    let centre = (predicted.0.round() as i64, predicted.1.round() as i64);
    let offset = (predicted.0 - centre.0 as f64, predicted.1 - centre.1 as f64);
    let r = (side / 2) as i64;
    let mut values = Vec::with_capacity(side * side);
    for dy in -r..=r {
        for dx in -r..=r {
            let p = (
                mapped.0 + (centre.0 + dx) as f64 - predicted.0,
                mapped.1 + (centre.1 + dy) as f64 - predicted.1,
            );
            let n = camera.raw_to_normalized(p.0, p.1)?;
            let q = camera.normalized_to_raw_checked(apply(&h_inv, n)?)?;
            values.push(bilinear(old, q.0, q.1)?);
        }
    }
    normalize(&mut values).then_some(Template {
        centre,
        offset,
        side,
        values,
    })
}

impl RawCamera {
    /// [`normalized_to_raw`](RawCamera::normalized_to_raw) of a point.
    fn normalized_to_raw_checked(&self, (x, y): (f64, f64)) -> Option<(f64, f64)> {
        self.normalized_to_raw(x, y)
    }
}

/// Makes `values` zero-mean and of unit norm; `false` if they are flat.
fn normalize(values: &mut [f32]) -> bool {
    let n = values.len() as f32;
    let mean = values.iter().sum::<f32>() / n;
    let mut norm = 0.0;
    for v in values.iter_mut() {
        *v -= mean;
        norm += *v * *v;
    }
    let norm = norm.sqrt();
    if norm < 1e-3 * n.sqrt() {
        return false;
    }
    values.iter_mut().for_each(|v| *v /= norm);
    true
}

/// The NCC of `template` against `image` with the template's centre at integer pixel
/// `(x, y)`; `None` if the window leaves the image or is flat.
pub fn ncc_at(image: &GrayImage, template: &Template, (x, y): (i64, i64)) -> Option<f32> {
    let r = (template.side / 2) as i64;
    let (w, h) = (image.width() as i64, image.height() as i64);
    if x - r < 0 || y - r < 0 || x + r >= w || y + r >= h {
        return None;
    }
    let raw = image.as_raw();
    let side = template.side;
    let (mut s, mut s2, mut st) = (0.0f32, 0.0f32, 0.0f32);
    for (k, row) in (y - r..=y + r).enumerate() {
        let start = (row * w + x - r) as usize;
        let pixels = &raw[start..start + side];
        let t = &template.values[k * side..(k + 1) * side];
        for (&p, &tv) in pixels.iter().zip(t) {
            let p = f32::from(p);
            s += p;
            s2 += p * p;
            st += p * tv;
        }
    }
    let n = (side * side) as f32;
    let var = s2 - s * s / n;
    // The template is zero-mean: Σ t (p − p̄) = Σ t p.
    (var > 1e-3 * n).then(|| st / var.sqrt())
}

/// A candidate position of a track in the new image: the raw pixel of the point and its
/// NCC score.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// Raw pixel of the point.
    pub uv: (f64, f64),
    /// NCC score.
    pub score: f32,
}

/// The local maxima of the NCC of `template` over the shifts within `radius` px of its
/// predicted position, at least `min_score`, best first, at most `most`; each with the
/// sub-pixel peak of a parabola through its neighbours.
pub fn search(
    image: &GrayImage,
    template: &Template,
    radius: f64,
    min_score: f32,
    most: usize,
) -> Vec<Candidate> {
    let r = radius.ceil() as i64;
    let n = (2 * r + 1) as usize;
    let mut map = vec![f32::NEG_INFINITY; n * n];
    let (cx, cy) = template.centre;
    for sy in -r..=r {
        for sx in -r..=r {
            if (sx * sx + sy * sy) as f64 > radius * radius {
                continue;
            }
            if let Some(v) = ncc_at(image, template, (cx + sx, cy + sy)) {
                map[((sy + r) as usize) * n + (sx + r) as usize] = v;
            }
        }
    }
    let at = |i: i64, j: i64| -> f32 {
        if i < 0 || j < 0 || i >= n as i64 || j >= n as i64 {
            f32::NEG_INFINITY
        } else {
            map[j as usize * n + i as usize]
        }
    };
    let mut peaks = Vec::new();
    for j in 0..n as i64 {
        for i in 0..n as i64 {
            let v = at(i, j);
            if v < min_score {
                continue;
            }
            let neighbours = [
                (-1, -1),
                (0, -1),
                (1, -1),
                (-1, 0),
                (1, 0),
                (-1, 1),
                (0, 1),
                (1, 1),
            ];
            if neighbours.iter().any(|&(a, b)| at(i + a, j + b) > v) {
                continue;
            }
            let sub = |l: f32, c: f32, rr: f32| {
                let d = l - 2.0 * c + rr;
                if l.is_finite() && rr.is_finite() && d < 0.0 {
                    f64::from((0.5 * (l - rr) / d).clamp(-0.5, 0.5))
                } else {
                    0.0
                }
            };
            let (ox, oy) = (
                sub(at(i - 1, j), v, at(i + 1, j)),
                sub(at(i, j - 1), v, at(i, j + 1)),
            );
            let shift = ((i - r) as f64 + ox, (j - r) as f64 + oy);
            peaks.push(Candidate {
                uv: (
                    cx as f64 + template.offset.0 + shift.0,
                    cy as f64 + template.offset.1 + shift.1,
                ),
                score: v,
            });
        }
    }
    peaks.sort_by(|a, b| b.score.total_cmp(&a.score));
    peaks.truncate(most);
    peaks
}

/// Refines a candidate by a translational Lucas–Kanade of the template against the image
/// (gain and offset normalized: both windows zero-mean and of unit norm): Gauss–Newton on
/// the shift, at most 20 iterations, stopping below 0.01 px. Returns the refined raw pixel
/// of the point, or `None` if it diverges, leaves the image or moves more than 2 px.
pub fn refine(image: &GrayImage, template: &Template, start: (f64, f64)) -> Option<(f64, f64)> {
    let r = (template.side / 2) as i64;
    let side = template.side;
    let mut p = start;
    let mut patch = vec![0.0f32; side * side];
    let mut gx = vec![0.0f32; side * side];
    let mut gy = vec![0.0f32; side * side];
    for _ in 0..20 {
        // The template's centre pixel sits at the point minus its offset.
        let (bx, by) = (p.0 - template.offset.0, p.1 - template.offset.1);
        for dy in -r..=r {
            for dx in -r..=r {
                let k = ((dy + r) as usize) * side + (dx + r) as usize;
                let (x, y) = (bx + dx as f64, by + dy as f64);
                patch[k] = bilinear(image, x, y)?;
                gx[k] = 0.5 * (bilinear(image, x + 1.0, y)? - bilinear(image, x - 1.0, y)?);
                gy[k] = 0.5 * (bilinear(image, x, y + 1.0)? - bilinear(image, x, y - 1.0)?);
            }
        }
        let n = patch.len() as f32;
        let mean = patch.iter().sum::<f32>() / n;
        let norm = patch
            .iter()
            .map(|v| (v - mean) * (v - mean))
            .sum::<f32>()
            .sqrt();
        if norm < 1e-3 {
            return None;
        }
        let (mut a11, mut a12, mut a22, mut b1, mut b2) = (0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for k in 0..patch.len() {
            let e = f64::from(template.values[k] - (patch[k] - mean) / norm);
            let (x, y) = (f64::from(gx[k] / norm), f64::from(gy[k] / norm));
            a11 += x * x;
            a12 += x * y;
            a22 += y * y;
            b1 += x * e;
            b2 += y * e;
        }
        let det = a11 * a22 - a12 * a12;
        if det.abs() < 1e-12 {
            return None;
        }
        let (dx, dy) = ((a22 * b1 - a12 * b2) / det, (a11 * b2 - a12 * b1) / det);
        p = (p.0 + dx, p.1 + dy);
        if (p.0 - start.0).hypot(p.1 - start.1) > 2.0 || !p.0.is_finite() {
            return None;
        }
        if dx.abs() < 0.01 && dy.abs() < 0.01 {
            return Some(p);
        }
    }
    Some(p)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    /// The plane homography moves a point of the plane exactly as the rigid motion does:
    /// a point at depth d, moved by the camera, reprojects where H sends it.
    #[test]
    fn plane_homography_matches_the_rigid_motion() {
        let motion = Isometry3::from_parts(
            Translation3::new(0.1, -0.05, 0.2),
            UnitQuaternion::from_euler_angles(0.1, -0.2, 1.0),
        );
        let d = 2.5;
        let h = plane_homography(&motion, d);
        for &(x, y) in &[(0.0, 0.0), (0.3, -0.2), (-0.25, 0.1)] {
            // A point of the plane z = d (old frame), at normalized (x, y).
            let p_old = Vector3::new(x * d, y * d, d);
            let p_new = motion.inverse_transform_vector(&(p_old - motion.translation.vector));
            let exact = (p_new.x / p_new.z, p_new.y / p_new.z);
            let by_h = apply(&h, (x, y)).unwrap();
            assert!((exact.0 - by_h.0).abs() < 1e-12 && (exact.1 - by_h.1).abs() < 1e-12);
        }
    }
}
