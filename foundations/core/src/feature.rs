//! The `Feature` trait: one visual primitive and the state that makes it integrable.

#[allow(unused_imports)]
use crate::prelude::*;

use crate::capability::{ObservableFeature, RigidFeature};
use crate::kernels::FeatureKernels;
use crate::{CoreError, Scalar, Twist};

/// Whether a state component is measured in the image or hidden (integrated only).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ComponentKind {
    /// Measured by the camera while the image is available (e.g. a point's `X`, `Y`).
    /// The [`Estimator`](crate::Estimator) re-anchors these on every image.
    Measured,
    /// Not measured in the image (e.g. a point's depth `z`): always integrated, unless a
    /// depth sensor or pose estimate re-anchors it explicitly.
    Hidden,
}

/// How the Jacobian `∂ψ_dot/∂ψ` of a feature's rate is laid out: block-diagonal, with the
/// blocks stored one after the other, each row-major.
///
/// A point's `(X, Y, z)` rate depends only on that point's state, so a set of `n` points is
/// `Uniform(3)`: `n` blocks of 3×3, `9 n` numbers (math §1.3).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BlockLayout<'a> {
    /// Blocks of equal size `b` (which divides the state dimension). `Uniform(dim)` is one
    /// dense `dim × dim` matrix.
    Uniform(usize),
    /// Blocks of the listed sizes (they add up to the state dimension).
    Blocks(&'a [usize]),
}

impl BlockLayout<'_> {
    /// Number of stored Jacobian entries for a state of dimension `dim`.
    pub fn storage_len(&self, dim: usize) -> usize {
        match self {
            BlockLayout::Uniform(0) => 0,
            BlockLayout::Uniform(b) => dim / b * b * b,
            BlockLayout::Blocks(sizes) => sizes.iter().map(|b| b * b).sum(),
        }
    }

    /// Calls `f(offset, size)` for every block, `offset` being its first state index.
    pub fn for_each_block(&self, dim: usize, mut f: impl FnMut(usize, usize)) {
        match self {
            BlockLayout::Uniform(0) => {}
            BlockLayout::Uniform(b) => (0..dim / b).for_each(|i| f(i * b, *b)),
            BlockLayout::Blocks(sizes) => {
                let mut offset = 0;
                for &b in sizes.iter() {
                    f(offset, b);
                    offset += b;
                }
            }
        }
    }

    /// Checks that the layout covers exactly `dim` state components.
    pub fn check(&self, dim: usize) -> Result<(), CoreError> {
        let covered = match self {
            BlockLayout::Uniform(0) => 0,
            BlockLayout::Uniform(b) if dim.is_multiple_of(*b) => dim,
            BlockLayout::Uniform(_) => usize::MAX,
            BlockLayout::Blocks(sizes) => sizes.iter().sum(),
        };
        if covered == dim {
            Ok(())
        } else {
            Err(CoreError::DimensionMismatch {
                what: "Jacobian block layout",
                expected: dim,
                got: covered,
            })
        }
    }
}

/// One visual primitive: a point with its depth, a set of points, an ellipse with the points
/// that carry its plane, ... — anything whose image motion is `ψ_dot = L(ψ) v_c`.
///
/// The trait is object-safe: a user keeps a `Vec<Box<dyn Feature>>` (see
/// [`FeatureSet`](crate::FeatureSet)), and every method writes into caller-owned buffers, so
/// the per-control-period path allocates nothing.
///
/// Conventions (math §0): camera frame x right, y down, z forward; pixel coordinates
/// relative to the principal point; twist `(V, Ω)` in the camera frame; columns of `L` in
/// the order `Vx, Vy, Vz, Ωx, Ωy, Ωz`.
///
/// # Example: a feature of your own
///
/// The inverse depth `w = 1/z` of a point on the optical axis: `z_dot = −Vz` gives
/// `w_dot = w² Vz`.
///
/// ```
/// use vislink_core::{ComponentKind, CoreError, Feature, Twist};
///
/// struct InverseDepth;
///
/// impl Feature for InverseDepth {
///     fn name(&self) -> String { "inverse-depth".into() }
///     fn dim(&self) -> usize { 1 }
///     fn component_kind(&self, _: usize) -> ComponentKind { ComponentKind::Hidden }
///     fn component_name(&self, _: usize) -> String { "w".into() }
///     fn check_state(&self, state: &[f64]) -> Result<(), CoreError> {
///         CoreError::check_len("state", 1, state)?;
///         CoreError::check_finite("state", state)
///     }
///     // `rate` comes from `interaction` (override it with a fused one on a hot path).
///     fn interaction(&self, state: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
///         out.copy_from_slice(&[0.0, 0.0, state[0] * state[0], 0.0, 0.0, 0.0]);
///         Ok(())
///     }
/// }
///
/// let feature: Box<dyn Feature> = Box::new(InverseDepth);
/// let mut rate = [0.0];
/// feature.rate(&[0.5], &Twist::from_array([0.0, 0.0, 2.0, 0.0, 0.0, 0.0]), &mut rate)?;
/// assert_eq!(rate[0], 0.5);
/// // The default `rate_jacobian` differentiates `rate` numerically: d(w² Vz)/dw = 2 w Vz.
/// let mut jac = [0.0];
/// let mut scratch = vec![0.0; feature.rate_jacobian_scratch()];
/// let twist = Twist::from_array([0.0, 0.0, 2.0, 0.0, 0.0, 0.0]);
/// feature.rate_jacobian(&[0.5], &twist, &mut jac, &mut scratch)?;
/// assert!((jac[0] - 2.0).abs() < 1e-8);
/// # Ok::<(), CoreError>(())
/// ```
pub trait Feature<T: Scalar = f64>: Send + Sync {
    /// A short human-readable name, for messages and tables (e.g. `"points(10)"`).
    fn name(&self) -> String;

