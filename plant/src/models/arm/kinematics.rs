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
//! which is exact (no finite differences). A joint that moves both ends of a piece turns it
//! rigidly (`e_k · (ŝ_j × (P_{k+1} - P_k)) = 0`), so only the joints between the two ends'
//! segments enter.
//!
//! **Sign convention.** A wire pulling with tension `f >= 0` does virtual work `-f δl`, so its
//! generalized force on `q_j` is `-f ∂l/∂q_j`. Eq. (1), `τ = A f + E p`, therefore has
//! `a_ij = -∂l_j/∂q_i` (and the same for E): a wire that shortens as `q_i` grows has a positive
//! moment arm about `q_i`. This is OpenSim's convention (it reports `-dl/dq`); MuJoCo reports
//! `+dl/dq`.

use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, Unit, Vector3};

use super::model::ArmModel;

thread_local! {
    /// The pose the allocation-free geometry reuses, per thread (the model is shared).
    static POSE: std::cell::RefCell<Pose> = std::cell::RefCell::new(Pose::default());
}

/// `f` of the model's pose at `q`, in this thread's pose buffer.
fn with_pose<R>(model: &ArmModel, q: &[f64], f: impl FnOnce(&Pose) -> R) -> R {
    let mut f = Some(f);
    let kept = POSE.try_with(|cell| {
        let mut pose = cell.try_borrow_mut().ok()?;
        model.pose_into(q, &mut pose);
        Some((f.take().expect("called once"))(&pose))
    });
    match kept {
        Ok(Some(result)) => result,
        // Reentered (f posing again), or the thread's buffer already gone: a pose of its own.
        _ => (f.take().expect("not called yet"))(&model.pose(q)),
    }
}

