//! Image moments: exact moments of a polygon from its vertices (Green's theorem, any order),
//! area, centre of gravity and centred moments (math §6.3–6.4), the moment rates
//! (math §6.2, normalized and pixel), and the paper's Algorithm 2 as a feature
//! ([`PolygonMoments`]).
//!
//! Conventions: `m_ij = ∬_R x^i y^j dx dy` over the region in whatever coordinates the
//! vertices are given (normalized `x = X/f`, or pixels, `M_ij = f^(i+j+2) m_ij`). The polygon
//! moments are **signed**: positive when the shoelace sum of the vertex order is positive
//! (clockwise on screen with y down); reversing the order changes the sign of every `m_ij`.
//! [`ImageMoments`] corrects the orientation.

use crate::{FeatureError, Plane, PlaneFit, Points};
use nalgebra::Isometry3;
use vislink_core::{
    BlockLayout, Camera, ComponentKind, CoreError, Feature, PartNoun, RigidFeature, Twist,
};

fn binomial(n: usize, k: usize) -> f64 {
    let k = k.min(n - k);
    (0..k).fold(1.0, |acc, t| acc * (n - t) as f64 / (t + 1) as f64)
}

/// A closed polygon given by its vertices, read in place from a flat slice: vertex `k` is
/// `scale · (coords[k·stride], coords[k·stride + 1])` (so a points-with-depth state, stride 3,
/// is read without copying). Edges join consecutive vertices and the last to the first.
#[derive(Debug, Clone, Copy)]
pub struct Polygon<'a> {
    coords: &'a [f64],
    stride: usize,
    scale: f64,
}

impl<'a> Polygon<'a> {
    /// The polygon of vertices `(x_0, y_0, x_1, y_1, ...)`.
    ///
    /// # Errors
    /// An odd length, or a non-finite coordinate.
    pub fn new(xy: &'a [f64]) -> Result<Self, FeatureError> {
        Polygon::with_layout(xy, 2, 1.0)
    }

    /// The polygon of vertices `scale · (coords[k·stride], coords[k·stride + 1])`.
    ///
    /// # Errors
    /// `stride < 2`, a length not a multiple of `stride`, or a non-finite coordinate or scale.
    pub fn with_layout(coords: &'a [f64], stride: usize, scale: f64) -> Result<Self, FeatureError> {
        if stride < 2 || !coords.len().is_multiple_of(stride) {
            return Err(CoreError::DimensionMismatch {
                what: "polygon coordinates (a multiple of the stride, stride >= 2)",
                expected: stride.max(2) * (coords.len() / stride.max(2)),
                got: coords.len(),
            }
            .into());
        }
        CoreError::check_finite("polygon coordinates", coords)?;
        CoreError::check_finite("polygon scale", &[scale])?;
        Ok(Polygon {
            coords,
            stride,
            scale,
        })
    }

