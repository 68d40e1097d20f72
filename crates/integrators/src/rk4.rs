//! The classical fourth-order Runge–Kutta scheme.

use vislink_core::{CoreError, Integrator, System};

/// Classical RK4 (`rk4`, order 4), MATH.md §7.2:
///
/// ```text
/// k1 = φ(ψ_n, t_n)
/// k2 = φ(ψ_n + (h/2) k1, t_n + h/2)
/// k3 = φ(ψ_n + (h/2) k2, t_n + h/2)
/// k4 = φ(ψ_n + h k3, t_n + h)
/// ψ_{n+1} = ψ_n + (h/6)(k1 + 2 k2 + 2 k3 + k4)
/// ```
///
/// Every stage uses the twist at its own time (the system's job). Four evaluations of `φ`
/// per step; the stage buffers are allocated in [`Integrator::prepare`].
#[derive(Debug, Clone, Default)]
pub struct Rk4 {
    k: [Vec<f64>; 4],
    probe: Vec<f64>,
}

impl Rk4 {
    /// A new RK4 scheme (call [`Integrator::prepare`] before stepping).
    pub fn new() -> Self {
        Self::default()
    }

    /// One RK4 step on caller-visible buffers, for schemes that start with RK4 (the
    /// multistep schemes' starter). Writes `φ(ψ_n, t_n)` into the first stage, which the
    /// caller may read back with [`Rk4::first_stage`].
    pub fn step_on(
        &mut self,
        system: &mut dyn System,
        t: f64,
        h: f64,
        psi: &mut [f64],
    ) -> Result<(), CoreError> {
        CoreError::check_len(
            "state (RK4 was prepared for another size)",
            self.probe.len(),
            psi,
        )?;
        let [k1, k2, k3, k4] = &mut self.k;
        let probe = &mut self.probe;
        let half = 0.5 * h;
        system.rate(t, psi, k1)?;
        for ((p, y), k) in probe.iter_mut().zip(psi.iter()).zip(k1.iter()) {
            *p = y + half * k;
        }
        system.rate(t + half, probe, k2)?;
        for ((p, y), k) in probe.iter_mut().zip(psi.iter()).zip(k2.iter()) {
            *p = y + half * k;
        }
        system.rate(t + half, probe, k3)?;
        for ((p, y), k) in probe.iter_mut().zip(psi.iter()).zip(k3.iter()) {
            *p = y + h * k;
        }
        system.rate(t + h, probe, k4)?;
        let sixth = h / 6.0;
        let stages = k1.iter().zip(k2.iter()).zip(k3.iter()).zip(k4.iter());
        for (y, (((k1, k2), k3), k4)) in psi.iter_mut().zip(stages) {
            *y += sixth * (k1 + 2.0 * (k2 + k3) + k4);
        }
        Ok(())
    }

    /// `φ(ψ_n, t_n)` of the last step (its first stage).
    pub fn first_stage(&self) -> &[f64] {
        &self.k[0]
    }
}

impl Integrator for Rk4 {
    fn name(&self) -> &str {
        "rk4"
    }

    fn order(&self) -> Option<u32> {
        Some(4)
    }

    fn prepare(&mut self, dim: usize) {
        for k in &mut self.k {
            k.resize(dim, 0.0);
        }
        self.probe.resize(dim, 0.0);
    }

    fn restart(&mut self) {}

    fn step(
        &mut self,
        system: &mut dyn System,
        t: f64,
        h: f64,
        psi: &mut [f64],
    ) -> Result<(), CoreError> {
        self.step_on(system, t, h, psi)
    }
}
