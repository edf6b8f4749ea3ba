//! The elbow's parameters declared once, for ElbowPlant.fmu (the plant's own parameters) and
//! for PolePlacementServo.fmu and OutputTracking.fmu (their internal plant model, named like the
//! plant's parameters so that an SSP binds both by name): each muscle's Table 2 constants with
//! the passive curve's shape, the joint's m, l_com, Theta, g, and for the plant the range
//! stops; and the controllers' measured-state inputs, named like the plant's outputs.
//!
//! Every parameter declares the sign `plant` validates (lengths, masses, stiffnesses and time
//! constants > 0, dampings >= 0, c < 0), so that fmi2SetReal refuses a bad value by name.
use fmu::variable::Sign;
use fmu::{Declaration, Handle, Real, Values, VariableId};
use plant::elbow::{ElbowParameters, ElbowPlant};
use plant::geometry::JointSide;
use plant::muscle_tendon::MuscleTendonParameters;

/// Whose parameters these are: the plant's, or a controller's internal model of it (its
/// descriptions say so).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Owner {
    Plant,
    InternalModel,
}

impl Owner {
    fn suffix(self) -> &'static str {
        match self {
            Owner::Plant => "",
            Owner::InternalModel => " (controller's internal model)",
        }
    }
}

/// The parameters of one muscle-tendon unit, named with the muscle's subscript (`_f`, `_e`).
pub struct MuscleParameterHandles {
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

/// (symbol, unit, description) of each muscle parameter, in the order of the fields.
#[rustfmt::skip]
const MUSCLE_PARAMETERS: [(&str, &str, &str); 15] = [
    ("tau_act", "s", "Activation time constant tau_act (eq. 4)"),
    ("beta", "1", "Activation/deactivation time-constant ratio beta (eq. 4)"),
    ("c", "1", "Force-length shape constant c (eq. 5)"),
    ("l_CE_opt", "m", "Optimal fibre length l_CE_opt (eq. 5)"),
    ("F_max", "N", "Maximal isometric force F_max (eq. 3)"),
    ("F_PE_max", "1", "Ratio F_PE_max of the maximal passive to the maximal active force (eq. 3)"),
    ("eps0_PE", "1", "Fibre strain at which the passive force reaches F_PE_max (Thelen 2003)"),
    ("k_PE", "1", "Exponential shape factor of the passive force (Thelen 2003)"),
    ("l_T_slack", "m", "Tendon slack length l_T_slack (eq. 8)"),
    ("k_T", "N/m", "Tendon stiffness k_T = F_max / (0.04 l_T_slack) (eq. 8)"),
    ("s_T", "N.s/m", "Tendon damping s_T (eq. 8)"),
    ("z_T", "kg", "Tendon mass-like constant z_T (eq. 8)"),
    ("d_prox", "m", "Distance d_prox of the via point on the upper arm from the joint"),
    ("d_dist", "m", "Distance d_dist of the insertion on the forearm from the joint"),
    ("l_fixed", "m", "Constant path length from the true origin to the via point (gap choice)"),
];

impl MuscleParameterHandles {
    pub fn declare(d: &mut Declaration, side: JointSide, owner: Owner) -> Self {
        let (s, name) = match side {
            JointSide::Flexor => ("f", "flexor"),
            JointSide::Extensor => ("e", "extensor"),
        };
        let m = MuscleTendonParameters::table_2(side);
        let start = [
            m.activation.activation_time_constant,
            m.activation.deactivation_ratio,
            m.contractile.force_length_shape,
            m.contractile.optimal_fibre_length,
            m.contractile.max_isometric_force,
            m.passive.max_force_ratio,
            m.passive.strain_at_unit_force,
            m.passive.shape_factor,
            m.tendon.slack_length,
            m.tendon.stiffness,
            m.tendon.damping,
            m.tendon.inertia,
            m.path.origin_distance,
            m.path.insertion_distance,
            m.path.fixed_length,
        ];
        let handles: [Real; 15] = std::array::from_fn(|i| {
            let (symbol, unit, what) = MUSCLE_PARAMETERS[i];
            let sign = match symbol {
                "c" => Sign::Negative,
                "F_PE_max" | "s_T" | "l_fixed" => Sign::NonNegative,
                _ => Sign::Positive,
            };
            d.real(
                &format!("{symbol}_{s}"),
                &format!("{what} of the {name}{}", owner.suffix()),
            )
            .parameter()
            .unit(unit)
            .sign(sign)
            .start(start[i])
            .into()
        });
        let [activation_time_constant, deactivation_ratio, force_length_shape, optimal_fibre_length, max_isometric_force, passive_max_force_ratio, passive_strain_at_unit_force, passive_shape_factor, tendon_slack_length, tendon_stiffness, tendon_damping, tendon_inertia, origin_distance, insertion_distance, fixed_path_length] =
            handles;
        Self {
            activation_time_constant,
            deactivation_ratio,
            force_length_shape,
            optimal_fibre_length,
            max_isometric_force,
            passive_max_force_ratio,
            passive_strain_at_unit_force,
            passive_shape_factor,
            tendon_slack_length,
            tendon_stiffness,
            tendon_damping,
            tendon_inertia,
            origin_distance,
            insertion_distance,
            fixed_path_length,
        }
    }

