//! vislink's built-in schemes by name, without a registry at hand: what
//! [`Registry::builtin`](crate::Registry::builtin) registers.

use crate::{Registry, RegistryError};
use vislink_core::Integrator;

/// The table schemes, in table order: what a scenario runs when it names none.
pub const NAMES: [&str; 6] = ["euler", "rk4", "abm4", "bdf4", "held-twist", "exact"];

/// The multistep variants that carry their history across period boundaries (math §7.3),
/// for comparison only; not table schemes.
pub const VARIANTS: [&str; 2] = ["abm4-cont", "bdf4-cont"];

/// A new instance of built-in scheme `name` (one of [`NAMES`] or [`VARIANTS`]).
///
/// # Errors
/// [`RegistryError::UnknownName`], listing the known names.
///
/// ```
/// let rk4 = vislink_registry::schemes::by_name("rk4")?;
/// assert_eq!(rk4.name(), "rk4");
/// assert!(vislink_registry::schemes::by_name("rk5").is_err());
/// # Ok::<(), vislink_registry::RegistryError>(())
/// ```
pub fn by_name(name: &str) -> Result<Box<dyn Integrator>, RegistryError> {
    Registry::builtin().scheme(name)
}

/// The built-in plain scheme `name` in `f32`: `euler`, `rk4`, `abm4`, `abm4-cont`,
/// `held-twist`, `exact` (BDF4 and the filters are `f64` only).
///
/// ```
/// let rk4 = vislink_registry::schemes::single("rk4")?;
/// assert_eq!(rk4.name(), "rk4");
/// assert!(vislink_registry::schemes::single("bdf4").is_err());
/// # Ok::<(), vislink_registry::RegistryError>(())
/// ```
///
/// # Errors
/// [`RegistryError::NoSinglePrecision`] for any other name.
pub fn single(name: &str) -> Result<Box<dyn vislink_core::Integrator<f32>>, RegistryError> {
    use vislink_closed_form::{ExactMotion, HeldTwist};
    use vislink_integrators::{Abm4, Euler, Rk4};
    Ok(match name {
        "euler" => Box::new(Euler::<f32>::new()),
        "rk4" => Box::new(Rk4::<f32>::new()),
        "abm4" => Box::new(Abm4::<f32>::new()),
        "abm4-cont" => Box::new(Abm4::<f32>::carried()),
        "held-twist" => Box::new(HeldTwist),
        "exact" => Box::new(ExactMotion),
        _ => {
            return Err(RegistryError::NoSinglePrecision {
                what: "scheme",
                name: name.to_string(),
            });
        }
    })
}
