//! Inverse dynamics τ0(q, q̇, q̈) of the segment chain with gravity, by the recursive
//! Newton-Euler algorithm, all vectors in the ground frame.
//!
//! Outward pass (parents before children; the ground is at rest and, to include gravity, is
//! given the acceleration `-g`):
//!
//! ```text
//! ω_i = ω_p + ŝ_i q̇_i
//! α_i = α_p + ŝ_i q̈_i + ω_p × ŝ_i q̇_i
//! a_i = a_p + α_p × r_pi + ω_p × (ω_p × r_pi)           r_pi = x_i - x_p (joint origins)
//! a_ci = a_i + α_i × c_i + ω_i × (ω_i × c_i)             c_i = R_i c_local (centre of mass)
//! F_i = m_i a_ci,   N_i = I_i α_i + ω_i × I_i ω_i        I_i = R_i I_local R_iᵀ
//! ```
//!
//! Inward pass (children before parents), `f_i` and `n_i` the force and moment (about `x_i`)
//! that the parent exerts on segment i:
//!
//! ```text
//! f_i = F_i + Σ_children f_c
//! n_i = N_i + c_i × F_i + Σ_children (n_c + (x_c - x_i) × f_c)
//! τ_i = ŝ_i · n_i
//! ```
//!
//! τ0 is the joint torque the actuation (muscles and exoskeleton, `A f + E p` of eq. (1)) must
//! supply for the motion: Step 1 of Ueda et al. It equals `M(q) q̈ + C(q, q̇) q̇ + G(q)`.

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

use super::model::ArmModel;

impl ArmModel {
    /// τ0 = M(q) q̈ + C(q, q̇) q̇ + G(q) [N m], one entry per coordinate.
    ///
    /// # Panics
    /// If `q`, `qd` or `qdd` do not have [`ArmModel::n_coordinates`] entries.
    pub fn inverse_dynamics(&self, q: &[f64], qd: &[f64], qdd: &[f64]) -> DVector<f64> {
        let nc = self.n_coordinates();
        assert!(
            qd.len() == nc && qdd.len() == nc,
            "q̇ and q̈ must have {nc} entries (got {} and {})",
            qd.len(),
            qdd.len()
        );
        let pose = self.pose(q);
        let n = self.segments.len();
        let mut omega = vec![Vector3::zeros(); n];
        let mut alpha = vec![Vector3::zeros(); n];
        let mut acc = vec![Vector3::zeros(); n];
        acc[0] = -Vector3::from(self.gravity);
        let mut force = vec![Vector3::zeros(); n];
        let mut moment = vec![Vector3::zeros(); n];
        let mut com = vec![Vector3::zeros(); n];
        for i in 0..n {
            let seg = &self.segments[i];
            if let (Some(p), Some(c)) = (
                self.resolved.parent[i],
                self.resolved.coordinate_of_segment[i],
            ) {
                let s = pose.axis[c];
                let r = pose.origin[i] - pose.origin[p];
                omega[i] = omega[p] + s * qd[c];
                alpha[i] = alpha[p] + s * qdd[c] + omega[p].cross(&s) * qd[c];
                acc[i] = acc[p] + alpha[p].cross(&r) + omega[p].cross(&omega[p].cross(&r));
            }
            let rot = pose.rotation[i];
            com[i] = rot * Vector3::from(seg.center_of_mass);
            let [ixx, iyy, izz, ixy, ixz, iyz] = seg.inertia;
            let local = Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz);
            let inertia = rot * local * rot.transpose();
            let a_com = acc[i] + alpha[i].cross(&com[i]) + omega[i].cross(&omega[i].cross(&com[i]));
            force[i] = a_com * seg.mass;
            moment[i] = inertia * alpha[i] + omega[i].cross(&(inertia * omega[i]));
            moment[i] += com[i].cross(&force[i]);
        }
        let mut tau = DVector::zeros(nc);
        for i in (1..n).rev() {
            let p = self.resolved.parent[i].expect("non-ground segment has a parent");
            let c = self.resolved.coordinate_of_segment[i].expect("non-ground segment has a joint");
            tau[c] = pose.axis[c].dot(&moment[i]);
            let r = pose.origin[i] - pose.origin[p];
            let f = force[i];
            let m = moment[i] + r.cross(&f);
            force[p] += f;
            moment[p] += m;
        }
        tau
    }

    /// The joint-space mass matrix M(q) [kg m²], column j = τ0(q, 0, e_j) - τ0(q, 0, 0).
    pub fn mass_matrix(&self, q: &[f64]) -> DMatrix<f64> {
        let nc = self.n_coordinates();
        let zero = vec![0.0; nc];
        let bias = self.inverse_dynamics(q, &zero, &zero);
        let mut m = DMatrix::zeros(nc, nc);
        for j in 0..nc {
            let mut e = zero.clone();
            e[j] = 1.0;
            m.set_column(j, &(self.inverse_dynamics(q, &zero, &e) - &bias));
        }
        m
    }
}
