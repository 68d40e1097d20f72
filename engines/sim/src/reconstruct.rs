//! A feature reconstructed alongside the points that drive the controller: the paper's
//! ellipse experiment (its Table 2, Algorithm 1) and moment experiment (its Table 3,
//! Algorithm 2), §3.3.1.
//!
//! In a closed-loop run with a scheme, a second [`Estimator`] with the same scheme, the same
//! robot and the same inputs reconstructs the chosen feature of a planar ellipse-shaped
//! target. It is initialized from the exact feature at `t_0`, re-anchored to it at every
//! step with an image (like the points), and compared with the truth at every step without
//! image:
//!
//! - **ellipse** ([`PlanarEllipse`], state `(E1..E5, X_i, Y_i, z_i)`): the truth `E` is the
//!   exact image conic of the 3D ellipse ([`EllipseTarget::image_conic`], from the target's
//!   3D geometry, not from a fit, so that the re-fitted route below is judged by an
//!   independent reference); ε_El is `max_i |X̃_i² + Ẽ1 Ỹ_i² + Ẽ2 X̃_i Ỹ_i + Ẽ3 X̃_i + 2 Ẽ4 Ỹ_i
//!   + Ẽ5|` over the estimated points with the estimated ellipse (the paper's eq. 28 with
//!   the absolute value of math §10). The second route, "points propagated, ellipse
//!   re-fitted", fits the conic through the same estimator's points
//!   ([`EllipseQuadric::through_points`]) and is scored the same way;
//! - **moments** ([`PolygonMoments`], state: the contour points in order): the truth is the
//!   moments of the polygon of the **true** projected contour points (math §6.3 caveat);
//!   the error of that polygon with respect to the true ellipse (area, centre) is measured
//!   too, to show how much of a moment error is the polygon's and not the scheme's;
//! - **a registered feature** (a plug-in's, or a built-in such as `points`): its truth is
//!   the feature seen from the target's contour points ([`ObservableFeature::observe`](vislink_core::ObservableFeature::observe)); its error is
//!   `|ψ_i − ψ̃_i|` per component, standard deviation and maximum over the steps without
//!   image ([`FeatureMetrics`]).

use crate::SimError;
use crate::metrics::{
    EllipseErrors, EllipseMetrics, FeatureMetrics, MomentErrors, MomentMetrics, Statistic,
};
use crate::world::World;
use nalgebra::{Isometry3, Matrix3, Point3, Vector3};
use std::sync::Arc;
use vislink_core::{
    Estimator, EstimatorConfig, Feature, Integrator, Kinematics, Reconstructor, capability,
};

/// What needs a registered feature's observation from points: the truth and the image noise
/// of a simulation (checked when the tracker is built).
pub(crate) const TRUTH: &str = "a simulation's truth of its `[reconstruct]` feature";
use vislink_features::{EllipseQuadric, PlanarEllipse, PlaneFit, PolygonMoments};

/// Which feature is reconstructed alongside the points.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum FeatureKind {
    /// The paper's Algorithm 1: `(E1..E5)` integrated with its rates, plus the points
    /// carrying the plane (the paper's Table 2).
    Ellipse,
    /// The paper's Algorithm 2: the contour points integrated, the moments `(m00, Xg, Yg)`
    /// computed from them (the paper's Table 3).
    Moments,
    /// A feature of the registry, by its name.
    Registered(String),
}

impl FeatureKind {
    /// `ellipse`, `moments`, or the registered feature's name (the scenario key's values).
    pub fn name(&self) -> &str {
        match self {
            FeatureKind::Ellipse => "ellipse",
            FeatureKind::Moments => "moments",
            FeatureKind::Registered(name) => name,
        }
    }
}

/// A planar ellipse-shaped target (world frame, metres): the points `centre + a cos α u +
/// b sin α w`, `u`, `w` orthonormal (the geometry of
/// [`ellipse_points`](crate::world::ellipse_points)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EllipseTarget {
    /// Centre, world frame, m.
    pub centre: Point3<f64>,
    /// Unit direction of the first semi-axis (horizontal: `facing × z_up`).
    pub u: Vector3<f64>,
    /// Unit direction of the second semi-axis (`u × facing`).
    pub w: Vector3<f64>,
    /// Semi-axes `(a, b)` along `u` and `w`, m.
    pub semi_axes: (f64, f64),
}

