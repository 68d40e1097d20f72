//! The registry: schemes, robots and features by name, for every tool (simulation, replay,
//! studies, the command line). The built-ins are registered by [`Registry::builtin`], through
//! the same calls a user makes for a plug-in of their own.

use crate::RegistryError;
use crate::table::{ParamError, Table};
use serde::de::DeserializeOwned;
use std::sync::Arc;
use vislink_core::{Camera, Feature, ImageView, Integrator, Kinematics};

/// A robot as the tools drive it: its kinematics, the configuration a replay starts from,
/// and which configuration entries a log re-anchors at every row (an encoder's reading,
/// in the column named [`Kinematics::configuration_name`]).
#[derive(Clone)]
pub struct Robot {
    /// The robot. Its inputs are read from log columns named [`Kinematics::input_name`].
    pub kinematics: Arc<dyn Kinematics>,
    /// The configuration a replay starts from, before the logged entries overwrite theirs
    /// (zeros by default).
    pub start: Vec<f64>,
    /// The configuration entries a log gives at every row (required columns of a replay).
    pub logged: Vec<usize>,
    /// The same robot in `f32`, for runs with `precision = "f32"` (`None`: the robot has no
    /// single-precision version, and such runs are refused).
    pub single: Option<Arc<dyn Kinematics<f32>>>,
}

impl Robot {
    /// `kinematics`, started at the zero configuration, with no logged entry.
    pub fn new(kinematics: impl Kinematics + 'static) -> Self {
        let start = vec![0.0; kinematics.configuration_dim()];
        Robot {
            kinematics: Arc::new(kinematics),
            start,
            logged: Vec::new(),
            single: None,
        }
    }

    /// The robot with its `f32` version `single` (the same model and parameters).
    pub fn with_single_precision(mut self, single: impl Kinematics<f32> + 'static) -> Self {
        self.single = Some(Arc::new(single));
        self
    }

    /// The robot started at `start` (a replay's configuration before the first row).
    pub fn starting_at(mut self, start: Vec<f64>) -> Self {
        self.start = start;
        self
    }

    /// The robot whose configuration entries `logged` are re-anchored from the log.
    pub fn logging(mut self, logged: Vec<usize>) -> Self {
        self.logged = logged;
        self
    }
}

impl std::fmt::Debug for Robot {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Robot")
            .field("kinematics", &self.kinematics.name())
            .field("start", &self.start)
            .field("logged", &self.logged)
            .finish()
    }
}

/// What a feature's constructor knows besides its own table: the camera, and what the run
/// holds: a replay's log columns (a constructor may size its feature from them, e.g. the
/// points `X1 .. Zn`), or a simulation's number of target points.
#[derive(Debug, Clone, Copy)]
pub struct FeatureContext<'a> {
    /// The camera.
    pub camera: Camera,
    /// A replay: the log's column names, in header order.
    pub columns: Option<&'a [String]>,
    /// A simulation: the number of points of the feature's target.
    pub points: Option<usize>,
    /// The camera's image as a point feature tests it, when it is not the ideal camera's
    /// rectangle: a calibrated camera's lens and raw image (math §14.5). A point feature
    /// takes it with its `with_view` constructor (`Points::with_view`).
    pub view: Option<&'a Arc<dyn ImageView>>,
}

