//! Stiff range stops of the free coordinates: per coordinate a one-sided spring and a gated
//! damper beyond each end of its range, exactly zero inside it (so a motion within the range is
//! the model's own, as OpenSim simulates it), continuously differentiable at the ends:
//!
//! ```text
//! τ_limit = S(q_lo - q) - S(q - q_hi) - D q̇ [G(q_lo - q) + G(q - q_hi)]
//! S(p) = 0 (p ≤ 0),  K p² / (2w) (0 < p < w),  K (p - w/2) (p ≥ w)
//! G(p) = 0 (p ≤ 0),  3 s² - 2 s³ with s = p/w (0 < p < w),  1 (p ≥ w)
//! ```
//!
//! S is C¹ (its stiffness rises linearly from 0 to K over the width w past the end) and G a
//! smoothstep, so the right-hand side and its Jacobian are continuous for implicit integrators.
//! The partials ∂/∂q and ∂/∂q̇ are exact (each stop acts on its own coordinate only).
//!
//! **Defaults** ([`CoordinateLimits::new`]): K = 5000 N m/rad (N/m for a translation), the
//! elbow's stop stiffness: 80 N m (about the largest elbow muscle torque) holds a coordinate
//! 0.021 rad past its end, 10 N m (a wrist's) 0.007 rad. w = 0.01 rad (m). D = 2 ζ √(K M_kk(q₀))
//! with ζ = 1: each stop critically damped for the coordinate's own inertia M_kk at the default
//! posture (a coordinate that moves no mass gets D = 0). A coordinate whose range is unbounded
//! (OpenSim's ±99999.9 or absent ranges) never engages.

use super::Multibody;

/// The stops of one coordinate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RangeStop {
    /// q_lo: below it the lower stop engages.
    pub lower: f64,
    /// q_hi: above it the upper stop engages.
    pub upper: f64,
    /// K [N m/rad or N/m].
    pub stiffness: f64,
    /// D [N m s/rad or N s/m].
    pub damping: f64,
    /// w [rad or m]: the width over which a stop stiffens to K.
    pub width: f64,
}

/// A stop's torque with its partials.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StopTorque {
    /// τ_limit [N m or N].
    pub torque: f64,
    /// ∂τ_limit/∂q.
    pub d_position: f64,
    /// ∂τ_limit/∂q̇.
    pub d_velocity: f64,
}

/// (S, S', G, G') at penetration p.
fn engagement(p: f64, stiffness: f64, width: f64) -> (f64, f64, f64, f64) {
    if p <= 0.0 {
        (0.0, 0.0, 0.0, 0.0)
    } else if p < width {
        let s = p / width;
        (
            stiffness * p * s / 2.0,
            stiffness * s,
            s * s * (3.0 - 2.0 * s),
            6.0 * s * (1.0 - s) / width,
        )
    } else {
        (stiffness * (p - width / 2.0), stiffness, 1.0, 0.0)
    }
}

impl RangeStop {
    /// The stops' torque at (q, q̇).
    pub fn torque(&self, q: f64, qd: f64) -> StopTorque {
        let (s_lo, ds_lo, g_lo, dg_lo) = engagement(self.lower - q, self.stiffness, self.width);
        let (s_hi, ds_hi, g_hi, dg_hi) = engagement(q - self.upper, self.stiffness, self.width);
        let gate = g_lo + g_hi;
        StopTorque {
            torque: s_lo - s_hi - self.damping * qd * gate,
            d_position: -ds_lo - ds_hi - self.damping * qd * (dg_hi - dg_lo),
            d_velocity: -self.damping * gate,
        }
    }
}

/// One [`RangeStop`] per free coordinate of a [`Multibody`].
#[derive(Debug, Clone, PartialEq)]
pub struct CoordinateLimits {
    limits: Vec<RangeStop>,
}

impl CoordinateLimits {
    /// K [N m/rad or N/m].
    pub const DEFAULT_STIFFNESS: f64 = 5000.0;
    /// w [rad or m].
    pub const DEFAULT_TRANSITION_WIDTH: f64 = 0.01;
    /// ζ: the damping as a fraction of the critical damping 2 √(K M_kk).
    pub const DEFAULT_DAMPING_RATIO: f64 = 1.0;

