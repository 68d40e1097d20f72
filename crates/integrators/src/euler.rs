//! The explicit Euler scheme.

use vislink_core::{CoreError, Integrator, System};

/// Explicit Euler (`euler`, order 1): `ψ_{n+1} = ψ_n + h φ(ψ_n, t_n)` (math §7.2).
/// One evaluation of `φ` per step.
#[derive(Debug, Clone, Default)]
pub struct Euler {
    rate: Vec<f64>,
}

impl Euler {
    /// A new Euler scheme (call [`Integrator::prepare`] before stepping).
    pub fn new() -> Self {
        Self::default()
    }
}

impl Integrator for Euler {
    fn name(&self) -> String {
        "euler".into()
    }

    fn order(&self) -> Option<u32> {
        Some(1)
    }

    fn prepare(&mut self, dim: usize) {
        self.rate.resize(dim, 0.0);
    }

    fn restart(&mut self) {}

    fn step(
        &mut self,
        system: &mut dyn System,
        t: f64,
        h: f64,
        psi: &mut [f64],
    ) -> Result<(), CoreError> {
        CoreError::check_len(
            "state (Euler was prepared for another size)",
            self.rate.len(),
            psi,
        )?;
        system.rate(t, psi, &mut self.rate)?;
        for (p, r) in psi.iter_mut().zip(&self.rate) {
            *p += h * r;
        }
        Ok(())
    }
}
