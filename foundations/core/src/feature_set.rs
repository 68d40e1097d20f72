//! A set of features is itself a feature.

#[allow(unused_imports)]
use crate::prelude::*;

use crate::capability::{self, RigidFeature};
use crate::{BlockLayout, ComponentKind, CoreError, Feature, Scalar, Twist};
use nalgebra::Isometry3;

/// Several features stacked into one: the state is the concatenation of the members'
/// states, `L` the stacking of their interaction matrices, the rate Jacobian the
/// block-diagonal union of theirs (the members are decoupled).
///
/// ```
/// use vislink_core::{Camera, Feature, FeatureSet};
/// # use vislink_core::{ComponentKind, CoreError, Twist};
/// # struct Scalar;
/// # impl Feature for Scalar {
/// #     fn name(&self) -> String { "scalar".into() }
/// #     fn dim(&self) -> usize { 1 }
/// #     fn component_kind(&self, _: usize) -> ComponentKind { ComponentKind::Measured }
/// #     fn component_name(&self, _: usize) -> String { "s".into() }
/// #     fn check_state(&self, s: &[f64]) -> Result<(), CoreError> { CoreError::check_finite("state", s) }
/// #     fn rate(&self, _: &[f64], t: &Twist, out: &mut [f64]) -> Result<(), CoreError> { out[0] = t.linear.x; Ok(()) }
/// #     fn interaction(&self, _: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
/// #         out.copy_from_slice(&[1.0, 0.0, 0.0, 0.0, 0.0, 0.0]); Ok(()) }
/// # }
/// let set = FeatureSet::new(vec![Box::new(Scalar), Box::new(Scalar)]);
/// assert_eq!(set.dim(), 2);
/// assert_eq!(set.component_name(1), "f1.s");
/// ```
pub struct FeatureSet<T: Scalar = f64> {
    members: Vec<Box<dyn Feature<T>>>,
    offsets: Vec<usize>,
    jacobian_offsets: Vec<usize>,
    blocks: Vec<usize>,
    uniform_block: Option<usize>,
    dim: usize,
    scratch: usize,
    numbered: bool,
}

impl<T: Scalar> FeatureSet<T> {
    /// Stacks `members` in order.
    pub fn new(members: Vec<Box<dyn Feature<T>>>) -> Self {
        let mut offsets = Vec::with_capacity(members.len() + 1);
        let mut jacobian_offsets = Vec::with_capacity(members.len() + 1);
        let mut blocks = Vec::new();
        let (mut dim, mut jac, mut scratch) = (0, 0, 0);
        for m in &members {
            offsets.push(dim);
            jacobian_offsets.push(jac);
            let d = m.dim();
            let layout = m.jacobian_layout();
            layout.for_each_block(d, |_, size| blocks.push(size));
            jac += layout.storage_len(d);
            scratch = scratch.max(m.rate_jacobian_scratch());
            dim += d;
        }
        offsets.push(dim);
        jacobian_offsets.push(jac);
        let uniform_block = match blocks.first() {
            Some(&b) if blocks.iter().all(|&s| s == b) => Some(b),
            None => Some(0),
            _ => None,
        };
        FeatureSet {
            members,
            offsets,
            jacobian_offsets,
            blocks,
            uniform_block,
            dim,
            scratch,
            numbered: false,
        }
    }

    /// Stacks `members` in order and names each component by its member's name followed by
    /// the member's number from 1 (`rho1, theta1, ..., rho2, ...`), as a log of several
    /// single features (lines, ellipses) numbers its columns. [`FeatureSet::new`] prefixes
    /// them instead (`f0.rho`).
    ///
    /// ```
    /// use vislink_core::{Feature, FeatureSet};
    /// # use vislink_core::{ComponentKind, CoreError, Twist};
    /// # struct Scalar;
    /// # impl Feature for Scalar {
    /// #     fn name(&self) -> String { "scalar".into() }
    /// #     fn dim(&self) -> usize { 1 }
    /// #     fn component_kind(&self, _: usize) -> ComponentKind { ComponentKind::Measured }
    /// #     fn component_name(&self, _: usize) -> String { "s".into() }
    /// #     fn check_state(&self, s: &[f64]) -> Result<(), CoreError> { CoreError::check_finite("state", s) }
    /// #     fn rate(&self, _: &[f64], t: &Twist, out: &mut [f64]) -> Result<(), CoreError> { out[0] = t.linear.x; Ok(()) }
    /// #     fn interaction(&self, _: &[f64], out: &mut [f64]) -> Result<(), CoreError> {
    /// #         out.copy_from_slice(&[1.0, 0.0, 0.0, 0.0, 0.0, 0.0]); Ok(()) }
    /// # }
    /// let set = FeatureSet::numbered(vec![Box::new(Scalar), Box::new(Scalar)]);
    /// assert_eq!((set.component_name(0), set.component_name(1)), ("s1".into(), "s2".into()));
    /// ```
    pub fn numbered(members: Vec<Box<dyn Feature<T>>>) -> Self {
        FeatureSet {
            numbered: true,
            ..FeatureSet::new(members)
        }
    }

