//! Fused kernels: the opt-in fast paths of features, systems and schemes.
//!
//! The contracts of [`Feature`], [`System`] and [`Integrator`] are enough to run every
//! scheme on every feature. A large state (a cloud of thousands of points) is faster when it
//! goes through memory once per control period instead of once per sub-step and stage, which
//! needs operations that do several contract steps in one pass: a rate on a piece of the
//! state, a rigid move by a whole sequence of motions, a move followed by the end state's
//! check. Those operations live here, in three extension traits, so that the contract traits
//! stay short:
//!
//! - [`FeatureKernels`], offered by a feature through [`Feature::kernels`];
//! - [`SystemKernels`], offered by a system through [`System::kernels`];
//! - [`IntegratorKernels`], offered by a scheme through [`Integrator::kernels`];
//! - and a rigid feature's moves by a sequence of motions, the provided methods of its
//!   capability [`RigidFeature`].
//!
//! Every provided method of these traits is the reference composition of contract calls,
//! and an override must give the same numbers and the same first error, bit for bit (the
//! test suite checks the built-in overrides against these references). The free functions
//! of this module are what the library calls: each uses the kernel when the object offers
//! one and the reference otherwise, so that a plug-in without kernels is never a special
//! case.

#[allow(unused_imports)]
use crate::prelude::*;

use crate::{CoreError, Feature, Flow, Integrator, RigidFeature, Scalar, System, Twist};
use nalgebra::Isometry3;

/// What a control period's last operation knows of the state it wrote: returned by
/// [`SystemKernels::flow_period`] and [`IntegratorKernels::step_period`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PeriodEnd {
    /// The end state has not been checked: the estimator checks it
    /// ([`check_state_in_view`]).
    Unchecked,
    /// The end state was checked in the pass that wrote it: it is a valid state of the
    /// feature, and `out_of_view` is [`Feature::out_of_view`]'s answer on it.
    Checked {
        /// The first component out of the image, if any.
        out_of_view: Option<usize>,
    },
}

/// The fused fast paths of a [`Feature`]. A feature offers them by returning itself from
/// [`Feature::kernels`]; every method has the reference composition as its default.
///
/// ```
/// use vislink_core::kernels::FeatureKernels;
/// use vislink_core::{ComponentKind, CoreError, Feature, Twist};
///
/// /// Two independent components: each one's rate depends on itself alone.
/// struct Pair;
/// impl Feature for Pair {
///     fn name(&self) -> String { "pair".into() }
///     fn dim(&self) -> usize { 2 }
///     fn component_kind(&self, _: usize) -> ComponentKind { ComponentKind::Measured }
///     fn component_name(&self, i: usize) -> String { format!("s{i}") }
///     fn check_state(&self, s: &[f64]) -> Result<(), CoreError> {
///         CoreError::check_len("pair state", 2, s)
///     }
///     fn rate(&self, s: &[f64], v: &Twist, out: &mut [f64]) -> Result<(), CoreError> {
///         self.rate_range(0, s, v, out)
///     }
///     fn interaction(&self, s: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
///         out.fill(0.0);
///         out[2] = -s[0];
///         out[8] = -s[1];
///         Ok(())
///     }
///     fn kernels(&self) -> Option<&dyn FeatureKernels> { Some(self) }
/// }
/// impl FeatureKernels for Pair {
///     fn independent_block_len(&self) -> Option<usize> { Some(1) }
///     fn rate_range(&self, _offset: usize, s: &[f64], v: &Twist, out: &mut [f64])
///         -> Result<(), CoreError> {
///         for (o, x) in out.iter_mut().zip(s) { *o = -x * v.linear.z; }
///         Ok(())
///     }
/// }
///
/// let twist = Twist::from_array([0.0, 0.0, 2.0, 0.0, 0.0, 0.0]);
/// let mut piece = [0.0];
/// Pair.kernels().unwrap().rate_range(1, &[3.0], &twist, &mut piece)?;
/// assert_eq!(piece, [-6.0]);
/// # Ok::<(), CoreError>(())
/// ```
pub trait FeatureKernels<T: Scalar = f64>: Feature<T> {
    /// `Some(g)` if the feature's rate is separable in blocks of `g` components: the rate
    /// of the components `a .. b` (`a` a multiple of `g`, `b` a multiple of `g` or
    /// [`dim`](Feature::dim)) depends only on the state in `a .. b` (a point's rate on its
    /// own `X, Y, z`). Schemes then evaluate the rate piece by piece through
    /// [`rate_range`](FeatureKernels::rate_range), so that a large state is advanced in
    /// cache-sized pieces. Default: `None`.
    fn independent_block_len(&self) -> Option<usize> {
        None
    }

