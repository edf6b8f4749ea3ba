//! Rigid-body dynamics of a model's segment tree in its free coordinates q,
//!
//! ```text
//! M(q) q̈ + C(q, q̇) q̇ + G(q) = τ
//! ```
//!
//! for the project's TOML models ([`Multibody::from_arm`]) and OpenSim models
//! ([`Multibody::from_osim`]), with a smooth stiff range limit per coordinate ([`limits`]).
//!
//! **Primitives.** Every joint is a chain of one-axis motions: a rotation about a fixed unit axis
//! `a`, or a translation along a fixed axis `a`, by a displacement θ that is a scalar function of
//! one free coordinate, `θ = h(q_k)`, with `h'` and `h''` known. A project model's revolute joint
//! is one rotation with `h(q) = q`. An OpenSim `CustomJoint` is its three translations (along
//! their axes in the joint's parent frame), then its three rotations (each about its axis in the
//! frame the previous ones give), each by its `Function` of its coordinate; a `PinJoint` is a
//! rotation about z. A dependent coordinate enters through its coupler, `q_dep = s g(q_ind)`, so
//! the axis function `f` of a dependent coordinate gives `h = f ∘ (s g)` (chains of couplers
//! compose), and by the chain rule, from `(u, u', u'') = (q, 1, 0)` through each map `s f`:
//!
//! ```text
//! (u, u', u'')  ↦  (s f(u),  s f'(u) u',  s (f''(u) u'² + f'(u) u''))
//! ```
//!
//! which is `q_dep' = s g'(q) q'` and `q_dep'' = s (g'' q'² + g' q'')`. A primitive whose
//! displacement does not move (a constant function, a locked coordinate, a coupler of a locked
//! one) is folded into the fixed placement of the next primitive; the bodies sit on the last
//! primitive of their joint (the massless intermediate frames carry nothing), and frames with no
//! inertia in their subtree are dropped.
//!
//! **Spatial vectors** (see `spatial`) are in ground, in Plücker coordinates about the ground
//! origin: a motion `[ω; v]`, a force `[n; f]`. Node i's frame has orientation `R_i` and origin
//! `x_i`; its primitive's axis in ground is `s_i = R_p E_i a_i` (`E_i`, `t_i` its fixed placement
//! in the parent's frame), and its motion axis is
//!
//! ```text
//! S_i = [s_i; x_i × s_i]   (rotation, x_i = x_p + R_p t_i on the axis)     S_i = [0; s_i]   (translation)
//! ```
//!
//! **Poses.** A node's offset rotation `E` and its axis `a` are combined when the tree is built
//! (`tree::Turn`): by Rodrigues' formula `E Rot(a, θ) = E a aᵀ + cos θ (E - E a aᵀ) + sin θ
//! E [a]×`, so a pose costs one product with the parent's orientation, `R_i = R_p E Rot(a, θ)`;
//! a body's inertia in ground, `R I_c Rᵀ`, is computed on its upper triangle.
//!
//! **Inverse dynamics** (recursive Newton-Euler, `dynamics`), parents before children, with the
//! ground at rest and accelerating at `[0; -g]` (which gives every body its weight):
//!
//! ```text
//! θ̇_i = h_i' q̇_k,   θ̈_i = h_i'' q̇_k² + h_i' q̈_k
//! v_i = v_p + S_i θ̇_i
//! a_i = a_p + S_i θ̈_i + v_i ×m S_i θ̇_i                      (Ṡ_i = v_i ×m S_i)
//! f_i = I_i a_i + v_i ×* I_i v_i                             (I_i: spatial inertia in ground)
//! ```
//!
//! then children before parents `f_p += f_i`, and the generalized force on each free coordinate
//! is the sum over its primitives of `h_i' (S_i · f_i)`: `τ_k = Σ_{i: k(i) = k} h_i' S_iᵀ f_i`.
//! With `q̈ = 0` this is the bias `C(q, q̇) q̇ + G(q)`.
//!
//! **Mass matrix** (composite rigid body algorithm): `I^c_i = I_i + Σ_children I^c_c` and, for
//! every node i and each j on its path to the root (i itself included),
//! `M_{k(i) k(j)} += h_i' h_j' S_jᵀ I^c_i S_i` (and the transposed entry for j ≠ i), which is
//! `Jᵀ M_θ J` with `J = ∂θ/∂q`.
//!
//! **Forward dynamics**: `q̈ = M⁻¹ (τ - C q̇ - G)` by Cholesky; a pivot that is not positive (to
//! 1e-13 of its diagonal entry) is an error.
//!
//! **Workspace**: the hot calls (`inverse_dynamics`, `forward_dynamics`) use a per-thread
//! workspace (`thread_local!`), grown to the largest model a thread evaluates and then reused, so
//! they allocate nothing after a thread's first call and [`Multibody`] stays immutable,
//! `Send` and `Sync`.
//!
//! The OpenSim models' generalized forces are on the independent coordinates with the dependent
//! ones moved through their couplers, as [`crate::opensim::OsimModel::moment_arms`] is: muscle
//! torques `R f` at [`Multibody::model_posture`], rows [`Multibody::posture_index`], are in the
//! same coordinates.
mod build;
mod dynamics;
pub mod limits;
mod spatial;
mod tree;

