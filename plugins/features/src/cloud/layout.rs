//! The struct-of-arrays block layout of a point cloud's state (blocks of [`LANES`] points,
//! interleaved by component), and the branch-free checks on it.

#[cfg(doc)]
use crate::PointCloud;
use crate::point::image_of_point;
use crate::points::PointSight;
use std::sync::Arc;
use vislink_core::{BlockLayout, Camera, ComponentKind, CoreError, ImageView, Scalar};

/// Points per block of a [`PointCloud`]'s (and an
/// [`InverseDepthCloud`](crate::InverseDepthCloud)'s) state, in both precisions. One
/// component of a block is one AVX-512 register or two AVX2 registers of `f64`, and one
/// AVX2 register of `f32`: 16 lanes would fill AVX-512 registers with `f32` too, but the
/// lane count is the state's layout (the component order of every state, rate and
/// Jacobian block), so it stays 8 for both precisions, and an `f32` cloud's state is its
/// `f64` twin's, rounded.
pub const LANES: usize = 8;

/// The block layout shared by [`PointCloud`] and
/// [`InverseDepthCloud`](crate::InverseDepthCloud): the number of points, the camera's focal
/// length and image bounds, and the rate Jacobian's block sizes. Block `b` holds points
/// `8b .. 8b + k` (`k = 8`, or fewer in the last block) as `(X.., Y.., w..)`, `w` the
/// depth or the inverse depth. Generic over the scalar `T` of the states.
#[derive(Debug, Clone)]
pub(crate) struct CloudLayout<T: Scalar = f64> {
    /// The camera's focal length, the number of points and where the image is.
    sight: PointSight<T>,
    /// Jacobian block sizes: `3 · (points in the block)`.
    blocks: Vec<usize>,
}

/// Equal parameters, and the same [`ImageView`] object (or none).
impl<T: Scalar> PartialEq for CloudLayout<T> {
    fn eq(&self, other: &Self) -> bool {
        self.sight == other.sight
    }
}

impl<T: Scalar> CloudLayout<T> {
    /// The layout of `count` points seen by `camera`. Allocates the block sizes once.
    pub(crate) fn new(camera: Camera<T>, count: usize) -> Self {
        let mut blocks = vec![3 * LANES; count / LANES];
        if !count.is_multiple_of(LANES) {
            blocks.push(3 * (count % LANES));
        }
        CloudLayout {
            sight: PointSight::new(camera, count),
            blocks,
        }
    }

    /// The layout with `view` deciding which points are in view instead of the camera's
    /// image rectangle.
    pub(crate) fn with_view(self, view: Arc<dyn ImageView<T>>) -> Self {
        CloudLayout {
            sight: self.sight.with_view(view),
            ..self
        }
    }

    /// Whether a [`ImageView`] decides the view (the checks then visit every point).
    pub(crate) fn has_view(&self) -> bool {
        self.sight.view.is_some()
    }

    /// Writes the layout's fields as a `PointCloud`'s `Debug` shows them, with `pool`
    /// (feature `parallel`) after them.
    pub(crate) fn fmt_as_cloud(
        &self,
        pool: Option<&super::pool::Pool>,
        f: &mut std::fmt::Formatter<'_>,
    ) -> std::fmt::Result {
        #[cfg(not(feature = "parallel"))]
        let _ = pool;
        let mut s = f.debug_struct("PointCloud");
        s.field("focal_px", &self.sight.focal_px)
            .field("inverse_focal", &self.sight.inverse_focal)
            .field("count", &self.sight.count)
            .field("bounds", &self.sight.bounds)
            .field("view", &self.sight.view)
            .field("blocks", &self.blocks);
        #[cfg(feature = "parallel")]
        s.field("pool", &pool);
        s.finish()
    }

    /// Number of points.
    pub(crate) fn count(&self) -> usize {
        self.sight.count
    }

    /// Focal length `f`, pixels.
    pub(crate) fn focal_px(&self) -> T {
        self.sight.focal_px
    }

