//! `PolePlacementServo.fmu`: the pole-placement servo of section 2.2.1 of the elbow paper for
//! the elbow of ElbowPlant.fmu. See [`controllers::servo`] for the design and the switching rule.

use controllers::pole_placement::PoleRule;
use controllers::servo::PolePlacementServo as Servo;
use fmu::{
    Context, Declaration, DefaultExperiment, Handle, Model, ModelError, ModelInfo, Real, Values,
    VariableId,
};
use plant::elbow::ElbowPlant;

use elbow_declaration::{
    controller_output, excitation_outputs, ElbowParameterHandles, MeasuredState, Owner, START_ANGLE,
};

pub struct PolePlacementServoFmu {
    reference: Real,
    measured: MeasuredState,
    model: ElbowParameterHandles,
    unstable_pole: Real,
    slowest_pole: Real,
    flexor_excitation: Real,
    extensor_excitation: Real,
    integral_output: Real,
    servo: Option<Servo>,
}

const DOCUMENTATION: &str = "\
Pole-placement servo of Fazekas, Szederkenyi and Hangos, 'Linear and nonlinear control of
musculoskeletal systems', sections 2.2.1 and 2.3, for the elbow of ElbowPlant.fmu.

Inputs: the reference angle alpha_ref and the measured plant state
x = [q_f, q_e, alpha, omega, l_T_f, l_T_e, v_T_f, v_T_e] (ElbowPlant's outputs, same names).
Outputs: the excitations u_f, u_e in [0, 1], computed in each doStep from the inputs at the
step start and meant to be held over the same step (connect plant outputs -> servo -> plant
in a Gauss-Seidel order; with a Jacobi master the plant sees them one step later).

Design at the reference angle alpha_R (recomputed whenever alpha_ref changes):
  operating point x_0, u_0: motionless, tendons static, the holding muscle's activation
    chosen so that d omega/dt = 0 (gravity and passive torques balanced);
  A = exact Jacobian of the plant at (x_0, u_0), C = e_alpha;
  SISO parts in the net excitation mu (mu >= 0: u_f = mu; mu < 0: u_e = -mu):
    b_f = g(x_0)[:, u_f], b_e = -g(x_0)[:, u_e];
  augmented model (11): d/dt [x; z] = [A 0; -C 0] [x; z] + [b; 0] mu + [0; 1] y_R,
    z = integral of (alpha_ref - alpha);
  state feedback (12): mu = mu_0 - K [x - x_0; z], K by pole placement on the modes that move:
    poles with Re >= 0 (the integrator's among them) -> unstable_pole (paper: about -5 1/s),
    stable complex poles -> their real part (projected onto the real axis),
    and, when slowest_pole < 0, every pole slower than slowest_pole -> slowest_pole;
    stable real poles faster than that stay where they are.
  slowest_pole = 0 applies the paper's rule alone. With this plant that leaves the lightly
  damped mechanical pair (about -0.15 +- 1.0i 1/s at 0.5 rad) projected to -0.15 1/s, a 7 s
  time constant; the default -5 1/s moves it with the unstable poles.

Switching: the holding muscle's part (normally the flexor) is applied if its mu has that
muscle's sign; otherwise the other part's mu if it has the other sign; otherwise both rest.
Excitations are clipped to [0, 1]. At initialization u is computed from the inputs if
they form an admissible state, else it is 0 (inputs not yet propagated); doStep refuses an
inadmissible state or reference with fmi2Error naming the value; fmi2SetReal already refuses,
naming it, a measured state outside the plant's admissible range (activations q_f, q_e in
[0, 1], 0 <= alpha < pi, tendon lengths l_T_f, l_T_e > 0), a reference outside (0, pi) and
internal-model parameters of the wrong sign. z integrates the error held over each step and is frozen
while the command is clipped (anti-windup); on a redesign z is rescaled so that K_z z stays
continuous. The internal model's parameters (Table 2 names, as in ElbowPlant) should match
the plant's.";

fn error(e: impl std::fmt::Display) -> ModelError {
    ModelError::Error(e.to_string())
}

impl PolePlacementServoFmu {
    fn rule(&self, v: &Values) -> PoleRule {
        let floor = v[self.slowest_pole];
        PoleRule {
            unstable_pole: v[self.unstable_pole],
            slowest_pole: if floor < 0.0 { Some(floor) } else { None },
        }
    }

    fn write(&mut self, v: &mut Values, u: [f64; 2]) {
        v[self.flexor_excitation] = u[0];
        v[self.extensor_excitation] = u[1];
        v[self.integral_output] = self.servo.as_ref().map_or(0.0, |s| s.integral());
    }
}

/// What a servo carries from one step to the next: z and the reference angle of its current
/// design (`None` before the first command). The design itself is recomputed on restore (it is a
/// function of the parameters and the angle), so that the next redesign rescales z by the same
/// gains as in the run that was never rolled back.
type ServoState = (f64, Option<f64>);

impl Model for PolePlacementServoFmu {
    type Snapshot = ServoState;

    fn info() -> ModelInfo {
        ModelInfo::new(
            "PolePlacementServo",
            "Elbow pole-placement servo: linearised at the reference angle, integral-augmented (11), state feedback (12)",
            DOCUMENTATION,
            DefaultExperiment::until(1.0, 1e-3),
        )
    }

    fn declare(d: &mut Declaration) -> Self {
        let start_state = elbow_declaration::start_state();
        // The servo linearises at the reference: an angle strictly inside (0, pi).
        let reference: Real = d
            .real("alpha_ref", "Reference joint angle y_R")
            .input()
            .unit("rad")
            .positive()
            .below(std::f64::consts::PI)
            .start(START_ANGLE)
            .into();
        let measured = MeasuredState::declare(d, start_state);
        let unstable_pole: Real = d
            .real(
                "unstable_pole",
                "Where open-loop poles with Re >= 0 are placed (paper: about -5)",
            )
            .parameter()
            .unit("1/s")
            .max(-1e-6)
            .start(-5.0)
            .into();
        let slowest_pole: Real = d
            .real(
                "slowest_pole",
                "Poles slower than this are moved to it; 0 = the paper's rule alone",
            )
            .parameter()
            .unit("1/s")
            .max(0.0)
            .start(-5.0)
            .into();
        let model = ElbowParameterHandles::declare(d, Owner::InternalModel);
        let inputs: Vec<VariableId> = std::iter::once(reference.id())
            .chain(measured.ids())
            .collect();
        let [flexor_excitation, extensor_excitation] = excitation_outputs(d, &inputs);
        let integral_output = controller_output(
            d,
            &inputs,
            "z",
            "rad.s",
            "Integral state z of (11), the integral of alpha_ref - alpha",
        );
        Self {
            reference,
            measured,
            model,
            unstable_pole,
            slowest_pole,
            flexor_excitation,
            extensor_excitation,
            integral_output,
            servo: None,
        }
    }

    fn initialize(&mut self, v: &mut Values, _: &Context) -> Result<(), ModelError> {
        let plant = ElbowPlant::new(self.model.read(v)).map_err(error)?;
        let mut servo = Servo::new(plant, self.rule(v)).map_err(error)?;
        // A master may call this while the plant's outputs are not yet propagated (zeros):
        // the initial outputs are then zero, and doStep refuses an inadmissible state.
        let excitations = servo
            .command(&self.measured.read(v), v[self.reference])
            .map_or([0.0, 0.0], |c| c.excitations);
        self.servo = Some(servo);
        self.write(v, excitations);
        Ok(())
    }

    fn do_step(&mut self, v: &mut Values, _t: f64, h: f64, _: &Context) -> Result<(), ModelError> {
        let x = self.measured.read(v);
        let reference = v[self.reference];
        let servo = self
            .servo
            .as_mut()
            .ok_or_else(|| ModelError::Error("doStep before initialization".into()))?;
        let command = servo.step(&x, reference, h).map_err(error)?;
        self.write(v, command.excitations);
        Ok(())
    }

    fn snapshot(&self) -> ServoState {
        (
            self.servo.as_ref().map_or(0.0, |s| s.integral()),
            self.servo
                .as_ref()
                .and_then(|s| s.design())
                .map(|d| d.operating_point.angle),
        )
    }

    fn restore(
        &mut self,
        v: &Values,
        &(integral, design_angle): &ServoState,
    ) -> Result<(), ModelError> {
        let plant = ElbowPlant::new(self.model.read(v)).map_err(error)?;
        let mut servo = Servo::new(plant, self.rule(v)).map_err(error)?;
        if let Some(angle) = design_angle {
            // A first design: no rescaling of z, which is set afterwards.
            servo.update_design(angle).map_err(error)?;
        }
        servo.set_integral(integral);
        self.servo = Some(servo);
        Ok(())
    }
}

fmu::export_fmu!(PolePlacementServoFmu);