    /// Dimension of the state `ψ` (features plus whatever makes them integrable).
    fn dim(&self) -> usize;

    /// Whether state component `index` is measured in the image or hidden.
    fn component_kind(&self, index: usize) -> ComponentKind;

    /// The name of state component `index` (e.g. `"X3"`, `"z3"`), as used in CSV headers.
    fn component_name(&self, index: usize) -> String;

    /// Checks that `state` is a valid state of this feature (length, finiteness, depths
    /// positive, ...), naming the first offending component.
    fn check_state(&self, state: &[T]) -> Result<(), CoreError>;

    /// Writes `ψ_dot = L(ψ) v_c` into `out` (length [`dim`](Feature::dim)). Returns an error
    /// if `state` is outside the feature's domain (e.g. `z ≤ 0`).
    ///
    /// Default: [`rate_from_interaction`], the interaction matrix times the twist (on the
    /// stack for `dim <=` [`RATE_STACK_DIM`], else in a buffer allocated per call). A feature
    /// on the per-control-period path overrides it with a fused rate that never forms `L`
    /// (every built-in feature does, and its tests check it equal to the default).
    fn rate(&self, state: &[T], twist: &Twist<T>, out: &mut [T]) -> Result<(), CoreError> {
        rate_from_interaction(self, state, twist, out)
    }

    /// Writes the interaction matrix `L(ψ)` (`dim × 6`, row-major, columns
    /// `Vx, Vy, Vz, Ωx, Ωy, Ωz`) into `out`, for controllers and checks.
    fn interaction(&self, state: &[T], out: &mut [T]) -> Result<(), CoreError>;

