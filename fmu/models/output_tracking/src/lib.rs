//! `OutputTracking.fmu`: asymptotic output tracking of the elbow angle (section 2.2.2 of the
//! elbow paper, law (16), relative degree 3). See [`controllers::output_tracking`].

use controllers::output_tracking::{
    OutputTrackingController, ReferenceDerivatives, TrackingDiscretization, TrackingGains,
};
use fmu::{
    Boolean, Context, Declaration, DefaultExperiment, Handle, Model, ModelError, ModelInfo, Real,
    Values, VariableId,
};
use plant::elbow::ElbowPlant;

use elbow_declaration::{
    controller_output, excitation_outputs, ElbowParameterHandles, MeasuredState, Owner, START_ANGLE,
};

pub struct OutputTracking {
    /// y_R, y_R', y_R'', y_R'''.
    reference: [Real; 4],
    measured: MeasuredState,
    model: ElbowParameterHandles,
    gains: [Real; 3],
    sample_and_hold: Boolean,
    flexor_excitation: Real,
    extensor_excitation: Real,
    jerk_demand: Real,
    plant: Option<ElbowPlant>,
    /// The controller for the last step size (the sample-and-hold gains depend on it).
    controller: Option<OutputTrackingController>,
}

const DOCUMENTATION: &str = "\
Asymptotic output tracking of Fazekas, Szederkenyi and Hangos, 'Linear and nonlinear control of
musculoskeletal systems', sections 2.2.2 and 2.3, for the elbow of ElbowPlant.fmu, with
output y = h(x) = alpha and relative degree r = 3 for each SISO part.

