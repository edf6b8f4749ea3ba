//! `MuscleAllocator.fmu`: the three-step muscle force control algorithm of the exoskeleton paper
//! (Step 1 nominal forces (3), Step 2 actuator driving forces for f_d = alpha f0 (4)-(5), Step 3
//! re-estimation (6)) on a musculoskeletal model: the shipped right forearm by default, or the
//! model in the FMU's `resources/` (the project's TOML format or an OpenSim `.osim` file), as
//! written by `cosim export allocator`. With no actuators it is static optimization (Step 1).

use controllers::allocation::{AllocationError, BodyAllocator, SavedWarmStarts};
use export_settings::arm::{checked_surrogate, surrogate_settings, ALLOCATOR_SURROGATE};
use fmu::{
    Boolean, Context, Declaration, DefaultExperiment, Handle, Model, ModelError, ModelInfo, Real,
    Values, VariableId,
};
use nalgebra::{DMatrix, DVector};
use plant::models::musculoskeletal::{FreeCoordinate, Musculoskeletal};
use plant::models::path_surrogate::PathSurrogate;
use std::path::Path;

/// `resources/allocator.toml`, written by `cosim export allocator`.
pub use export_settings::{ExportKind, ExportSettings};

pub const SETTINGS_FILE: &str = ExportKind::Allocator.settings_file();

/// The model in `resources/` (as `cosim export allocator` writes it) with its path surrogate
/// where the settings ask for one, or the shipped forearm.
fn load_model(
    resources: Option<&Path>,
) -> Result<(String, Musculoskeletal, Option<PathSurrogate>), String> {
    let Some((settings, settings_path)) = ExportSettings::find(resources, ExportKind::Allocator)?
    else {
        return Ok(("MuscleAllocator".into(), Musculoskeletal::forearm(), None));
    };
    let named = |e: String| format!("{}: {e}", settings_path.display());
    let model_path = settings_path.with_file_name(&settings.model_file);
    let model = Musculoskeletal::load(&model_path, &settings.locked).map_err(named)?;
    if settings.path_surrogate && model.osim().is_none() {
        return Err(named(format!(
            "path_surrogate is for OpenSim models; {} is in this project's format, whose \
             paths are analytic (their exact moment arms A(q) and E(q) cost about what the \
             surrogate does)",
            settings.model_file
        )));
    }
    let fit = surrogate_settings(&ALLOCATOR_SURROGATE, &settings);
    let surrogate = checked_surrogate(&settings_path, &settings, &model, &fit).map_err(named)?;
    Ok((settings.model_identifier, model, surrogate))
}

/// The moment arms the allocator uses: the exact paths, or a surrogate fitted at export.
enum Paths {
    Exact,
    /// The surrogate and the storage its evaluation overwrites (lengths, moment arms).
    Surrogate {
        surrogate: Box<PathSurrogate>,
        lengths: DVector<f64>,
        arms: DMatrix<f64>,
    },
}

struct CoordinateVars {
    angle: Real,
    torque: Real,
    velocity: Option<Real>,
    acceleration: Option<Real>,
}

impl CoordinateVars {
    /// The inputs of one free coordinate: its angle (within its range where it has one) and
    /// torque, and with inverse dynamics its velocity and acceleration.
    fn declare(d: &mut Declaration, c: &FreeCoordinate, has_dynamics: bool) -> Self {
        let (name, range, default, bounded) = (&c.name, c.range, c.default, c.bounded);
        let mut angle = d
            .real(
                &format!("q_{name}"),
                &format!("Coordinate {name} (range {} to {})", range[0], range[1]),
            )
            .input()
            .unit("rad")
            .start(default);
        // The declared range refuses postures outside it in fmi2SetReal; it holds the
        // default even where a model's default lies outside its own range.
        if bounded && range[0] <= range[1] {
            angle = angle.range(range[0].min(default), range[1].max(default));
        }
        let angle: Real = angle.into();
        let torque: Real = d
            .real(
                &format!("tau_{name}"),
                &format!("Joint torque tau0 about {name} the actuation must supply"),
            )
            .input()
            .unit("N.m")
            .start(0.0)
            .into();
        let (velocity, acceleration) = if has_dynamics {
            let qd: Real = d
                .real(
                    &format!("qd_{name}"),
                    &format!("Velocity of {name} (inverse dynamics)"),
                )
                .input()
                .unit("rad/s")
                .start(0.0)
                .into();
            let qdd: Real = d
                .real(
                    &format!("qdd_{name}"),
                    &format!("Acceleration of {name} (inverse dynamics)"),
                )
                .input()
                .unit("rad/s2")
                .start(0.0)
                .into();
            (Some(qd), Some(qdd))
        } else {
            (None, None)
        };
        CoordinateVars {
            angle,
            torque,
            velocity,
            acceleration,
        }
    }