    /// The members, in state order.
    pub fn members(&self) -> &[Box<dyn Feature<T>>] {
        &self.members
    }

    /// The state range of member `k`.
    pub fn range(&self, k: usize) -> core::ops::Range<usize> {
        self.offsets[k]..self.offsets[k + 1]
    }

    fn locate(&self, index: usize) -> (usize, usize) {
        // offsets is sorted; the member holding `index` is the last offset <= index
        // among members with a non-empty state.
        let k = self.offsets[1..].partition_point(|&end| end <= index);
        (k, index - self.offsets[k])
    }
}

impl<T: Scalar> Feature<T> for FeatureSet<T> {
    fn name(&self) -> String {
        let names: Vec<String> = self.members.iter().map(|m| m.name()).collect();
        format!("set[{}]", names.join(", "))
    }

    fn dim(&self) -> usize {
        self.dim
    }

    fn component_kind(&self, index: usize) -> ComponentKind {
        let (k, i) = self.locate(index);
        self.members[k].component_kind(i)
    }

    fn component_name(&self, index: usize) -> String {
        let (k, i) = self.locate(index);
        let inner = self.members[k].component_name(i);
        if self.numbered {
            format!("{inner}{}", k + 1)
        } else if self.members.len() == 1 {
            inner
        } else {
            format!("f{k}.{inner}")
        }
    }

    fn check_state(&self, state: &[T]) -> Result<(), CoreError> {
        CoreError::check_len("state", self.dim, state)?;
        for (k, m) in self.members.iter().enumerate() {
            m.check_state(&state[self.range(k)])?;
        }
        Ok(())
    }

    fn rate(&self, state: &[T], twist: &Twist<T>, out: &mut [T]) -> Result<(), CoreError> {
        CoreError::check_len("state", self.dim, state)?;
        CoreError::check_len("rate output", self.dim, out)?;
        for (k, m) in self.members.iter().enumerate() {
            let r = self.range(k);
            m.rate(&state[r.clone()], twist, &mut out[r])?;
        }
        Ok(())
    }

    fn interaction(&self, state: &[T], out: &mut [T]) -> Result<(), CoreError> {
        CoreError::check_len("state", self.dim, state)?;
        CoreError::check_len("interaction output", 6 * self.dim, out)?;
        for (k, m) in self.members.iter().enumerate() {
            let r = self.range(k);
            m.interaction(&state[r.clone()], &mut out[6 * r.start..6 * r.end])?;
        }
        Ok(())
    }

    fn jacobian_layout(&self) -> BlockLayout<'_> {
        match self.uniform_block {
            Some(b) => BlockLayout::Uniform(b),
            None => BlockLayout::Blocks(&self.blocks),
        }
    }

    fn rate_jacobian_scratch(&self) -> usize {
        self.scratch
    }

    fn rate_jacobian(
        &self,
        state: &[T],
        twist: &Twist<T>,
        out: &mut [T],
        scratch: &mut [T],
    ) -> Result<(), CoreError> {
        CoreError::check_len("state", self.dim, state)?;
        for (k, m) in self.members.iter().enumerate() {
            let r = self.range(k);
            let j = self.jacobian_offsets[k]..self.jacobian_offsets[k + 1];
            m.rate_jacobian(&state[r], twist, &mut out[j], scratch)?;
        }
        Ok(())
    }

    fn out_of_view(&self, state: &[T]) -> Option<usize> {
        self.members.iter().enumerate().find_map(|(k, m)| {
            let r = self.range(k);
            m.out_of_view(state.get(r.clone())?).map(|i| r.start + i)
        })
    }

    /// Rigid when every member is.
    fn rigid(&self) -> Option<&dyn RigidFeature<T>> {
        self.members
            .iter()
            .all(|m| m.rigid().is_some())
            .then_some(self as &dyn RigidFeature<T>)
    }
}

/// Every member moved by its own rigid move ([`Feature::rigid`] is `Some` only when every
/// member has one).
impl<T: Scalar> RigidFeature<T> for FeatureSet<T> {
    fn displace(&self, state: &mut [T], motion: &Isometry3<T>) -> Result<(), CoreError> {
        CoreError::check_len("state", self.dim, state)?;
        for (k, m) in self.members.iter().enumerate() {
            let r = self.range(k);
            capability::rigid(m.as_ref(), "a rigid move of its set")?
                .displace(&mut state[r], motion)?;
        }
        Ok(())
    }
}
