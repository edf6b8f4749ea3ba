//! What the elbow controller FMUs share: the measured plant states as inputs, named like
//! ElbowPlant.fmu's outputs, and the controller's internal plant model as parameters, named like
//! ElbowPlant.fmu's parameters (Table 2). Included by both controller crates (`#[path]`).

use fmu::variable::Sign;
use fmu::{Declaration, Real, Values};
use plant::elbow::ElbowParameters;
use plant::geometry::JointSide;
use plant::muscle_tendon::MuscleTendonParameters;

/// The Table 2 parameters of one muscle of the internal model.
pub struct MuscleModel {
    activation_time_constant: Real,
    deactivation_ratio: Real,
    force_length_shape: Real,
    optimal_fibre_length: Real,
    max_isometric_force: Real,
    passive_max_force_ratio: Real,
    tendon_slack_length: Real,
    tendon_stiffness: Real,
    tendon_damping: Real,
    tendon_inertia: Real,
    origin_distance: Real,
    insertion_distance: Real,
    fixed_path_length: Real,
}

impl MuscleModel {
    fn declare(d: &mut Declaration, side: JointSide) -> Self {
        let (s, name) = match side {
            JointSide::Flexor => ("f", "flexor"),
            JointSide::Extensor => ("e", "extensor"),
        };
        let m = MuscleTendonParameters::table_2(side);
        // The signs plant::muscle_tendon validates, so that fmi2SetReal refuses a bad value.
        let sign = |symbol: &str| match symbol {
            "c" => Sign::Negative,
            "F_PE_max" | "s_T" | "l_fixed" => Sign::NonNegative,
            _ => Sign::Positive,
        };
        let mut p = |symbol: &str, unit: &str, start: f64, what: &str| -> Real {
            d.real(
                &format!("{symbol}_{s}"),
                &format!("{what} of the {name} (controller's internal model)"),
            )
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
                "Activation time constant tau_act",
            ),
            deactivation_ratio: p(
                "beta",
                "1",
                m.activation.deactivation_ratio,
                "Ratio beta = tau_act / tau_deact",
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
                "Optimal fibre length",
            ),
            max_isometric_force: p(
                "F_max",
                "N",
                m.contractile.max_isometric_force,
                "Maximal isometric force",
            ),
            passive_max_force_ratio: p(
                "F_PE_max",
                "1",
                m.passive.max_force_ratio,
                "Passive to maximal force ratio",
            ),
            tendon_slack_length: p(
                "l_T_slack",
                "m",
                m.tendon.slack_length,
                "Tendon slack length",
            ),
            tendon_stiffness: p("k_T", "N/m", m.tendon.stiffness, "Tendon stiffness k_T"),
            tendon_damping: p("s_T", "N.s/m", m.tendon.damping, "Tendon damping s_T"),
            tendon_inertia: p("z_T", "kg", m.tendon.inertia, "Tendon inertia z_T"),
            origin_distance: p(
                "d_prox",
                "m",
                m.path.origin_distance,
                "Via point distance d_prox from the joint",
            ),
            insertion_distance: p(
                "d_dist",
                "m",
                m.path.insertion_distance,
                "Insertion distance d_dist from the joint",
            ),
            fixed_path_length: p(
                "l_fixed",
                "m",
                m.path.fixed_length,
                "Constant path length from the true origin to the via point",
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

/// The internal plant model: both muscles and the joint's m, l_com, Theta, g. The passive-curve
/// shape and the range-limit parameters keep the plant crate's defaults.
pub struct ElbowModel {
    flexor: MuscleModel,
    extensor: MuscleModel,
    segment_mass: Real,
    centre_of_mass_distance: Real,
    inertia: Real,
    gravity: Real,
}

impl ElbowModel {
    pub fn declare(d: &mut Declaration) -> Self {
        let flexor = MuscleModel::declare(d, JointSide::Flexor);
        let extensor = MuscleModel::declare(d, JointSide::Extensor);
        let j = ElbowParameters::default().joint;
        // m > 0, l_com and Theta >= 0 (plant::single_joint), g of either sign.
        let mut p = |name: &str, unit: &str, start: f64, what: &str| -> Real {
            let sign = match name {
                "m" => Sign::Positive,
                "l_com" | "Theta" => Sign::NonNegative,
                _ => Sign::Any,
            };
            d.real(name, &format!("{what} (controller's internal model)"))
                .parameter()
                .unit(unit)
                .sign(sign)
                .start(start)
                .into()
        };
        Self {
            flexor,
            extensor,
            segment_mass: p("m", "kg", j.segment_mass, "Mass m of the forearm"),
            centre_of_mass_distance: p(
                "l_com",
                "m",
                j.centre_of_mass_distance,
                "Distance l_com of the centre of mass from the joint",
            ),
            inertia: p(
                "Theta",
                "kg.m2",
                j.inertia_about_centre_of_mass,
                "Moment of inertia Theta about the centre of mass",
            ),
            gravity: p(
                "g",
                "m/s2",
                j.gravity,
                "Signed gravitational acceleration g",
            ),
        }
    }

    pub fn read(&self, v: &Values) -> ElbowParameters {
        let mut p = ElbowParameters {
            flexor: self.flexor.read(v, JointSide::Flexor),
            extensor: self.extensor.read(v, JointSide::Extensor),
            ..ElbowParameters::default()
        };
        p.joint.segment_mass = v[self.segment_mass];
        p.joint.centre_of_mass_distance = v[self.centre_of_mass_distance];
        p.joint.inertia_about_centre_of_mass = v[self.inertia];
        p.joint.gravity = v[self.gravity];
        p
    }
}

/// The measured plant state x = [q_f, q_e, alpha, omega, l_T_f, l_T_e, v_T_f, v_T_e] as inputs.
pub struct MeasuredState {
    states: [Real; 8],
}

impl MeasuredState {
    /// Inputs starting at `start` (a valid state, so that the FMU runs with its start values).
    pub fn declare(d: &mut Declaration, start: [f64; 8]) -> Self {
        let spec: [(&str, &str, &str); 8] = [
            ("q_f", "1", "Measured activation of the flexor"),
            ("q_e", "1", "Measured activation of the extensor"),
            ("alpha", "rad", "Measured joint angle (0 = full extension)"),
            ("omega", "rad/s", "Measured joint angular velocity"),
            ("l_T_f", "m", "Measured tendon length of the flexor"),
            ("l_T_e", "m", "Measured tendon length of the extensor"),
            (
                "v_T_f",
                "m/s",
                "Measured tendon elongation velocity of the flexor",
            ),
            (
                "v_T_e",
                "m/s",
                "Measured tendon elongation velocity of the extensor",
            ),
        ];
        // The admissible states (plant::single_joint::check_state): activations in [0, 1],
        // 0 <= alpha < pi, tendon lengths > 0; fmi2SetReal refuses others by name.
        let states = std::array::from_fn(|i| {
            let (name, unit, what) = spec[i];
            let b = d.real(name, what).input().unit(unit);
            let b = match name {
                "q_f" | "q_e" => b.range(0.0, 1.0),
                "alpha" => b.min(0.0).below(std::f64::consts::PI),
                "l_T_f" | "l_T_e" => b.positive(),
                _ => b,
            };
            b.start(start[i]).into()
        });
        Self { states }
    }

    pub fn read(&self, v: &Values) -> [f64; 8] {
        std::array::from_fn(|i| v[self.states[i]])
    }
}
