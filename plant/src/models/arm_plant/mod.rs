//! The forward-dynamic arm: a body's segment tree ([`Multibody`]) moved by Hill muscles with
//! compliant tendons along their paths ([`Musculoskeletal`]'s lengths and moment arms) and by
//! external (exoskeleton) torques,
//!
//! ```text
//! M(q) q̈ + C(q, q̇) q̇ + G(q) = A(q) f_T + τ_ext + τ_limit(q, q̇)
//! ȧ_j   = g_j(u_j, a_j)                         activation dynamics
//! l̇_m,j = v_j(a_j, l_m,j, l_mt,j(q))             fibre velocity from the force equilibrium
//! f_T,j = f_se,j(l_mt,j(q) - l_m,j cos φ_j)       tendon force
//! ```
//!
//! with states x = [q, q̇, a, l_m] (n coordinates, m muscles). Every muscle is OpenSim 4.6's
//! `Thelen2003Muscle` ([`crate::muscle::thelen`]) or `Millard2012EquilibriumMuscle`
//! ([`crate::muscle::millard`], [`muscle`]), with an elastic or (Millard's
//! `ignore_tendon_compliance`) a rigid tendon: for `.osim` files the class and properties the
//! file gives, Thelen
//! for the project's TOML models as [`toml_muscles`] derives them (F0 = ε PCSA, a constant
//! added to each wire's length so that the fibre is optimal at the middle of the ranges). τ_limit are the coordinates' range stops ([`CoordinateLimits`]).
//!
//! **Jacobian** (`jacobian`): the muscles couple only through q and q̇, so the blocks of the
//! muscle states are exact and cheap: ∂ȧ/∂a and ∂l̇_m/∂(a, l_m) are diagonal, ∂q̈/∂a = 0 for a compliant tendon (its
//! tendon force depends on a only through l_m), ∂q̈/∂l_m,j = M⁻¹ A_j ∂f_T,j/∂l_m,j. What goes
//! through the paths' dependence on q (M, C, G, A(q) and l_mt(q), whose derivatives cross
//! wrapping) is differenced: ∂q̈/∂q and ∂q̈/∂q̇ are forward differences of q̈ at fixed muscle
//! states, and ∂l̇_m,j/∂q_c = (∂v_j/∂l_mt) ∂l_mt,j/∂q_c with the length's slope from the same
//! shifted postures: 2n evaluations of the rigid part per Jacobian. In the q columns the tendon
//! forces are linearised in the path lengths (f_T + ∂f_T/∂l_mt Δl_mt), which differs from the
//! shifted forces by the order of the quotient's own truncation error and saves the fibre
//! velocities. The differenced entries and M⁻¹ A form the Jacobian's posture part, which a
//! nearby state's Jacobian may reuse with its own muscle partials (`jacobian`).
//!
//! A **rigid tendon** (Millard's `ignore_tendon_compliance`) has no fibre-length state in
//! OpenSim; here it keeps its l_m slot, whose derivative is OpenSim's fibre velocity, so that it
//! tracks the fibre length the path gives without being read ([`muscle`]). Its force
//! f_T,j(a_j, l_mt,j(q), l̇_mt,j) with l̇_mt = -A(q)ᵀ q̇ depends on a and q̇ directly, which adds
//! exact blocks: ∂q̈/∂a_j = M⁻¹ A_j ∂f_T,j/∂a_j, ∂q̈/∂q̇ += Σ_j M⁻¹ A_j (∂f_T,j/∂l̇_mt) (-A_jᵀ)
//! and ∂l̇_m,j/∂q̇ = (∂v_j/∂l̇_mt)(-A_jᵀ); in the q columns the forces and fibre velocities are
//! linearised in the lengthening speeds too (Δl̇_mt from the shifted moment arms). Its l_m
//! column and diagonal are zero. `arm_lu` eliminates these muscles as the others.
//! [`ArmPlant::evaluate_into`] and [`ArmPlant::geometry_into`] evaluate into
//! existing storage (no allocation with a path surrogate that interpolates every muscle), as
//! the integrator calls them.
mod dynamics;
mod jacobian;
pub mod muscle;
mod statics;

use std::sync::Arc;

