//! The algorithms over the tree of primitives (see the module doc of [`super`] for the
//! equations): the kinematics pass, the recursive Newton-Euler algorithm, the composite rigid
//! body algorithm and the Cholesky solve, each over a per-thread [`Workspace`].

use std::cell::RefCell;

use nalgebra::{Matrix3, Vector3};

use super::spatial::{Force, Motion, SpatialInertia};
use super::tree::MotionKind;
use super::Multibody;

/// Per-node and per-coordinate arrays of one evaluation, kept between calls so that the hot calls
/// allocate nothing once a thread's workspace has grown to the largest model it meets.
#[derive(Debug, Default)]
pub(super) struct Workspace {
    /// R_i: the orientation of node i's frame in ground.
    rotation: Vec<Matrix3<f64>>,
    /// x_i: the ground position of node i's frame origin.
    position: Vec<Vector3<f64>>,
    /// S_i: node i's motion axis as a spatial motion (per unit displacement).
    axis: Vec<Motion>,
    /// dθ_i/dq.
    slope: Vec<f64>,
    /// d²θ_i/dq².
    curvature: Vec<f64>,
    /// θ̇_i = (dθ_i/dq) q̇.
    rate: Vec<f64>,
    /// v_i: node i's spatial velocity.
    velocity: Vec<Motion>,
    /// a_i: node i's spatial acceleration.
    acceleration: Vec<Motion>,
    /// f_i: the spatial force node i's parent exerts on its subtree.
    force: Vec<Force>,
    /// I_i: the spatial inertia attached to node i, in ground about the origin.
    inertia: Vec<SpatialInertia>,
    /// I^c_i: the composite inertia of node i's subtree.
    composite: Vec<SpatialInertia>,
    /// M(q), n × n row by row; its Cholesky factor in place.
    pub(super) mass_matrix: Vec<f64>,
}

thread_local! {
    static WORKSPACE: RefCell<Workspace> = RefCell::new(Workspace::default());
    /// A second workspace, for a [`super::Posture`] kept while the first one evaluates.
    static POSTURE_WORKSPACE: RefCell<Workspace> = RefCell::new(Workspace::default());
}

/// Runs `f` with this thread's workspace.
pub(super) fn with_workspace<R>(f: impl FnOnce(&mut Workspace) -> R) -> R {
    WORKSPACE.with_borrow_mut(f)
}

/// Runs `f` with this thread's posture workspace.
pub(super) fn with_posture_workspace<R>(f: impl FnOnce(&mut Workspace) -> R) -> R {
    POSTURE_WORKSPACE.with_borrow_mut(f)
}

impl Workspace {
    /// Sizes the arrays for `nodes` nodes and `n` coordinates (nothing to do once sized, no
    /// allocation once grown).
    fn prepare(&mut self, nodes: usize, n: usize) {
        if self.rotation.len() == nodes && self.mass_matrix.len() == n * n {
            return;
        }
        self.rotation.resize(nodes, Matrix3::identity());
        self.position.resize(nodes, Vector3::zeros());
        self.axis.resize(nodes, Motion::zero());
        self.slope.resize(nodes, 0.0);
        self.curvature.resize(nodes, 0.0);
        self.rate.resize(nodes, 0.0);
        self.velocity.resize(nodes, Motion::zero());
        self.acceleration.resize(nodes, Motion::zero());
        self.force.resize(nodes, Force::zero());
        self.inertia.resize(nodes, SpatialInertia::default());
        self.composite.resize(nodes, SpatialInertia::default());
        self.mass_matrix.resize(n * n, 0.0);
    }

    /// Asserts that the arrays have `nodes` entries, which lets the passes index them
    /// without a check per access.
    #[inline(always)]
    fn check_sizes(&self, nodes: usize) {
        assert!(
            [
                self.rotation.len(),
                self.position.len(),
                self.axis.len(),
                self.slope.len(),
                self.curvature.len(),
                self.rate.len(),
                self.velocity.len(),
                self.acceleration.len(),
                self.force.len(),
                self.inertia.len(),
                self.composite.len(),
            ]
            .iter()
            .all(|&len| len == nodes),
            "the workspace is prepared for the model"
        );
    }
}

impl Multibody {
    /// The kinematics pass, parents before children: each node's pose, motion axis, drive
    /// derivatives, velocity (at rest without `qd`) and inertia in ground.
    pub(super) fn kinematics(&self, q: &[f64], qd: Option<&[f64]>, w: &mut Workspace) {
        self.positions(q, w);
        self.velocities(qd, w);
    }