    /// The polygon of the image points of a points-with-depth state `(X_i, Y_i, z_i)`, in
    /// **normalized** coordinates (`x = X/f`).
    ///
    /// # Errors
    /// As [`with_layout`](Polygon::with_layout).
    pub fn from_points_state(state: &'a [f64], focal_px: f64) -> Result<Self, FeatureError> {
        Polygon::with_layout(state, 3, 1.0 / focal_px)
    }

    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.coords.len() / self.stride
    }

    /// Vertex `k` (scaled).
    pub fn vertex(&self, k: usize) -> (f64, f64) {
        let i = k * self.stride;
        (self.coords[i] * self.scale, self.coords[i + 1] * self.scale)
    }

    /// The exact signed moment `m_ij` of the polygon region, any order (math §6.3): every
    /// edge `(v_k, v_{k+1})` contributes the triangle `(0, v_k, v_{k+1})`, integrated with the
    /// Dirichlet formula, `c_k = x_k y_{k+1} − x_{k+1} y_k`,
    ///
    /// ```text
    /// m_ij = Σ_k c_k Σ_{p≤i} Σ_{q≤j} C(p+q, p) C(i+j−p−q, i−p) x_k^p x_{k+1}^(i−p) y_k^q y_{k+1}^(j−q)
    ///        / ((i+j+2)(i+j+1) C(i+j, i))
    /// ```
    ///
    /// Valid for any simple polygon, convex or not. Fewer than 3 vertices give 0.
    pub fn moment(&self, i: usize, j: usize) -> f64 {
        let n = self.vertex_count();
        if n < 3 {
            return 0.0;
        }
        let mut sum = 0.0;
        for k in 0..n {
            let (x0, y0) = self.vertex(k);
            let (x1, y1) = self.vertex((k + 1) % n);
            let ck = x0 * y1 - x1 * y0;
            let mut inner = 0.0;
            for p in 0..=i {
                let xp = x0.powi(p as i32) * x1.powi((i - p) as i32);
                for q in 0..=j {
                    inner += binomial(p + q, p)
                        * binomial(i + j - p - q, i - p)
                        * xp
                        * y0.powi(q as i32)
                        * y1.powi((j - q) as i32);
                }
            }
            sum += ck * inner;
        }
        let order = i + j;
        sum / ((order + 2) as f64 * (order + 1) as f64 * binomial(order, i))
    }

    /// The signed area `m00`.
    pub fn area(&self) -> f64 {
        self.moment(0, 0)
    }

    /// The centre of gravity `(m10/m00, m01/m00)` (independent of the orientation), or `None`
    /// for a zero area.
    pub fn centroid(&self) -> Option<(f64, f64)> {
        let m00 = self.area();
        (m00 != 0.0).then(|| (self.moment(1, 0) / m00, self.moment(0, 1) / m00))
    }

    /// The signed centred moment `μ_ij = Σ_{k≤i} Σ_{l≤j} C(i,k) C(j,l) (−xg)^(i−k)
    /// (−yg)^(j−l) m_kl` (math §6.4); 0 for a zero area.
    pub fn centred_moment(&self, i: usize, j: usize) -> f64 {
        let Some((xg, yg)) = self.centroid() else {
            return 0.0;
        };
        let mut mu = 0.0;
        for k in 0..=i {
            for l in 0..=j {
                mu += binomial(i, k)
                    * binomial(j, l)
                    * (-xg).powi((i - k) as i32)
                    * (-yg).powi((j - l) as i32)
                    * self.moment(k, l);
            }
        }
        mu
    }
}

/// `m(i, j)` with moments of a negative index taken as 0.
fn at(moments: &dyn Fn(usize, usize) -> f64, i: isize, j: isize) -> f64 {
    if i < 0 || j < 0 {
        0.0
    } else {
        moments(i as usize, j as usize)
    }
}

/// The interaction row of `m_ij` in **normalized** coordinates for a planar region on
/// `plane` (math §6.2; the paper's eq. 10 with the sign of its first Ωy term corrected).
/// `moments(p, q)` must give `m_pq` up to order `i + j + 1`.
pub fn moment_interaction(
    moments: &dyn Fn(usize, usize) -> f64,
    i: usize,
    j: usize,
    plane: &Plane,
) -> [f64; 6] {
    let m = |p: isize, q: isize| at(moments, p, q);
    let (ii, jj) = (i as isize, j as isize);
    let (fi, fj, k) = (i as f64, j as f64, (i + j + 3) as f64);
    let Plane { a, b, c } = *plane;
    let mij = m(ii, jj);
    [
        -fi * (a * mij + b * m(ii - 1, jj + 1) + c * m(ii - 1, jj)) - a * mij,
        -fj * (a * m(ii + 1, jj - 1) + b * mij + c * m(ii, jj - 1)) - b * mij,
        k * (a * m(ii + 1, jj) + b * m(ii, jj + 1) + c * mij) - c * mij,
        k * m(ii, jj + 1) + fj * m(ii, jj - 1),
        -k * m(ii + 1, jj) - fi * m(ii - 1, jj),
        fi * m(ii - 1, jj + 1) - fj * m(ii + 1, jj - 1),
    ]
}

