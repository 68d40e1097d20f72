//! Schemes by name: the names of the architecture chapter, the same everywhere (scenarios, setups, flags,
//! tables).

use crate::SimError;
use vislink_closed_form::{ExactMotion, HeldTwist};
use vislink_core::Integrator;
use vislink_integrators::{Abm4, Bdf4, Euler, Rk4};

/// Every scheme name, in table order.
pub const NAMES: [&str; 6] = ["euler", "rk4", "abm4", "bdf4", "held-twist", "exact"];

/// The multistep variants that carry their history across period boundaries (math §7.3,
/// "seed-like variant", order 1 when the inputs change), for comparison only; not table
/// schemes.
pub const VARIANTS: [&str; 2] = ["abm4-cont", "bdf4-cont"];

/// Builds the scheme called `name`: one of [`NAMES`] or [`VARIANTS`].
///
/// # Errors
/// [`SimError::UnknownScheme`], listing the known names.
///
/// ```
/// let rk4 = vislink_sim::schemes::by_name("rk4")?;
/// assert_eq!(rk4.name(), "rk4");
/// assert!(vislink_sim::schemes::by_name("rk5").is_err());
/// # Ok::<(), vislink_sim::SimError>(())
/// ```
pub fn by_name(name: &str) -> Result<Box<dyn Integrator>, SimError> {
    match name {
        "euler" => Ok(Box::new(Euler::new())),
        "rk4" => Ok(Box::new(Rk4::new())),
        "held-twist" => Ok(Box::new(HeldTwist)),
        "exact" => Ok(Box::new(ExactMotion)),
        "abm4" => Ok(Box::new(Abm4::new())),
        "bdf4" => Ok(Box::new(Bdf4::new())),
        "abm4-cont" => Ok(Box::new(Abm4::carried())),
        "bdf4-cont" => Ok(Box::new(Bdf4::carried())),
        _ => Err(SimError::UnknownScheme {
            name: name.into(),
            known: NAMES
                .iter()
                .chain(&VARIANTS)
                .copied()
                .collect::<Vec<_>>()
                .join(", "),
        }),
    }
}