    /// [`rate`](Feature::rate) restricted to the components `offset .. offset + state.len()`:
    /// `state` and `out` are that range of the full state and rate, `offset` a multiple of
    /// the independent block length and the range ending at a multiple of it or at
    /// [`dim`](Feature::dim). The result equals the same range of the full
    /// [`rate`](Feature::rate), bit for bit; errors name components and points by their index
    /// in the full state. Default: unsupported (only called when the independent block length
    /// is `Some`).
    fn rate_range(
        &self,
        offset: usize,
        state: &[T],
        twist: &Twist<T>,
        out: &mut [T],
    ) -> Result<(), CoreError> {
        let _ = (offset, state, twist, out);
        Err(CoreError::Unsupported {
            what: "chunked rate evaluation",
            by: self.name(),
        })
    }

    /// [`check_state`](Feature::check_state), then, on a valid state,
    /// [`out_of_view`](Feature::out_of_view), in one pass over a large state: the same first
    /// error, the same component. Default: the two calls.
    fn check_state_in_view(&self, state: &[T]) -> Result<Option<usize>, CoreError> {
        check_then_view(self, state)
    }
}

/// The fused fast paths of a [`System`]. A system offers them by returning itself from
/// [`System::kernels`]; every method has the reference composition as its default.
pub trait SystemKernels<T: Scalar = f64>: System<T> {
    /// `Some(g)` if `φ` is separable in blocks of `g` components (see
    /// [`FeatureKernels::independent_block_len`]): schemes may then evaluate it piece by
    /// piece with [`rate_range`](SystemKernels::rate_range). Default: `None`.
    fn independent_block_len(&self) -> Option<usize> {
        None
    }

    /// `φ(ψ, t)` on the components `offset .. offset + psi.len()` only (`psi`, `out`: that
    /// range of the full state and rate; `offset` a multiple of the independent block length,
    /// the range ending at a multiple of it or at [`dim`](System::dim)), equal to that range
    /// of [`rate`](System::rate). Default: unsupported.
    fn rate_range(
        &mut self,
        t: f64,
        offset: usize,
        psi: &[T],
        out: &mut [T],
    ) -> Result<(), CoreError> {
        let _ = (t, offset, psi, out);
        Err(CoreError::Unsupported {
            what: "chunked rate evaluation",
            by: "this system".into(),
        })
    }

    /// A view of [`rate_range`](SystemKernels::rate_range) at the stage times `times` that
    /// threads may share, for a scheme that runs the pieces of a separable state in parallel
    /// (at most [`TWIST_TABLE`](crate::TWIST_TABLE) times). `None` if the system offers none:
    /// the scheme then runs serially. Default: `None`.
    fn stage_rates(&mut self, times: &[f64]) -> Option<&dyn StageRates<T>> {
        let _ = times;
        None
    }

    /// [`flow`](System::flow) out of place: `psi` becomes `from` (of equal length) moved
    /// from `t` to `t + h`, in one pass; equal to copying then flowing. Default: exactly
    /// that.
    fn flow_from(
        &mut self,
        kind: Flow,
        t: f64,
        h: f64,
        from: &[T],
        psi: &mut [T],
    ) -> Result<(), CoreError> {
        copy_then_flow(self, kind, t, h, from, psi)
    }