/// The interaction row of the **pixel** moment `M_ij = ∬ X^i Y^j dX dY` for a planar region
/// on `plane` seen with focal length `focal_px` (math §6.2, pixel form, `A = a/f`,
/// `B = b/f`, `C = c`). `moments(p, q)` must give `M_pq` up to order `i + j + 1`.
pub fn moment_interaction_px(
    moments: &dyn Fn(usize, usize) -> f64,
    i: usize,
    j: usize,
    plane: &Plane,
    focal_px: f64,
) -> [f64; 6] {
    let m = |p: isize, q: isize| at(moments, p, q);
    let (ii, jj) = (i as isize, j as isize);
    let (fi, fj, k, f) = (i as f64, j as f64, (i + j + 3) as f64, focal_px);
    let [a, b, c] = plane.pixel(f);
    let mij = m(ii, jj);
    [
        -f * (fi * (a * mij + b * m(ii - 1, jj + 1) + c * m(ii - 1, jj)) + a * mij),
        -f * (fj * (a * m(ii + 1, jj - 1) + b * mij + c * m(ii, jj - 1)) + b * mij),
        k * (a * m(ii + 1, jj) + b * m(ii, jj + 1) + c * mij) - c * mij,
        k * m(ii, jj + 1) / f + fj * f * m(ii, jj - 1),
        -k * m(ii + 1, jj) / f - fi * f * m(ii - 1, jj),
        fi * m(ii - 1, jj + 1) - fj * m(ii + 1, jj - 1),
    ]
}

/// The area, centre of gravity and normalized centred moments of a region,
/// orientation-corrected (area ≥ 0), in the units of its coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImageMoments {
    /// Area `m00` (≥ 0).
    pub area: f64,
    /// `xg = m10/m00`.
    pub xg: f64,
    /// `yg = m01/m00`.
    pub yg: f64,
    /// `n20 = μ20/m00`.
    pub n20: f64,
    /// `n11 = μ11/m00`.
    pub n11: f64,
    /// `n02 = μ02/m00`.
    pub n02: f64,
}

impl ImageMoments {
    /// The moments of a polygon (math §6.3–6.4).
    ///
    /// # Errors
    /// [`FeatureError::Degenerate`] for a zero area.
    pub fn of_polygon(polygon: &Polygon) -> Result<Self, FeatureError> {
        let m00 = polygon.area();
        if m00 == 0.0 || !m00.is_finite() {
            return Err(FeatureError::Degenerate {
                what: "image moments of a polygon",
                reason: "the polygon has zero area",
            });
        }
        let (xg, yg) = (polygon.moment(1, 0) / m00, polygon.moment(0, 1) / m00);
        let mu20 = polygon.moment(2, 0) - m00 * xg * xg;
        let mu11 = polygon.moment(1, 1) - m00 * xg * yg;
        let mu02 = polygon.moment(0, 2) - m00 * yg * yg;
        Ok(ImageMoments {
            area: m00.abs(),
            xg,
            yg,
            n20: mu20 / m00,
            n11: mu11 / m00,
            n02: mu02 / m00,
        })
    }

    /// `[area, xg, yg, n20, n11, n02]`.
    pub fn to_array(&self) -> [f64; 6] {
        [self.area, self.xg, self.yg, self.n20, self.n11, self.n02]
    }

    /// The same moments in coordinates scaled by `s` (`s = f`: normalized to pixels): area
    /// and `n_ij` × s², centre × s.
    pub fn rescaled(&self, s: f64) -> Self {
        let s2 = s * s;
        ImageMoments {
            area: s2 * self.area,
            xg: s * self.xg,
            yg: s * self.yg,
            n20: s2 * self.n20,
            n11: s2 * self.n11,
            n02: s2 * self.n02,
        }
    }