use std::fmt;

use nalgebra::{DMatrix, Vector3};

use dynamics::{
    cholesky_factor, cholesky_substitute, with_posture_workspace, with_workspace, Workspace,
};
pub use limits::CoordinateLimits;
use tree::Node;

/// Why a model's dynamics could not be built or evaluated; names the model, and the coordinate
/// or body.
#[derive(Debug, Clone, PartialEq)]
pub struct MultibodyError {
    pub message: String,
}

impl fmt::Display for MultibodyError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for MultibodyError {}

/// The rigid-body dynamics of a model in its free coordinates (see the module doc). Immutable
/// after construction.
#[derive(Debug, Clone)]
pub struct Multibody {
    /// The model's name, for errors.
    name: String,
    /// The primitives, parents before children.
    nodes: Vec<Node>,
    /// g [m/s²] in ground.
    gravity: Vector3<f64>,
    coordinate_names: Vec<String>,
    coordinate_ranges: Vec<(f64, f64)>,
    default_coordinates: Vec<f64>,
    /// The model's posture with every coordinate at its default.
    default_posture: Vec<f64>,
    /// Index in the posture of each free coordinate.
    posture_index: Vec<usize>,
}

impl Multibody {
    /// The model's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Number of free coordinates.
    pub fn n_coordinates(&self) -> usize {
        self.coordinate_names.len()
    }

    /// The free coordinates' names, in the order of q.
    pub fn coordinate_names(&self) -> &[String] {
        &self.coordinate_names
    }

    /// The free coordinates' ranges [min, max] from the model (rad or m).
    pub fn coordinate_ranges(&self) -> &[(f64, f64)] {
        &self.coordinate_ranges
    }

    /// The free coordinates' default values (OpenSim: the file's; project models: 0 clamped into
    /// the range).
    pub fn default_coordinates(&self) -> Vec<f64> {
        self.default_coordinates.clone()
    }

    /// g [m/s²] in ground, from the model.
    pub fn gravity(&self) -> Vector3<f64> {
        self.gravity
    }

    /// The same dynamics under another gravity (zero for a horizontal plane or an energy check).
    pub fn with_gravity(mut self, gravity: Vector3<f64>) -> Self {
        self.gravity = gravity;
        self
    }

    /// For an OpenSim model: the posture [`crate::opensim::OsimModel::muscle_lengths`] and
    /// `moment_arms` take (all independent coordinates, locked ones at their defaults), from the
    /// free coordinates `q`; for a project model: `q` itself.
    ///
    /// # Panics
    /// If `q` does not have [`Multibody::n_coordinates`] entries.
    pub fn model_posture(&self, q: &[f64], out: &mut Vec<f64>) {
        self.check("q", q);
        out.clear();
        out.extend_from_slice(&self.default_posture);
        for (&k, &v) in self.posture_index.iter().zip(q) {
            out[k] = v;
        }
    }

    /// The index in [`Multibody::model_posture`]'s posture of each free coordinate (the rows of
    /// the model's moment arms that act on q).
    pub fn posture_index(&self) -> &[usize] {
        &self.posture_index
    }

    /// τ = M(q) q̈ + C(q, q̇) q̇ + G(q) (gravity from the model), written into `tau`.
    ///
    /// # Panics
    /// If a slice does not have [`Multibody::n_coordinates`] entries.
    pub fn inverse_dynamics(&self, q: &[f64], qd: &[f64], qdd: &[f64], tau: &mut [f64]) {
        for (what, v) in [("q", q), ("qd", qd), ("qdd", qdd), ("tau", &*tau)] {
            self.check(what, v);
        }
        with_workspace(|w| {
            self.kinematics(q, Some(qd), w);
            self.newton_euler(Some(qd), Some(qdd), w, tau);
        });
    }

    /// M(q) [kg m², kg m or kg], symmetric positive definite for a model whose every free
    /// coordinate moves some mass.
    ///
    /// # Panics
    /// If `q` does not have [`Multibody::n_coordinates`] entries.
    pub fn mass_matrix(&self, q: &[f64]) -> DMatrix<f64> {
        self.check("q", q);
        let n = self.n_coordinates();
        with_workspace(|w| {
            self.kinematics(q, None, w);
            self.composite_rigid_body(w);
            DMatrix::from_row_slice(n, n, &w.mass_matrix)
        })
    }