    /// `1/f`, computed once.
    pub(crate) fn inverse_focal(&self) -> T {
        self.sight.inverse_focal
    }

    /// `(u0, v0, width, height)` when the camera has an image size.
    pub(crate) fn bounds(&self) -> Option<[T; 4]> {
        self.sight.bounds
    }

    /// The state's length, `3 · count`.
    pub(crate) fn dim(&self) -> usize {
        3 * self.sight.count
    }

    /// Writes the state of camera-frame `points` in this layout: `X = f x / z`,
    /// `Y = f y / z` and `depth(z)` as the third component (`z` itself, or `1/z`).
    ///
    /// # Errors
    /// A point count other than the layout's, a state of the wrong length, a depth that is
    /// not positive (named by its point).
    pub(crate) fn observe(
        &self,
        points: &[nalgebra::Point3<T>],
        state: &mut [T],
        depth: impl Fn(T) -> T,
    ) -> Result<(), CoreError> {
        if points.len() != self.count() {
            return Err(CoreError::DimensionMismatch {
                what: "camera-frame points",
                expected: self.count(),
                got: points.len(),
            });
        }
        CoreError::check_len("state", self.dim(), state)?;
        let f = self.focal_px();
        for (i, p) in points.iter().enumerate() {
            if p.z.is_nan() || p.z <= T::zero() {
                return Err(CoreError::NonPositiveDepth {
                    index: i,
                    depth: p.z.as_f64(),
                });
            }
            let [x, y, z] = image_of_point(f, p);
            state[self.index(i, 0)] = x;
            state[self.index(i, 1)] = y;
            state[self.index(i, 2)] = depth(z);
        }
        Ok(())
    }

    /// Writes the interaction matrix of a state in this layout (`6 × dim`, row-major), the
    /// lengths checked, then the state by `check`: each point's three rows `rows(X, Y, w)`
    /// (`w` its depth or inverse depth) at the rows of its three components.
    pub(crate) fn place_interaction(
        &self,
        state: &[T],
        out: &mut [T],
        check: impl FnOnce(&[T]) -> Result<(), CoreError>,
        rows: impl Fn(T, T, T) -> [[T; 6]; 3],
    ) -> Result<(), CoreError> {
        CoreError::check_len("state", self.dim(), state)?;
        CoreError::check_len("interaction output", 6 * self.dim(), out)?;
        check(state)?;
        for i in 0..self.count() {
            let index = [self.index(i, 0), self.index(i, 1), self.index(i, 2)];
            let point_rows = rows(state[index[0]], state[index[1]], state[index[2]]);
            for (k, row) in index.into_iter().zip(point_rows) {
                out[6 * k..6 * k + 6].copy_from_slice(&row);
            }
        }
        Ok(())
    }

    /// Writes the rate Jacobian of a state in this layout (the storage of
    /// [`jacobian_layout`](CloudLayout::jacobian_layout)), the lengths checked, then the
    /// state by `check`: each point's analytic `3 × 3` derivatives `entries(X, Y, w)` placed
    /// in its block of points' dense block ([`place_point_blocks`]).
    pub(crate) fn place_rate_jacobian(
        &self,
        state: &[T],
        out: &mut [T],
        check: impl FnOnce(&[T]) -> Result<(), CoreError>,
        entries: impl Fn(T, T, T) -> [T; 9],
    ) -> Result<(), CoreError> {
        CoreError::check_len("state", self.dim(), state)?;
        check_block_storage(self.jacobian_layout().storage_len(self.dim()), out)?;
        check(state)?;
        place_point_blocks(state, out, entries);
        Ok(())
    }

    /// The state index of component `axis` (0 = `X`, 1 = `Y`, 2 = `z`) of point `point`.
    pub(crate) fn index(&self, point: usize, axis: usize) -> usize {
        let (block, lane) = (point / LANES, point % LANES);
        let k = self.block_points(block);
        3 * LANES * block + axis * k + lane
    }

