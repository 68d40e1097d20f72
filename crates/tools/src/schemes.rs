//! vislink's built-in schemes by name, without a registry at hand: what
//! [`Registry::builtin`](crate::Registry::builtin) registers.

use crate::{Registry, ToolsError};
use vislink_core::Integrator;

/// The table schemes, in table order: what a scenario runs when it names none.
pub const NAMES: [&str; 6] = ["euler", "rk4", "abm4", "bdf4", "held-twist", "exact"];

/// The multistep variants that carry their history across period boundaries (math §7.3),
/// for comparison only; not table schemes.
pub const VARIANTS: [&str; 2] = ["abm4-cont", "bdf4-cont"];

/// A new instance of built-in scheme `name` (one of [`NAMES`] or [`VARIANTS`]).
///
/// # Errors
/// [`ToolsError::UnknownName`], listing the known names.
///
/// ```
/// let rk4 = vislink_tools::schemes::by_name("rk4")?;
/// assert_eq!(rk4.name(), "rk4");
/// assert!(vislink_tools::schemes::by_name("rk5").is_err());
/// # Ok::<(), vislink_tools::ToolsError>(())
/// ```
pub fn by_name(name: &str) -> Result<Box<dyn Integrator>, ToolsError> {
    Registry::builtin().scheme(name)
}