use nalgebra::DMatrix;

use super::multibody::{CoordinateLimits, Multibody};
use super::musculoskeletal::{BodySource, Musculoskeletal};
use super::opensim::MuscleModel;
use super::path_surrogate::PathSurrogate;
use crate::error::PlantError;
use crate::muscle::millard::MillardMuscle;
use crate::muscle::thelen::{ThelenMuscle, ThelenParameters};
pub use muscle::{ArmMuscle, DirectPartials, MuscleDynamics};

pub use dynamics::{ArmOutputs, MuscleGeometry};
pub use jacobian::JacobianPosture;

/// The immutable arm plant: body, dynamics, muscles and limits (the model of the model/data
/// split; the state lives in [`crate::integration::arm_simulation::ArmSimulation`]).
#[derive(Debug, Clone)]
pub struct ArmPlant {
    body: Arc<Musculoskeletal>,
    dynamics: Multibody,
    muscles: Vec<ArmMuscle>,
    /// Added to the body's path lengths: 0 for OpenSim models (see [`toml_muscles`]).
    length_offsets: Vec<f64>,
    /// Where set, the paths' lengths and moment arms come from this fit of the exact geometry.
    paths: Option<Arc<PathSurrogate>>,
    limits: CoordinateLimits,
    coordinate_names: Vec<String>,
    muscle_names: Vec<String>,
}

fn model_error(message: impl Into<String>) -> PlantError {
    PlantError::UnsupportedModel {
        message: message.into(),
    }
}

/// The share of l_opt over which a TOML muscle's path may lengthen across the coordinate
/// ranges where the file gives no optimal fibre length (see [`toml_muscles`]).
pub const FIBER_EXCURSION: f64 = 0.8;

/// The Thelen muscles of a TOML model and the offsets added to its wire lengths.
///
/// A TOML model's wires stand for the muscles' lines of action near the joints (their moment
/// arms), not for their whole lengths, so the muscle-tendon length is the wire's length plus a
/// constant: L_j(q) = l_wire,j(q) - l_wire,j(q_mid) + l_opt,j + l_s,j, which puts the fibre at its
/// optimal length with a slack tendon at the middle of the coordinate ranges q_mid. F0 = ε PCSA.
/// l_opt and l_s are the file's where it gives them; where it gives no l_opt, l_opt is the
/// wire's excursion over the ranges (the largest minus the smallest length over the grid of
/// range ends and middles) divided by [`FIBER_EXCURSION`] (0.8: the fibre then stays within
/// 0.6..1.4 l_opt, where Thelen's active force is above a fifth of its peak); where it gives no
/// l_s, l_s = l_opt. The rest are OpenSim's Thelen defaults.
pub fn toml_muscles(
    body: &Musculoskeletal,
) -> Result<(Vec<ThelenParameters>, Vec<f64>), PlantError> {
    let arm = body.arm().expect("a TOML model");
    let ranges: Vec<[f64; 2]> = body.free_coordinates().iter().map(|c| c.range).collect();
    let mid: Vec<f64> = ranges.iter().map(|r| 0.5 * (r[0] + r[1])).collect();
    let at_mid = body.muscle_lengths(&mid).map_err(model_error)?;
    let (mut shortest, mut longest) = (at_mid.clone(), at_mid.clone());
    let n = ranges.len();
    for index in 0..3usize.pow(n as u32) {
        let q: Vec<f64> = (0..n)
            .map(|c| {
                let r = ranges[c];
                r[0] + 0.5 * (r[1] - r[0]) * ((index / 3usize.pow(c as u32)) % 3) as f64
            })
            .collect();
        let l = body.muscle_lengths(&q).map_err(model_error)?;
        shortest = shortest.inf(&l);
        longest = longest.sup(&l);
    }
    let mut parameters = Vec::new();
    let mut offsets = Vec::new();
    for (j, m) in arm.muscles.iter().enumerate() {
        let excursion = longest[j] - shortest[j];
        let optimal = m
            .optimal_fiber_length
            .unwrap_or(excursion / FIBER_EXCURSION);
        if optimal.is_nan() || optimal <= 0.0 {
            return Err(PlantError::InvalidParameter {
                name: format!("muscle {}.optimal_fiber_length", m.name),
                value: optimal,
                expected: "a path that changes length over the ranges, or a given l_opt > 0".into(),
            });
        }
        let slack = m.tendon_slack_length.unwrap_or(optimal);
        let f0 = arm.max_muscle_stress * m.pcsa;
        parameters.push(ThelenParameters::with_defaults(f0, optimal, slack, 0.0));
        offsets.push(optimal + slack - at_mid[j]);
    }
    Ok((parameters, offsets))
}