impl EllipseTarget {
    /// The target of [`ellipse_points`](crate::world::ellipse_points)' parameters.
    ///
    /// # Errors
    /// [`SimError::InvalidTarget`] for a zero, non-finite or vertical `facing`.
    pub fn new(
        centre: Point3<f64>,
        facing: Vector3<f64>,
        semi_axes: (f64, f64),
    ) -> Result<Self, SimError> {
        let invalid = |what: &str| SimError::InvalidTarget(what.to_string());
        let n = facing
            .try_normalize(1e-12)
            .ok_or_else(|| invalid("the facing direction is zero"))?;
        let u = n
            .cross(&Vector3::z())
            .try_normalize(1e-9)
            .ok_or_else(|| invalid("the facing direction is vertical"))?;
        Ok(EllipseTarget {
            centre,
            u,
            w: u.cross(&n),
            semi_axes,
        })
    }

    /// The exact image of the target's contour seen by a camera of focal length `focal_px`
    /// at pose `camera_pose` (camera → world), in the paper's quadric form (pixels relative
    /// to the principal point, math §5.1): with `H = K [u_c | w_c | C_c]` the homography
    /// from the target's plane coordinates `(s, t, 1)` to the pixel `K p`, the contour
    /// `s²/a² + t²/b² = 1` maps to `Q = H⁻ᵀ diag(1/a², 1/b², −1) H⁻¹`, scaled to `Q11 = 1`.
    ///
    /// ```
    /// use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
    /// use vislink_sim::reconstruct::EllipseTarget;
    /// // A circle of radius 0.25 m, 2 m straight ahead of a camera looking along world x
    /// // (camera x = world −y, camera y = world −z): a centred image circle of radius f r / d.
    /// let circle = EllipseTarget::new(Point3::new(2.0, 0.0, 0.0), -Vector3::x(), (0.25, 0.25))?;
    /// let axes = Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0);
    /// let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(axes));
    /// let pose = Isometry3::from_parts(Translation3::identity(), rotation);
    /// let e = circle.image_conic(&pose, 800.0)?.e;
    /// let radius = 800.0 * 0.25 / 2.0;
    /// for (got, want) in e.iter().zip([1.0, 0.0, 0.0, 0.0, -radius * radius]) {
    ///     assert!((got - want).abs() < 1e-9 * radius * radius, "{e:?}");
    /// }
    /// # Ok::<(), vislink_sim::SimError>(())
    /// ```
    ///
    /// # Errors
    /// [`SimError::InvalidTarget`] if the camera's centre is on the target's plane (the
    /// image is degenerate).
    pub fn image_conic(
        &self,
        camera_pose: &Isometry3<f64>,
        focal_px: f64,
    ) -> Result<EllipseQuadric, SimError> {
        let to_camera = camera_pose.inverse();
        let c = to_camera * self.centre;
        let (u, w) = (to_camera * self.u, to_camera * self.w);
        let k = Matrix3::from_diagonal(&Vector3::new(focal_px, focal_px, 1.0));
        let h = k * Matrix3::from_columns(&[u, w, c.coords]);
        let degenerate = || SimError::InvalidTarget("the camera is on the target's plane".into());
        let h_inv = h.try_inverse().ok_or_else(degenerate)?;
        let (a, b) = self.semi_axes;
        let d = Matrix3::from_diagonal(&Vector3::new(1.0 / (a * a), 1.0 / (b * b), -1.0));
        EllipseQuadric::from_matrix(&(h_inv.transpose() * d * h_inv)).map_err(|_| degenerate())
    }
}

/// What a scenario reconstructs alongside its points (`[reconstruct]`, scenarios/README.md).
#[derive(Clone)]
pub struct Reconstruct {
    /// The feature.
    pub kind: FeatureKind,
    /// The target whose feature it is.
    pub target: EllipseTarget,
    /// The feature's own points on the target's contour (world frame, m, in contour order)
    /// and the camera: the paper uses 25 for the ellipse, 15 for the moments.
    pub world: World,
    /// A registered feature, as its constructor built it from the `[reconstruct]` table.
    pub feature: Option<Arc<dyn Feature>>,
}

