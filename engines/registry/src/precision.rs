//! The precision of a run (`[estimator] precision = "f64" | "f32"`) and the single-precision
//! reconstructor the tools drive like the `f64` one.

use crate::RegistryError;
use std::sync::Arc;
use vislink_core::{
    CoreError, Estimator, EstimatorConfig, Feature, ImageView, Integrator, Kinematics,
    MeasurementReport, Reconstructor, convert,
};

/// The scalar a run's estimator computes in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Precision {
    /// Double precision, the default.
    #[default]
    F64,
    /// Single precision: the same schemes, points and robots in `f32`, for controllers whose
    /// FPU is single precision (its accuracy is measured in the book's precision chapter).
    F32,
}

impl Precision {
    /// The precision named `"f64"` or `"f32"`.
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "f64" => Some(Precision::F64),
            "f32" => Some(Precision::F32),
            _ => None,
        }
    }

    /// `"f64"` or `"f32"`.
    pub fn name(self) -> &'static str {
        match self {
            Precision::F64 => "f64",
            Precision::F32 => "f32",
        }
    }
}

/// An `f32` [`Estimator`] behind the `f64` [`Reconstructor`] interface the tools use: every
/// value crosses the boundary through [`convert`] (rounded to `f32` on the way in, exact on
/// the way out), into buffers allocated here, so a control period allocates nothing.
///
/// The `f64` twin of the feature answers the tools' questions about components (names,
/// kinds, image bounds); the `f32` one is integrated.
pub struct SinglePrecision {
    estimator: Estimator<f32>,
    feature: Box<dyn Feature>,
    state: Vec<f64>,
    configuration: Vec<f64>,
    values: Vec<f32>,
    inputs: Vec<f32>,
    single_configuration: Vec<f32>,
}

impl SinglePrecision {
    /// The `f32` estimator of `single` (the feature) on `kinematics` with `scheme`, and
    /// `feature`, the same feature in `f64`, for the tools.
    ///
    /// # Errors
    /// The features' dimensions differ, or the estimator refuses the configuration.
    pub fn new(
        feature: Box<dyn Feature>,
        single: Box<dyn Feature<f32>>,
        kinematics: Box<dyn Kinematics<f32>>,
        scheme: Box<dyn Integrator<f32>>,
        config: EstimatorConfig,
    ) -> Result<Self, RegistryError> {
        let dim = feature.dim();
        if single.dim() != dim {
            return Err(CoreError::DimensionMismatch {
                what: "f32 feature (against its f64 twin)",
                expected: dim,
                got: single.dim(),
            }
            .into());
        }
        let (qdim, udim) = (kinematics.configuration_dim(), kinematics.input_dim());
        let estimator = Estimator::with_precision(single, kinematics, scheme, config)?;
        Ok(SinglePrecision {
            estimator,
            feature,
            state: vec![0.0; dim],
            configuration: vec![0.0; qdim],
            values: vec![0.0; dim],
            inputs: vec![0.0; udim],
            single_configuration: vec![0.0; qdim],
        })
    }

    /// The estimator in `f32`.
    pub fn estimator(&self) -> &Estimator<f32> {
        &self.estimator
    }

    /// Copies the estimator's state and configuration out, in `f64` (exact).
    fn refresh(&mut self) -> Result<(), CoreError> {
        convert(self.estimator.state(), &mut self.state)?;
        convert(self.estimator.configuration(), &mut self.configuration)
    }
}

impl Reconstructor for SinglePrecision {
    fn initialize(
        &mut self,
        t: f64,
        state: &[f64],
        configuration: &[f64],
    ) -> Result<(), CoreError> {
        convert(state, &mut self.values)?;
        convert(configuration, &mut self.single_configuration)?;
        self.estimator
            .initialize(t, &self.values, &self.single_configuration)?;
        self.refresh()
    }

    fn predict(&mut self, inputs: &[f64], period: f64) -> Result<(), CoreError> {
        convert(inputs, &mut self.inputs)?;
        self.estimator.predict(&self.inputs, period)?;
        self.refresh()
    }

    fn set_configuration(&mut self, configuration: &[f64]) -> Result<(), CoreError> {
        convert(configuration, &mut self.single_configuration)?;
        self.estimator
            .set_configuration(&self.single_configuration)?;
        self.refresh()
    }

    fn apply_measurement(
        &mut self,
        values: &[f64],
        mask: &[bool],
    ) -> Result<MeasurementReport, CoreError> {
        convert(values, &mut self.values)?;
        self.estimator.reanchor(&self.values, mask)?;
        self.refresh()?;
        Ok(MeasurementReport::default())
    }

    fn state(&self) -> &[f64] {
        &self.state
    }

    fn configuration(&self) -> &[f64] {
        &self.configuration
    }

    fn time(&self) -> f64 {
        self.estimator.time()
    }

    fn feature(&self) -> &dyn Feature {
        self.feature.as_ref()
    }

    fn evaluations(&self) -> u64 {
        self.estimator.evaluations()
    }
}

/// The `f32` reconstructor of a run: the plain scheme `scheme` (built in, not a filter) on
/// the robot's `f32` version, integrating `single`, with `feature` its `f64` twin.
///
/// # Errors
/// [`RegistryError::NoSinglePrecision`] for a filter, a scheme without an `f32` version or a
/// robot without one (`robot_kind` names it); the estimator's own refusal.
pub fn single_reconstructor(
    scheme: &str,
    robot_kind: &str,
    robot: &crate::Robot,
    feature: Box<dyn Feature>,
    single: Box<dyn Feature<f32>>,
    config: EstimatorConfig,
) -> Result<Box<dyn Reconstructor>, RegistryError> {
    let kinematics = robot
        .single
        .clone()
        .ok_or_else(|| RegistryError::NoSinglePrecision {
            what: "robot kind",
            name: robot_kind.to_string(),
        })?;
    let scheme = crate::schemes::single(scheme)?;
    Ok(Box::new(SinglePrecision::new(
        feature,
        single,
        Box::new(kinematics),
        scheme,
        config,
    )?))
}

/// The built-in points feature in `f32`: `dim / 3` points seen by `camera` rounded to `f32`,
/// in view where `view` says so (a calibrated camera's lens and raw image, tested in `f64`
/// on the `f32` state widened).
///
/// # Errors
/// `feature` is not `"points"` ([`RegistryError::NoSinglePrecision`]), or the camera does not
/// fit in `f32`.
pub fn single_points(
    feature: &str,
    camera: &vislink_core::Camera,
    view: Option<&Arc<dyn ImageView>>,
    dim: usize,
) -> Result<Box<dyn Feature<f32>>, RegistryError> {
    if feature != "points" {
        return Err(RegistryError::NoSinglePrecision {
            what: "feature",
            name: feature.to_string(),
        });
    }
    let camera = camera.cast::<f32>()?;
    Ok(match view {
        Some(view) => Box::new(vislink_features::Points::with_view(
            camera,
            dim / 3,
            Arc::new(WidenedView(Arc::clone(view))),
        )),
        None => Box::new(vislink_features::Points::new(camera, dim / 3)),
    })
}

/// An `f64` image view asked about `f32` states.
#[derive(Debug)]
struct WidenedView(Arc<dyn ImageView>);

impl ImageView<f32> for WidenedView {
    fn leaves(&self, x: f32, y: f32) -> Option<usize> {
        self.0.leaves(f64::from(x), f64::from(y))
    }
}