    /// The 6 × 6 interaction matrix of `(area, xg, yg, n20, n11, n02)` of a polygon on
    /// `plane`, in **normalized** coordinates: the chain rule applied to the rows
    /// [`moment_interaction`] of `m_ij`, `i + j ≤ 2` (so valid for any planar region, no
    /// symmetry assumed): `L_xg = (L_m10 − xg L_m00)/m00`,
    /// `L_μ20 = L_m20 − 2 xg L_m10 + xg² L_m00`,
    /// `L_μ11 = L_m11 − yg L_m10 − xg L_m01 + xg yg L_m00`, `L_n = (L_μ − n L_m00)/m00`.
    ///
    /// # Errors
    /// As [`of_polygon`](ImageMoments::of_polygon).
    pub fn interaction(polygon: &Polygon, plane: &Plane) -> Result<[[f64; 6]; 6], FeatureError> {
        let moments = ImageMoments::of_polygon(polygon)?;
        let sign = polygon.area().signum();
        let m = |i: usize, j: usize| sign * polygon.moment(i, j);
        let row = |i, j| moment_interaction(&m, i, j, plane);
        let (l00, l10, l01) = (row(0, 0), row(1, 0), row(0, 1));
        let (l20, l11, l02) = (row(2, 0), row(1, 1), row(0, 2));
        let ImageMoments {
            area,
            xg,
            yg,
            n20,
            n11,
            n02,
        } = moments;
        let mut out = [[0.0; 6]; 6];
        for c in 0..6 {
            let mu20 = l20[c] - 2.0 * xg * l10[c] + xg * xg * l00[c];
            let mu11 = l11[c] - yg * l10[c] - xg * l01[c] + xg * yg * l00[c];
            let mu02 = l02[c] - 2.0 * yg * l01[c] + yg * yg * l00[c];
            out[0][c] = l00[c];
            out[1][c] = (l10[c] - xg * l00[c]) / area;
            out[2][c] = (l01[c] - yg * l00[c]) / area;
            out[3][c] = (mu20 - n20 * l00[c]) / area;
            out[4][c] = (mu11 - n11 * l00[c]) / area;
            out[5][c] = (mu02 - n02 * l00[c]) / area;
        }
        Ok(out)
    }
}

/// The closed-form interaction row of the area `m00` of any planar region on `plane`
/// (normalized, math §6.4): `L_m00 = m00 [−a, −b, 3ζ_g − c, 3 yg, −3 xg, 0]`,
/// `ζ_g = a xg + b yg + c`.
pub fn area_interaction(area: f64, xg: f64, yg: f64, plane: &Plane) -> [f64; 6] {
    let Plane { a, b, c } = *plane;
    let zeta = a * xg + b * yg + c;
    [
        -a * area,
        -b * area,
        (3.0 * zeta - c) * area,
        3.0 * yg * area,
        -3.0 * xg * area,
        0.0,
    ]
}

/// The closed-form interaction rows of the centre of gravity `(xg, yg)` of any planar region
/// on `plane` (normalized, math §6.4), `ζ_g = a xg + b yg + c`:
/// `L_xg = [−ζ_g, 0, xg ζ_g + 4(a n20 + b n11), xg yg + 4 n11, −(1 + xg² + 4 n20), yg]`,
/// `L_yg = [0, −ζ_g, yg ζ_g + 4(a n11 + b n02), 1 + yg² + 4 n02, −xg yg − 4 n11, −xg]`.
pub fn centroid_interaction(moments: &ImageMoments, plane: &Plane) -> [[f64; 6]; 2] {
    let m = moments;
    centre_rows([m.xg, m.yg], [m.n20, m.n11, m.n02], plane)
}

/// `L_xg`, `L_yg` of math §6.4 from the centre `[xg, yg]` and the normalized centred
/// moments `[n20, n11, n02]`: shared by [`centroid_interaction`] and the ellipse's centre
/// rows (they hold for any planar region).
pub(crate) fn centre_rows(centre: [f64; 2], n: [f64; 3], plane: &Plane) -> [[f64; 6]; 2] {
    let ([xg, yg], [n20, n11, n02]) = (centre, n);
    let Plane { a, b, c } = *plane;
    let z = a * xg + b * yg + c;
    [
        [
            -z,
            0.0,
            xg * z + 4.0 * (a * n20 + b * n11),
            xg * yg + 4.0 * n11,
            -(1.0 + xg * xg + 4.0 * n20),
            yg,
        ],
        [
            0.0,
            -z,
            yg * z + 4.0 * (a * n11 + b * n02),
            1.0 + yg * yg + 4.0 * n02,
            -xg * yg - 4.0 * n11,
            -xg,
        ],
    ]
}