    fn ids(&self) -> impl Iterator<Item = VariableId> {
        [
            Some(self.angle),
            Some(self.torque),
            self.velocity,
            self.acceleration,
        ]
        .into_iter()
        .flatten()
        .map(|h| h.id())
    }
}

struct MuscleVars {
    ratio: Real,
    nominal: Real,
    desired: Real,
    controlled: Real,
    moment_arms: Vec<Real>,
}

pub struct MuscleAllocator {
    model: Musculoskeletal,
    paths: Paths,
    /// The actuators' moment arms E (free coordinates x 0) of an OpenSim model, which has none.
    no_actuators: DMatrix<f64>,
    coordinates: Vec<CoordinateVars>,
    muscles: Vec<MuscleVars>,
    actuators: Vec<Real>,
    inverse_dynamics: Option<Boolean>,
    min_force_ratio: Real,
    feasible: Boolean,
    residual: Real,
    solver: Option<BodyAllocator>,
}

const DOCUMENTATION: &str = "\
The three-step muscle force control algorithm of Ueda, Ming, Hyodo, Shimada and Oya,
'Individual muscle control using an exoskeleton robot for muscle function testing', on a model
whose moment arms A(q) (muscles) and E(q) (actuators) are -dl/dq (eq. 1: tau = A f + E p).

  Step 1 (3): f0 = argmin sum (f_j / PCSA_j)^2  s.t.  A f = tau0, f_min <= f <= f_max
  Step 2 (4)-(5): f_d = alpha o f0;  p_d = argmin sum (p_i / C_i)^2  s.t.  E p = tau0 - A f_d,
                  0 <= p <= p_max
  Step 3 (6): f = argmin sum (f_j / PCSA_j)^2  s.t.  A f = tau0 - E p_d, f_min <= f <= f_max

Crowninshield's cost with r = 2; f_max = 0.7e6 N/m^2 PCSA for the project's models, F0 for
OpenSim models (PCSA = F0 / sigma), f_min = f_min_ratio f_max (0 by default; OpenSim's static
optimization uses 0.01). tau0 is the input tau_<coordinate>, plus, when inverse_dynamics is true
(project models only), M(q) qdd + C(q, qd) qd + G(q) from the inputs q_, qd_, qdd_.
Each QP is solved by a dual Newton method warm-started from the previous frame's multipliers;
where that gives up (degenerate frames: zero torque, a single admissible point, active bounds)
by an exact dual active-set method (Goldfarb-Idnani, rows and columns equilibrated, finite);
and should that break down numerically, by clarabel (interior point), each answer accepted only
if it passes a KKT check (relative residuals <= 1e-9). With no actuators only Step 1 runs
(f = fd = f0 with alpha applied to fd). Outputs are computed from the inputs at once
(feedthrough) and at each step.

An unreachable request is not an error: feasible becomes false, residual is ||A f - b|| (N m)
of the nearest admissible forces: within the bounds, least squares in the torque residual
(regularised by 1e-6 of the cost), and those forces are the outputs (Steps 2 and 3 go on from
them). The warm starts are part of the FMU state, so a restored or deserialized state
continues bit for bit.
Moment arms r_<coordinate>_<muscle> are outputs too, OpenSim's sign (-dl/dq).
Exported with --path-surrogate (OpenSim models), the moment arms come from a surrogate fitted once
at export to the exact paths (plant/src/models/path_surrogate/: tensor-product cubic stencils
per muscle over the coordinates it spans), kept in resources/path_surrogate.bin with its check
against the exact moment arms in resources/path_surrogate_check.txt: within 0.05 mm where the
geometry is smooth, or the export is refused; near wrap transitions (a wrap that engages, flips
sides or fails) the surrogate smooths what the exact path does. Muscles whose grid the fitting
budget makes coarse (MoBL's ECRL, ECRB, FCU and EDCM) are computed on their exact paths at every
doStep, unless exported with --coarse-grids interpolate.
fmi2SetReal refuses a posture q_ outside its coordinate's range (for OpenSim models, the
ranges of clamped coordinates) and alpha_ outside [0, 100].";

impl MuscleAllocator {
    fn q(&self, v: &Values) -> Vec<f64> {
        self.coordinates.iter().map(|c| v[c.angle]).collect()
    }

