//! `ElbowPlant.fmu`: the 1-DOF elbow with a flexor and an extensor Hill muscle of section 2.1 of
//! Fazekas, Szederkényi and Hangos (eqs. (1)-(8), Table 2), integrated inside each doStep with
//! diffsol's ESDIRK34 (the default) or BDF (`integrator` = 0). The physics and the choices for
//! the paper's gaps are in [`plant::elbow`].

use fmu::variable::Sign;
use fmu::{
    Context, Declaration, DefaultExperiment, Integer, Model, ModelError, ModelInfo, Real, Values,
};
use plant::elbow::{ElbowParameters, ElbowSimulation, ElbowSnapshot};
use plant::geometry::JointSide;
use plant::muscle_tendon::MuscleTendonParameters;
use plant::simulation::{HistoryPolicy, Integrator};

/// The parameters of one muscle-tendon unit, named with the muscle's subscript (`_f`, `_e`).
struct MuscleParameters {
    activation_time_constant: Real,
    deactivation_ratio: Real,
    force_length_shape: Real,
    optimal_fibre_length: Real,
    max_isometric_force: Real,
    passive_max_force_ratio: Real,
    passive_strain_at_unit_force: Real,
    passive_shape_factor: Real,
    tendon_slack_length: Real,
    tendon_stiffness: Real,
    tendon_damping: Real,
    tendon_inertia: Real,
    origin_distance: Real,
    insertion_distance: Real,
    fixed_path_length: Real,
}

impl MuscleParameters {
    fn declare(d: &mut Declaration, side: JointSide) -> Self {
        let (s, name) = match side {
            JointSide::Flexor => ("f", "flexor"),
            JointSide::Extensor => ("e", "extensor"),
        };
        let m = MuscleTendonParameters::table_2(side);
        // The sign each parameter must have (plant::muscle_tendon validates the same), so that
        // fmi2SetReal refuses a bad one by name.
        let sign = |symbol: &str| match symbol {
            "c" => Sign::Negative,
            "F_PE_max" | "s_T" | "l_fixed" => Sign::NonNegative,
            _ => Sign::Positive,
        };
        let mut p = |symbol: &str, unit: &str, start: f64, what: &str| -> Real {
            d.real(&format!("{symbol}_{s}"), &format!("{what} of the {name}"))
                .parameter()
                .unit(unit)
                .sign(sign(symbol))
                .start(start)
                .into()
        };
        Self {
            activation_time_constant: p(
                "tau_act",
                "s",
                m.activation.activation_time_constant,
                "Activation time constant tau_act (eq. 4)",
            ),
            deactivation_ratio: p(
                "beta",
                "1",
                m.activation.deactivation_ratio,
                "Activation/deactivation time-constant ratio beta (eq. 4)",
            ),
            force_length_shape: p(
                "c",
                "1",
                m.contractile.force_length_shape,
                "Force-length shape constant c (eq. 5)",
            ),
            optimal_fibre_length: p(
                "l_CE_opt",
                "m",
                m.contractile.optimal_fibre_length,
                "Optimal fibre length l_CE_opt (eq. 5)",
            ),
            max_isometric_force: p(
                "F_max",
                "N",
                m.contractile.max_isometric_force,
                "Maximal isometric force F_max (eq. 3)",
            ),
            passive_max_force_ratio: p(
                "F_PE_max",
                "1",
                m.passive.max_force_ratio,
                "Ratio F_PE_max of the maximal passive to the maximal active force (eq. 3)",
            ),
            passive_strain_at_unit_force: p(
                "eps0_PE",
                "1",
                m.passive.strain_at_unit_force,
                "Fibre strain at which the passive force reaches F_PE_max (Thelen 2003)",
            ),
            passive_shape_factor: p(
                "k_PE",
                "1",
                m.passive.shape_factor,
                "Exponential shape factor of the passive force (Thelen 2003)",
            ),
            tendon_slack_length: p(
                "l_T_slack",
                "m",
                m.tendon.slack_length,
                "Tendon slack length l_T_slack (eq. 8)",
            ),
            tendon_stiffness: p(
                "k_T",
                "N/m",
                m.tendon.stiffness,
                "Tendon stiffness k_T = F_max / (0.04 l_T_slack) (eq. 8)",
            ),
            tendon_damping: p(
                "s_T",
                "N.s/m",
                m.tendon.damping,
                "Tendon damping s_T (eq. 8)",
            ),
            tendon_inertia: p(
                "z_T",
                "kg",
                m.tendon.inertia,
                "Tendon mass-like constant z_T (eq. 8)",
            ),
            origin_distance: p(
                "d_prox",
                "m",
                m.path.origin_distance,
                "Distance d_prox of the via point on the upper arm from the joint",
            ),
            insertion_distance: p(
                "d_dist",
                "m",
                m.path.insertion_distance,
                "Distance d_dist of the insertion on the forearm from the joint",
            ),
            fixed_path_length: p(
                "l_fixed",
                "m",
                m.path.fixed_length,
                "Constant path length from the true origin to the via point (gap choice)",
            ),
        }
    }