    /// A closed-form solver's whole period: `psi` becomes `from` moved by `substeps` flows
    /// of `h`, flow `i` from `t + i h`. The state, and the error if any, equal
    /// [`flow_stepwise`]'s; the returned [`PeriodEnd`] says whether the end state was also
    /// checked in the same pass. Default: [`flow_stepwise`], unchecked.
    #[allow(clippy::too_many_arguments)]
    fn flow_period(
        &mut self,
        kind: Flow,
        t: f64,
        h: f64,
        substeps: usize,
        from: &[T],
        psi: &mut [T],
    ) -> Result<PeriodEnd, CoreError> {
        flow_stepwise(self, kind, t, h, substeps, from, psi)?;
        Ok(PeriodEnd::Unchecked)
    }
}

/// The rates of a separable system at a fixed list of stage times, shareable between
/// threads: what a scheme evaluates in parallel, piece by piece of the state, over one
/// period (see [`SystemKernels::stage_rates`]).
pub trait StageRates<T: Scalar = f64>: Sync {
    /// `φ` at the `stage`-th of the times given to [`SystemKernels::stage_rates`], on the
    /// components `offset .. offset + psi.len()`: equal, bit for bit, to
    /// [`SystemKernels::rate_range`] at that time (same conditions on `offset` and the
    /// length).
    fn rate_at_stage(
        &self,
        stage: usize,
        offset: usize,
        psi: &[T],
        out: &mut [T],
    ) -> Result<(), CoreError>;
}

/// The fused fast paths of an [`Integrator`]. A scheme offers them by returning itself from
/// [`Integrator::kernels`]; every method has the reference composition as its default.
pub trait IntegratorKernels<T: Scalar = f64>: Integrator<T> {
    /// [`step`](Integrator::step) out of place: `psi` becomes the state `from` advanced from
    /// `t` to `t + h` (equal lengths), e.g. a closed-form solver's move in one pass instead
    /// of a copy and a pass. The result equals copying `from` into `psi` then stepping.
    /// Default: exactly that.
    ///
    /// # Errors
    /// Unequal lengths, or what [`step`](Integrator::step) returns.
    fn step_from(
        &mut self,
        system: &mut dyn System<T>,
        t: f64,
        h: f64,
        from: &[T],
        psi: &mut [T],
    ) -> Result<(), CoreError> {
        CoreError::check_len("state (out-of-place step)", from.len(), psi)?;
        psi.copy_from_slice(from);
        self.step(system, t, h, psi)
    }

    /// A whole control period when only its end state is needed: `psi` becomes `from`
    /// advanced by `substeps` sub-steps of `h`, sub-step `i` starting at `t + i h`. The
    /// result, and the scheme's state afterwards (its history), equal [`stepwise_period`]'s.
    /// A scheme may run every sub-step of one piece of a separable system while it is in
    /// cache, then the next piece. It returns [`PeriodEnd::Checked`] only when its result is
    /// the unchanged output of a [`SystemKernels::flow_period`] that checked it. Default:
    /// [`stepwise_period`], unchecked.
    ///
    /// # Errors
    /// Unequal lengths, or what the sub-steps return.
    fn step_period(
        &mut self,
        system: &mut dyn System<T>,
        t: f64,
        h: f64,
        substeps: usize,
        from: &[T],
        psi: &mut [T],
    ) -> Result<PeriodEnd, CoreError> {
        stepwise_period(self, system, t, h, substeps, from, psi)?;
        Ok(PeriodEnd::Unchecked)
    }
}

/// [`FeatureKernels::check_state_in_view`] when the feature offers kernels, else its
/// reference: [`Feature::check_state`] then [`Feature::out_of_view`].
///
/// # Errors
/// The feature's first state error.
pub fn check_state_in_view<T: Scalar, F: Feature<T> + ?Sized>(
    feature: &F,
    state: &[T],
) -> Result<Option<usize>, CoreError> {
    match feature.kernels() {
        Some(kernels) => kernels.check_state_in_view(state),
        None => check_then_view(feature, state),
    }
}