impl std::fmt::Debug for Reconstruct {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Reconstruct")
            .field("kind", &self.kind)
            .field("target", &self.target)
            .field("world", &self.world)
            .field("feature", &self.feature.as_ref().map(|f| f.name()))
            .finish()
    }
}

/// The largest condition number accepted for the re-fitted conic (normalized coordinates;
/// a well-spread contour gives far less): above it the re-fit route is reported failed.
const REFIT_MAX_CONDITION: f64 = 1e12;

/// The second estimator of a run and its error statistics.
pub(crate) struct Tracker {
    kind: FeatureKind,
    target: EllipseTarget,
    world: World,
    estimator: Estimator,
    ellipse: Option<PlanarEllipse>,
    moments: Option<PolygonMoments>,
    /// A registered feature's per-component error statistics.
    components: Vec<Statistic>,
    /// The target's points in the camera frame (a registered feature's truth).
    camera_points: Vec<nalgebra::Point3<f64>>,
    truth: Vec<f64>,
    pose: Isometry3<f64>,
    all: Vec<bool>,
    integrated: [Statistic; 6],
    refit: [Statistic; 6],
    reconstruction: [Statistic; 3],
    polygon: [Statistic; 3],
    failed: Option<String>,
    refit_failed: Option<String>,
    /// A registered feature's noisy images (a scenario with `[noise]`).
    noise: Option<ImageNoise>,
}

/// The image noise of a registered feature: each of its points moved in its own depth plane
/// so that its image moves by a Gaussian `σ` pixels per axis, and the feature observed from
/// the moved points. Exact for any feature that observes from points
/// ([`ObservableFeature`](vislink_core::ObservableFeature)) (a point's
/// `X = f x / z` moves by `σ n` exactly), so a segment's ends, a cloud's points or a plug-in's
/// own points are perturbed alike.
struct ImageNoise {
    rng: crate::noise::Rng,
    /// `σ`, pixels of the ideal image (focal length `f`).
    sigma_px: f64,
    points: Vec<Point3<f64>>,
    /// The feature observed from the moved points: what the step's image gives.
    state: Vec<f64>,
}

impl ImageNoise {
    /// Observes `feature` from `points` (camera frame) with their images moved by the noise.
    fn observe(
        &mut self,
        feature: &dyn Feature,
        points: &[Point3<f64>],
        focal_px: f64,
    ) -> Result<(), vislink_core::CoreError> {
        self.points.clear();
        for p in points {
            let scale = self.sigma_px * p.z / focal_px;
            let (dx, dy) = (self.rng.normal(), self.rng.normal());
            self.points
                .push(Point3::new(p.x + scale * dx, p.y + scale * dy, p.z));
        }
        capability::observable(feature, TRUTH)?.observe(&self.points, &mut self.state)
    }
}

impl Tracker {
    /// A tracker of `reconstruct` with the scheme `integrator`, started from the exact
    /// feature at configuration `q`.
    pub(crate) fn new(
        reconstruct: &Reconstruct,
        robot: &dyn Kinematics,
        kinematics: Box<dyn Kinematics>,
        integrator: Box<dyn Integrator>,
        config: EstimatorConfig,
        q: &[f64],
    ) -> Result<Tracker, SimError> {
        let camera = reconstruct.world.camera;
        let count = reconstruct.world.landmarks.len();
        let (feature, ellipse, moments): (Box<dyn Feature>, _, _) = match &reconstruct.kind {
            FeatureKind::Ellipse => {
                let f = PlanarEllipse::with_points(camera, count, PlaneFit::default());
                (Box::new(f.clone()), Some(f), None)
            }
            FeatureKind::Moments => {
                let f = PolygonMoments::new(camera, count, PlaneFit::default());
                (Box::new(f.clone()), None, Some(f))
            }
            FeatureKind::Registered(name) => {
                let f = reconstruct.feature.clone().ok_or_else(|| {
                    SimError::InvalidTarget(format!("the feature `{name}` was not built"))
                })?;
                capability::observable(f.as_ref(), TRUTH)?;
                (Box::new(f), None, None)
            }
        };
        let dim = feature.dim();
        let mut tracker = Tracker {
            kind: reconstruct.kind.clone(),
            target: reconstruct.target,
            world: reconstruct.world.clone(),
            estimator: Estimator::new(feature, kinematics, integrator, config)?,
            ellipse,
            moments,
            components: vec![Statistic::default(); dim],
            camera_points: Vec::with_capacity(count),
            truth: vec![0.0; dim],
            pose: Isometry3::identity(),
            all: vec![true; dim],
            integrated: Default::default(),
            refit: Default::default(),
            reconstruction: Default::default(),
            polygon: Default::default(),
            failed: None,
            refit_failed: None,
            noise: None,
        };
        tracker.observe(robot, q, 0.0)?;
        tracker.estimator.initialize(0.0, &tracker.truth, q)?;
        Ok(tracker)
    }