    pub fn read(&self, v: &Values, side: JointSide) -> MuscleTendonParameters {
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

/// The range stops (the plant's own; a controller's internal model keeps the defaults).
struct StopHandles {
    lower_limit: Real,
    upper_limit: Real,
    limit_stiffness: Real,
    limit_damping: Real,
    limit_width: Real,
}

/// Both muscles and the joint: the elbow's parameters as one declaration.
pub struct ElbowParameterHandles {
    flexor: MuscleParameterHandles,
    extensor: MuscleParameterHandles,
    segment_mass: Real,
    centre_of_mass_distance: Real,
    inertia: Real,
    gravity: Real,
    stops: Option<StopHandles>,
}

impl ElbowParameterHandles {
    pub fn declare(d: &mut Declaration, owner: Owner) -> Self {
        let flexor = MuscleParameterHandles::declare(d, JointSide::Flexor, owner);
        let extensor = MuscleParameterHandles::declare(d, JointSide::Extensor, owner);
        let j = ElbowParameters::default().joint;
        // As plant::single_joint validates: m, K_limit, w_limit > 0; l_com, Theta, D_limit >= 0;
        // the stops inside [0, pi) (that alpha_min < alpha_max is checked at initialization).
        let mut p = |name: &str, unit: &str, start: f64, what: &str| -> Real {
            let b = d
                .real(name, &format!("{what}{}", owner.suffix()))
                .parameter()
                .unit(unit);
            let b = match name {
                "m" | "K_limit" | "w_limit" => b.positive(),
                "l_com" | "Theta" | "D_limit" => b.min(0.0),
                "alpha_min" => b.min(0.0).below(std::f64::consts::PI),
                "alpha_max" => b.positive().below(std::f64::consts::PI),
                _ => b,
            };
            b.start(start).into()
        };
        let segment_mass = p("m", "kg", j.segment_mass, "Mass m of the forearm (eq. 1)");
        let centre_of_mass_distance = p(
            "l_com",
            "m",
            j.centre_of_mass_distance,
            "Distance l_com of the forearm's centre of mass from the joint (eq. 1)",
        );
        let inertia = p(
            "Theta",
            "kg.m2",
            j.inertia_about_centre_of_mass,
            "Moment of inertia Theta about the centre of mass (eq. 1)",
        );
        let gravity = p(
            "g",
            "m/s2",
            j.gravity,
            "Signed gravitational acceleration g of eq. (1); negative pulls towards alpha = 0",
        );
        let stops = (owner == Owner::Plant).then(|| StopHandles {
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
        });
        Self {
            flexor,
            extensor,
            segment_mass,
            centre_of_mass_distance,
            inertia,
            gravity,
            stops,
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
        if let Some(s) = &self.stops {
            p.joint.limit.lower_angle = v[s.lower_limit];
            p.joint.limit.upper_angle = v[s.upper_limit];
            p.joint.limit.stiffness = v[s.limit_stiffness];
            p.joint.limit.damping = v[s.limit_damping];
            p.joint.limit.transition_width = v[s.limit_width];
        }
        p
    }
}

/// The angle the elbow controllers' reference and measured-state inputs start at [rad].
pub const START_ANGLE: f64 = 0.5;

/// The default elbow's state at rest at [`START_ANGLE`] (the excitations that hold it, tendons
/// in equilibrium): where the measured-state inputs start, so that a controller runs with its
/// start values.
pub fn start_state() -> [f64; 8] {
    let plant = ElbowPlant::new(ElbowParameters::default()).expect("Table 2 is valid");
    controllers::operating_point::holding_point(&plant, START_ANGLE)
        .expect("the default elbow holds 0.5 rad")
        .state
}

/// The measured plant state x = [q_f, q_e, alpha, omega, l_T_f, l_T_e, v_T_f, v_T_e] as a
/// controller's inputs.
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

    /// The eight inputs, for dependencies.
    pub fn ids(&self) -> impl Iterator<Item = VariableId> + '_ {
        self.states.iter().map(Handle::id)
    }
}

/// A controller's output whose initial value depends on `inputs` (its reference and the
/// measured state).
pub fn controller_output(
    d: &mut Declaration,
    inputs: &[VariableId],
    name: &str,
    unit: &str,
    what: &str,
) -> Real {
    d.real(name, what)
        .output()
        .unit(unit)
        .initial_dependencies(inputs)
        .into()
}

/// The excitations `u_f`, `u_e` a controller commands, named like ElbowPlant.fmu's inputs.
pub fn excitation_outputs(d: &mut Declaration, inputs: &[VariableId]) -> [Real; 2] {
    [
        controller_output(d, inputs, "u_f", "1", "Excitation of the flexor"),
        controller_output(d, inputs, "u_e", "1", "Excitation of the extensor"),
    ]
}