    fn read(&self, v: &Values, side: JointSide) -> MuscleTendonParameters {
        let mut m = MuscleTendonParameters::table_2(side);
        m.activation.activation_time_constant = v[self.activation_time_constant];
        m.activation.deactivation_ratio = v[self.deactivation_ratio];
        m.contractile.force_length_shape = v[self.force_length_shape];
        m.contractile.optimal_fibre_length = v[self.optimal_fibre_length];
        m.contractile.max_isometric_force = v[self.max_isometric_force];
        m.passive.max_force_ratio = v[self.passive_max_force_ratio];
        m.passive.strain_at_unit_force = v[self.passive_strain_at_unit_force];
        m.passive.shape_factor = v[self.passive_shape_factor];
        m.tendon.slack_length = v[self.tendon_slack_length];
        m.tendon.stiffness = v[self.tendon_stiffness];
        m.tendon.damping = v[self.tendon_damping];
        m.tendon.inertia = v[self.tendon_inertia];
        m.path.origin_distance = v[self.origin_distance];
        m.path.insertion_distance = v[self.insertion_distance];
        m.path.fixed_length = v[self.fixed_path_length];
        m
    }
}

struct JointParameters {
    segment_mass: Real,
    centre_of_mass_distance: Real,
    inertia: Real,
    gravity: Real,
    lower_limit: Real,
    upper_limit: Real,
    limit_stiffness: Real,
    limit_damping: Real,
    limit_width: Real,
}

pub struct ElbowPlant {
    flexor_excitation: Real,
    extensor_excitation: Real,
    flexor: MuscleParameters,
    extensor: MuscleParameters,
    joint: JointParameters,
    initial_angle: Real,
    relative_tolerance: Real,
    absolute_tolerance: Real,
    history_policy: Integer,
    integrator: Integer,
    /// x = [q_f, q_e, alpha, omega, l_T_f, l_T_e, v_T_f, v_T_e], in this order.
    states: [Real; 8],
    flexor_force: Real,
    extensor_force: Real,
    joint_torque: Real,
    flexor_contraction_velocity: Real,
    extensor_contraction_velocity: Real,
    flexor_moment_arm: Real,
    extensor_moment_arm: Real,
    gravity_torque: Real,
    limit_torque: Real,
    simulation: Option<ElbowSimulation>,
}

fn integrator(code: i32) -> Integrator {
    match code {
        0 => Integrator::Bdf,
        _ => Integrator::Esdirk34,
    }
}

fn policy(code: i32) -> HistoryPolicy {
    match code {
        0 => HistoryPolicy::KeepAcrossCalls,
        1 => HistoryPolicy::RestartOnInputChange,
        _ => HistoryPolicy::RestartEveryCall,
    }
}

