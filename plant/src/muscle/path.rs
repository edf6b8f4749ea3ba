//! Muscle path geometry by the cosine theorem (section 2.1 of the elbow paper).
//!
//! The muscle runs in a straight line from a point at distance `d_prox` from the joint axis on
//! the fixed upper segment to a point at distance `d_dist` on the moving segment. With `θ` the
//! angle at the joint between the two rays to these points, the cosine theorem gives the length
//! of that straight part and the triangle's area gives its distance to the joint axis, which the
//! paper takes as the moment arm:
//!
//! ```text
//! l_line(θ) = √(d_prox² + d_dist² - 2 d_prox d_dist cos θ)
//! d(θ)      = d_prox d_dist sin θ / l_line(θ)          (= |dl_line/dθ|)
//! l_MT(α)   = l_fixed + l_line(θ(α))
//! ```
//!
//! Joint angle convention (eq. (1), the fixed segment vertical): α = 0 is the forearm hanging
//! straight down, in line with the upper arm (full extension); flexion increases α; α = π would
//! fold the forearm onto the upper arm. A flexor spans the front of the joint, where the angle
//! between the segments is θ = π - α; an extensor inserts on the olecranon side, on the ray
//! opposite the forearm, so θ = α. A flexor shortens as α grows and an extensor lengthens.
//! The signed moment arm `r = -dl_MT/dα` (positive for a flexor) turns a muscle force `F` into a
//! joint torque `F r`, which is eq. (2), M = F_f d_f - F_e d_e, for one flexor and one extensor.
//! The largest moment arm, `d_dist`, is reached where the muscle is perpendicular to the moving
//! segment: Table 2's d = 0.05 m is this maximum (at α = π/2 the moment arm is 0.0485 m).
//!
//! **Gap choice (consistent lengths):** with d_prox = 0.2 m and d_dist = 0.05 m the straight
//! line is 0.15 to 0.25 m long, too short for Table 2's 0.3 m optimal fibre plus 0.1 m slack
//! tendon. The points at d_prox and d_dist are read as the via point and the insertion that set
//! the line of action near the joint; the rest of the path, from the true origin (the shoulder
//! region for the biceps and triceps) to the via point, does not change with α and has the
//! constant length `l_fixed`. Its default makes the fibre optimal with a slack tendon at
//! α = π/2, mid-range: l_fixed = l_CE_opt + l_T_slack - √(d_prox² + d_dist²) = 0.19385 m. Over
//! 0 ≤ α ≤ π the fibre then spans 0.81 to 1.15 l_CE_opt, inside the positive region of (5).

use serde::{Deserialize, Serialize};

/// Which side of the joint a muscle spans, fixing θ(α).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum JointSide {
    /// θ = π - α: shortens with flexion, positive moment arm.
    Flexor,
    /// θ = α: lengthens with flexion, negative moment arm.
    Extensor,
}

/// Parameters of one muscle's path.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MusclePath {
    /// d_prox [m]: distance of the via point on the fixed segment from the joint axis.
    pub origin_distance: f64,
    /// d_dist [m]: distance of the insertion on the moving segment from the joint axis.
    pub insertion_distance: f64,
    /// l_fixed [m]: constant path length from the true origin to the via point (gap choice).
    pub fixed_length: f64,
    /// Side of the joint the muscle spans.
    pub side: JointSide,
}

/// The path's length and moment arm at one joint angle, with their angle derivatives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathKinematics {
    /// l_MT [m]: muscle-tendon length.
    pub length: f64,
    /// r = -dl_MT/dα [m]: signed moment arm (flexor positive).
    pub moment_arm: f64,
    /// dr/dα [m/rad].
    pub d_moment_arm: f64,
}

impl MusclePath {
    /// Table 2's d_prox = 0.2 m and d_dist = 0.05 m, with `l_fixed` making the fibre optimal at
    /// α = π/2 for the given optimal fibre and slack tendon lengths.
    pub fn with_optimal_length_at_right_angle(
        side: JointSide,
        optimal_fibre_length: f64,
        tendon_slack_length: f64,
    ) -> Self {
        let (origin_distance, insertion_distance): (f64, f64) = (0.2, 0.05);
        let line =
            (origin_distance * origin_distance + insertion_distance * insertion_distance).sqrt();
        Self {
            origin_distance,
            insertion_distance,
            fixed_length: optimal_fibre_length + tendon_slack_length - line,
            side,
        }
    }

    /// Length, signed moment arm and its derivative at joint angle α.
    pub fn kinematics(&self, joint_angle: f64) -> PathKinematics {
        let (sin, cos) = joint_angle.sin_cos();
        self.kinematics_from_trig(sin, cos)
    }

    /// [`Self::kinematics`] from sin α and cos α, which every muscle of a joint shares.
    pub fn kinematics_from_trig(&self, sin_angle: f64, cos_angle: f64) -> PathKinematics {
        let (a, b) = (self.origin_distance, self.insertion_distance);
        // θ = π - α (flexor) or α (extensor): sin θ = sin α, cos θ = ∓cos α.
        let (sin, cos, dtheta) = match self.side {
            JointSide::Flexor => (sin_angle, -cos_angle, -1.0),
            JointSide::Extensor => (sin_angle, cos_angle, 1.0),
        };
        let line = (a * a + b * b - 2.0 * a * b * cos).sqrt();
        let distance = a * b * sin / line;
        // d(distance)/dθ = (a b cos θ - distance²) / l_line; dθ/dα = ∓1 squares away in dr/dα.
        let d_distance = (a * b * cos - distance * distance) / line;
        PathKinematics {
            length: self.fixed_length + line,
            moment_arm: -dtheta * distance,
            d_moment_arm: -d_distance,
        }
    }

    /// The unsigned moment arm d(α) of the paper [m].
    pub fn moment_arm_distance(&self, joint_angle: f64) -> f64 {
        self.kinematics(joint_angle).moment_arm.abs()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn moment_arm_is_minus_length_derivative() {
        for side in [JointSide::Flexor, JointSide::Extensor] {
            let p = MusclePath::with_optimal_length_at_right_angle(side, 0.3, 0.1);
            for alpha in [0.1, 0.8, PI / 2.0, 2.5, 3.0] {
                let e = 1e-6;
                let k = p.kinematics(alpha);
                let dl =
                    (p.kinematics(alpha + e).length - p.kinematics(alpha - e).length) / (2.0 * e);
                assert!((k.moment_arm + dl).abs() < 1e-9);
                let dr = (p.kinematics(alpha + e).moment_arm - p.kinematics(alpha - e).moment_arm)
                    / (2.0 * e);
                assert!((k.d_moment_arm - dr).abs() < 1e-8);
            }
        }
    }

    #[test]
    fn geometry_matches_table_2() {
        let f = MusclePath::with_optimal_length_at_right_angle(JointSide::Flexor, 0.3, 0.1);
        let e = MusclePath::with_optimal_length_at_right_angle(JointSide::Extensor, 0.3, 0.1);
        assert!((f.kinematics(PI / 2.0).length - 0.4).abs() < 1e-15);
        assert!(f.kinematics(1.0).moment_arm > 0.0 && e.kinematics(1.0).moment_arm < 0.0);
        // Largest moment arm d_dist = 0.05 m where cos θ = d_dist / d_prox.
        let theta = (0.05f64 / 0.2).acos();
        assert!((f.moment_arm_distance(PI - theta) - 0.05).abs() < 1e-12);
        assert!((e.moment_arm_distance(theta) - 0.05).abs() < 1e-12);
    }
}
