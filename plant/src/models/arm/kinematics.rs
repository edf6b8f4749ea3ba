//! Forward kinematics of the segment chain, wire lengths and the moment-arm matrices A(q), E(q)
//! of eq. (1) as exact length derivatives.
//!
//! Segment `i` hangs on a revolute joint with origin `o_i` (in the parent frame), unit axis
//! `s_i` and coordinate `q_i`. Its pose in the ground frame is
//!
//! ```text
//! R_i = R_parent Rot(s_i, q_i)          (Rodrigues' formula)
//! x_i = x_parent + R_parent o_i         (ground position of the joint origin)
//! P   = x_i + R_i p                     (a point p fixed in segment i)
//! ```
//!
//! A wire through the ground points `P_0 ... P_K` has length `l = Σ_k |P_{k+1} - P_k|`.
//! Each joint on a point's path to the ground turns it about the joint's ground axis
//! `ŝ_j = R_parent(j) s_j` through `x_j`, so
//!
//! ```text
//! ∂P/∂q_j = ŝ_j × (P - x_j)   if joint j moves P's segment, else 0
//! ∂l/∂q_j = Σ_k e_k · (∂P_{k+1}/∂q_j - ∂P_k/∂q_j),   e_k = (P_{k+1} - P_k) / |P_{k+1} - P_k|
//! ```
//!
//! which is exact (no finite differences).
//!
//! **Sign convention.** A wire pulling with tension `f >= 0` does virtual work `-f δl`, so its
//! generalized force on `q_j` is `-f ∂l/∂q_j`. Eq. (1), `τ = A f + E p`, therefore has
//! `a_ij = -∂l_j/∂q_i` (and the same for E): a wire that shortens as `q_i` grows has a positive
//! moment arm about `q_i`. This is OpenSim's convention (it reports `-dl/dq`); MuJoCo reports
//! `+dl/dq`.

use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, Unit, Vector3};

use super::model::ArmModel;

/// Ground-frame pose of every segment and joint axis at one configuration `q`.
#[derive(Debug, Clone)]
pub struct Pose {
    /// R_i: orientation of each segment frame in the ground.
    pub rotation: Vec<Matrix3<f64>>,
    /// x_i: ground position of each segment's frame origin (its joint origin).
    pub origin: Vec<Vector3<f64>>,
    /// ŝ_j: ground direction of each coordinate's joint axis.
    pub axis: Vec<Vector3<f64>>,
    /// x_j: ground position of each coordinate's joint origin.
    pub joint_origin: Vec<Vector3<f64>>,
}

/// Length and ∂l/∂q of one wire.
#[derive(Debug, Clone)]
pub struct WireKinematics {
    pub length: f64,
    /// ∂l/∂q_j for every coordinate.
    pub length_gradient: DVector<f64>,
}

impl ArmModel {
    fn check_q(&self, q: &[f64]) {
        assert_eq!(
            q.len(),
            self.n_coordinates(),
            "q has {} entries, the model {} has {} coordinates ({:?})",
            q.len(),
            self.name,
            self.n_coordinates(),
            self.coordinate_names()
        );
    }

    /// The ground-frame pose of every segment at `q`.
    ///
    /// # Panics
    /// If `q.len()` is not [`ArmModel::n_coordinates`].
    pub fn pose(&self, q: &[f64]) -> Pose {
        self.check_q(q);
        let n = self.segments.len();
        let nc = self.n_coordinates();
        let mut rotation = vec![Matrix3::identity(); n];
        let mut origin = vec![Vector3::zeros(); n];
        let mut axis = vec![Vector3::zeros(); nc];
        let mut joint_origin = vec![Vector3::zeros(); nc];
        for i in 1..n {
            let p = self.resolved.parent[i].expect("non-ground segment has a parent");
            let c = self.resolved.coordinate_of_segment[i].expect("non-ground segment has a joint");
            let joint = self.segments[i].joint.as_ref().expect("validated joint");
            let s = Vector3::from(joint.axis);
            let local = Rotation3::from_axis_angle(&Unit::new_unchecked(s), q[c]);
            let x = origin[p] + rotation[p] * Vector3::from(joint.origin);
            axis[c] = rotation[p] * s;
            joint_origin[c] = x;
            rotation[i] = rotation[p] * local.matrix();
            origin[i] = x;
        }
        Pose {
            rotation,
            origin,
            axis,
            joint_origin,
        }
    }

