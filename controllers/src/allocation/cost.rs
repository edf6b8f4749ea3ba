//! The actors of the integrated model and Crowninshield's cost (2),
//!
//! ```text
//!     u(f, p) = Σ_j (f_j / PCSA_j)^r + Σ_j (p_j / C_j)^r,    r = 2,
//! ```
//!
//! with the muscle force bounds 0 ≤ f_j ≤ f_j,max = ε PCSA_j of Step 1 (ε = 0.7e6 N/m², from
//! Karlsson) and the actuator bounds 0 ≤ p_j ≤ p_j,max = 60 N, C_j = 1e-4 π m² of Step 2
//! (the pneumatic actuators of section II.B).

use std::marker::PhantomData;

use nalgebra::DVector;

use super::error::{check_finite_entries, check_len, AllocationError};

/// ε (N/m²): maximum muscle stress, f_max = ε PCSA (Step 1, after Karlsson).
pub const MAX_MUSCLE_STRESS: f64 = 0.7e6;
/// C_j (m²): cross-sectional area of a pneumatic actuator (Step 2).
pub const PNEUMATIC_ACTUATOR_AREA: f64 = 1.0e-4 * std::f64::consts::PI;
/// p_j,max (N): maximum driving force of a pneumatic actuator (Step 2, section II.B).
pub const PNEUMATIC_ACTUATOR_MAX_FORCE: f64 = 60.0;
/// r: the exponent of Crowninshield's cost (2); the paper chooses r = 2, which makes every
/// step a quadratic program.
pub const COST_EXPONENT: i32 = 2;

/// Force generators of one kind, the terms of one sum of (2): names, an area each (PCSA_j of
/// a muscle, C_j of an actuator) and force bounds. [`Muscles`] and [`Actuators`] are its two
/// kinds.
#[derive(Debug, Clone, PartialEq)]
pub struct ForceGenerators<K> {
    names: Vec<String>,
    /// PCSA_j or C_j (m²).
    area: DVector<f64>,
    /// Lower force bound (N): 0 in the paper, 0.01 F0 in OpenSim's static optimization; 0 for
    /// an actuator.
    min_force: DVector<f64>,
    /// f_j,max or p_j,max (N).
    max_force: DVector<f64>,
    kind: PhantomData<K>,
}

/// The kind of the skeletal muscles.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SkeletalMuscle;

/// The kind of the exoskeleton's actuators.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ExoskeletonActuator;

/// The skeletal muscles: names, PCSA_j and force bounds.
pub type Muscles = ForceGenerators<SkeletalMuscle>;

/// The actuators of the exoskeleton: names, C_j and p_j,max (lower bound 0: they only pull).
pub type Actuators = ForceGenerators<ExoskeletonActuator>;

impl<K> ForceGenerators<K> {
    /// The number of generators: m muscles or n actuators.
    pub fn len(&self) -> usize {
        self.names.len()
    }

    /// Never true (a set has at least one generator).
    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }

    /// The names.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Lower force bounds (N).
    pub fn min_force(&self) -> &DVector<f64> {
        &self.min_force
    }

    /// f_j,max or p_j,max (N).
    pub fn max_force(&self) -> &DVector<f64> {
        &self.max_force
    }

    /// The weights 1/PCSA_j² or 1/C_j² of this kind's term of (2).
    pub fn cost_weights(&self) -> DVector<f64> {
        self.area.map(|a| 1.0 / (a * a))
    }

    /// The term of (2) for `forces`: Σ (f_j / area_j)^r.
    fn cost_term(&self, forces: &DVector<f64>) -> f64 {
        forces
            .iter()
            .zip(self.area.iter())
            .map(|(f, a)| (f / a).powi(COST_EXPONENT))
            .sum()
    }
}

impl Muscles {
    /// Muscles as in Step 1: PCSA_j given, 0 ≤ f_j ≤ ε PCSA_j.
    pub fn from_pcsa(names: Vec<String>, pcsa: DVector<f64>) -> Result<Self, AllocationError> {
        let max_force = &pcsa * MAX_MUSCLE_STRESS;
        let min_force = DVector::zeros(pcsa.len());
        Self::with_bounds(names, pcsa, min_force, max_force)
    }

    /// Muscles from their maximum isometric forces F0_j (N), PCSA_j = F0_j / ε, with bounds
    /// `min_fraction` F0_j ≤ f_j ≤ F0_j. With `min_fraction` = 0.01 the cost and bounds are
    /// those of OpenSim's static optimization (Σ (f/F0)², 0.01 F0 ≤ f ≤ F0).
    pub fn from_max_isometric_force(
        names: Vec<String>,
        max_isometric_force: DVector<f64>,
        min_fraction: f64,
    ) -> Result<Self, AllocationError> {
        if !(0.0..1.0).contains(&min_fraction) {
            return Err(AllocationError::InvalidValue {
                what: "minimum force fraction of F0".into(),
                value: min_fraction,
                expected: "0 <= fraction < 1".into(),
            });
        }
        let pcsa = &max_isometric_force / MAX_MUSCLE_STRESS;
        let min_force = &max_isometric_force * min_fraction;
        Self::with_bounds(names, pcsa, min_force, max_isometric_force)
    }