    /// The defaults of the module doc, at each free coordinate's range ends.
    pub fn new(multibody: &Multibody) -> Self {
        let inertia = multibody.mass_matrix(&multibody.default_coordinates());
        let k = Self::DEFAULT_STIFFNESS;
        Self {
            limits: multibody
                .coordinate_ranges()
                .iter()
                .enumerate()
                .map(|(i, &(lower, upper))| RangeStop {
                    lower,
                    upper,
                    stiffness: k,
                    damping: Self::DEFAULT_DAMPING_RATIO
                        * 2.0
                        * (k * inertia[(i, i)].max(0.0)).sqrt(),
                    width: Self::DEFAULT_TRANSITION_WIDTH,
                })
                .collect(),
        }
    }

    /// Stops of one's own choosing, one per free coordinate in the order of q.
    pub fn from_limits(limits: Vec<RangeStop>) -> Self {
        Self { limits }
    }

    /// The stops of each free coordinate.
    pub fn limits(&self) -> &[RangeStop] {
        &self.limits
    }

    /// Each coordinate's stop torque with its partials ∂/∂q_k and ∂/∂q̇_k, into `out`.
    ///
    /// # Panics
    /// If a slice does not have one entry per limit.
    pub fn evaluate(&self, q: &[f64], qd: &[f64], out: &mut [StopTorque]) {
        self.check(q, qd, out.len());
        for ((limit, o), (&q, &qd)) in self.limits.iter().zip(out).zip(q.iter().zip(qd)) {
            *o = limit.torque(q, qd);
        }
    }

    /// Adds each coordinate's stop torque to `tau`.
    ///
    /// # Panics
    /// If a slice does not have one entry per limit.
    pub fn add_torques(&self, q: &[f64], qd: &[f64], tau: &mut [f64]) {
        self.check(q, qd, tau.len());
        for ((limit, t), (&q, &qd)) in self.limits.iter().zip(tau).zip(q.iter().zip(qd)) {
            *t += limit.torque(q, qd).torque;
        }
    }

    fn check(&self, q: &[f64], qd: &[f64], out: usize) {
        let n = self.limits.len();
        assert!(
            q.len() == n && qd.len() == n && out == n,
            "{n} limits, but q, qd and the output have {}, {} and {} entries",
            q.len(),
            qd.len(),
            out
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::arm::ArmModel;

    #[test]
    fn stops_are_zero_inside_the_range_and_their_partials_are_exact() {
        let body = Multibody::from_arm(&ArmModel::default_forearm());
        let limits = CoordinateLimits::new(&body);
        let n = body.n_coordinates();
        let mass = body.mass_matrix(&body.default_coordinates());
        for (k, (limit, &(lo, hi))) in limits
            .limits()
            .iter()
            .zip(body.coordinate_ranges())
            .enumerate()
        {
            assert_eq!((limit.lower, limit.upper), (lo, hi));
            let critical = 2.0 * (limit.stiffness * mass[(k, k)]).sqrt();
            assert!((limit.damping - critical).abs() < 1e-12 * critical);
            assert!(limit.torque(lo - 0.03, 0.0).torque > 100.0);
            assert!(limit.torque(hi + 0.03, 0.0).torque < -100.0);
            for q in [lo, hi, 0.5 * (lo + hi), lo + 1e-9] {
                assert_eq!(limit.torque(q, 3.0), StopTorque::default(), "{q}");
            }
        }
        let h = 1e-7;
        for offset in [0.004, 0.02, -0.003] {
            let q: Vec<f64> = body
                .coordinate_ranges()
                .iter()
                .map(|r| r.0 - offset)
                .collect();
            let qd = vec![-0.3; n];
            let mut out = vec![StopTorque::default(); n];
            limits.evaluate(&q, &qd, &mut out);
            let mut tau = vec![1.0; n];
            limits.add_torques(&q, &qd, &mut tau);
            for k in 0..n {
                assert_eq!(tau[k], 1.0 + out[k].torque);
                let l = &limits.limits()[k];
                let dq = (l.torque(q[k] + h, qd[k]).torque - l.torque(q[k] - h, qd[k]).torque)
                    / (2.0 * h);
                let dv = (l.torque(q[k], qd[k] + h).torque - l.torque(q[k], qd[k] - h).torque)
                    / (2.0 * h);
                assert!(
                    (dq - out[k].d_position).abs() < 1e-5 * dq.abs().max(1.0),
                    "{dq} {:?}",
                    out[k]
                );
                assert!((dv - out[k].d_velocity).abs() < 1e-6 * dv.abs().max(1.0));
            }
        }
    }
}
