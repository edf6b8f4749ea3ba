//! Spatial (6D) vectors and rigid-body inertia in Plücker coordinates, all in the ground frame
//! about the ground origin (Featherstone, "Rigid Body Dynamics Algorithms", 2008, ch. 2).
//!
//! A [`Motion`] `[ω; v]` is a body's angular velocity and the velocity of the body-fixed point
//! at the origin; a [`Force`] `[n; f]` is a moment about the origin and a force. Their pairing is
//! `ω · n + v · f` (power). A [`SpatialInertia`] about the origin, of a body with mass `m`,
//! centre of mass `c` and inertia `I_c` about it, is
//!
//! ```text
//! I = [ I_O    [h]× ]       h = m c,   I_O = I_c + m (|c|² 1 - c cᵀ)
//!     [ [h]×ᵀ  m 1  ]
//! ```
//!
//! so that `I [ω; v] = [I_O ω + h × v; m v - h × ω]` is the body's momentum about the origin.

use std::ops::{Add, AddAssign, Mul, Sub};

use nalgebra::{Matrix3, Vector3};

/// A spatial motion vector `[ω; v]`: velocity, acceleration, or a joint's motion axis.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(super) struct Motion {
    pub(super) angular: Vector3<f64>,
    pub(super) linear: Vector3<f64>,
}

/// A spatial force vector `[n; f]`: a moment about the origin and a force.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(super) struct Force {
    pub(super) moment: Vector3<f64>,
    pub(super) force: Vector3<f64>,
}

/// The inertia of a rigid body (or several) about the origin, in ground.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(super) struct SpatialInertia {
    /// m [kg]
    pub(super) mass: f64,
    /// h = m c [kg m]
    pub(super) first_moment: Vector3<f64>,
    /// I_O [kg m²]: the rotational inertia about the origin.
    pub(super) rotational: Matrix3<f64>,
}

impl Motion {
    pub(super) fn zero() -> Self {
        Self::default()
    }

    /// `v ×m u`: the rate of change of `u` fixed in a body moving with `self`.
    pub(super) fn cross_motion(&self, u: &Motion) -> Motion {
        Motion {
            angular: self.angular.cross(&u.angular),
            linear: self.angular.cross(&u.linear) + self.linear.cross(&u.angular),
        }
    }

    /// `v ×* f`: the rate of change of `f` fixed in a body moving with `self`.
    pub(super) fn cross_force(&self, f: &Force) -> Force {
        Force {
            moment: self.angular.cross(&f.moment) + self.linear.cross(&f.force),
            force: self.angular.cross(&f.force),
        }
    }

    /// The power pairing `ω · n + v · f`.
    pub(super) fn dot(&self, f: &Force) -> f64 {
        self.angular.dot(&f.moment) + self.linear.dot(&f.force)
    }
}

impl Add for Motion {
    type Output = Motion;
    fn add(self, o: Motion) -> Motion {
        Motion {
            angular: self.angular + o.angular,
            linear: self.linear + o.linear,
        }
    }
}

impl Mul<f64> for Motion {
    type Output = Motion;
    fn mul(self, s: f64) -> Motion {
        Motion {
            angular: self.angular * s,
            linear: self.linear * s,
        }
    }
}

impl Force {
    pub(super) fn zero() -> Self {
        Self::default()
    }
}

impl Add for Force {
    type Output = Force;
    fn add(self, o: Force) -> Force {
        Force {
            moment: self.moment + o.moment,
            force: self.force + o.force,
        }
    }
}

impl Sub for Force {
    type Output = Force;
    fn sub(self, o: Force) -> Force {
        Force {
            moment: self.moment - o.moment,
            force: self.force - o.force,
        }
    }
}

impl AddAssign for Force {
    fn add_assign(&mut self, o: Force) {
        self.moment += o.moment;
        self.force += o.force;
    }
}

impl SpatialInertia {
    /// A body of mass `m` with its centre of mass at `c` and inertia `I_c` about it (in ground).
    pub(super) fn of_body(
        mass: f64,
        centre_of_mass: Vector3<f64>,
        about_centre: Matrix3<f64>,
    ) -> Self {
        let c = centre_of_mass;
        Self {
            mass,
            first_moment: c * mass,
            rotational: about_centre + parallel_axis(mass, &c),
        }
    }

    /// `I v`: the momentum of the body moving with `v`.
    pub(super) fn apply(&self, v: &Motion) -> Force {
        Force {
            moment: self.rotational * v.angular + self.first_moment.cross(&v.linear),
            force: v.linear * self.mass - self.first_moment.cross(&v.angular),
        }
    }
}

impl AddAssign for SpatialInertia {
    fn add_assign(&mut self, o: SpatialInertia) {
        self.mass += o.mass;
        self.first_moment += o.first_moment;
        self.rotational += o.rotational;
    }
}

/// `m (|d|² 1 - d dᵀ)`: what moving a mass `m` by `d` from a point adds to the inertia about it.
pub(super) fn parallel_axis(mass: f64, d: &Vector3<f64>) -> Matrix3<f64> {
    (Matrix3::identity() * d.norm_squared() - d * d.transpose()) * mass
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn momentum_of_a_point_mass_is_m_v_and_r_cross_m_v() {
        let (m, c) = (2.0, Vector3::new(0.3, -0.1, 0.2));
        let inertia = SpatialInertia::of_body(m, c, Matrix3::zeros());
        let v = Motion {
            angular: Vector3::new(0.4, 1.0, -0.5),
            linear: Vector3::new(0.2, 0.0, 0.7),
        };
        // The point's velocity: the origin's plus ω × c.
        let velocity = v.linear + v.angular.cross(&c);
        let p = inertia.apply(&v);
        assert!((p.force - velocity * m).norm() < 1e-15);
        assert!((p.moment - c.cross(&(velocity * m))).norm() < 1e-15);
    }
}