    fn torque(&self, v: &Values, q: &[f64]) -> DVector<f64> {
        let mut tau = DVector::from_iterator(
            self.coordinates.len(),
            self.coordinates.iter().map(|c| v[c.torque]),
        );
        if let (Some(flag), Some(model)) = (self.inverse_dynamics, self.model.arm()) {
            if v[flag] {
                let qd: Vec<f64> = self
                    .coordinates
                    .iter()
                    .map(|c| c.velocity.map_or(0.0, |h| v[h]))
                    .collect();
                let qdd: Vec<f64> = self
                    .coordinates
                    .iter()
                    .map(|c| c.acceleration.map_or(0.0, |h| v[h]))
                    .collect();
                tau += model.inverse_dynamics(q, &qd, &qdd);
            }
        }
        tau
    }

    fn build_solver(&self, v: &Values) -> Result<BodyAllocator, ModelError> {
        BodyAllocator::new(&self.model, v[self.min_force_ratio])
            .map_err(|e| ModelError::Error(e.to_string()))
    }

    fn compute(&mut self, v: &mut Values) -> Result<(), ModelError> {
        if self.solver.is_none() {
            self.solver = Some(self.build_solver(v)?);
        }
        let q = self.q(v);
        let tau = self.torque(v, &q);
        let exact;
        let (a, e) = match &mut self.paths {
            Paths::Exact => {
                exact = self.model.moment_arms(&q).map_err(ModelError::Error)?;
                (&exact.0, &exact.1)
            }
            Paths::Surrogate {
                surrogate,
                lengths,
                arms,
            } => {
                surrogate
                    .geometry_into(&self.model, &q, lengths, arms)
                    .map_err(ModelError::Error)?;
                (&*arms, &self.no_actuators)
            }
        };
        if let Some(i) = (0..tau.len()).find(|&i| !tau[i].is_finite()) {
            return Err(ModelError::Error(format!(
                "the joint torque about {} is {} at this posture",
                self.model.free_coordinates()[i].name,
                tau[i]
            )));
        }
        if let Some(k) = a.iter().chain(e.iter()).position(|x| !x.is_finite()) {
            return Err(ModelError::Error(format!(
                "the model's moment arms are not finite at q = {q:?} (entry {k}): a degenerate path"
            )));
        }
        let ratios =
            DVector::from_iterator(self.muscles.len(), self.muscles.iter().map(|m| v[m.ratio]));
        let s = self
            .solver
            .as_mut()
            .expect("built above")
            .solve(a, e, &tau, &ratios)
            .map_err(|e| ModelError::Error(e.to_string()))?;
        for (j, m) in self.muscles.iter().enumerate() {
            v[m.nominal] = s.nominal[j];
            v[m.desired] = s.desired[j];
            v[m.controlled] = s.controlled[j];
            for (i, r) in m.moment_arms.iter().enumerate() {
                v[*r] = a[(i, j)];
            }
        }
        for (i, p) in self.actuators.iter().enumerate() {
            v[*p] = s.actuation[i];
        }
        v[self.feasible] = s.residual == 0.0;
        v[self.residual] = s.residual;
        Ok(())
    }