impl ArmPlant {
    /// The plant of `body` with every free coordinate's range stops; errors name the muscle
    /// whose model is not supported (`.osim` files: `Thelen2003Muscle` and
    /// `Millard2012EquilibriumMuscle`, elastic or rigid tendon).
    pub fn new(body: Musculoskeletal) -> Result<Self, PlantError> {
        let dynamics = match body.source() {
            BodySource::Arm(m) => Multibody::from_arm(m),
            BodySource::OpenSim(m) => {
                Multibody::from_osim(m, body.locked()).map_err(|e| model_error(e.message))?
            }
        };
        let (muscles, length_offsets) = Self::build_muscles(&body)?;
        let limits = CoordinateLimits::new(&dynamics);
        Ok(Self {
            coordinate_names: dynamics.coordinate_names().to_vec(),
            muscle_names: body.muscle_names(),
            body: Arc::new(body),
            dynamics,
            muscles,
            length_offsets,
            paths: None,
            limits,
        })
    }

    /// The muscles and the offsets added to the body's path lengths (0 for OpenSim models).
    fn build_muscles(body: &Musculoskeletal) -> Result<(Vec<ArmMuscle>, Vec<f64>), PlantError> {
        let refused = |name: &str, e: String| model_error(format!("muscle {name}: {e}"));
        match body.source() {
            BodySource::OpenSim(m) => {
                let muscles = m
                    .muscles()
                    .iter()
                    .map(
                        |muscle| match (muscle.model, &muscle.thelen, &muscle.millard) {
                            (MuscleModel::Thelen2003, Some(p), _) => ThelenMuscle::new(p.clone())
                                .map(ArmMuscle::Thelen)
                                .map_err(|e| refused(&muscle.name, e)),
                            (MuscleModel::Millard2012Equilibrium, _, Some(p)) => {
                                MillardMuscle::new(p.clone())
                                    .map(|m| ArmMuscle::Millard(Box::new(m)))
                                    .map_err(|e| refused(&muscle.name, e))
                            }
                            (model, _, _) => Err(model_error(format!(
                                "muscle {} is a {model:?} muscle; the arm plant simulates \
                             Thelen2003Muscle and Millard2012EquilibriumMuscle",
                                muscle.name
                            ))),
                        },
                    )
                    .collect::<Result<Vec<_>, _>>()?;
                let offsets = vec![0.0; muscles.len()];
                Ok((muscles, offsets))
            }
            BodySource::Arm(_) => {
                let (parameters, offsets) = toml_muscles(body)?;
                let muscles = parameters
                    .into_iter()
                    .zip(body.muscle_names())
                    .map(|(p, name)| {
                        ThelenMuscle::new(p)
                            .map(ArmMuscle::Thelen)
                            .map_err(|e| refused(&name, e))
                    })
                    .collect::<Result<Vec<_>, _>>()?;
                Ok((muscles, offsets))
            }
        }
    }

    /// The body (paths, names, ranges).
    pub fn body(&self) -> &Musculoskeletal {
        &self.body
    }

    /// The rigid-body dynamics.
    pub fn dynamics(&self) -> &Multibody {
        &self.dynamics
    }

    /// The muscles, in the order of the body's muscles.
    pub fn muscles(&self) -> &[ArmMuscle] {
        &self.muscles
    }

    /// The range stops of the free coordinates.
    pub fn limits(&self) -> &CoordinateLimits {
        &self.limits
    }

    /// n, the free coordinates.
    pub fn n_coordinates(&self) -> usize {
        self.coordinate_names.len()
    }

    /// m, the muscles.
    pub fn n_muscles(&self) -> usize {
        self.muscle_names.len()
    }

