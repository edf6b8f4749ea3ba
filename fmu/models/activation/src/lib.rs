//! `Activation.fmu`: the first-order activation dynamics of one muscle (eq. (4) of the elbow
//! paper), stepped by its exact solution. See [`plant::activation`].

use fmu::{Context, Declaration, DefaultExperiment, Model, ModelError, ModelInfo, Real, Values};
use plant::activation::ActivationDynamics;

pub struct Activation {
    excitation: Real,
    activation: Real,
    activation_time_constant: Real,
    deactivation_ratio: Real,
    initial_activation: Real,
}

impl Activation {
    fn dynamics(&self, v: &Values) -> ActivationDynamics {
        ActivationDynamics {
            activation_time_constant: v[self.activation_time_constant],
            deactivation_ratio: v[self.deactivation_ratio],
        }
    }
}

impl Model for Activation {
    type Snapshot = ();

    fn info() -> ModelInfo {
        ModelInfo::new(
            "Activation",
            "First-order muscle activation dynamics (Fazekas et al., eq. 4)",
            "dq/dt = -(1/tau_act) (beta + (1 - beta) u) q + u / tau_act\n\n\
                q: activation [1], u: excitation in [0, 1] held over each step,\n\
                tau_act: activation time constant (fully excited muscle),\n\
                tau_act / beta: deactivation time constant (u = 0).\n\n\
                With u held the equation is linear, and each doStep applies its exact solution\n\
                q(t+h) = q_inf + (q(t) - q_inf) exp(-k h), k = (beta + (1 - beta) u) / tau_act,\n\
                q_inf = u / (beta + (1 - beta) u); the result does not depend on the step size.\n\
                Source: C. Fazekas, G. Szederkenyi, K.M. Hangos, Linear and nonlinear control of\n\
                musculoskeletal systems, eq. (4), after Zajac (1989); defaults from its Table 2.",
            DefaultExperiment::until(0.2, 1e-3),
        )
    }

    fn declare(d: &mut Declaration) -> Self {
        let defaults = ActivationDynamics::default();
        let excitation: Real = d
            .real("u", "Neural excitation of the muscle")
            .input()
            .unit("1")
            .range(0.0, 1.0)
            .start(0.0)
            .into();
        let activation_time_constant: Real = d
            .real(
                "tau_act",
                "Activation time constant of a fully excited muscle",
            )
            .parameter()
            .unit("s")
            .min(1e-6)
            .start(defaults.activation_time_constant)
            .into();
        let deactivation_ratio: Real = d
            .real(
                "beta",
                "tau_act / tau_deact: ratio of activation to deactivation time constants",
            )
            .parameter()
            .unit("1")
            .range(1e-6, 1.0)
            .start(defaults.deactivation_ratio)
            .into();
        let initial_activation: Real = d
            .real("q_start", "Activation at the start time")
            .parameter()
            .unit("1")
            .range(0.0, 1.0)
            .start(0.0)
            .into();
        let activation: Real = d
            .real("q", "Muscle activation")
            .output()
            .unit("1")
            .initial_dependencies(&[fmu::Handle::id(&initial_activation)])
            .into();
        Self {
            excitation,
            activation,
            activation_time_constant,
            deactivation_ratio,
            initial_activation,
        }
    }

    fn initialize(&mut self, v: &mut Values, _: &Context) -> Result<(), ModelError> {
        v[self.activation] = v[self.initial_activation];
        Ok(())
    }

    fn do_step(&mut self, v: &mut Values, _t: f64, h: f64, _: &Context) -> Result<(), ModelError> {
        v[self.activation] = self
            .dynamics(v)
            .exact_step(v[self.activation], v[self.excitation], h);
        Ok(())
    }

    fn snapshot(&self) {}

    fn restore(&mut self, _: &Values, _: &()) -> Result<(), ModelError> {
        Ok(())
    }
}

fmu::export_fmu!(Activation);

#[cfg(test)]
mod tests {
    use super::Activation;
    use fmu::harness::Harness;

    #[test]
    fn the_fmu_steps_the_exact_solution_and_refuses_an_excitation_above_one() {
        let mut fmu = Harness::<Activation>::new().unwrap();
        fmu.set("tau_act", 0.02).unwrap();
        fmu.initialize(0.0).unwrap();
        fmu.set("u", 1.0).unwrap();
        for _ in 0..10 {
            fmu.step(1e-3).unwrap();
        }
        // q' = (u - q) / tau_act for u = 1 from q = 0 (beta does not enter when u = 1).
        let expected = 1.0 - (-0.01f64 / 0.02).exp();
        assert!((fmu.get("q").unwrap() - expected).abs() < 1e-12);
        let refused = fmu.set("u", 1.5).unwrap_err();
        assert!(refused.message.contains("'u'"), "{}", refused.message);
    }
}