    fn declare_for(
        d: &mut Declaration,
        model: Musculoskeletal,
        surrogate: Option<PathSurrogate>,
    ) -> Self {
        let has_dynamics = model.arm().is_some();
        let inverse_dynamics: Option<Boolean> = has_dynamics.then(|| {
            d.boolean(
                "inverse_dynamics",
                "Add M(q) qdd + C(q, qd) qd + G(q) of the model to tau_",
            )
            .parameter()
            .start(false)
            .into()
        });
        let default_min = if has_dynamics { 0.0 } else { 0.01 };
        let min_force_ratio: Real = d
            .real("f_min_ratio", "Lower force bound as a fraction of the upper bound (OpenSim's static optimization: 0.01)")
            .parameter()
            .unit("1")
            .range(0.0, 0.99)
            .start(default_min)
            .into();
        let mut inputs = Vec::new();
        let free = model.free_coordinates();
        let coordinates: Vec<CoordinateVars> = free
            .iter()
            .map(|c| {
                let c = CoordinateVars::declare(d, c, has_dynamics);
                inputs.extend(c.ids());
                c
            })
            .collect();
        let muscle_names = model.muscle_names();
        let ratios: Vec<Real> = muscle_names
            .iter()
            .map(|m| {
                let r: Real = d
                    .real(
                        &format!("alpha_{m}"),
                        &format!("Requested force ratio f_d / f0 of {m} (eq. 4)"),
                    )
                    .input()
                    .unit("1")
                    .range(0.0, 100.0)
                    .start(1.0)
                    .into();
                inputs.push(r.id());
                r
            })
            .collect();
        let mut out =
            |name: String, unit: &str, what: String| d.real_output(&name, &what, unit, &inputs);
        let muscles = muscle_names
            .iter()
            .zip(ratios)
            .map(|(m, ratio)| MuscleVars {
                ratio,
                nominal: out(
                    format!("f0_{m}"),
                    "N",
                    format!("Step 1 nominal force of {m}"),
                ),
                desired: out(
                    format!("fd_{m}"),
                    "N",
                    format!("Desired force alpha f0 of {m} (eq. 4)"),
                ),
                controlled: out(
                    format!("f_{m}"),
                    "N",
                    format!("Step 3 controlled force of {m}"),
                ),
                moment_arms: free
                    .iter()
                    .map(|c| {
                        let c = &c.name;
                        out(
                            format!("r_{c}_{m}"),
                            "m",
                            format!("Moment arm of {m} about {c} (-dl/dq)"),
                        )
                    })
                    .collect(),
            })
            .collect();
        let actuators = model
            .actuator_names()
            .iter()
            .map(|a| {
                out(
                    format!("p_{a}"),
                    "N",
                    format!("Step 2 driving force of actuator {a}"),
                )
            })
            .collect();
        let residual = out(
            "residual".into(),
            "N.m",
            "Torque residual of the least-violating forces; 0 when feasible".into(),
        );
        let feasible = d.flag_output(
            "feasible",
            "Whether every step met its torque balance within the bounds",
            &inputs,
        );
        let (n, n_muscles) = (model.n_coordinates(), model.muscle_names().len());
        let paths = match surrogate {
            None => Paths::Exact,
            Some(surrogate) => Paths::Surrogate {
                surrogate: Box::new(surrogate),
                lengths: DVector::zeros(n_muscles),
                arms: DMatrix::zeros(n, n_muscles),
            },
        };
        Self {
            model,
            paths,
            no_actuators: DMatrix::zeros(n, 0),
            coordinates,
            muscles,
            actuators,
            inverse_dynamics,
            min_force_ratio,
            feasible,
            residual,
            solver: None,
        }
    }
}

/// The warm starts of the solver's programs (one for static optimization, three for Steps 1-3),
/// `None` before the solver is built.
type WarmStarts = Option<SavedWarmStarts>;

impl Model for MuscleAllocator {
    /// The warm starts: the only state that carries from one frame to the next.
    type Snapshot = WarmStarts;

    fn info() -> ModelInfo {
        ModelInfo::new(
            "MuscleAllocator",
            "Three-step muscle force control (Ueda et al.): nominal forces, actuator driving forces, re-estimation",
            DOCUMENTATION,
            DefaultExperiment::until(1.0, 1e-3),
        )
    }

    fn declare(d: &mut Declaration) -> Self {
        Self::declare_for(d, Musculoskeletal::forearm(), None)
    }

    fn configure(resources: Option<&Path>) -> Result<(ModelInfo, Declaration, Self), String> {
        let (identifier, model, surrogate) = load_model(resources)?;
        let mut info = Self::info();
        if identifier != info.model_identifier {
            info.description = format!("{} for {}", info.description, identifier).into();
            info.model_identifier = identifier.into();
        }
        let mut d = Declaration::new();
        let allocator = Self::declare_for(&mut d, model, surrogate);
        Ok((info, d, allocator))
    }

    fn initialize(&mut self, v: &mut Values, _: &Context) -> Result<(), ModelError> {
        self.solver = None;
        self.compute(v)
    }

    fn do_step(&mut self, v: &mut Values, _t: f64, _h: f64, _: &Context) -> Result<(), ModelError> {
        self.compute(v)
    }

    fn update_outputs(&mut self, v: &mut Values) -> Result<(), ModelError> {
        self.compute(v)
    }

    fn snapshot(&self) -> WarmStarts {
        self.solver.as_ref().map(BodyAllocator::warm_starts)
    }

    fn restore(&mut self, v: &Values, snapshot: &WarmStarts) -> Result<(), ModelError> {
        // The warm starts decide the dual Newton iterates and so the last bits of the result:
        // the solver is rebuilt from the restored parameters with the saved ones.
        let Some(saved) = snapshot else {
            self.solver = None;
            return Ok(());
        };
        let error = |e: AllocationError| ModelError::Error(format!("saved warm start: {e}"));
        let mut solver = self.build_solver(v)?;
        solver.set_warm_starts(saved).map_err(error)?;
        self.solver = Some(solver);
        Ok(())
    }
}

fmu::export_fmu!(MuscleAllocator);
