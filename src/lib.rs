//! # vislink
//!
//! vislink keeps a vision-based robot task running when its camera image is lost. While the
//! target is visible it tracks the visual features; when the image disappears (occlusion,
//! camera or image-processing failure, a camera slower than the control loop) it
//! reconstructs them from the last measured features and the robot's own motion, by
//! integrating the vision/motion link
//!
//! ```text
//! ψ_dot = L(ψ) J(q) q_dot
//! ```
//!
//! (interaction matrix `L`, robot Jacobian `J`), after Folio & Cadenat, "Treating image loss
//! by using the vision/motion link: a generic framework".
//!
//! This facade re-exports the workspace's crates:
//!
//! | module | crate | holds |
//! |---|---|---|
//! | [`core`] | `vislink-core` | `Twist`, `Camera`, the `Feature` / `Kinematics` / `Integrator` traits, `Estimator` |
//! | [`integrators`] | `vislink-integrators` | Euler, RK4, ABM4, BDF4 |
//! | [`features`] | `vislink-features` | points with depth, plane, ellipse, line, moments, 3D points |
//! | [`robots`] | `vislink-robots` | the Super-Scout II, a free-flying camera |
//! | [`arm`] | `vislink-arm` | a serial arm (DH parameters) with an eye-in-hand camera |
//! | [`camera`] | `vislink-camera` | calibrated cameras: intrinsics, lens models and their inverses, ROS camera_info |
//! | [`closed_form`] | `vislink-closed-form` | held-twist and exact-motion solvers |
//! | [`filter`] | `vislink-filter` | the extended Kalman filter over the same traits |
//! | [`registry`] | `vislink-registry` | the registry of schemes, robots and features by name; plug-in tables; the `[noise]` table |
//! | [`stream`] | `vislink-stream` | the live estimator of timestamped streams: tracks, images at their exposure, re-acquisition |
//! | [`io`] | `vislink-io` | outputs written whole, never over an input; bounded reads |
//!
//! The most used items are also at the top level.
//!
//! The facade is the library only: the simulator (`vislink-sim`), the replay of recorded
//! logs (`vislink-replay`, which reads CSV) and the command line (`vislink-cli`, the
//! `vislink` binary, with its plots and progress bars) are crates of their own, so that a
//! program embedding the estimator compiles none of them.
//!
//! ```
//! use vislink::{Camera, Estimator, EstimatorConfig, Points, SuperScout, Reconstructor};
//!
//! // Ten points seen by the Super-Scout's pan camera, reconstructed by RK4.
//! let camera = Camera::new(800.0)?;
//! let robot = SuperScout::new(0.1, 0.05, 0.0, 0.5)?;
//! let scheme = vislink::Registry::builtin().scheme("rk4")?;
//! let mut estimator = Estimator::new(
//!     Box::new(Points::new(camera, 1)),
//!     Box::new(robot),
//!     scheme,
//!     EstimatorConfig::default(),
//! )?;
//! // Last image: a point 10 px right of the centre, 3 m ahead; robot at the origin, pan 0.
//! estimator.initialize(0.0, &[10.0, 5.0, 3.0], &[0.0, 0.0, 0.0, 0.0])?;
//! // The image is lost: predict one control period of 50 ms, driving forward at 0.2 m/s.
//! estimator.predict(&[0.2, 0.0, 0.0], 0.05)?;
//! let z = estimator.state()[2];
//! assert!((z - (3.0 - 0.2 * 0.05)).abs() < 1e-12);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub use vislink_arm as arm;
pub use vislink_camera as camera;
pub use vislink_closed_form as closed_form;
pub use vislink_core as core;
pub use vislink_features as features;
pub use vislink_filter as filter;
pub use vislink_integrators as integrators;
pub use vislink_io as io;
pub use vislink_registry as registry;
pub use vislink_robots as robots;
pub use vislink_stream as stream;

/// nalgebra, whose types the traits' signatures use (`Isometry3`, `Point3`, `Vector3`): a
/// user's crate needs no direct dependency on it to implement a feature or a robot.
pub use nalgebra;

pub use vislink_arm::Arm;
pub use vislink_closed_form::{ExactMotion, HeldTwist};
pub use vislink_core::{
    Boundary, Camera, ComponentKind, CoreError, EstimateStatus, Estimator, EstimatorConfig,
    ExactKinematics, Feature, FeatureSet, History, Integrator, Kinematics, MeasurementReport,
    ObservableFeature, Reconstructor, RigidFeature, Scalar, System, Twist, TwistMode,
};
pub use vislink_features::InverseDepthCloud;
pub use vislink_features::Points;
pub use vislink_features::{
    CameraPoints, EllipseCentred, EllipseQuadric, FeatureError, ImageMoments, PlanarEllipse,
    PlanarLine, Plane, PlaneDynamics, PlaneFit, Polygon, PolygonMoments,
};
pub use vislink_integrators::{Abm4, Bdf4, Euler, Rk4};
pub use vislink_registry::{FeatureContext, ParamError, Registry, Robot};
pub use vislink_robots::{FreeCamera, SuperScout};

/// The book's chapters, compiled and run as doc-tests so that no example can rot.
#[cfg(doctest)]
pub mod book {
    #[doc = include_str!("../book/src/introduction.md")]
    pub struct Introduction;
    #[doc = include_str!("../book/src/getting-started.md")]
    pub struct GettingStarted;
    #[doc = include_str!("../book/src/replaying-a-log.md")]
    pub struct ReplayingALog;
    #[doc = include_str!("../book/src/control-loop.md")]
    pub struct ControlLoop;
    #[doc = include_str!("../book/src/plugins-in-the-tools.md")]
    pub struct PluginsInTheTools;
    #[doc = include_str!("../book/src/choosing-a-method.md")]
    pub struct ChoosingAMethod;
    #[doc = include_str!("../book/src/vision-motion-link.md")]
    pub struct VisionMotionLink;
    #[doc = include_str!("../book/src/custom-feature.md")]
    pub struct CustomFeature;
    #[doc = include_str!("../book/src/swapping-integrators.md")]
    pub struct SwappingIntegrators;
    #[doc = include_str!("../book/src/adding-a-robot.md")]
    pub struct AddingARobot;
    #[doc = include_str!("../book/src/performance.md")]
    pub struct Performance;
    #[doc = include_str!("../book/src/precision.md")]
    pub struct Precision;
    #[doc = include_str!("../book/src/c-binding.md")]
    pub struct CBinding;
    #[doc = include_str!("../book/src/noise-depth-faults.md")]
    pub struct NoiseDepthFaults;
    #[doc = include_str!("../book/src/architecture.md")]
    pub struct Architecture;
    #[doc = include_str!("../book/src/math.md")]
    pub struct Math;
}