    /// The block-diagonal layout of [`rate_jacobian`](Feature::rate_jacobian). Default: one
    /// dense block.
    fn jacobian_layout(&self) -> BlockLayout<'_> {
        BlockLayout::Uniform(self.dim())
    }

    /// Scratch length that [`rate_jacobian`](Feature::rate_jacobian) needs. Default: `3 dim`
    /// (what the finite-difference default uses).
    fn rate_jacobian_scratch(&self) -> usize {
        3 * self.dim()
    }

    /// Writes `∂ψ_dot/∂ψ` at `(state, twist)` into `out`, in the blocks of
    /// [`jacobian_layout`](Feature::jacobian_layout), for implicit schemes.
    ///
    /// Default: central finite differences of [`rate`](Feature::rate)
    /// ([`finite_difference_jacobian`]). Features that know it analytically override it.
    fn rate_jacobian(
        &self,
        state: &[T],
        twist: &Twist<T>,
        out: &mut [T],
        scratch: &mut [T],
    ) -> Result<(), CoreError> {
        finite_difference_jacobian(self, state, twist, out, scratch)
    }

    /// The first component whose feature the camera could not see in `state` (e.g. a
    /// point projecting outside the image bounds), if any. The estimator reports it
    /// ([`EstimateStatus::OutOfView`](crate::EstimateStatus)) so that the controller knows the
    /// reconstructed feature left the image. Default: `None` (no image bounds).
    fn out_of_view(&self, state: &[T]) -> Option<usize> {
        let _ = state;
        None
    }

    /// What the feature calls one of its parts, the groups of its state in
    /// [`jacobian_layout`](Feature::jacobian_layout)'s blocks: `("point", "points")`,
    /// `("segment", "segments")`. Messages and summaries speak of the feature with it
    /// (`1 segment`, `point 3 left the image`). Default: `("part", "parts")`.
    fn part_noun(&self) -> PartNoun {
        PartNoun::new("part", "parts")
    }

    /// The feature's image points in `state`, centred pixels: `visit(part, X, Y)` for every
    /// point the camera sees of it, `part` the 0-based block of
    /// [`jacobian_layout`](Feature::jacobian_layout) it belongs to (a point's own `(X, Y)`;
    /// a segment's two ends). The tools test these against the image bounds
    /// ([`first_outside`]).
    ///
    /// Default: the measured components taken two by two as `(X, Y)` (a point layout); a
    /// feature whose measured components are not image positions (a segment's length and
    /// angle) overrides it.
    fn image_points(&self, state: &[T], visit: &mut dyn FnMut(usize, T, T)) {
        let mut part = 0;
        self.jacobian_layout()
            .for_each_block(state.len().min(self.dim()), |offset, size| {
                let mut pending = None;
                for (c, &value) in state.iter().enumerate().skip(offset).take(size) {
                    if self.component_kind(c) != ComponentKind::Measured {
                        continue;
                    }
                    match pending.take() {
                        None => pending = Some(value),
                        Some(x) => visit(part, x, value),
                    }
                }
                part += 1;
            });
    }

    /// The feature's exact rigid move ([`RigidFeature`]), if it offers one: what the
    /// closed-form schemes need, asked once when their estimator is built. A feature that
    /// implements [`RigidFeature`] returns `Some(self)`. Default: `None`.
    fn rigid(&self) -> Option<&dyn RigidFeature<T>> {
        None
    }

    /// The feature's observation from camera-frame points ([`ObservableFeature`]), if it
    /// offers one: what a simulation's truth, its image noise and a feature's convergence
    /// study need, asked once when they are built. A feature that implements
    /// [`ObservableFeature`] returns `Some(self)`. Default: `None`.
    fn observable(&self) -> Option<&dyn ObservableFeature<T>> {
        None
    }

    /// The feature's fused kernels, if it offers any ([`FeatureKernels`]): rates piece by
    /// piece of a separable state, the state's check and its view test in one pass (the
    /// fused rigid moves are [`RigidFeature`]'s). Schemes and the estimator use them through the
    /// functions of [`kernels`](crate::kernels), which fall back to the contract methods
    /// above. A feature that implements [`FeatureKernels`] returns `Some(self)`. Default:
    /// `None`.
    fn kernels(&self) -> Option<&dyn FeatureKernels<T>> {
        None
    }
}

/// The noun of a feature's parts, singular and plural ([`Feature::part_noun`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct PartNoun {
    /// One part: `"point"`.
    pub one: &'static str,
    /// Several: `"points"`.
    pub many: &'static str,
}

impl PartNoun {
    /// The noun `one`, plural `many`.
    pub const fn new(one: &'static str, many: &'static str) -> Self {
        PartNoun { one, many }
    }

    /// `count` parts in words: `"1 segment"`, `"3 points"`.
    pub fn count(&self, count: usize) -> String {
        format!("{count} {}", if count == 1 { self.one } else { self.many })
    }

    /// Part `index` (0-based), for a message: `"point 3"`, 1-based as the component names
    /// (`X3`).
    pub fn nth(&self, index: usize) -> String {
        format!("{} {}", self.one, index + 1)
    }
}

/// The first of the feature's [image points](Feature::image_points) in `state` for which
/// `outside(X, Y)` holds: its part and the point. The tools call it with the image's bounds.
pub fn first_outside<T: Scalar, F: Feature<T> + ?Sized>(
    feature: &F,
    state: &[T],
    outside: impl Fn(T, T) -> bool,
) -> Option<(usize, T, T)> {
    let mut first = None;
    feature.image_points(state, &mut |part, x, y| {
        if first.is_none() && outside(x, y) {
            first = Some((part, x, y));
        }
    });
    first
}

/// The largest state dimension whose interaction matrix [`rate_from_interaction`] forms on
/// the stack (`6 × 16` numbers); a larger one takes a buffer allocated per call.
pub const RATE_STACK_DIM: usize = 16;