type SchemeBuild = Arc<dyn Fn() -> Box<dyn Integrator> + Send + Sync>;
type RobotBuild = Arc<dyn Fn(&Table<'_>) -> Result<Robot, RegistryError> + Send + Sync>;
type FeatureBuild = Arc<
    dyn Fn(&Table<'_>, &FeatureContext<'_>) -> Result<Box<dyn Feature>, RegistryError>
        + Send
        + Sync,
>;

#[derive(Clone)]
struct SchemeEntry {
    name: String,
    build: SchemeBuild,
    /// Listed when a scenario names no schemes (the table schemes).
    default: bool,
}

#[derive(Clone)]
struct RobotEntry {
    name: String,
    build: RobotBuild,
    /// Log columns only this kind has, to tell a user whose log belongs to another kind.
    log_columns: Vec<String>,
}

#[derive(Clone)]
struct FeatureEntry {
    name: String,
    build: FeatureBuild,
}

/// The schemes, robots and features the tools know by name.
///
/// [`Registry::builtin`] holds vislink's own; a user adds theirs with
/// [`add_scheme`](Registry::add_scheme), [`add_robot`](Registry::add_robot) and
/// [`add_feature`](Registry::add_feature) (a name that is taken is refused), and hands the
/// registry to the tools or to the whole command line (`vislink_cli::main_with`). A robot or
/// a feature reads its own parameters from its table of the scenario or setup, through a
/// serde struct of its own; errors are placed at `file:line:column` and key.
///
/// ```
/// use serde::Deserialize;
/// use vislink_robots::SuperScout;
/// use vislink_registry::{ParamError, Registry, Robot};
///
/// #[derive(Deserialize)]
/// #[serde(deny_unknown_fields)]
/// struct Params {
///     dx: f64,
/// }
///
/// let mut registry = Registry::builtin();
/// registry.add_robot("short-scout", |p: Params| {
///     let robot = SuperScout::new(p.dx, 0.0, 0.0, 0.0)?;
///     Ok::<_, ParamError>(Robot::new(robot).logging(vec![3]))
/// })?;
/// assert!(registry.robot_kinds().contains(&"short-scout"));
/// // A name that is taken is refused.
/// assert!(registry.add_scheme("rk4", || Box::new(vislink_integrators::Rk4::new())).is_err());
/// # Ok::<(), vislink_registry::RegistryError>(())
/// ```
#[derive(Clone, Default)]
pub struct Registry {
    schemes: Vec<SchemeEntry>,
    robots: Vec<RobotEntry>,
    features: Vec<FeatureEntry>,
}

impl std::fmt::Debug for Registry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Registry")
            .field("schemes", &self.scheme_names())
            .field("robots", &self.robot_kinds())
            .field("features", &self.feature_names())
            .finish()
    }
}

/// Refuses a name that cannot be one: empty, with a blank, a comma or a colon (`ekf:<scheme>`
/// names a filter's scheme after a colon), the filter's own name, or one already `taken`.
fn check_name(what: &'static str, name: &str, taken: bool) -> Result<(), RegistryError> {
    let bad = |reason: &str| {
        Err(RegistryError::BadName {
            what,
            name: name.to_string(),
            reason: reason.to_string(),
        })
    };
    if name.is_empty() {
        bad("a name cannot be empty")
    } else if name
        .chars()
        .any(|c| c.is_whitespace() || c.is_control() || c == ',' || c == ':')
    {
        bad("a name holds no blank, comma or colon")
    } else if what == "scheme" && crate::noise::predictor(name).is_some() {
        bad("`ekf` names the filter (and `ekf:<scheme>` the filter of a scheme)")
    } else if taken {
        bad("the name is taken")
    } else {
        Ok(())
    }
}

impl Registry {
    /// A registry with nothing in it.
    pub fn empty() -> Self {
        Registry::default()
    }

    /// vislink's built-in schemes (`euler`, `rk4`, `abm4`, `bdf4`, `held-twist`, `exact`,
    /// and the comparison variants `abm4-cont`, `bdf4-cont`), robots (`superscout`, `camera`,
    /// `arm`) and features (`points`, `lines`, `inverse-depth-points`).
    pub fn builtin() -> Self {
        let mut registry = Registry::empty();
        crate::builtin::register(&mut registry);
        registry
    }

    /// Registers scheme `name`, built by `build` for every run that names it.
    ///
    /// # Errors
    /// [`RegistryError::BadName`]: taken, empty, or holding a blank, comma or colon.
    pub fn add_scheme<F>(&mut self, name: &str, build: F) -> Result<&mut Self, RegistryError>
    where
        F: Fn() -> Box<dyn Integrator> + Send + Sync + 'static,
    {
        self.insert_scheme(name, Arc::new(build), false)
    }