    /// The point and axis of state component `index` (the inverse of
    /// [`index`](CloudLayout::index)).
    pub(crate) fn point_of(&self, index: usize) -> (usize, usize) {
        let block = index / (3 * LANES);
        let k = self.block_points(block).max(1);
        let within = index - 3 * LANES * block;
        (LANES * block + within % k, within / k)
    }

    fn block_points(&self, block: usize) -> usize {
        (self.sight.count - (LANES * block).min(self.sight.count)).min(LANES)
    }

    /// Reorders a state in [`Points`](crate::Points)' layout `(X_1, Y_1, z_1, ...)` into this
    /// layout.
    ///
    /// # Errors
    /// Wrong lengths.
    pub(crate) fn interleaved_into_blocks(
        &self,
        interleaved: &[T],
        out: &mut [T],
    ) -> Result<(), CoreError> {
        CoreError::check_len("interleaved state", 3 * self.sight.count, interleaved)?;
        CoreError::check_len("point-cloud state", 3 * self.sight.count, out)?;
        for (i, p) in interleaved.chunks_exact(3).enumerate() {
            for (axis, &v) in p.iter().enumerate() {
                out[self.index(i, axis)] = v;
            }
        }
        Ok(())
    }

    /// Reorders a state in this layout into [`Points`](crate::Points)' layout.
    ///
    /// # Errors
    /// Wrong lengths.
    pub(crate) fn blocks_into_interleaved(
        &self,
        state: &[T],
        out: &mut [T],
    ) -> Result<(), CoreError> {
        CoreError::check_len("point-cloud state", 3 * self.sight.count, state)?;
        CoreError::check_len("interleaved state", 3 * self.sight.count, out)?;
        for (i, p) in out.chunks_exact_mut(3).enumerate() {
            for (axis, v) in p.iter_mut().enumerate() {
                *v = state[self.index(i, axis)];
            }
        }
        Ok(())
    }

    /// The first point whose depth is not strictly positive (or NaN), as a typed error.
    pub(crate) fn check_depths(&self, state: &[T]) -> Result<(), CoreError> {
        match state
            .chunks(3 * LANES)
            .position(|block| !depths_positive(block))
        {
            None => Ok(()),
            Some(b) => Err(depth_error(b, &state[3 * LANES * b..])),
        }
    }

    /// `X`, `Y` measured, the third component of a point hidden.
    pub(crate) fn component_kind(&self, index: usize) -> ComponentKind {
        if self.point_of(index).1 == 2 {
            ComponentKind::Hidden
        } else {
            ComponentKind::Measured
        }
    }