    /// Ground position of a point `p` fixed in segment `segment`.
    pub fn point_in_ground(&self, pose: &Pose, segment: usize, p: &[f64; 3]) -> Vector3<f64> {
        pose.origin[segment] + pose.rotation[segment] * Vector3::from(*p)
    }

    fn wire(&self, pose: &Pose, path: &[(usize, [f64; 3])]) -> WireKinematics {
        let nc = self.n_coordinates();
        let points: Vec<Vector3<f64>> = path
            .iter()
            .map(|(s, p)| self.point_in_ground(pose, *s, p))
            .collect();
        let mut length = 0.0;
        let mut gradient = DVector::zeros(nc);
        for k in 0..points.len() - 1 {
            let d = points[k + 1] - points[k];
            let l = d.norm();
            length += l;
            if l == 0.0 {
                continue;
            }
            let e = d / l;
            // e · (∂P_{k+1}/∂q_j - ∂P_k/∂q_j); the joints moving both ends cancel exactly.
            for (sign, idx) in [(1.0, k + 1), (-1.0, k)] {
                let seg = path[idx].0;
                for &j in &self.resolved.ancestors[seg] {
                    let dp = pose.axis[j].cross(&(points[idx] - pose.joint_origin[j]));
                    gradient[j] += sign * e.dot(&dp);
                }
            }
        }
        WireKinematics {
            length,
            length_gradient: gradient,
        }
    }

    /// Length and ∂l/∂q of muscle `j` at `q`.
    pub fn muscle_kinematics(&self, q: &[f64], muscle: usize) -> WireKinematics {
        self.wire(&self.pose(q), &self.resolved.muscle_paths[muscle])
    }

    /// Length and ∂l/∂q of actuator `j` at `q`.
    pub fn actuator_kinematics(&self, q: &[f64], actuator: usize) -> WireKinematics {
        self.wire(&self.pose(q), &self.resolved.actuator_paths[actuator])
    }

    /// Muscle path lengths l_j(q) [m].
    pub fn muscle_lengths(&self, q: &[f64]) -> DVector<f64> {
        let pose = self.pose(q);
        DVector::from_iterator(
            self.n_muscles(),
            self.resolved
                .muscle_paths
                .iter()
                .map(|p| self.wire(&pose, p).length),
        )
    }

    /// Actuator path lengths [m].
    pub fn actuator_lengths(&self, q: &[f64]) -> DVector<f64> {
        let pose = self.pose(q);
        DVector::from_iterator(
            self.n_actuators(),
            self.resolved
                .actuator_paths
                .iter()
                .map(|p| self.wire(&pose, p).length),
        )
    }

    fn arm_matrix(&self, q: &[f64], paths: &[Vec<(usize, [f64; 3])>]) -> DMatrix<f64> {
        let pose = self.pose(q);
        let mut a = DMatrix::zeros(self.n_coordinates(), paths.len());
        for (j, path) in paths.iter().enumerate() {
            let w = self.wire(&pose, path);
            a.set_column(j, &(-w.length_gradient));
        }
        a
    }

    /// A(q) [m], `n_coordinates × n_muscles`: `a_ij = -∂l_j/∂q_i`, the moment arm of muscle j
    /// about coordinate i, so that the muscles' joint torques are `A f` (eq. (1)).
    pub fn moment_arms(&self, q: &[f64]) -> DMatrix<f64> {
        self.arm_matrix(q, &self.resolved.muscle_paths)
    }

    /// E(q) [m], `n_coordinates × n_actuators`: `e_ij = -∂l_j/∂q_i` for the actuators, so the
    /// exoskeleton's joint torques are `E p` (eq. (1)).
    pub fn actuator_moment_arms(&self, q: &[f64]) -> DMatrix<f64> {
        self.arm_matrix(q, &self.resolved.actuator_paths)
    }
}