    /// The exact feature state at `q` into `self.truth`.
    fn observe(&mut self, robot: &dyn Kinematics, q: &[f64], t: f64) -> Result<(), SimError> {
        self.pose = robot.camera_pose(q)?;
        let offset = match self.kind {
            FeatureKind::Ellipse => {
                let conic = self
                    .target
                    .image_conic(&self.pose, self.world.camera.focal_px())?;
                self.truth[..5].copy_from_slice(&conic.e);
                5
            }
            FeatureKind::Moments => 0,
            FeatureKind::Registered(_) => {
                let world_to_camera = self.pose.inverse();
                self.camera_points.clear();
                self.camera_points.extend(
                    self.world
                        .landmarks
                        .iter()
                        .map(|p| world_to_camera.transform_point(p)),
                );
                capability::observable(self.estimator.feature(), TRUTH)?
                    .observe(&self.camera_points, &mut self.truth)?;
                return Ok(());
            }
        };
        self.world.observe(robot, q, t, &mut self.truth[offset..])
    }

    fn fail(&mut self, e: impl std::fmt::Display) {
        if self.failed.is_none() {
            self.failed = Some(e.to_string());
        }
    }

    /// Predicts over one period under `q_dot`, then reads the truth at the new `q`.
    pub(crate) fn step(
        &mut self,
        robot: &dyn Kinematics,
        q_dot: &[f64],
        period: f64,
        q: &[f64],
        t: f64,
    ) {
        if self.failed.is_some() {
            return;
        }
        if let Err(e) = self.estimator.predict(q_dot, period) {
            return self.fail(e);
        }
        if let Err(e) = self.observe(robot, q, t) {
            self.fail(e);
        }
    }

    /// Adds the errors of the current estimate to the statistics (a step without image).
    pub(crate) fn measure(&mut self) {
        if self.failed.is_some() {
            return;
        }
        let state = self.estimator.state();
        if matches!(self.kind, FeatureKind::Registered(_)) {
            for ((s, a), b) in self.components.iter_mut().zip(&self.truth).zip(state) {
                s.add((a - b).abs());
            }
        }
        if let Some(feature) = &self.ellipse {
            let truth = feature.ellipse(&self.truth);
            let integrated = feature.ellipse(state);
            let points = &state[5..];
            add_ellipse(&mut self.integrated, &truth, &integrated, points);
            if self.refit_failed.is_none() {
                let f = self.world.camera.focal_px();
                match EllipseQuadric::through_points(
                    points.chunks_exact(3).map(|p| (p[0], p[1])),
                    f,
                    REFIT_MAX_CONDITION,
                ) {
                    Ok((refit, _)) => add_ellipse(&mut self.refit, &truth, &refit, points),
                    Err(e) => self.refit_failed = Some(e.to_string()),
                }
            }
        }
        if let Some(feature) = &self.moments {
            let (truth, estimate) = match (feature.moments(&self.truth), feature.moments(state)) {
                (Ok(a), Ok(b)) => (a, b),
                (Err(e), _) | (_, Err(e)) => return self.fail(e),
            };
            for (s, (a, b)) in self.reconstruction.iter_mut().zip([
                (truth.area, estimate.area),
                (truth.xg, estimate.xg),
                (truth.yg, estimate.yg),
            ]) {
                s.add((a - b).abs());
            }
            match self.exact_ellipse_moments() {
                Ok((area, xc, yc)) => {
                    for (s, (a, b)) in self.polygon.iter_mut().zip([
                        (truth.area, area),
                        (truth.xg, xc),
                        (truth.yg, yc),
                    ]) {
                        s.add((a - b).abs());
                    }
                }
                Err(e) => self.fail(e),
            }
        }
    }