/// The feature's independent block length ([`FeatureKernels::independent_block_len`]), or
/// `None` for a feature without kernels.
pub fn feature_block_len<T: Scalar, F: Feature<T> + ?Sized>(feature: &F) -> Option<usize> {
    feature.kernels().and_then(|k| k.independent_block_len())
}

/// The system's independent block length ([`SystemKernels::independent_block_len`]), or
/// `None` for a system without kernels.
pub fn system_block_len<T: Scalar, S: System<T> + ?Sized>(system: &mut S) -> Option<usize> {
    system.kernels().and_then(|k| k.independent_block_len())
}

/// [`SystemKernels::flow_from`] when the system offers kernels, else a copy and
/// [`System::flow`].
///
/// # Errors
/// Unequal lengths, or the flow's error.
pub fn flow_from<T: Scalar, S: System<T> + ?Sized>(
    system: &mut S,
    kind: Flow,
    t: f64,
    h: f64,
    from: &[T],
    psi: &mut [T],
) -> Result<(), CoreError> {
    match system.kernels() {
        Some(kernels) => kernels.flow_from(kind, t, h, from, psi),
        None => copy_then_flow(system, kind, t, h, from, psi),
    }
}

/// [`SystemKernels::flow_period`] when the system offers kernels, else [`flow_stepwise`]
/// (unchecked).
///
/// # Errors
/// Unequal lengths, or the first failing flow's error.
#[allow(clippy::too_many_arguments)]
pub fn flow_period<T: Scalar, S: System<T> + ?Sized>(
    system: &mut S,
    kind: Flow,
    t: f64,
    h: f64,
    substeps: usize,
    from: &[T],
    psi: &mut [T],
) -> Result<PeriodEnd, CoreError> {
    match system.kernels() {
        Some(kernels) => kernels.flow_period(kind, t, h, substeps, from, psi),
        None => {
            flow_stepwise(system, kind, t, h, substeps, from, psi)?;
            Ok(PeriodEnd::Unchecked)
        }
    }
}

/// [`IntegratorKernels::step_from`] when the scheme offers kernels, else a copy and
/// [`Integrator::step`].
///
/// # Errors
/// Unequal lengths, or the step's error.
pub fn step_from<T: Scalar, I: Integrator<T> + ?Sized>(
    integrator: &mut I,
    system: &mut dyn System<T>,
    t: f64,
    h: f64,
    from: &[T],
    psi: &mut [T],
) -> Result<(), CoreError> {
    match integrator.kernels() {
        Some(kernels) => kernels.step_from(system, t, h, from, psi),
        None => {
            CoreError::check_len("state (out-of-place step)", from.len(), psi)?;
            psi.copy_from_slice(from);
            integrator.step(system, t, h, psi)
        }
    }
}

/// [`IntegratorKernels::step_period`] when the scheme offers kernels, else
/// [`stepwise_period`] (unchecked).
///
/// # Errors
/// Unequal lengths, or the first failing sub-step's error.
pub fn step_period<T: Scalar, I: Integrator<T> + ?Sized>(
    integrator: &mut I,
    system: &mut dyn System<T>,
    t: f64,
    h: f64,
    substeps: usize,
    from: &[T],
    psi: &mut [T],
) -> Result<PeriodEnd, CoreError> {
    match integrator.kernels() {
        Some(kernels) => kernels.step_period(system, t, h, substeps, from, psi),
        None => {
            stepwise_period(integrator, system, t, h, substeps, from, psi)?;
            Ok(PeriodEnd::Unchecked)
        }
    }
}

/// The reference of [`RigidFeature::displace_sequence`]: `out` becomes `state` moved by
/// each motion in turn, one [`RigidFeature::displace_from`] then one
/// [`RigidFeature::displace`] per further motion (with no motion, a copy).
///
/// # Errors
/// Unequal lengths, or the first failing displacement's error.
pub fn displace_stepwise<T: Scalar, F: RigidFeature<T> + ?Sized>(
    feature: &F,
    state: &[T],
    out: &mut [T],
    motions: &[Isometry3<T>],
) -> Result<(), CoreError> {
    let Some((first, rest)) = motions.split_first() else {
        CoreError::check_len("displaced state", state.len(), out)?;
        out.copy_from_slice(state);
        return Ok(());
    };
    feature.displace_from(state, out, first)?;
    for motion in rest {
        feature.displace(out, motion)?;
    }
    Ok(())
}