    /// Muscles with explicit bounds min_force_j ≤ f_j ≤ max_force_j.
    pub fn with_bounds(
        names: Vec<String>,
        pcsa: DVector<f64>,
        min_force: DVector<f64>,
        max_force: DVector<f64>,
    ) -> Result<Self, AllocationError> {
        check_set(
            "muscle",
            &names,
            (&pcsa, "PCSA vector", "PCSA (m^2)"),
            &min_force,
            &max_force,
        )?;
        Ok(Self {
            names,
            area: pcsa,
            min_force,
            max_force,
            kind: PhantomData,
        })
    }

    /// PCSA_j (m²).
    pub fn pcsa(&self) -> &DVector<f64> {
        &self.area
    }
}

impl Actuators {
    /// `count` pneumatic actuators of section II.B (C = 1e-4 π m², p_max = 60 N), named p1...
    pub fn pneumatic(count: usize) -> Result<Self, AllocationError> {
        Self::new(
            (1..=count).map(|j| format!("p{j}")).collect(),
            DVector::from_element(count, PNEUMATIC_ACTUATOR_AREA),
            DVector::from_element(count, PNEUMATIC_ACTUATOR_MAX_FORCE),
        )
    }

    /// Actuators with C_j (m²) and 0 ≤ p_j ≤ p_j,max (N).
    pub fn new(
        names: Vec<String>,
        cross_section: DVector<f64>,
        max_force: DVector<f64>,
    ) -> Result<Self, AllocationError> {
        let zeros = DVector::zeros(names.len());
        check_set(
            "actuator",
            &names,
            (
                &cross_section,
                "actuator cross-sections C",
                "cross-section C (m^2)",
            ),
            &zeros,
            &max_force,
        )?;
        Ok(Self {
            names,
            area: cross_section,
            min_force: zeros,
            max_force,
            kind: PhantomData,
        })
    }

    /// C_j (m²).
    pub fn cross_section(&self) -> &DVector<f64> {
        &self.area
    }
}

/// Checks a set of force generators (`kind`: muscle or actuator): at least one, one area and
/// bound of each per name (`area`: the vector, its name in a length error, in a value error),
/// then [`check_bounds`].
fn check_set(
    kind: &str,
    names: &[String],
    area: (&DVector<f64>, &str, &str),
    min: &DVector<f64>,
    max: &DVector<f64>,
) -> Result<(), AllocationError> {
    let count = names.len();
    if count == 0 {
        return Err(AllocationError::DimensionMismatch {
            what: format!("number of {kind}s"),
            expected: 1,
            found: 0,
        });
    }
    let (values, length_name, value_name) = area;
    check_len(
        &format!("{length_name} (one per {kind})"),
        count,
        values.len(),
    )?;
    check_len(
        &format!("minimum {kind} forces (one per {kind})"),
        count,
        min.len(),
    )?;
    check_len(
        &format!("maximum {kind} forces (one per {kind})"),
        count,
        max.len(),
    )?;
    check_bounds(kind, names, values, min, max, value_name)
}

fn check_bounds(
    kind: &str,
    names: &[String],
    area: &DVector<f64>,
    min: &DVector<f64>,
    max: &DVector<f64>,
    area_name: &str,
) -> Result<(), AllocationError> {
    check_finite_entries(area.as_slice(), |i| {
        format!("{area_name} of {kind} {}", names[i])
    })?;
    check_finite_entries(min.as_slice(), |i| {
        format!("minimum force of {kind} {}", names[i])
    })?;
    check_finite_entries(max.as_slice(), |i| {
        format!("maximum force of {kind} {}", names[i])
    })?;
    for i in 0..names.len() {
        if area[i] <= 0.0 {
            return Err(AllocationError::InvalidValue {
                what: format!("{area_name} of {kind} {}", names[i]),
                value: area[i],
                expected: "a positive area".into(),
            });
        }
        if min[i] < 0.0 {
            return Err(AllocationError::InvalidValue {
                what: format!("minimum force (N) of {kind} {}", names[i]),
                value: min[i],
                expected: "at least 0 (it can only pull)".into(),
            });
        }
        if max[i] <= min[i] {
            return Err(AllocationError::InvalidValue {
                what: format!("maximum force (N) of {kind} {}", names[i]),
                value: max[i],
                expected: format!("more than its minimum force {}", min[i]),
            });
        }
    }
    Ok(())
}

/// Crowninshield's cost (2) with r = 2: Σ (f_j/PCSA_j)² + Σ (p_j/C_j)².
pub fn crowninshield_cost(
    muscles: &Muscles,
    forces: &DVector<f64>,
    actuators: &Actuators,
    driving_forces: &DVector<f64>,
) -> Result<f64, AllocationError> {
    check_len(
        "muscle forces f (one per muscle)",
        muscles.len(),
        forces.len(),
    )?;
    check_len(
        "actuator driving forces p (one per actuator)",
        actuators.len(),
        driving_forces.len(),
    )?;
    Ok(muscles.cost_term(forces) + actuators.cost_term(driving_forces))
}