    /// Area (px²) and centre (px) of the exact image ellipse at the configuration of the
    /// last truth.
    fn exact_ellipse_moments(&self) -> Result<(f64, f64, f64), SimError> {
        let conic = self
            .target
            .image_conic(&self.pose, self.world.camera.focal_px())?;
        let c = conic
            .to_centred()
            .map_err(|e| SimError::InvalidTarget(e.to_string()))?;
        Ok((c.area(), c.xc, c.yc))
    }

    /// Gives a registered feature noisy images: every re-anchoring then takes the feature
    /// seen from its points with their images moved by a Gaussian `sigma_px` per axis,
    /// drawn from the generator of `seed` (its own sequence, so the controller's points see
    /// the same noise with or without a feature alongside). The ellipse and moment
    /// experiments keep exact images.
    pub(crate) fn with_image_noise(mut self, seed: u64, sigma_px: f64) -> Tracker {
        if matches!(self.kind, FeatureKind::Registered(_)) && sigma_px > 0.0 {
            self.noise = Some(ImageNoise {
                rng: crate::noise::Rng::new(seed),
                sigma_px,
                points: Vec::with_capacity(self.camera_points.capacity()),
                state: vec![0.0; self.truth.len()],
            });
        }
        self
    }

    /// Re-anchors the estimate to the feature the step's image gives: the exact feature,
    /// or with [`Tracker::with_image_noise`] the noisy one.
    pub(crate) fn reanchor(&mut self) {
        if self.failed.is_some() {
            return;
        }
        let focal_px = self.world.camera.focal_px();
        let anchored = match &mut self.noise {
            Some(noise) => noise
                .observe(self.estimator.feature(), &self.camera_points, focal_px)
                .and_then(|()| self.estimator.reanchor(&noise.state, &self.all)),
            None => self.estimator.reanchor(&self.truth, &self.all),
        };
        if let Err(e) = anchored {
            self.fail(e);
        }
    }

    /// The metrics of the run: `(ellipse, moments, feature)`, one of them `Some`.
    pub(crate) fn finish(
        &self,
    ) -> (
        Option<EllipseMetrics>,
        Option<MomentMetrics>,
        Option<FeatureMetrics>,
    ) {
        let points = self.world.landmarks.len();
        match &self.kind {
            FeatureKind::Ellipse => (
                Some(EllipseMetrics {
                    points,
                    window_steps: self.integrated[0].count(),
                    integrated: EllipseErrors::from_statistics(&self.integrated),
                    refit: EllipseErrors::from_statistics(&self.refit),
                    failed: self.failed.clone(),
                    refit_failed: self.refit_failed.clone(),
                }),
                None,
                None,
            ),
            FeatureKind::Moments => (
                None,
                Some(MomentMetrics {
                    points,
                    window_steps: self.reconstruction[0].count(),
                    reconstruction: MomentErrors::from_statistics(&self.reconstruction),
                    polygon_vs_ellipse: MomentErrors::from_statistics(&self.polygon),
                    failed: self.failed.clone(),
                }),
                None,
            ),
            FeatureKind::Registered(name) => {
                let feature = self.estimator.feature();
                (
                    None,
                    None,
                    Some(FeatureMetrics {
                        feature: name.clone(),
                        points,
                        window_steps: self.components.first().map_or(0, Statistic::count),
                        components: (0..feature.dim())
                            .map(|c| feature.component_name(c))
                            .collect(),
                        std: self.components.iter().map(Statistic::std).collect(),
                        max: self.components.iter().map(Statistic::max).collect(),
                        failed: self.failed.clone(),
                    }),
                )
            }
        }
    }
}

/// Adds `|E_i − Ẽ_i|` (i = 1..5) and ε_El of `estimate` over `points` (X, Y, z triples).
fn add_ellipse(
    stats: &mut [Statistic; 6],
    truth: &EllipseQuadric,
    estimate: &EllipseQuadric,
    points: &[f64],
) {
    for (s, (a, b)) in stats.iter_mut().zip(truth.e.iter().zip(&estimate.e)) {
        s.add((a - b).abs());
    }
    let eps = points
        .chunks_exact(3)
        .map(|p| estimate.residual(p[0], p[1]).abs())
        .fold(0.0, f64::max);
    stats[5].add(eps);
}