    /// The posture part of [`Multibody::kinematics`]: poses, motion axes, drive derivatives and
    /// inertias.
    pub(super) fn positions(&self, q: &[f64], w: &mut Workspace) {
        w.prepare(self.nodes.len(), self.n_coordinates());
        w.check_sizes(self.nodes.len());
        for (i, node) in self.nodes.iter().enumerate() {
            let c = node.primitive.drive.coordinate;
            let [theta, slope, curvature] = node.primitive.drive.evaluate(q[c]);
            let turn = &node.turn;
            // The node's orientation in its parent's frame, and where its origin moves there.
            let (local, moved) = match node.primitive.kind {
                MotionKind::Rotation => (turn.rotation(theta), node.offset.translation),
                MotionKind::Translation => (
                    node.offset.rotation,
                    node.offset.translation + turn.direction * theta,
                ),
            };
            // A root is placed in ground directly.
            let (rotation, position, direction) = match node.parent {
                Some(p) => {
                    let parent = &w.rotation[p];
                    (
                        parent * local,
                        w.position[p] + parent * moved,
                        parent * turn.direction,
                    )
                }
                None => (local, moved, turn.direction),
            };
            w.axis[i] = match node.primitive.kind {
                MotionKind::Rotation => Motion {
                    angular: direction,
                    linear: position.cross(&direction),
                },
                MotionKind::Translation => Motion {
                    angular: Vector3::zeros(),
                    linear: direction,
                },
            };
            w.rotation[i] = rotation;
            w.position[i] = position;
            w.slope[i] = slope;
            w.curvature[i] = curvature;
            w.inertia[i] = match &node.inertia {
                Some(body) => SpatialInertia::of_body(
                    body.mass,
                    position + rotation * body.centre_of_mass,
                    rotated(&rotation, &body.about_centre),
                ),
                None => SpatialInertia::default(),
            };
        }
    }

    /// The velocity part of [`Multibody::kinematics`] after [`Multibody::positions`]: each
    /// node's drive rate and spatial velocity (at rest without `qd`).
    pub(super) fn velocities(&self, qd: Option<&[f64]>, w: &mut Workspace) {
        for (i, node) in self.nodes.iter().enumerate() {
            let parent_velocity = node.parent.map_or(Motion::zero(), |p| w.velocity[p]);
            let c = node.primitive.drive.coordinate;
            let rate = qd.map_or(0.0, |qd| w.slope[i] * qd[c]);
            w.rate[i] = rate;
            w.velocity[i] = parent_velocity + w.axis[i] * rate;
        }
    }

    /// The recursive Newton-Euler algorithm after [`Multibody::kinematics`]: the generalized
    /// forces for accelerations `qdd` (0 without), with gravity, into `tau`.
    pub(super) fn newton_euler(
        &self,
        qd: Option<&[f64]>,
        qdd: Option<&[f64]>,
        w: &mut Workspace,
        tau: &mut [f64],
    ) {
        // The ground accelerates at -g, which gives every body its weight.
        let ground = Motion {
            angular: Vector3::zeros(),
            linear: -self.gravity,
        };
        w.check_sizes(self.nodes.len());
        for (i, node) in self.nodes.iter().enumerate() {
            let parent = node.parent.map_or(ground, |p| w.acceleration[p]);
            let c = node.primitive.drive.coordinate;
            let speed = qd.map_or(0.0, |qd| qd[c]);
            let theta_dd =
                w.curvature[i] * speed * speed + w.slope[i] * qdd.map_or(0.0, |qdd| qdd[c]);
            let v = w.velocity[i];
            let a = parent + w.axis[i] * theta_dd + v.cross_motion(&(w.axis[i] * w.rate[i]));
            w.acceleration[i] = a;
            let inertia = &w.inertia[i];
            w.force[i] = inertia.apply(&a) + v.cross_force(&inertia.apply(&v));
        }
        tau.fill(0.0);
        for (i, node) in self.nodes.iter().enumerate().rev() {
            let f = w.force[i];
            tau[node.primitive.drive.coordinate] += w.slope[i] * w.axis[i].dot(&f);
            if let Some(p) = node.parent {
                w.force[p] += f;
            }
        }
    }

    /// The composite rigid body algorithm after [`Multibody::kinematics`]: M(q) into
    /// `w.mass_matrix`.
    pub(super) fn composite_rigid_body(&self, w: &mut Workspace) {
        let n = self.n_coordinates();
        w.check_sizes(self.nodes.len());
        w.composite.copy_from_slice(&w.inertia);
        w.mass_matrix.fill(0.0);
        for (i, node) in self.nodes.iter().enumerate().rev() {
            let composite = w.composite[i];
            if let Some(p) = node.parent {
                w.composite[p] += composite;
            }
            let f = composite.apply(&w.axis[i]);
            let (ci, si) = (node.primitive.drive.coordinate, w.slope[i]);
            w.mass_matrix[ci * n + ci] += si * si * w.axis[i].dot(&f);
            let mut ancestor = node.parent;
            while let Some(j) = ancestor {
                let cj = self.nodes[j].primitive.drive.coordinate;
                let m = si * w.slope[j] * w.axis[j].dot(&f);
                w.mass_matrix[ci * n + cj] += m;
                w.mass_matrix[cj * n + ci] += m;
                ancestor = self.nodes[j].parent;
            }
        }
    }
}