impl ElbowPlant {
    fn parameters(&self, v: &Values) -> ElbowParameters {
        let mut p = ElbowParameters {
            flexor: self.flexor.read(v, JointSide::Flexor),
            extensor: self.extensor.read(v, JointSide::Extensor),
            ..ElbowParameters::default()
        };
        let j = &self.joint;
        p.joint.segment_mass = v[j.segment_mass];
        p.joint.centre_of_mass_distance = v[j.centre_of_mass_distance];
        p.joint.inertia_about_centre_of_mass = v[j.inertia];
        p.joint.gravity = v[j.gravity];
        p.joint.limit.lower_angle = v[j.lower_limit];
        p.joint.limit.upper_angle = v[j.upper_limit];
        p.joint.limit.stiffness = v[j.limit_stiffness];
        p.joint.limit.damping = v[j.limit_damping];
        p.joint.limit.transition_width = v[j.limit_width];
        p
    }

    fn new_simulation(
        &self,
        v: &Values,
        x0: Option<[f64; 8]>,
        t0: f64,
    ) -> Result<ElbowSimulation, ModelError> {
        let parameters = self.parameters(v);
        let error = |e: plant::PlantError| ModelError::Error(e.to_string());
        let x0 = match x0 {
            Some(x) => x,
            None => plant::elbow::ElbowPlant::new(parameters.clone())
                .and_then(|p| p.equilibrium_state(v[self.initial_angle]))
                .map_err(error)?,
        };
        let mut s = ElbowSimulation::new(
            parameters,
            x0,
            t0,
            v[self.relative_tolerance],
            v[self.absolute_tolerance],
        )
        .map_err(error)?;
        s.set_history_policy(policy(v[self.history_policy]));
        s.set_integrator(integrator(v[self.integrator]));
        Ok(s)
    }

    fn write_states(&self, v: &mut Values) {
        let Some(s) = &self.simulation else { return };
        for (handle, value) in self.states.iter().zip(s.state()) {
            v[*handle] = value;
        }
    }

    /// The outputs declared on demand.
    fn write_derived(&self, v: &mut Values) {
        let Some(s) = &self.simulation else { return };
        let o = s.outputs();
        v[self.flexor_force] = o.flexor_force;
        v[self.extensor_force] = o.extensor_force;
        v[self.joint_torque] = o.joint_torque;
        v[self.flexor_contraction_velocity] = o.flexor_contraction_velocity;
        v[self.extensor_contraction_velocity] = o.extensor_contraction_velocity;
        v[self.flexor_moment_arm] = o.flexor_moment_arm;
        v[self.extensor_moment_arm] = o.extensor_moment_arm;
        v[self.gravity_torque] = o.gravity_torque;
        v[self.limit_torque] = o.limit_torque;
    }
}

const DOCUMENTATION: &str = "\
The elbow of Fazekas, Szederkenyi and Hangos, 'Linear and nonlinear control of musculoskeletal
systems', section 2.1, with a flexor (subscript f) and an extensor (subscript e).

States x = [q_f, q_e, alpha, omega, l_T_f, l_T_e, v_T_f, v_T_e], inputs u_f, u_e in [0, 1].

  d omega/dt = (M + m l_com cos(alpha - pi/2) g + M_limit) / (Theta + m l_com^2)        (1)
  M = F_f d_f - F_e d_e                                                               (2)
  F = F_max (FL(l_CE) FV(v_CE) q + F_PE_max F_PE(l_CE))                               (3)
  dq/dt = -(1/tau_act) (beta + (1 - beta) u) q + u / tau_act                          (4)
  FL(l_CE) = c (l_CE/l_CE_opt)^2 - 2 c (l_CE/l_CE_opt) + c + 1                        (5)
  FV(v_CE) = -(3/2) arctan((9/5) v_CE - 9/25) / pi + 167/200   (v_CE > 0 shortening)  (6)
  dl_T/dt = v_T                                                                      (7)
  dv_T/dt = -(k_T (l_T - l_T_slack) + s_T v_T - F) / z_T                              (8)
  l_CE = l_MT(alpha) - l_T,  v_CE = -(dl_MT/dalpha omega - v_T)