/// Ground-frame pose of every segment and joint axis at one configuration `q`.
#[derive(Debug, Clone, Default)]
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
        let mut pose = Pose::default();
        self.pose_into(q, &mut pose);
        pose
    }

    /// [`ArmModel::pose`] into `pose`, reusing its storage.
    ///
    /// # Panics
    /// If `q.len()` is not [`ArmModel::n_coordinates`].
    pub fn pose_into(&self, q: &[f64], pose: &mut Pose) {
        self.check_q(q);
        let n = self.segments.len();
        let nc = self.n_coordinates();
        pose.rotation.clear();
        pose.rotation.resize(n, Matrix3::identity());
        pose.origin.clear();
        pose.origin.resize(n, Vector3::zeros());
        pose.axis.clear();
        pose.axis.resize(nc, Vector3::zeros());
        pose.joint_origin.clear();
        pose.joint_origin.resize(nc, Vector3::zeros());
        for i in 1..n {
            let p = self.resolved.parent[i].expect("non-ground segment has a parent");
            let c = self.resolved.coordinate_of_segment[i].expect("non-ground segment has a joint");
            let joint = self.segments[i].joint.as_ref().expect("validated joint");
            let s = Vector3::from(joint.axis);
            let local = Rotation3::from_axis_angle(&Unit::new_unchecked(s), q[c]);
            let x = pose.origin[p] + pose.rotation[p] * Vector3::from(joint.origin);
            pose.axis[c] = pose.rotation[p] * s;
            pose.joint_origin[c] = x;
            pose.rotation[i] = pose.rotation[p] * local.matrix();
            pose.origin[i] = x;
        }
    }

    /// Ground position of a point `p` fixed in segment `segment`.
    pub fn point_in_ground(&self, pose: &Pose, segment: usize, p: &[f64; 3]) -> Vector3<f64> {
        pose.origin[segment] + pose.rotation[segment] * Vector3::from(*p)
    }

    /// The length of the wire through `path`, with ∂l/∂q added into `gradient` where given
    /// (one entry per coordinate).
    fn wire_into(
        &self,
        pose: &Pose,
        path: &[(usize, [f64; 3])],
        mut gradient: Option<&mut [f64]>,
    ) -> f64 {
        let point = |k: usize| self.point_in_ground(pose, path[k].0, &path[k].1);
        let mut length = 0.0;
        let mut start = point(0);
        for k in 0..path.len() - 1 {
            let end = point(k + 1);
            let d = end - start;
            let l = d.norm();
            length += l;
            if let (Some(gradient), true) = (gradient.as_deref_mut(), l != 0.0) {
                let e = d / l;
                // e · (∂P_{k+1}/∂q_j - ∂P_k/∂q_j) over the joints that move one end only: a
                // joint both ends hang from turns the piece rigidly, e · (ŝ_j × d) = 0.
                let (near, far) = (
                    &self.resolved.ancestors[path[k].0],
                    &self.resolved.ancestors[path[k + 1].0],
                );
                let shared = near.iter().zip(far).take_while(|(a, b)| a == b).count();
                let term = |j: usize, at: &Vector3<f64>| {
                    e.dot(&pose.axis[j].cross(&(at - pose.joint_origin[j])))
                };
                for &j in &far[shared..] {
                    gradient[j] += term(j, &end);
                }
                for &j in &near[shared..] {
                    gradient[j] -= term(j, &start);
                }
            }
            start = end;
        }
        length
    }

    fn wire(&self, pose: &Pose, path: &[(usize, [f64; 3])]) -> WireKinematics {
        let mut gradient = DVector::zeros(self.n_coordinates());
        let length = self.wire_into(pose, path, Some(gradient.as_mut_slice()));
        WireKinematics {
            length,
            length_gradient: gradient,
        }
    }

    /// The wires' lengths into `lengths` (where given) and their moment arms -∂l/∂q into the
    /// columns of `arms` (coordinates x wires), all from one pose.
    fn wires_into(
        &self,
        pose: &Pose,
        paths: &[Vec<(usize, [f64; 3])>],
        mut lengths: Option<&mut [f64]>,
        arms: &mut DMatrix<f64>,
    ) {
        assert_eq!(arms.shape(), (self.n_coordinates(), paths.len()));
        for (j, path) in paths.iter().enumerate() {
            let mut column = arms.column_mut(j);
            let column = column.as_mut_slice();
            column.fill(0.0);
            let length = self.wire_into(pose, path, Some(&mut *column));
            for a in column.iter_mut() {
                *a = -*a;
            }
            if let Some(lengths) = lengths.as_deref_mut() {
                lengths[j] = length;
            }
        }
    }

    /// The muscles' path lengths l(q) [m] into `lengths` and their moment arms A(q) [m]
    /// (coordinates x muscles) into `arms`, from one pose and one pass over each path: the
    /// values of [`ArmModel::muscle_lengths`] and [`ArmModel::moment_arms`], bit for bit. It
    /// allocates nothing once the thread has posed a model of this size.
    ///
    /// # Panics
    /// If `q`, `lengths` or `arms` do not have this model's sizes.
    pub fn muscle_geometry_into(&self, q: &[f64], lengths: &mut [f64], arms: &mut DMatrix<f64>) {
        assert_eq!(lengths.len(), self.n_muscles(), "one length per muscle");
        with_pose(self, q, |pose| {
            self.wires_into(pose, &self.resolved.muscle_paths, Some(lengths), arms)
        });
    }

    /// The actuators' path lengths [m] and moment arms E(q) [m] (coordinates x actuators), as
    /// [`ArmModel::muscle_geometry_into`] gives the muscles'.
    pub fn actuator_geometry(&self, q: &[f64]) -> (DVector<f64>, DMatrix<f64>) {
        let mut lengths = DVector::zeros(self.n_actuators());
        let mut arms = DMatrix::zeros(self.n_coordinates(), self.n_actuators());
        with_pose(self, q, |pose| {
            let paths = &self.resolved.actuator_paths;
            self.wires_into(pose, paths, Some(lengths.as_mut_slice()), &mut arms)
        });
        (lengths, arms)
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
        self.lengths(q, &self.resolved.muscle_paths)
    }

    /// Actuator path lengths [m].
    pub fn actuator_lengths(&self, q: &[f64]) -> DVector<f64> {
        self.lengths(q, &self.resolved.actuator_paths)
    }

    fn lengths(&self, q: &[f64], paths: &[Vec<(usize, [f64; 3])>]) -> DVector<f64> {
        with_pose(self, q, |pose| {
            DVector::from_iterator(
                paths.len(),
                paths.iter().map(|p| self.wire_into(pose, p, None)),
            )
        })
    }

    fn arm_matrix(&self, q: &[f64], paths: &[Vec<(usize, [f64; 3])>]) -> DMatrix<f64> {
        let mut a = DMatrix::zeros(self.n_coordinates(), paths.len());
        with_pose(self, q, |pose| self.wires_into(pose, paths, None, &mut a));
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
