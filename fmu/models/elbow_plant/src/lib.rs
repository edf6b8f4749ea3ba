//! `ElbowPlant.fmu`: the 1-DOF elbow with a flexor and an extensor Hill muscle of section 2.1 of
//! Fazekas, Szederkényi and Hangos (eqs. (1)-(8), Table 2), integrated inside each doStep with
//! diffsol's ESDIRK34 (the default) or BDF (`integrator` = 0). The physics and the choices for
//! the paper's gaps are in [`plant::elbow`].

use elbow_declaration::{ElbowParameterHandles, Owner};
use fmu::{
    Context, Declaration, DefaultExperiment, Handle, Integer, Model, ModelError, ModelInfo, Real,
    Values,
};
use plant::elbow::{ElbowParameters, ElbowSimulation, ElbowSnapshot};
use plant::simulation::{HistoryPolicy, Integrator};

pub struct ElbowPlantFmu {
    flexor_excitation: Real,
    extensor_excitation: Real,
    /// The Table 2 parameters of both muscles and the joint, with the range stops.
    elbow: ElbowParameterHandles,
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

impl ElbowPlantFmu {
    fn parameters(&self, v: &Values) -> ElbowParameters {
        self.elbow.read(v)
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

impl Model for ElbowPlantFmu {
    type Snapshot = Option<ElbowSnapshot>;

    fn info() -> ModelInfo {
        ModelInfo::new(
            "ElbowPlant",
            "1-DOF elbow with a flexor and an extensor Hill muscle and second-order tendons (8 states), diffsol ESDIRK34 or BDF",
            DOCUMENTATION,
            DefaultExperiment::until(2.0, 1e-3).with_tolerance(1e-6),
        )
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
        let elbow = ElbowParameterHandles::declare(d, Owner::Plant);
        let initial_angle: Real = d
            .real("alpha_start", "Joint angle at the start; the muscles start relaxed with tendons in static equilibrium")
            .parameter()
            .unit("rad")
            .min(0.0)
            .below(std::f64::consts::PI)
            .start(std::f64::consts::FRAC_PI_2)
            .into();
        let (relative_tolerance, absolute_tolerance) =
            d.integrator_tolerances(1e-5, 3e-7, "alpha, omega, l_T; 10 atol for v_T");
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
        let initial = [initial_angle.id()];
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
            elbow,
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
        // The integrator may carry the state out of the model's domain (the joint past
        // [0, π) where weak stops let it): fmi2SetFMUstate would refuse such a state, so the
        // step is an error, after which a saved state or fmi2Reset continues.
        let in_domain = simulation.plant().check_state(&simulation.state());
        self.write_states(v);
        in_domain.map_err(|e| ModelError::Error(format!("the step left the model's domain: {e}")))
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

fmu::export_fmu!(ElbowPlantFmu);