/// `ψ_dot = L(ψ) v_c` from the feature's [`interaction`](Feature::interaction) matrix: the
/// default of [`Feature::rate`], and the reference a fused rate is checked against.
///
/// # Errors
/// [`CoreError::DimensionMismatch`] if `out` is not [`dim`](Feature::dim) long; the error of
/// `interaction`.
pub fn rate_from_interaction<T: Scalar, F: Feature<T> + ?Sized>(
    feature: &F,
    state: &[T],
    twist: &Twist<T>,
    out: &mut [T],
) -> Result<(), CoreError> {
    let dim = feature.dim();
    CoreError::check_len("rate", dim, out)?;
    let v = [
        twist.linear.x,
        twist.linear.y,
        twist.linear.z,
        twist.angular.x,
        twist.angular.y,
        twist.angular.z,
    ];
    let mut multiply = |l: &mut [T]| {
        feature.interaction(state, l)?;
        for (rate, row) in out.iter_mut().zip(l.chunks_exact(6)) {
            *rate = row
                .iter()
                .zip(&v)
                .fold(T::zero(), |sum, (&lij, &vj)| sum + lij * vj);
        }
        Ok(())
    };
    if dim <= RATE_STACK_DIM {
        let mut l = [T::zero(); 6 * RATE_STACK_DIM];
        multiply(&mut l[..6 * dim])
    } else {
        multiply(&mut vec![T::zero(); 6 * dim])
    }
}

/// Central finite differences of `feature.rate` with respect to the state, written in the
/// feature's [`BlockLayout`]. Step for component `j`: `ε^(1/3) max(1, |ψ_j|)`.
///
/// `scratch` must hold at least `3 dim` numbers. Cost: `2 dim` rate evaluations.
pub fn finite_difference_jacobian<T: Scalar, F: Feature<T> + ?Sized>(
    feature: &F,
    state: &[T],
    twist: &Twist<T>,
    out: &mut [T],
    scratch: &mut [T],
) -> Result<(), CoreError> {
    let dim = feature.dim();
    CoreError::check_len("state", dim, state)?;
    let layout = feature.jacobian_layout();
    layout.check(dim)?;
    let needed = layout.storage_len(dim);
    if out.len() < needed {
        return Err(CoreError::DimensionMismatch {
            what: "rate Jacobian output",
            expected: needed,
            got: out.len(),
        });
    }
    if scratch.len() < 3 * dim {
        return Err(CoreError::DimensionMismatch {
            what: "rate Jacobian scratch",
            expected: 3 * dim,
            got: scratch.len(),
        });
    }
    let (probe, rest) = scratch.split_at_mut(dim);
    let (plus, rest) = rest.split_at_mut(dim);
    let minus = &mut rest[..dim];
    probe.copy_from_slice(state);
    let step_scale = T::default_epsilon().cbrt();
    let mut result = Ok(());
    let mut block_start = 0;
    layout.for_each_block(dim, |offset, size| {
        if result.is_err() {
            return;
        }
        for col in 0..size {
            let j = offset + col;
            let step = step_scale * state[j].abs().max(T::one());
            probe[j] = state[j] + step;
            let r = feature.rate(probe, twist, plus);
            probe[j] = state[j] - step;
            let r = r.and_then(|_| feature.rate(probe, twist, minus));
            probe[j] = state[j];
            if let Err(e) = r {
                result = Err(e);
                return;
            }
            for row in 0..size {
                let i = offset + row;
                out[block_start + row * size + col] = (plus[i] - minus[i]) / (T::of(2.0) * step);
            }
        }
        block_start += size * size;
    });
    result
}

macro_rules! forward_feature {
    ($ptr:ty) => {
        impl<T: Scalar, F: Feature<T> + ?Sized> Feature<T> for $ptr {
            fn name(&self) -> String {
                (**self).name()
            }
            fn dim(&self) -> usize {
                (**self).dim()
            }
            fn component_kind(&self, index: usize) -> ComponentKind {
                (**self).component_kind(index)
            }
            fn component_name(&self, index: usize) -> String {
                (**self).component_name(index)
            }
            fn check_state(&self, state: &[T]) -> Result<(), CoreError> {
                (**self).check_state(state)
            }
            fn rate(&self, state: &[T], twist: &Twist<T>, out: &mut [T]) -> Result<(), CoreError> {
                (**self).rate(state, twist, out)
            }
            fn interaction(&self, state: &[T], out: &mut [T]) -> Result<(), CoreError> {
                (**self).interaction(state, out)
            }
            fn jacobian_layout(&self) -> BlockLayout<'_> {
                (**self).jacobian_layout()
            }
            fn rate_jacobian_scratch(&self) -> usize {
                (**self).rate_jacobian_scratch()
            }
            fn rate_jacobian(
                &self,
                state: &[T],
                twist: &Twist<T>,
                out: &mut [T],
                scratch: &mut [T],
            ) -> Result<(), CoreError> {
                (**self).rate_jacobian(state, twist, out, scratch)
            }
            fn out_of_view(&self, state: &[T]) -> Option<usize> {
                (**self).out_of_view(state)
            }
            fn part_noun(&self) -> PartNoun {
                (**self).part_noun()
            }
            fn image_points(&self, state: &[T], visit: &mut dyn FnMut(usize, T, T)) {
                (**self).image_points(state, visit)
            }
            fn rigid(&self) -> Option<&dyn RigidFeature<T>> {
                (**self).rigid()
            }
            fn observable(&self) -> Option<&dyn ObservableFeature<T>> {
                (**self).observable()
            }
            fn kernels(&self) -> Option<&dyn FeatureKernels<T>> {
                (**self).kernels()
            }
        }
    };
}