    /// One dense `3k × 3k` block per block of points.
    pub(crate) fn jacobian_layout(&self) -> BlockLayout<'_> {
        BlockLayout::Blocks(&self.blocks)
    }

    /// Length, finiteness and positive third components, in one branch-free pass (the
    /// offender is searched only on failure).
    pub(crate) fn check_state(&self, state: &[T]) -> Result<(), CoreError> {
        CoreError::check_len("state", self.dim(), state)?;
        let valid = state.chunks(3 * LANES).fold(true, |ok, block| {
            let finite = block.iter().fold(true, |ok, v| ok & v.is_finite());
            ok & finite & depths_positive(block)
        });
        if valid {
            return Ok(());
        }
        CoreError::check_finite("state", state)?;
        self.check_depths(state)
    }

    /// The `X` (or `Y`) component of the first point (in point order) outside the image, if
    /// the camera has an image size.
    pub(crate) fn out_of_view(&self, state: &[T]) -> Option<usize> {
        if state.len() != self.dim() {
            return None;
        }
        if let Some(view) = &self.sight.view {
            return (0..self.sight.count).find_map(|i| {
                let (ix, iy) = (self.index(i, 0), self.index(i, 1));
                view.leaves(state[ix], state[iy])
                    .map(|axis| if axis == 0 { ix } else { iy })
            });
        }
        let bounds = self.sight.bounds?;
        let first = state
            .chunks(3 * LANES)
            .position(|block| !block_in_view(block, bounds))?;
        self.first_out_of_view_from(state, first)
    }

    /// One pass over the blocks for both checks (each block's finiteness, depths and
    /// bounds while it is in cache); only a state failing one of them is looked at again,
    /// by [`check_state`](CloudLayout::check_state) and [`out_of_view`](CloudLayout::out_of_view).
    pub(crate) fn check_state_in_view(&self, state: &[T]) -> Result<Option<usize>, CoreError> {
        let Some(bounds) = self.sight.bounds else {
            self.check_state(state)?;
            return Ok(self.out_of_view(state));
        };
        CoreError::check_len("state", self.dim(), state)?;
        // The first block with a point out of view is kept, so that finding the point
        // looks at that block only.
        let (valid, first_out) = state.chunks(3 * LANES).enumerate().fold(
            (true, usize::MAX),
            |(ok, first_out), (b, block)| {
                let (valid, in_view) = match <&[T; 3 * LANES]>::try_from(block) {
                    Ok(full) => full_block_checks(full, bounds),
                    Err(_) => (
                        block.iter().fold(true, |ok, v| ok & v.is_finite())
                            & depths_positive(block),
                        block_in_view(block, bounds),
                    ),
                };
                (
                    ok & valid,
                    if in_view { first_out } else { first_out.min(b) },
                )
            },
        );
        if !valid {
            self.check_state(state)?;
        }
        Ok(match first_out {
            usize::MAX => None,
            block => self.first_out_of_view_from(state, block),
        })
    }

    /// The first component out of view, looking from block `block` on (every block before
    /// it known to be in view); `state` of the cloud's length, the camera with bounds.
    pub(crate) fn first_out_of_view_from(&self, state: &[T], block: usize) -> Option<usize> {
        let [u0, v0, w, h] = self.sight.bounds?;
        (LANES * block..self.sight.count).find_map(|i| {
            let (ix, iy) = (self.index(i, 0), self.index(i, 1));
            if !(T::zero()..w).contains(&(state[ix] + u0)) {
                Some(ix)
            } else if !(T::zero()..h).contains(&(state[iy] + v0)) {
                Some(iy)
            } else {
                None
            }
        })
    }
}

/// Whether every depth of one block (`3k` numbers, `z` last) is strictly positive: a
/// branch-free reduction, false on NaN.
#[inline(always)]
pub(crate) fn depths_positive<T: Scalar>(block: &[T]) -> bool {
    let k = block.len() / 3;
    block[2 * k..]
        .iter()
        .fold(true, |ok, &z| ok & (z > T::zero()))
}

/// Whether every depth (third component) of a full block is strictly positive, false on
/// NaN: each lane's depth if positive, else zero (a packed comparison and `and`), then
/// their minimum (packed minima) compared with zero once.
#[inline(always)]
pub(crate) fn depths_positive_full<T: Scalar>(s: &[T; 3 * LANES]) -> bool {
    let smallest = s[2 * LANES..].iter().fold(T::one(), |m, &w| {
        let w = if w > T::zero() { w } else { T::zero() };
        if w < m { w } else { m }
    });
    smallest > T::zero()
}

/// The error for the first bad depth of block `b` (which has one), named by point and
/// state index.
#[cold]
pub(crate) fn depth_error<T: Scalar>(b: usize, rest: &[T]) -> CoreError {
    let block = &rest[..rest.len().min(3 * LANES)];
    let k = block.len() / 3;
    let lane = block[2 * k..]
        .iter()
        .position(|z| *z <= T::zero() || z.is_nan())
        .unwrap_or(0);
    let depth = block[2 * k + lane];
    if depth.is_nan() {
        CoreError::NonFinite {
            what: "state",
            index: 3 * LANES * b + 2 * k + lane,
            value: depth.as_f64(),
        }
    } else {
        CoreError::NonPositiveDepth {
            index: LANES * b + lane,
            depth: depth.as_f64(),
        }
    }
}