    /// A built-in table scheme (listed by [`default_schemes`](Registry::default_schemes)).
    pub(crate) fn add_table_scheme<F>(&mut self, name: &str, build: F)
    where
        F: Fn() -> Box<dyn Integrator> + Send + Sync + 'static,
    {
        let _ = self.insert_scheme(name, Arc::new(build), true);
    }

    fn insert_scheme(
        &mut self,
        name: &str,
        build: SchemeBuild,
        default: bool,
    ) -> Result<&mut Self, RegistryError> {
        check_name("scheme", name, self.has_scheme(name))?;
        self.schemes.push(SchemeEntry {
            name: name.to_string(),
            build,
            default,
        });
        Ok(self)
    }

    /// Registers robot kind `name`: `build` makes it from its parameters `P`, read from the
    /// `[robot]` table of a scenario or setup without the tools' own keys (`kind`, and a
    /// scenario's `start` and `goal`).
    ///
    /// # Errors
    /// [`RegistryError::BadName`].
    pub fn add_robot<P, F>(&mut self, name: &str, build: F) -> Result<&mut Self, RegistryError>
    where
        P: DeserializeOwned,
        F: Fn(P) -> Result<Robot, ParamError> + Send + Sync + 'static,
    {
        check_name("robot kind", name, self.robot_entry(name).is_some())?;
        self.robots.push(RobotEntry {
            name: name.to_string(),
            build: Arc::new(move |table: &Table<'_>| {
                let params = table.deserialize::<P>()?;
                build(params).map_err(|e| table.error(e))
            }),
            log_columns: Vec::new(),
        });
        Ok(self)
    }

    /// Names the log columns only robot kind `name` has (its inputs, its logged
    /// configuration), so that a replay of a log of that kind under another kind's setup
    /// says so. Optional.
    pub fn set_log_columns(&mut self, name: &str, columns: &[&str]) {
        if let Some(entry) = self.robots.iter_mut().find(|e| e.name == name) {
            entry.log_columns = columns.iter().map(|c| c.to_string()).collect();
        }
    }

    /// Registers feature `name`: `build` makes it from its parameters `P` (read from the
    /// `[feature]` table of a setup, or `[reconstruct]` of a scenario, without the tools'
    /// keys) and the [`FeatureContext`] of the run.
    ///
    /// # Errors
    /// [`RegistryError::BadName`].
    pub fn add_feature<P, F>(&mut self, name: &str, build: F) -> Result<&mut Self, RegistryError>
    where
        P: DeserializeOwned,
        F: Fn(P, &FeatureContext<'_>) -> Result<Box<dyn Feature>, ParamError>
            + Send
            + Sync
            + 'static,
    {
        check_name("feature", name, self.feature_entry(name).is_some())?;
        self.features.push(FeatureEntry {
            name: name.to_string(),
            build: Arc::new(move |table: &Table<'_>, context: &FeatureContext<'_>| {
                let params = table.deserialize::<P>()?;
                build(params, context).map_err(|e| table.error(e))
            }),
        });
        Ok(self)
    }

    /// Whether scheme `name` is registered (a filter's name `ekf:<scheme>` is not: see
    /// [`crate::noise::predictor`]).
    pub fn has_scheme(&self, name: &str) -> bool {
        self.schemes.iter().any(|e| e.name == name)
    }

    /// A new instance of scheme `name`.
    ///
    /// # Errors
    /// [`RegistryError::UnknownName`], listing every registered scheme and the filter's names.
    pub fn scheme(&self, name: &str) -> Result<Box<dyn Integrator>, RegistryError> {
        match self.schemes.iter().find(|e| e.name == name) {
            Some(e) => Ok((e.build)()),
            None => Err(self.unknown_scheme(name)),
        }
    }

    /// The error for an unknown scheme `name`.
    pub(crate) fn unknown_scheme(&self, name: &str) -> RegistryError {
        let mut known = self.scheme_names().join(", ");
        known.push_str(&format!(", {f}, {f}:<scheme>", f = crate::noise::FILTER));
        RegistryError::UnknownName {
            what: "scheme",
            name: name.to_string(),
            known,
        }
    }

    /// Every registered scheme's name, in registration order.
    pub fn scheme_names(&self) -> Vec<&str> {
        self.schemes.iter().map(|e| e.name.as_str()).collect()
    }

    /// The schemes a scenario runs when it names none (vislink's table schemes).
    pub fn default_schemes(&self) -> Vec<&str> {
        self.schemes
            .iter()
            .filter(|e| e.default)
            .map(|e| e.name.as_str())
            .collect()
    }

    fn robot_entry(&self, name: &str) -> Option<&RobotEntry> {
        self.robots.iter().find(|e| e.name == name)
    }

    /// Builds robot kind `kind` from its table (the tools' keys taken out).
    ///
    /// # Errors
    /// [`RegistryError::UnknownName`] (placed at `kind_at` by the caller), or the robot's own
    /// parameter errors, placed in the file.
    pub fn robot(&self, kind: &str, table: &Table<'_>) -> Result<Robot, RegistryError> {
        let entry = self
            .robot_entry(kind)
            .ok_or_else(|| RegistryError::UnknownName {
                what: "robot kind",
                name: kind.to_string(),
                known: self.robot_kinds().join(", "),
            })?;
        (entry.build)(table)
    }

    /// Every registered robot kind.
    pub fn robot_kinds(&self) -> Vec<&str> {
        self.robots.iter().map(|e| e.name.as_str()).collect()
    }

    /// The kind (other than `kind`) whose log columns include `column`, if any.
    pub fn kind_with_log_column(&self, kind: &str, column: &str) -> Option<&str> {
        self.robots
            .iter()
            .find(|e| e.name != kind && e.log_columns.iter().any(|c| c == column))
            .map(|e| e.name.as_str())
    }

    fn feature_entry(&self, name: &str) -> Option<&FeatureEntry> {
        self.features.iter().find(|e| e.name == name)
    }

    /// Builds feature `name` from its table (the tools' keys taken out) and the run's
    /// context.
    ///
    /// # Errors
    /// [`RegistryError::UnknownName`], or the feature's own parameter errors, placed in the file.
    pub fn feature(
        &self,
        name: &str,
        table: &Table<'_>,
        context: &FeatureContext<'_>,
    ) -> Result<Box<dyn Feature>, RegistryError> {
        let entry = self
            .feature_entry(name)
            .ok_or_else(|| RegistryError::UnknownName {
                what: "feature",
                name: name.to_string(),
                known: self.feature_names().join(", "),
            })?;
        (entry.build)(table, context)
    }

    /// Every registered feature's name.
    pub fn feature_names(&self) -> Vec<&str> {
        self.features.iter().map(|e| e.name.as_str()).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_checked() {
        let mut r = Registry::builtin();
        let rk4 = || Box::new(vislink_integrators::Rk4::new()) as Box<dyn Integrator>;
        for (name, reason) in [
            ("rk4", "taken"),
            ("", "empty"),
            ("my scheme", "blank"),
            ("a,b", "comma"),
            ("ekf", "filter"),
            ("ekf:x", "colon"),
        ] {
            let e = r.add_scheme(name, rk4).map(|_| ()).unwrap_err();
            assert!(e.to_string().contains(reason), "{name}: {e}");
        }
        r.add_scheme("rk4-again", rk4).unwrap();
        assert_eq!(r.scheme("rk4-again").unwrap().name(), "rk4");
        assert!(!r.default_schemes().contains(&"rk4-again"));
        let e = r.scheme("rk5").map(|_| ()).unwrap_err().to_string();
        assert!(
            e.starts_with("unknown scheme `rk5`; known schemes: euler, rk4, abm4, bdf4"),
            "{e}"
        );
        assert!(e.ends_with("rk4-again, ekf, ekf:<scheme>"), "{e}");
    }
}
