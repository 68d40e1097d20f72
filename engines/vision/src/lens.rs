//! The camera as the front end sees it: raw pixels to the estimator's feature state and to
//! undistorted normalized coordinates, and back (math §14.5).

use std::sync::Arc;
use vislink_camera::CalibratedCamera;
use vislink_core::Camera;

/// A camera's raw image: an ideal pinhole (`X = u − u0`, `x = X / f`) or a calibrated
/// camera with its lens.
#[derive(Debug, Clone)]
pub enum RawCamera {
    /// The ideal camera: focal length and principal point, px.
    Ideal {
        /// Focal length, px.
        f: f64,
        /// Principal point, px.
        u0: f64,
        /// Principal point, px.
        v0: f64,
    },
    /// A calibrated camera (intrinsics and lens).
    Calibrated(Arc<CalibratedCamera>),
}

impl RawCamera {
    /// The raw camera of a setup's camera: the calibrated one if given, else the ideal one.
    pub fn new(camera: &Camera, calibrated: Option<&Arc<CalibratedCamera>>) -> Self {
        match calibrated {
            Some(c) => RawCamera::Calibrated(Arc::clone(c)),
            None => {
                let (u0, v0) = camera.principal_point();
                RawCamera::Ideal {
                    f: camera.focal_px(),
                    u0,
                    v0,
                }
            }
        }
    }

    /// The focal length the feature states are scaled by (`fx`), px.
    pub fn focal(&self) -> f64 {
        match self {
            RawCamera::Ideal { f, .. } => *f,
            RawCamera::Calibrated(c) => c.intrinsics().fx(),
        }
    }

    /// The feature state `(X, Y)` of raw pixel `(u, v)`, if the lens inverts there.
    pub fn raw_to_state(&self, u: f64, v: f64) -> Option<(f64, f64)> {
        match self {
            RawCamera::Ideal { u0, v0, .. } => Some((u - u0, v - v0)),
            RawCamera::Calibrated(c) => c.raw_to_state(u, v).ok(),
        }
    }

    /// The raw pixel of the feature state `(X, Y)`, if the lens gives one.
    pub fn state_to_raw(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        match self {
            RawCamera::Ideal { u0, v0, .. } => Some((x + u0, y + v0)),
            RawCamera::Calibrated(c) => c.state_to_raw(x, y).ok(),
        }
    }

    /// The undistorted normalized point `(x, y) = (X, Y) / f` of raw pixel `(u, v)`.
    pub fn raw_to_normalized(&self, u: f64, v: f64) -> Option<(f64, f64)> {
        let f = self.focal();
        self.raw_to_state(u, v).map(|(x, y)| (x / f, y / f))
    }

    /// The raw pixel of the undistorted normalized point `(x, y)`.
    pub fn normalized_to_raw(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        let f = self.focal();
        self.state_to_raw(f * x, f * y)
    }
}