/// Whether every `X, Y` of one block lies in `[0, w) × [0, h)` after adding `(u0, v0)`.
#[inline(always)]
pub(crate) fn block_in_view<T: Scalar>(block: &[T], [u0, v0, w, h]: [T; 4]) -> bool {
    let k = block.len() / 3;
    let (x, y) = (&block[..k], &block[k..2 * k]);
    x.iter().zip(y).fold(true, |ok, (&x, &y)| {
        let (u, v) = (x + u0, y + v0);
        ok & (u >= T::zero()) & (u < w) & (v >= T::zero()) & (v < h)
    })
}

/// The checks of [`FeatureKernels::check_state_in_view`](vislink_core::FeatureKernels::check_state_in_view) on a full block, lane by lane with no
/// branch (packed comparisons): whether every number is finite and every depth strictly
/// positive, and whether every point is in view ([`block_in_view`]'s comparisons).
#[inline(always)]
pub(crate) fn full_block_checks<T: Scalar>(
    b: &[T; 3 * LANES],
    [u0, v0, w, h]: [T; 4],
) -> (bool, bool) {
    let (mut valid, mut in_view) = ([true; LANES], [true; LANES]);
    for j in 0..LANES {
        let (x, y, z) = (b[j], b[LANES + j], b[2 * LANES + j]);
        valid[j] = x.is_finite() & y.is_finite() & z.is_finite() & (z > T::zero());
        let (u, v) = (x + u0, y + v0);
        in_view[j] = (u >= T::zero()) & (u < w) & (v >= T::zero()) & (v < h);
    }
    (
        valid.iter().fold(true, |a, &b| a & b),
        in_view.iter().fold(true, |a, &b| a & b),
    )
}

/// Checks a [`FeatureKernels::rate_range`](vislink_core::FeatureKernels::rate_range) call on a batch layout of `dim` numbers: the range
/// `offset .. offset + state.len()` is whole blocks inside the state (the last block may be
/// short at the state's end) and `out` has its length. Returns the range's first block.
pub(crate) fn check_block_range<T: Scalar>(
    dim: usize,
    offset: usize,
    state: &[T],
    out: &[T],
) -> Result<usize, CoreError> {
    let end = offset.saturating_add(state.len());
    let aligned =
        offset.is_multiple_of(3 * LANES) && (state.len().is_multiple_of(3 * LANES) || end == dim);
    if !aligned || end > dim {
        return Err(CoreError::DimensionMismatch {
            what: "rate range (whole blocks of 8 points inside the state)",
            expected: dim,
            got: end,
        });
    }
    CoreError::check_len("rate range output", state.len(), out)?;
    Ok(offset / (3 * LANES))
}

/// Checks that a rate Jacobian's output holds the `needed` numbers of its block storage.
fn check_block_storage<T: Scalar>(needed: usize, out: &[T]) -> Result<(), CoreError> {
    if out.len() < needed {
        return Err(CoreError::DimensionMismatch {
            what: "rate Jacobian output",
            expected: needed,
            got: out.len(),
        });
    }
    Ok(())
}

/// Writes a batch layout's rate Jacobian: for each block of `k` points, its dense
/// `3k × 3k` block (row-major, zero between different points), with point `lane`'s `3 × 3`
/// derivatives `entries(c0, c1, c2)` (row-major, from its three components) placed at its
/// interleaved rows and columns `c k + lane`.
fn place_point_blocks<T: Scalar>(state: &[T], out: &mut [T], entries: impl Fn(T, T, T) -> [T; 9]) {
    let mut start = 0;
    for s in state.chunks(3 * LANES) {
        let k = s.len() / 3;
        let n = 3 * k;
        let m = &mut out[start..start + n * n];
        m.fill(T::zero());
        for lane in 0..k {
            let e = entries(s[lane], s[k + lane], s[2 * k + lane]);
            for row in 0..3 {
                for col in 0..3 {
                    m[(row * k + lane) * n + col * k + lane] = e[3 * row + col];
                }
            }
        }
        start += n * n;
    }
}