/// `R S Rᵀ` of a symmetric `S`: its upper triangle computed, the lower one mirrored.
fn rotated(r: &Matrix3<f64>, s: &Matrix3<f64>) -> Matrix3<f64> {
    let rs = r * s;
    let entry = |i: usize, j: usize| {
        rs[(i, 0)] * r[(j, 0)] + rs[(i, 1)] * r[(j, 1)] + rs[(i, 2)] * r[(j, 2)]
    };
    let (xx, xy, xz, yy, yz, zz) = (
        entry(0, 0),
        entry(0, 1),
        entry(0, 2),
        entry(1, 1),
        entry(1, 2),
        entry(2, 2),
    );
    Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz)
}

/// A pivot below this fraction of its diagonal entry means M is not positive definite (to
/// rounding).
const PIVOT_TOLERANCE: f64 = 1e-13;

/// Overwrites the symmetric `n × n` matrix `a` (row by row) with its Cholesky factor L in its
/// lower triangle (a = L Lᵀ); `Err((k, pivot))` at the first pivot that is not positive.
pub(super) fn cholesky_factor(n: usize, a: &mut [f64]) -> Result<(), (usize, f64)> {
    // The usual few coordinates with their loops unrolled (the same operations).
    match n {
        1 => factor_in(1, a),
        2 => factor_in(2, a),
        3 => factor_in(3, a),
        4 => factor_in(4, a),
        _ => factor_in(n, a),
    }
}

#[inline(always)]
fn factor_in(n: usize, a: &mut [f64]) -> Result<(), (usize, f64)> {
    let a = &mut a[..n * n];
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        let positive = d > PIVOT_TOLERANCE * a[j * n + j] && d.is_finite();
        if !positive {
            return Err((j, d));
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = s / d;
        }
    }
    Ok(())
}

/// `b` becomes L⁻ᵀ L⁻¹ b for the factor L of [`cholesky_factor`] in `l`.
pub(super) fn cholesky_substitute(n: usize, l: &[f64], b: &mut [f64]) {
    match n {
        1 => substitute_in(1, l, b),
        2 => substitute_in(2, l, b),
        3 => substitute_in(3, l, b),
        4 => substitute_in(4, l, b),
        _ => substitute_in(n, l, b),
    }
}

#[inline(always)]
fn substitute_in(n: usize, l: &[f64], b: &mut [f64]) {
    let (l, b) = (&l[..n * n], &mut b[..n]);
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i * n + k] * b[k];
        }
        b[i] = s / l[i * n + i];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= l[k * n + i] * b[k];
        }
        b[i] = s / l[i * n + i];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Solves `a x = b` in place (`b` becomes x) for the symmetric `n × n` matrix `a` (row by row,
    /// overwritten with its Cholesky factor L, a = L Lᵀ); `Err((k, pivot))` at the first pivot that is
    /// not positive.
    fn cholesky_solve(n: usize, a: &mut [f64], b: &mut [f64]) -> Result<(), (usize, f64)> {
        cholesky_factor(n, a)?;
        cholesky_substitute(n, a, b);
        Ok(())
    }

    #[test]
    fn rotated_is_r_s_r_transposed() {
        let r = super::super::tree::rotation_about(&Vector3::new(0.6, 0.0, 0.8), 1.1);
        let s = Matrix3::new(0.4, 0.01, -0.02, 0.01, 0.3, 0.03, -0.02, 0.03, 0.2);
        let error = (rotated(&r, &s) - r * s * r.transpose()).abs().max();
        assert!(error < 1e-16, "{error:e}");
    }

    #[test]
    fn cholesky_solves_and_refuses_an_indefinite_matrix() {
        let mut a = vec![4.0, 2.0, 0.4, 2.0, 5.0, 1.0, 0.4, 1.0, 3.0];
        let original = a.clone();
        let x = [0.3, -1.2, 2.0];
        let mut b: Vec<f64> = (0..3)
            .map(|i| (0..3).map(|k| original[i * 3 + k] * x[k]).sum())
            .collect();
        cholesky_solve(3, &mut a, &mut b).unwrap();
        for k in 0..3 {
            assert!((b[k] - x[k]).abs() < 1e-14);
        }
        let mut indefinite = vec![1.0, 2.0, 2.0, 1.0];
        assert_eq!(
            cholesky_solve(2, &mut indefinite, &mut [0.0, 0.0]).map_err(|e| e.0),
            Err(1)
        );
        let mut singular = vec![0.0];
        assert!(cholesky_solve(1, &mut singular, &mut [1.0]).is_err());
    }
}
