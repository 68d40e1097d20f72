//! The camera's kinematic screw (body twist).

#[allow(unused_imports)]
use crate::prelude::*;

use crate::Scalar;
use nalgebra::{Vector3, Vector6};

/// The camera twist `v_c = (V, Ω)`: linear velocity of the optical centre and angular
/// velocity of the camera frame with respect to the world, **both expressed in the camera
/// frame** (math §0.1). Units: m/s and rad/s.
///
/// A point fixed in the world, with camera coordinates `p`, moves as `p_dot = −V − Ω × p`
/// (math eq. 0.1).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Twist<T: Scalar = f64> {
    /// `V = (Vx, Vy, Vz)`, m/s, camera frame.
    pub linear: Vector3<T>,
    /// `Ω = (Ωx, Ωy, Ωz)`, rad/s, camera frame.
    pub angular: Vector3<T>,
}

impl Twist<f64> {
    /// The zero twist.
    pub const ZERO: Twist = Twist {
        linear: Vector3::new(0.0, 0.0, 0.0),
        angular: Vector3::new(0.0, 0.0, 0.0),
    };
}

impl<T: Scalar> Twist<T> {
    /// The zero twist, in any precision.
    pub fn zero() -> Self {
        Twist {
            linear: Vector3::zeros(),
            angular: Vector3::zeros(),
        }
    }

    /// The twist in precision `U` (each component rounded by [`Scalar::of`]).
    pub fn cast<U: Scalar>(&self) -> Twist<U> {
        Twist::from_array(self.to_array().map(|c| U::of(c.as_f64())))
    }

    /// A twist from its linear and angular parts.
    pub fn new(linear: Vector3<T>, angular: Vector3<T>) -> Self {
        Twist { linear, angular }
    }

    /// A twist from `[Vx, Vy, Vz, Ωx, Ωy, Ωz]`, the column order of every interaction
    /// matrix in vislink (math §1.2).
    pub fn from_array(v: [T; 6]) -> Self {
        Twist {
            linear: Vector3::new(v[0], v[1], v[2]),
            angular: Vector3::new(v[3], v[4], v[5]),
        }
    }

    /// `[Vx, Vy, Vz, Ωx, Ωy, Ωz]`.
    pub fn to_array(&self) -> [T; 6] {
        [
            self.linear.x,
            self.linear.y,
            self.linear.z,
            self.angular.x,
            self.angular.y,
            self.angular.z,
        ]
    }

    /// The twist as a 6-vector `(V, Ω)`.
    pub fn to_vector(&self) -> Vector6<T> {
        Vector6::from(self.to_array())
    }

    /// Whether all six components are finite.
    pub fn is_finite(&self) -> bool {
        self.to_array().iter().all(|c| c.is_finite())
    }

    /// The twist scaled by `s`.
    pub fn scaled(&self, s: T) -> Twist<T> {
        Twist {
            linear: self.linear * s,
            angular: self.angular * s,
        }
    }
}