    /// q̈ for the applied generalized forces `tau` (muscles, external, limits): the solution of
    /// `M(q) q̈ = τ - C(q, q̇) q̇ - G(q)` by Cholesky, written into `qdd`. An error (naming the
    /// coordinate at the failing pivot, `qdd` then NaN) if M is not positive definite.
    ///
    /// # Panics
    /// If a slice does not have [`Multibody::n_coordinates`] entries.
    pub fn forward_dynamics(
        &self,
        q: &[f64],
        qd: &[f64],
        tau: &[f64],
        qdd: &mut [f64],
    ) -> Result<(), MultibodyError> {
        for (what, v) in [("q", q), ("qd", qd), ("tau", tau), ("qdd", &*qdd)] {
            self.check(what, v);
        }
        with_workspace(|w| {
            self.positions(q, w);
            self.factor_mass_matrix(q, w)?;
            self.accelerations_in(qd, tau, w, qdd);
            Ok(())
        })
        .inspect_err(|_| qdd.fill(f64::NAN))
    }

    /// M(q) into the workspace after [`Multibody::positions`], factored (Cholesky).
    fn factor_mass_matrix(&self, q: &[f64], w: &mut Workspace) -> Result<(), MultibodyError> {
        self.composite_rigid_body(w);
        cholesky_factor(self.n_coordinates(), &mut w.mass_matrix).map_err(|(k, pivot)| {
            MultibodyError {
                message: format!(
                    "{}: the mass matrix is not positive definite at q = {q:?}: the pivot of \
                     coordinate {} is {pivot:e} (does it move any mass?)",
                    self.name, self.coordinate_names[k]
                ),
            }
        })
    }

    /// q̈ = M⁻¹ (τ - C q̇ - G) into `qdd`, with the workspace's poses and factored mass matrix.
    fn accelerations_in(&self, qd: &[f64], tau: &[f64], w: &mut Workspace, qdd: &mut [f64]) {
        self.velocities(Some(qd), w);
        // The bias C q̇ + G into qdd, then the right-hand side τ - bias.
        self.newton_euler(Some(qd), None, w, qdd);
        for (bias, t) in qdd.iter_mut().zip(tau) {
            *bias = t - *bias;
        }
        cholesky_substitute(self.n_coordinates(), &w.mass_matrix, qdd);
    }

    /// Runs `f` with the posture-dependent part of the dynamics at `q` evaluated once (the
    /// poses and the factored mass matrix), for q̈ at several (q̇, τ) and for solves with M(q)
    /// (a Jacobian's velocity columns). The error is [`Multibody::forward_dynamics`]'s.
    ///
    /// # Panics
    /// If `q` does not have [`Multibody::n_coordinates`] entries.
    pub fn with_posture<R>(
        &self,
        q: &[f64],
        f: impl FnOnce(&mut Posture<'_>) -> R,
    ) -> Result<R, MultibodyError> {
        self.check("q", q);
        with_posture_workspace(|w| {
            self.positions(q, w);
            self.factor_mass_matrix(q, w)?;
            Ok(f(&mut Posture { body: self, w }))
        })
    }
    /// True when free coordinate `c` drives translations only (its value is a length in m,
    /// its generalized force in N); false for a rotation or a mix.
    pub fn is_translation(&self, c: usize) -> bool {
        let mut driven = self
            .nodes
            .iter()
            .filter(|n| n.primitive.drive.coordinate == c)
            .peekable();
        driven.peek().is_some() && driven.all(|n| n.primitive.kind == tree::MotionKind::Translation)
    }

    fn check(&self, what: &str, v: &[f64]) {
        assert_eq!(
            v.len(),
            self.n_coordinates(),
            "{what} has {} entries, the model {} has {} free coordinates ({:?})",
            v.len(),
            self.name,
            self.n_coordinates(),
            self.coordinate_names
        );
    }
}

/// The dynamics at one posture q (from [`Multibody::with_posture`]).
pub struct Posture<'a> {
    body: &'a Multibody,
    w: &'a mut Workspace,
}

impl Posture<'_> {
    /// q̈ at this posture for (q̇, τ), as [`Multibody::forward_dynamics`] gives it, bit for bit.
    ///
    /// # Panics
    /// If a slice does not have [`Multibody::n_coordinates`] entries.
    pub fn accelerations(&mut self, qd: &[f64], tau: &[f64], qdd: &mut [f64]) {
        for (what, v) in [("qd", qd), ("tau", tau), ("qdd", &*qdd)] {
            self.body.check(what, v);
        }
        self.body.accelerations_in(qd, tau, self.w, qdd);
    }

    /// `b` becomes M(q)⁻¹ b.
    ///
    /// # Panics
    /// If `b` does not have [`Multibody::n_coordinates`] entries.
    pub fn solve_mass_matrix(&self, b: &mut [f64]) {
        self.body.check("b", b);
        cholesky_substitute(self.body.n_coordinates(), &self.w.mass_matrix, b);
    }
}
