//! Schemes by name: the names of DESIGN.md, the same everywhere (scenarios, setups, flags,
//! tables).

use crate::SimError;
use vislink_closed_form::{ExactMotion, HeldTwist};
use vislink_core::Integrator;
use vislink_integrators::{Euler, Rk4};

/// Every scheme name, in table order.
pub const NAMES: [&str; 6] = ["euler", "rk4", "abm4", "bdf4", "held-twist", "exact"];

/// Builds the scheme called `name`.
///
/// # Errors
/// [`SimError::UnknownScheme`] (listing the known names) or, for a name of the design that
/// is not built yet, [`SimError::SchemeNotBuilt`].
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
        "abm4" | "bdf4" => Err(SimError::SchemeNotBuilt { name: name.into() }),
        _ => Err(SimError::UnknownScheme {
            name: name.into(),
            known: NAMES.join(", "),
        }),
    }
}