/// The paper's Algorithm 2: a planar region reconstructed from `l` contour points with
/// depth. The state is that of [`Points`] (`X_i, Y_i, z_i`, the polygon's vertices in order);
/// it is integrated as points, and the moment features `(area, Xg, Yg, N20, N11, N02)`
/// (pixels: px², px, px²) are computed from the reconstructed points
/// ([`moments`](PolygonMoments::moments)), with their interaction matrix for a controller
/// ([`moments_interaction`](PolygonMoments::moments_interaction)) from the plane identified
/// from the same points.
///
/// The moments are those of the polygon of the points: for a curved contour they
/// underestimate the region (math §6.3 caveat).
#[derive(Debug, Clone, PartialEq)]
pub struct PolygonMoments {
    focal_px: f64,
    points: Points,
    fit: PlaneFit,
}

impl PolygonMoments {
    /// A polygon of `count` contour points seen by `camera`; `fit` identifies its plane.
    pub fn new(camera: Camera, count: usize, fit: PlaneFit) -> Self {
        PolygonMoments {
            focal_px: camera.focal_px(),
            points: Points::new(camera, count),
            fit,
        }
    }

    /// The contour points as a [`Points`] feature.
    pub fn points(&self) -> &Points {
        &self.points
    }

    /// The moment features of a state, in pixels (px², px, px²).
    ///
    /// # Errors
    /// A wrong state length or a polygon of zero area.
    pub fn moments(&self, state: &[f64]) -> Result<ImageMoments, FeatureError> {
        CoreError::check_len("state", self.points.dim(), state)?;
        let polygon = Polygon::from_points_state(state, self.focal_px)?;
        Ok(ImageMoments::of_polygon(&polygon)?.rescaled(self.focal_px))
    }

    /// The 6 × 6 interaction matrix of the pixel moment features
    /// `(area, Xg, Yg, N20, N11, N02)` at `state`, the plane fitted from the state's points.
    ///
    /// # Errors
    /// A wrong length, a zero area, or a refused plane fit.
    pub fn moments_interaction(&self, state: &[f64]) -> Result<[[f64; 6]; 6], FeatureError> {
        CoreError::check_len("state", self.points.dim(), state)?;
        let plane = self.fit.plane_of_state(self.focal_px, state)?;
        let polygon = Polygon::from_points_state(state, self.focal_px)?;
        let mut rows = ImageMoments::interaction(&polygon, &plane)?;
        let f = self.focal_px;
        for (row, s) in rows.iter_mut().zip([f * f, f, f, f * f, f * f, f * f]) {
            row.iter_mut().for_each(|v| *v *= s);
        }
        Ok(rows)
    }
}

impl Feature for PolygonMoments {
    fn part_noun(&self) -> PartNoun {
        PartNoun::new("polygon", "polygons")
    }

    /// None: the measured components are the polygon's moments, not image positions.
    fn image_points(&self, _state: &[f64], _visit: &mut dyn FnMut(usize, f64, f64)) {}

    fn name(&self) -> String {
        format!("polygon-moments({})", self.points.count())
    }

    fn dim(&self) -> usize {
        self.points.dim()
    }

    fn component_kind(&self, index: usize) -> ComponentKind {
        self.points.component_kind(index)
    }

    fn component_name(&self, index: usize) -> String {
        self.points.component_name(index)
    }

    fn check_state(&self, state: &[f64]) -> Result<(), CoreError> {
        self.points.check_state(state)?;
        self.moments(state)?;
        Ok(())
    }

    fn rate(&self, state: &[f64], twist: &Twist, out: &mut [f64]) -> Result<(), CoreError> {
        self.points.rate(state, twist, out)
    }

    fn interaction(&self, state: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
        self.points.interaction(state, out)
    }

    fn jacobian_layout(&self) -> BlockLayout<'_> {
        self.points.jacobian_layout()
    }

    fn rate_jacobian_scratch(&self) -> usize {
        self.points.rate_jacobian_scratch()
    }

    fn rate_jacobian(
        &self,
        state: &[f64],
        twist: &Twist,
        out: &mut [f64],
        scratch: &mut [f64],
    ) -> Result<(), CoreError> {
        self.points.rate_jacobian(state, twist, out, scratch)
    }

    fn rigid(&self) -> Option<&dyn RigidFeature> {
        Some(self)
    }
}

impl RigidFeature for PolygonMoments {
    fn displace(&self, state: &mut [f64], motion: &Isometry3<f64>) -> Result<(), CoreError> {
        self.points.displace(state, motion)
    }
}
