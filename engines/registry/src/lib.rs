//! # vislink-registry
//!
//! What every vislink tool shares (the simulation, the replay, the studies, the command
//! line), so that a user's own feature, robot and scheme reach all of them:
//!
//! - the [`Registry`] of schemes, robots and features by name: vislink's built-ins
//!   ([`Registry::builtin`]) and a user's plug-ins, registered through the same calls;
//! - a plug-in's [`Table`] of a scenario or setup, read into the plug-in's own serde struct
//!   with every error placed at `file:line:column` and key ([`ParamError`]);
//! - the `[noise]` table and the reconstructor of a scheme name ([`noise::reconstructor`]:
//!   the plain estimator, or the filter for `ekf` / `ekf:<scheme>`);
//! - the one configuration layer of every TOML file ([`config`]: typed serde tables, every
//!   error at `file:line:column` and key from `toml`'s spans), the ranges the files share
//!   ([`ranges`]), the strict TOML values ([`toml_values`]), and memory limits ([`memory`]);
//! - a free camera's inputs from a trajectory of poses ([`poses`]);
//! - the crate's one error type, [`RegistryError`].
//!
//! ```
//! use vislink_registry::Registry;
//!
//! let registry = Registry::builtin();
//! let rk4 = registry.scheme("rk4")?;
//! assert_eq!(rk4.name(), "rk4");
//! assert_eq!(registry.default_schemes(), ["euler", "rk4", "abm4", "bdf4", "held-twist", "exact"]);
//! let e = registry.scheme("rk5").map(|_| ()).unwrap_err();
//! assert!(e.to_string().starts_with("unknown scheme `rk5`; known schemes: euler, rk4"));
//! # Ok::<(), vislink_registry::RegistryError>(())
//! ```

mod builtin;
pub mod camera;
pub mod config;
mod error;
pub mod memory;
pub mod noise;
pub mod poses;
pub mod precision;
pub mod ranges;
mod registry;
pub mod schemes;
mod table;
pub mod toml_values;

pub use config::Source;
pub use error::{RegistryError, located};
pub use registry::{FeatureContext, Registry, Robot};
pub use table::{ParamError, Table};