    /// 2n + 2m.
    pub fn n_states(&self) -> usize {
        2 * (self.n_coordinates() + self.n_muscles())
    }

    pub fn coordinate_names(&self) -> &[String] {
        &self.coordinate_names
    }

    pub fn muscle_names(&self) -> &[String] {
        &self.muscle_names
    }

    /// The name of state `i` of x = [q, q̇, a, l_m] (`q_<c>`, `qd_<c>`, `a_<m>`, `l_m_<m>`).
    pub fn state_name(&self, i: usize) -> String {
        let (n, m) = (self.n_coordinates(), self.n_muscles());
        if i < n {
            format!("q_{}", self.coordinate_names[i])
        } else if i < 2 * n {
            format!("qd_{}", self.coordinate_names[i - n])
        } else if i < 2 * n + m {
            format!("a_{}", self.muscle_names[i - 2 * n])
        } else {
            format!("l_m_{}", self.muscle_names[i - 2 * n - m])
        }
    }

    /// The plant with its paths' lengths and moment arms from `surrogate` (fitted to this
    /// plant's body) instead of the exact geometry.
    pub fn with_path_surrogate(mut self, surrogate: PathSurrogate) -> Result<Self, PlantError> {
        let (lengths, arms) = surrogate
            .geometry(&self.body, &self.dynamics.default_coordinates())
            .map_err(model_error)?;
        if lengths.len() != self.n_muscles() || arms.nrows() != self.n_coordinates() {
            return Err(model_error(format!(
                "the path surrogate has {} muscles and {} coordinates, the plant {} and {}",
                lengths.len(),
                arms.nrows(),
                self.n_muscles(),
                self.n_coordinates()
            )));
        }
        self.paths = Some(Arc::new(surrogate));
        Ok(self)
    }

    /// The path surrogate, if the plant uses one.
    pub fn path_surrogate(&self) -> Option<&PathSurrogate> {
        self.paths.as_deref()
    }

    /// The lengths l_mt(q) and moment arms A(q) of every muscle.
    pub fn geometry(&self, q: &[f64]) -> Result<MuscleGeometry, PlantError> {
        let (n, m) = (self.n_coordinates(), self.n_muscles());
        let mut geometry = MuscleGeometry {
            lengths: nalgebra::DVector::zeros(m),
            moment_arms: DMatrix::zeros(n, m),
        };
        self.geometry_into(q, &mut geometry)?;
        Ok(geometry)
    }

    /// [`ArmPlant::geometry`] into `geometry`, reusing its storage where it has the plant's
    /// shapes (without allocating, with a path surrogate that interpolates every muscle or a
    /// project model's paths; a surrogate's muscles on their exact paths are computed there).
    pub fn geometry_into(
        &self,
        q: &[f64],
        geometry: &mut MuscleGeometry,
    ) -> Result<(), PlantError> {
        let (n, m) = (self.n_coordinates(), self.n_muscles());
        if q.len() != n {
            return Err(PlantError::DimensionMismatch {
                what: "the posture".into(),
                expected: n,
                found: q.len(),
            });
        }
        if geometry.lengths.len() != m || geometry.moment_arms.shape() != (n, m) {
            geometry.lengths = nalgebra::DVector::zeros(m);
            geometry.moment_arms = DMatrix::zeros(n, m);
        }
        match &self.paths {
            Some(paths) => paths.geometry_into(
                &self.body,
                q,
                &mut geometry.lengths,
                &mut geometry.moment_arms,
            ),
            None => {
                self.body
                    .muscle_geometry_into(q, &mut geometry.lengths, &mut geometry.moment_arms)
            }
        }
        .map_err(|e| PlantError::InvalidState {
            name: "q".into(),
            value: f64::NAN,
            expected: e,
        })?;
        for (l, offset) in geometry.lengths.iter_mut().zip(&self.length_offsets) {
            *l += offset;
        }
        Ok(())
    }

    /// The moment arms A(q) (free coordinates x muscles) [m].
    pub fn moment_arms(&self, q: &[f64]) -> Result<DMatrix<f64>, PlantError> {
        Ok(self.geometry(q)?.moment_arms)
    }
}