/// The reference of [`SystemKernels::flow_period`]: [`flow_from`] from `t`, then
/// [`System::flow`] from `t + i h`, `i = 1 .. substeps` (with `substeps = 0`, a copy).
///
/// # Errors
/// Unequal lengths, or the first failing flow's error.
#[allow(clippy::too_many_arguments)]
pub fn flow_stepwise<T: Scalar, S: System<T> + ?Sized>(
    system: &mut S,
    kind: Flow,
    t: f64,
    h: f64,
    substeps: usize,
    from: &[T],
    psi: &mut [T],
) -> Result<(), CoreError> {
    sub_steps(
        "state (out-of-place flow)",
        system,
        t,
        h,
        substeps,
        from,
        psi,
        |system, t, from, psi| flow_from(&mut **system, kind, t, h, from, psi),
        |system, t, psi| system.flow(kind, t, h, psi),
    )
}

/// One control period sub-step by sub-step, the reference of
/// [`IntegratorKernels::step_period`]: `psi` becomes `from` advanced by `substeps` sub-steps
/// of `h` ([`step_from`] from `t`, then [`Integrator::step`] from `t + i h`,
/// `i = 1 .. substeps`); with `substeps = 0`, a copy of `from`.
///
/// # Errors
/// Unequal lengths, or the first failing sub-step's error.
pub fn stepwise_period<T: Scalar, I: Integrator<T> + ?Sized>(
    integrator: &mut I,
    system: &mut dyn System<T>,
    t: f64,
    h: f64,
    substeps: usize,
    from: &[T],
    psi: &mut [T],
) -> Result<(), CoreError> {
    sub_steps(
        "state (out-of-place period)",
        (integrator, system),
        t,
        h,
        substeps,
        from,
        psi,
        |(integrator, system), t, from, psi| {
            step_from(&mut **integrator, &mut **system, t, h, from, psi)
        },
        |(integrator, system), t, psi| integrator.step(&mut **system, t, h, psi),
    )
}

/// `substeps` sub-steps of `h` from `t` on `on`: `first` out of place from `from` into
/// `psi`, then `next` in place from `t + i h` (the times accumulated, `t_{i+1} = t_i + h`);
/// with no sub-step, a copy (`what` names the state in a length error).
#[allow(clippy::too_many_arguments)]
fn sub_steps<T: Scalar, O>(
    what: &'static str,
    mut on: O,
    t: f64,
    h: f64,
    substeps: usize,
    from: &[T],
    psi: &mut [T],
    first: impl FnOnce(&mut O, f64, &[T], &mut [T]) -> Result<(), CoreError>,
    mut next: impl FnMut(&mut O, f64, &mut [T]) -> Result<(), CoreError>,
) -> Result<(), CoreError> {
    if substeps == 0 {
        CoreError::check_len(what, from.len(), psi)?;
        psi.copy_from_slice(from);
        return Ok(());
    }
    first(&mut on, t, from, psi)?;
    let mut ti = t;
    for _ in 1..substeps {
        ti += h;
        next(&mut on, ti, psi)?;
    }
    Ok(())
}

fn check_then_view<T: Scalar, F: Feature<T> + ?Sized>(
    feature: &F,
    state: &[T],
) -> Result<Option<usize>, CoreError> {
    feature.check_state(state)?;
    Ok(feature.out_of_view(state))
}

fn copy_then_flow<T: Scalar, S: System<T> + ?Sized>(
    system: &mut S,
    kind: Flow,
    t: f64,
    h: f64,
    from: &[T],
    psi: &mut [T],
) -> Result<(), CoreError> {
    CoreError::check_len("state (out-of-place flow)", from.len(), psi)?;
    psi.copy_from_slice(from);
    system.flow(kind, t, h, psi)
}