Inputs: the reference alpha_ref = y_R with its derivatives alpha_ref_d1..alpha_ref_d3 (from
ReferenceSignal.fmu; leave them 0 for a constant reference) and the measured plant state
x = [q_f, q_e, alpha, omega, l_T_f, l_T_e, v_T_f, v_T_e] (ElbowPlant's outputs, same names).
Outputs: the excitations u_f, u_e in [0, 1], computed in each doStep from the inputs at the
step start and meant to be held over the same step (Gauss-Seidel: plant outputs -> controller
-> plant; a Jacobi master applies them one step later).

Lie derivatives of the input-affine plant dx/dt = f(x) + g(x) u (exact: the omega row of the
plant's analytic Jacobian-vector product, no finite differences):
  L_f h = omega, L_f^2 h = f_omega(x), L_f^3 h = grad f_omega . f(x),
  L_g h = L_g L_f h = 0, b = L_g L_f^2 h = grad f_omega . g(x) (b_f > 0, b_e < 0).
Law (16) for r = 3, e = alpha - alpha_ref:
  v = y_R''' - L_f^3 h - c2 (L_f^2 h - y_R'') - c1 (omega - y_R') - c0 e,   u = v / b,
giving e''' + c2 e'' + c1 e' + c0 e = 0 (17); defaults c0 = 5e5, c1 = 1e5, c2 = 5e3.
Switching: v >= 0 drives the flexor part (u_f = v / b_f, u_e = 0), v < 0 the extensor part
(u_e = v / b_e, u_f = 0); excitations are clipped to [0, 1].

Sampling: held over a step h, (16) diverges once c2 h > 2 (h > 0.4 ms with the defaults). With
sample_and_hold = true (default) the feedback on (e, e', e'') is the sample-and-hold equivalent
of (17) for the doStep's h: the held jerk places the sampled triple integrator's poles at
exp(s_i h), s_i the roots of s^3 + c2 s^2 + c1 s + c0; it tends to (c0, c1, c2) as h -> 0.
sample_and_hold = false applies (c0, c1, c2) unchanged (the continuous law).
At initialization u is computed from the inputs if they form an admissible state, else it is
0 (inputs not yet propagated); doStep refuses an inadmissible state with fmi2Error.
fmi2SetReal refuses, naming it, a measured state outside the plant's admissible range
(activations q_f, q_e in [0, 1], 0 <= alpha < pi, tendon lengths l_T_f, l_T_e > 0), a
reference alpha_ref outside [0, pi) and internal-model parameters of the wrong sign.
The internal model's parameters (Table 2 names, as in ElbowPlant) should match the plant's.";

fn error(e: impl std::fmt::Display) -> ModelError {
    ModelError::Error(e.to_string())
}

impl OutputTracking {
    fn tracking_gains(&self, v: &Values) -> TrackingGains {
        TrackingGains {
            c0: v[self.gains[0]],
            c1: v[self.gains[1]],
            c2: v[self.gains[2]],
        }
    }

    /// Builds the controller for this step, or keeps the one built for an equal step.
    fn controller_for(
        &mut self,
        v: &Values,
        h: f64,
    ) -> Result<&OutputTrackingController, ModelError> {
        let discretization = if v[self.sample_and_hold] {
            TrackingDiscretization::SampleAndHold {
                interval: sampling_interval(h),
            }
        } else {
            TrackingDiscretization::Continuous
        };
        let stale = self
            .controller
            .as_ref()
            .is_none_or(|c| c.discretization() != discretization);
        if stale {
            let plant = self
                .plant
                .clone()
                .ok_or_else(|| ModelError::Error("doStep before initialization".into()))?;
            self.controller = Some(
                OutputTrackingController::new(plant, self.tracking_gains(v), discretization)
                    .map_err(error)?,
            );
        }
        Ok(self.controller.as_ref().expect("set above"))
    }

    fn compute(&mut self, v: &mut Values, h: f64) -> Result<(), ModelError> {
        let x = self.measured.read(v);
        let reference = ReferenceDerivatives {
            value: v[self.reference[0]],
            first: v[self.reference[1]],
            second: v[self.reference[2]],
            third: v[self.reference[3]],
        };
        let command = self
            .controller_for(v, h)?
            .command(&x, &reference)
            .map_err(error)?;
        v[self.flexor_excitation] = command.excitations[0];
        v[self.extensor_excitation] = command.excitations[1];
        v[self.jerk_demand] = command.jerk_demand;
        Ok(())
    }
}

impl Model for OutputTracking {
    /// The controller is static (no internal state).
    type Snapshot = ();

    fn info() -> ModelInfo {
        ModelInfo::new(
            "OutputTracking",
            "Elbow asymptotic output tracking: input-output linearisation, relative degree 3, law (16)",
            DOCUMENTATION,
            DefaultExperiment::until(1.0, 1e-3),
        )
    }

    fn declare(d: &mut Declaration) -> Self {
        let start_state = elbow_declaration::start_state();
        let spec = [
            ("alpha_ref", "rad", "Reference joint angle y_R", START_ANGLE),
            (
                "alpha_ref_d1",
                "rad/s",
                "First time derivative of the reference",
                0.0,
            ),
            (
                "alpha_ref_d2",
                "rad/s2",
                "Second time derivative of the reference",
                0.0,
            ),
            (
                "alpha_ref_d3",
                "rad/s3",
                "Third time derivative of the reference",
                0.0,
            ),
        ];
        // The reference angle lies in the joint's range [0, pi); its derivatives are free.
        let reference: [Real; 4] = std::array::from_fn(|i| {
            let (name, unit, what, start) = spec[i];
            let b = d.real(name, what).input().unit(unit);
            let b = if i == 0 {
                b.min(0.0).below(std::f64::consts::PI)
            } else {
                b
            };
            b.start(start).into()
        });
        let measured = MeasuredState::declare(d, start_state);
        let defaults = TrackingGains::default();
        let gain_spec = [
            ("c0", "1/s3", "Gain c0 on e in (16)", defaults.c0),
            ("c1", "1/s2", "Gain c1 on e' in (16)", defaults.c1),
            ("c2", "1/s", "Gain c2 on e'' in (16)", defaults.c2),
        ];
        let gains: [Real; 3] = std::array::from_fn(|i| {
            let (name, unit, what, start) = gain_spec[i];
            d.real(name, what)
                .parameter()
                .unit(unit)
                .min(0.0)
                .start(start)
                .into()
        });
        let sample_and_hold: Boolean = d
            .boolean(
                "sample_and_hold",
                "Use the sample-and-hold equivalent of (17) for the step size (false: (16) unchanged)",
            )
            .parameter()
            .start(true)
            .into();
        let model = ElbowParameterHandles::declare(d, Owner::InternalModel);
        let inputs: Vec<VariableId> = (reference.iter().map(Handle::id))
            .chain(measured.ids())
            .collect();
        let [flexor_excitation, extensor_excitation] = excitation_outputs(d, &inputs);
        let jerk_demand = controller_output(
            d,
            &inputs,
            "v",
            "rad/s3",
            "Jerk v the muscles must add (numerator of (16))",
        );
        Self {
            reference,
            measured,
            model,
            gains,
            sample_and_hold,
            flexor_excitation,
            extensor_excitation,
            jerk_demand,
            plant: None,
            controller: None,
        }
    }

    fn initialize(&mut self, v: &mut Values, _: &Context) -> Result<(), ModelError> {
        let plant = ElbowPlant::new(self.model.read(v)).map_err(error)?;
        // Bad gains fail initialization, naming the gain.
        OutputTrackingController::new(
            plant.clone(),
            self.tracking_gains(v),
            TrackingDiscretization::Continuous,
        )
        .map_err(error)?;
        self.plant = Some(plant);
        self.controller = None;
        // The initial outputs use the default experiment's step for the sample-and-hold gains.
        // A master may call this while the plant's outputs are not yet propagated (zeros): the
        // initial outputs are then zero, and doStep refuses an inadmissible state.
        if self
            .compute(v, Self::info().default_experiment.step_size)
            .is_err()
        {
            v[self.flexor_excitation] = 0.0;
            v[self.extensor_excitation] = 0.0;
            v[self.jerk_demand] = 0.0;
        }
        Ok(())
    }

    fn do_step(&mut self, v: &mut Values, _t: f64, h: f64, _: &Context) -> Result<(), ModelError> {
        self.compute(v, h)
    }

    fn snapshot(&self) {}

    fn restore(&mut self, v: &Values, _: &()) -> Result<(), ModelError> {
        self.plant = Some(ElbowPlant::new(self.model.read(v)).map_err(error)?);
        self.controller = None;
        Ok(())
    }
}

/// The step the sampled-data gains are computed for: h rounded to 12 significant digits. A
/// master's steps t_(k+1) - t_k differ from its nominal step in their last bits; rounded, they
/// share one set of gains (rebuilding them costs a Schur decomposition), and the gains still
/// depend on the step alone, so a restored FMU state continues bit-identically.
fn sampling_interval(h: f64) -> f64 {
    if !(h.is_finite() && h > 0.0) {
        return h;
    }
    let scale = 10f64.powi(11 - h.log10().floor() as i32);
    (h * scale).round() / scale
}

fmu::export_fmu!(OutputTracking);

#[cfg(test)]
mod tests {
    use super::sampling_interval;

    #[test]
    fn steps_that_differ_in_their_last_bits_share_their_gains() {
        let h = 1e-3;
        let grid_step = (9.0 * h) - (8.0 * h);
        assert_ne!(grid_step, h);
        assert_eq!(sampling_interval(grid_step), h);
        assert_eq!(sampling_interval(h), h);
        assert_eq!(sampling_interval(2.5e-3), 2.5e-3);
        assert_ne!(sampling_interval(1.0001e-3), h);
    }
}