Sign conventions: alpha = 0 is full extension (forearm in line with the upper arm), flexion
increases alpha: flexor excitation raises alpha, extensor excitation lowers it. Gravity
(g = -9.81 m/s^2, Table 2) pulls towards alpha = 0. M is positive in the flexing direction.

Choices where the paper is silent (details and sources in the plant crate's docs):
- tendon stiffness: 4 % strain at F_max, k_T = F_max / (0.04 l_T_slack) = 2.5e5 N/m;
- passive force: the exponential curve of Thelen (2003), J Biomech Eng 125:70-77, scaled by
  F_PE_max, smoothed below slack;
- geometry: the cosine theorem between a via point d_prox from the joint on the upper arm and the
  insertion d_dist from it on the forearm, plus a constant length l_fixed from the true origin to
  the via point, chosen so that the fibre is optimal with a slack tendon at alpha = pi/2; moment
  arm d = d_prox d_dist sin(theta) / l_line;
- range 0 <= alpha < pi: a smooth stiff limit torque M_limit (stiffness K_limit, damping
  D_limit, engagement width w_limit beyond alpha_min and alpha_max), no events.

Integration: within each doStep the activations follow the exact solution of (4) with u held;
a diffsol implicit method (dense LU, exact Jacobian-vector products) integrates the six
mechanical states from t to t+h with tolerances rtol and atol (atol for alpha, omega and l_T;
10 atol for the stiff tendon velocities v_T). integrator: 1 (default) ESDIRK34, a one-step,
L-stable, stiffly accurate SDIRK method of order 3, restarted at each doStep from (t, x, f(x, u),
h); 0 diffsol's variable-order BDF. At the defaults rtol = 1e-5, atol = 3e-7 ESDIRK34 tracks an
rtol 1e-11 reference within 2.8e-6 rad under excitations that change every 1 ms step, as BDF
does at rtol = 1e-6, atol = 1e-8 (use those with integrator 0: BDF at the ESDIRK34 defaults is
far less accurate, because its history straddles the kink each input change puts in the
activations' slope); ESDIRK34 needs about 40 % of BDF's work for it (plant/src/simulation.rs).
history_policy (BDF only): 0 (default) keeps the BDF history across communication points, 1
restarts it at order 1 when an input changes, 2 restarts every step.
fmi2SetFMUstate restarts the integrator from the saved state and step size, so restoring a state
twice gives bit-identical results; with ESDIRK34, with BDF policy 2, or with BDF policy 1 when
the inputs change at the saved time, also bit-identical to the run that was never rolled back.

Every parameter declares the range the plant accepts (lengths, masses, stiffnesses and time
constants > 0, dampings >= 0, c < 0, angles in [0, pi)); values outside it, and inputs outside
[0, 1] (or NaN), are refused by fmi2SetReal with fmi2Error naming them: nothing is written,
the values stay readable, and the instance enters the error phase (fmi2SetFMUstate or fmi2Reset
go on from there). A failed BDF step returns fmi2Discard with the solver's message.";

impl Model for ElbowPlant {
    type Snapshot = Option<ElbowSnapshot>;

    fn info() -> ModelInfo {
        ModelInfo {
            model_identifier: "ElbowPlant".into(),
            description: "1-DOF elbow with a flexor and an extensor Hill muscle and second-order tendons (8 states), diffsol ESDIRK34 or BDF".into(),
            documentation: DOCUMENTATION.into(),
            default_experiment: DefaultExperiment {
                start_time: 0.0,
                stop_time: 2.0,
                step_size: 1e-3,
                tolerance: Some(1e-6),
            },
        }
    }

    fn declare(d: &mut Declaration) -> Self {
        let excitation = |d: &mut Declaration, name: &str, what: &str| -> Real {
            d.real(name, what)
                .input()
                .unit("1")
                .range(0.0, 1.0)
                .start(0.0)
                .into()
        };
        let flexor_excitation = excitation(d, "u_f", "Excitation of the flexor");
        let extensor_excitation = excitation(d, "u_e", "Excitation of the extensor");
        let flexor = MuscleParameters::declare(d, JointSide::Flexor);
        let extensor = MuscleParameters::declare(d, JointSide::Extensor);
        let j = ElbowParameters::default().joint;
        // As plant::single_joint validates: m, K_limit, w_limit > 0; l_com, Theta, D_limit >= 0;
        // the stops inside [0, pi) (that alpha_min < alpha_max is checked at initialization).
        let mut p = |name: &str, unit: &str, start: f64, what: &str| -> Real {
            let b = d.real(name, what).parameter().unit(unit);
            let b = match name {
                "m" | "K_limit" | "w_limit" => b.positive(),
                "l_com" | "Theta" | "D_limit" => b.min(0.0),
                "alpha_min" => b.min(0.0).below(std::f64::consts::PI),
                "alpha_max" => b.positive().below(std::f64::consts::PI),
                _ => b,
            };
            b.start(start).into()
        };
        let joint = JointParameters {
            segment_mass: p("m", "kg", j.segment_mass, "Mass m of the forearm (eq. 1)"),
            centre_of_mass_distance: p(
                "l_com",
                "m",
                j.centre_of_mass_distance,
                "Distance l_com of the forearm's centre of mass from the joint (eq. 1)",
            ),
            inertia: p(
                "Theta",
                "kg.m2",
                j.inertia_about_centre_of_mass,
                "Moment of inertia Theta about the centre of mass (eq. 1)",
            ),
            gravity: p(
                "g",
                "m/s2",
                j.gravity,
                "Signed gravitational acceleration g of eq. (1); negative pulls towards alpha = 0",
            ),
            lower_limit: p(
                "alpha_min",
                "rad",
                j.limit.lower_angle,
                "Angle below which the extension stop engages",
            ),
            upper_limit: p(
                "alpha_max",
                "rad",
                j.limit.upper_angle,
                "Angle above which the flexion stop engages",
            ),
            limit_stiffness: p(
                "K_limit",
                "N.m/rad",
                j.limit.stiffness,
                "Stiffness of the range stops",
            ),
            limit_damping: p(
                "D_limit",
                "N.m.s/rad",
                j.limit.damping,
                "Damping of the range stops",
            ),
            limit_width: p(
                "w_limit",
                "rad",
                j.limit.transition_width,
                "Width over which a range stop engages",
            ),
        };
        let initial_angle: Real = d
            .real("alpha_start", "Joint angle at the start; the muscles start relaxed with tendons in static equilibrium")
            .parameter()
            .unit("rad")
            .min(0.0)
            .below(std::f64::consts::PI)
            .start(std::f64::consts::FRAC_PI_2)
            .into();
        let relative_tolerance: Real = d
            .real("rtol", "Relative tolerance of the integrator")
            .parameter()
            .unit("1")
            .range(1e-12, 0.1)
            .start(1e-5)
            .into();
        let absolute_tolerance: Real = d
            .real(
                "atol",
                "Absolute tolerance of the integrator (alpha, omega, l_T; 10 atol for v_T)",
            )
            .parameter()
            .unit("1")
            .range(1e-14, 0.1)
            .start(3e-7)
            .into();
        let history_policy: Integer = d
            .integer("history_policy", "BDF history at communication points (integrator 0): 0 keep, 1 restart when an input changes, 2 restart every step")
            .parameter()
            .range(0.0, 2.0)
            .start(0)
            .into();
        let integrator: Integer = d
            .integer(
                "integrator",
                "Implicit method: 1 ESDIRK34 (one-step; defaults rtol 1e-5, atol 3e-7), 0 BDF (variable order; use rtol 1e-6, atol 1e-8 for the same accuracy)",
            )
            .parameter()
            .range(0.0, 1.0)
            .start(1)
            .into();
        let initial = [initial_angle.index];
        let mut out = |name: &str, unit: &str, what: &str| -> Real {
            d.real(name, what)
                .output()
                .unit(unit)
                .initial_dependencies(&initial)
                .into()
        };
        let states = [
            out("q_f", "1", "Activation of the flexor"),
            out("q_e", "1", "Activation of the extensor"),
            out("alpha", "rad", "Joint angle (0 = full extension)"),
            out("omega", "rad/s", "Joint angular velocity"),
            out("l_T_f", "m", "Tendon length of the flexor"),
            out("l_T_e", "m", "Tendon length of the extensor"),
            out("v_T_f", "m/s", "Tendon elongation velocity of the flexor"),
            out("v_T_e", "m/s", "Tendon elongation velocity of the extensor"),
        ];
        // Forces, torques, velocities and moment arms cost a muscle evaluation: computed only
        // when read (a controller that feeds back the states never reads them).
        let mut derived = |name: &str, unit: &str, what: &str| -> Real {
            d.real(name, what)
                .output()
                .unit(unit)
                .initial_dependencies(&initial)
                .on_demand()
                .into()
        };
        Self {
            flexor_excitation,
            extensor_excitation,
            flexor,
            extensor,
            joint,
            initial_angle,
            relative_tolerance,
            absolute_tolerance,
            history_policy,
            integrator,
            states,
            flexor_force: derived("F_f", "N", "Force of the flexor (eq. 3)"),
            extensor_force: derived("F_e", "N", "Force of the extensor (eq. 3)"),
            joint_torque: derived("M", "N.m", "Muscle torque M = F_f d_f - F_e d_e (eq. 2)"),
            flexor_contraction_velocity: derived(
                "v_CE_f",
                "m/s",
                "Contraction velocity of the flexor (shortening positive)",
            ),
            extensor_contraction_velocity: derived(
                "v_CE_e",
                "m/s",
                "Contraction velocity of the extensor (shortening positive)",
            ),
            flexor_moment_arm: derived("d_f", "m", "Moment arm of the flexor"),
            extensor_moment_arm: derived("d_e", "m", "Moment arm of the extensor"),
            gravity_torque: derived(
                "M_g",
                "N.m",
                "Gravity torque m l_com cos(alpha - pi/2) g (eq. 1)",
            ),
            limit_torque: derived("M_limit", "N.m", "Torque of the smooth range stops"),
            simulation: None,
        }
    }

    fn initialize(&mut self, v: &mut Values, context: &Context) -> Result<(), ModelError> {
        self.simulation = Some(self.new_simulation(v, None, context.start_time)?);
        self.write_states(v);
        self.write_derived(v);
        Ok(())
    }

    fn do_step(&mut self, v: &mut Values, t: f64, h: f64, _: &Context) -> Result<(), ModelError> {
        let u = [v[self.flexor_excitation], v[self.extensor_excitation]];
        let simulation = self
            .simulation
            .as_mut()
            .ok_or_else(|| ModelError::Error("the plant was not initialized".into()))?;
        if let Err(e) = simulation.advance_to(t + h, u) {
            // The simulation stays at its last good state; the master can roll back with
            // fmi2SetFMUstate and retry.
            return Err(ModelError::Discard(e.to_string()));
        }
        self.write_states(v);
        Ok(())
    }

    fn compute_on_demand(&mut self, v: &mut Values) -> Result<(), ModelError> {
        self.write_derived(v);
        Ok(())
    }

    fn snapshot(&self) -> Option<ElbowSnapshot> {
        self.simulation.as_ref().map(ElbowSimulation::snapshot)
    }

    fn restore(&mut self, v: &Values, snapshot: &Option<ElbowSnapshot>) -> Result<(), ModelError> {
        self.simulation = match snapshot {
            None => None,
            Some(s) => {
                let mut simulation = self.new_simulation(v, Some(s.state), s.time)?;
                simulation
                    .restore(s)
                    .map_err(|e| ModelError::Error(e.to_string()))?;
                Some(simulation)
            }
        };
        Ok(())
    }
}

fmu::export_fmu!(ElbowPlant);
