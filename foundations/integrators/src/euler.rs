//! The explicit Euler scheme.

#[allow(unused_imports)]
use crate::prelude::*;

use vislink_core::{CoreError, Integrator, Scalar, System};

/// Explicit Euler (`euler`, order 1): `ψ_{n+1} = ψ_n + h φ(ψ_n, t_n)` (math §7.2).
/// One evaluation of `φ` per step.
#[derive(Debug, Clone, Default)]
pub struct Euler<T: Scalar = f64> {
    rate: Vec<T>,
}

impl<T: Scalar> Euler<T> {
    /// A new Euler scheme (call [`Integrator::prepare`] before stepping).
    pub fn new() -> Self {
        Self::default()
    }
}

impl<T: Scalar> Integrator<T> for Euler<T> {
    fn name(&self) -> String {
        "euler".into()
    }

    fn order(&self) -> Option<u32> {
        Some(1)
    }

    fn prepare(&mut self, dim: usize) {
        self.rate.resize(dim, T::zero());
    }

    fn restart(&mut self) {}

    fn step(
        &mut self,
        system: &mut dyn System<T>,
        t: f64,
        h: f64,
        psi: &mut [T],
    ) -> Result<(), CoreError> {
        CoreError::check_len(
            "state (Euler was prepared for another size)",
            self.rate.len(),
            psi,
        )?;
        system.rate(t, psi, &mut self.rate)?;
        let h = T::of(h);
        for (p, &r) in psi.iter_mut().zip(&self.rate) {
            *p += h * r;
        }
        Ok(())
    }
}