forward_feature!(alloc::sync::Arc<F>);
forward_feature!(Box<F>);

#[cfg(test)]
mod tests {
    use super::*;

    /// `n` image points `(X, Y, Z)` of the pinhole of focal length `f` (math §1.1), written
    /// with `interaction` only: `rate` is the default.
    struct InteractionOnly {
        n: usize,
        f: f64,
    }

    impl Feature for InteractionOnly {
        fn name(&self) -> String {
            "interaction-only points".into()
        }
        fn dim(&self) -> usize {
            3 * self.n
        }
        fn component_kind(&self, _: usize) -> ComponentKind {
            ComponentKind::Measured
        }
        fn component_name(&self, index: usize) -> String {
            format!("c{index}")
        }
        fn check_state(&self, state: &[f64]) -> Result<(), CoreError> {
            CoreError::check_len("state", self.dim(), state)
        }
        fn interaction(&self, state: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
            let f = self.f;
            for (p, l) in state.chunks_exact(3).zip(out.chunks_exact_mut(18)) {
                let (x, y, z) = (p[0], p[1], p[2]);
                l.copy_from_slice(&[
                    -f / z,
                    0.0,
                    x / z,
                    x * y / f,
                    -(f + x * x / f),
                    y,
                    0.0,
                    -f / z,
                    y / z,
                    f + y * y / f,
                    -x * y / f,
                    -x,
                    0.0,
                    0.0,
                    -1.0,
                    -y * z / f,
                    x * z / f,
                    0.0,
                ]);
            }
            Ok(())
        }
    }

    /// The rate of the exact rigid motion: a camera-frame point moves as `Ṗ = −V − Ω × P`
    /// under the camera's twist, and `X = f Px / Pz` differentiates by the quotient rule.
    fn geometric_rate(f: f64, state: &[f64], twist: &Twist) -> Vec<f64> {
        state
            .chunks_exact(3)
            .flat_map(|p| {
                let point = nalgebra::Vector3::new(p[0] * p[2] / f, p[1] * p[2] / f, p[2]);
                let velocity = -twist.linear - twist.angular.cross(&point);
                let z = point.z;
                [
                    f * (velocity.x * z - point.x * velocity.z) / (z * z),
                    f * (velocity.y * z - point.y * velocity.z) / (z * z),
                    velocity.z,
                ]
            })
            .collect()
    }

    #[test]
    fn the_default_rate_is_the_interaction_times_the_twist_and_the_rigid_motions() {
        let twist = Twist::from_array([0.3, -0.2, 0.5, 0.1, -0.4, 0.25]);
        // On the stack (2 points) and in a buffer (7 points, 21 > RATE_STACK_DIM).
        for n in [2, 7] {
            let feature = InteractionOnly { n, f: 800.0 };
            let state: Vec<f64> = (0..n)
                .flat_map(|i| {
                    let i = i as f64;
                    [40.0 * i - 100.0, 25.0 - 30.0 * i, 1.0 + 0.4 * i]
                })
                .collect();
            let mut rate = vec![0.0; 3 * n];
            feature.rate(&state, &twist, &mut rate).unwrap();
            let exact = geometric_rate(800.0, &state, &twist);
            for (got, want) in rate.iter().zip(&exact) {
                assert!(
                    (got - want).abs() <= 1e-12 * want.abs().max(1.0),
                    "{got} {want}"
                );
            }
            let mut wrong = vec![0.0; 3 * n + 1];
            assert!(matches!(
                feature.rate(&state, &twist, &mut wrong),
                Err(CoreError::DimensionMismatch { .. })
            ));
        }
    }
}
