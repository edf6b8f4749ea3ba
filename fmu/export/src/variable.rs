//! Variable declarations: a model declares each variable once (name, type, causality,
//! variability, initial, unit, start, min/max, description); the declaration drives the
//! instance's value store, the checks on every fmi2Set/Get, modelDescription.xml and the docs.

pub use fmu_types::{Causality, Initial, VarType, Variability};
use serde::{Deserialize, Serialize};
use std::marker::PhantomData;
use std::ops::{Index, IndexMut};

/// The `min` of a quantity that must be > 0 (see [`VariableBuilder::positive`]).
pub const POSITIVE_MIN: f64 = f64::MIN_POSITIVE;

/// The sign a physical quantity must have ([`VariableBuilder::sign`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sign {
    /// > 0: lengths, masses, stiffnesses, time constants.
    Positive,
    /// >= 0: dampings, ratios that may vanish.
    NonNegative,
    /// < 0.
    Negative,
    /// No bound (a signed acceleration, say).
    Any,
}

/// A start value of any type.
#[derive(Debug, Clone, PartialEq)]
pub enum StartValue {
    Real(f64),
    Integer(i32),
    Boolean(bool),
    String(String),
}

/// One declared variable.
#[derive(Debug, Clone, PartialEq)]
pub struct Variable {
    pub name: String,
    pub value_reference: u32,
    pub var_type: VarType,
    /// Position in the instance's store for this type.
    pub slot: usize,
    pub causality: Causality,
    pub variability: Variability,
    pub initial: Option<Initial>,
    pub start: Option<StartValue>,
    pub min: Option<f64>,
    pub max: Option<f64>,
    pub unit: Option<String>,
    pub description: String,
    /// Inputs this output depends on at the same communication point (direct feedthrough);
    /// none by default: outputs change only in doStep.
    pub feedthrough: Vec<usize>,
    /// Known variables (parameters, inputs) the initial value depends on; `None` = all.
    pub initial_dependencies: Option<Vec<usize>>,
    /// An output the model computes only when it is read ([`crate::model::Model::compute_on_demand`]),
    /// not in every doStep.
    pub on_demand: bool,
}

impl Variable {
    /// The effective `initial` (FMI 2.0 table of defaults when not given).
    pub fn effective_initial(&self) -> Option<Initial> {
        if self.initial.is_some() {
            return self.initial;
        }
        match (self.causality, self.variability) {
            (_, Variability::Constant) => Some(Initial::Exact),
            (Causality::Parameter, _) => Some(Initial::Exact),
            (Causality::CalculatedParameter, _) => Some(Initial::Calculated),
            (Causality::Output | Causality::Local, _) => Some(Initial::Calculated),
            (Causality::Input | Causality::Independent, _) => None,
        }
    }

    /// Whether fmi2Set may write this variable in `phase` (FMI 2.0 section 4.2.4's table).
    pub fn settable_in(&self, phase: SetPhase) -> bool {
        if self.variability == Variability::Constant || self.causality == Causality::Independent {
            return false;
        }
        match phase {
            // Inputs always carry a start value, and importers (fmpy among them) set it before
            // initialization, as the standard's start-value rules intend.
            SetPhase::Instantiated | SetPhase::Initialization => {
                self.causality == Causality::Input
                    || matches!(
                        self.effective_initial(),
                        Some(Initial::Exact | Initial::Approx)
                    )
            }
            SetPhase::Stepping => {
                self.causality == Causality::Input
                    || (self.causality == Causality::Parameter
                        && self.variability == Variability::Tunable)
            }
        }
    }

    /// The variable's type, causality and variability as a human would say it.
    pub fn kind_phrase(&self) -> String {
        format!(
            "{} {:?} {:?}",
            self.var_type.name(),
            self.variability,
            self.causality
        )
        .to_lowercase()
    }
}

/// The phases in which fmi2Set is possible at all.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SetPhase {
    Instantiated,
    Initialization,
    Stepping,
}

/// Handle to a Real variable: indexes [`Values`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Real {
    pub(crate) slot: usize,
    pub(crate) index: usize,
}
/// Handle to an Integer variable.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Integer {
    pub(crate) slot: usize,
    pub(crate) index: usize,
}
/// Handle to a Boolean variable.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Boolean {
    pub(crate) slot: usize,
    pub(crate) index: usize,
}
/// Handle to a String variable.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Str {
    pub(crate) slot: usize,
    pub(crate) index: usize,
}

/// A declared variable of any type, as dependencies name it ([`VariableBuilder::feedthrough`],
/// [`VariableBuilder::initial_dependencies`]): from a handle's [`Handle::id`], never from an
/// index computed by hand.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct VariableId(pub(crate) usize);

/// Anything that names a declared variable.
pub trait Handle: Copy {
    /// The variable, for dependencies.
    fn id(&self) -> VariableId;
}
macro_rules! handle_impl {
    ($($t:ty),*) => {$(
        impl Handle for $t { fn id(&self) -> VariableId { VariableId(self.index) } }
    )*};
}
handle_impl!(Real, Integer, Boolean, Str);

/// The current values of all variables of one instance, by type.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Values {
    pub reals: Vec<f64>,
    pub integers: Vec<i32>,
    pub booleans: Vec<bool>,
    pub strings: Vec<String>,
}

impl Index<Real> for Values {
    type Output = f64;
    fn index(&self, h: Real) -> &f64 {
        &self.reals[h.slot]
    }
}
impl IndexMut<Real> for Values {
    fn index_mut(&mut self, h: Real) -> &mut f64 {
        &mut self.reals[h.slot]
    }
}
impl Index<Integer> for Values {
    type Output = i32;
    fn index(&self, h: Integer) -> &i32 {
        &self.integers[h.slot]
    }
}
impl IndexMut<Integer> for Values {
    fn index_mut(&mut self, h: Integer) -> &mut i32 {
        &mut self.integers[h.slot]
    }
}
impl Index<Boolean> for Values {
    type Output = bool;
    fn index(&self, h: Boolean) -> &bool {
        &self.booleans[h.slot]
    }
}
impl IndexMut<Boolean> for Values {
    fn index_mut(&mut self, h: Boolean) -> &mut bool {
        &mut self.booleans[h.slot]
    }
}
impl Index<Str> for Values {
    type Output = String;
    fn index(&self, h: Str) -> &String {
        &self.strings[h.slot]
    }
}
impl IndexMut<Str> for Values {
    fn index_mut(&mut self, h: Str) -> &mut String {
        &mut self.strings[h.slot]
    }
}

/// The list of declared variables of a model, built by [`crate::Model::declare`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Declaration {
    pub variables: Vec<Variable>,
    counts: [usize; 4],
}

impl Declaration {
    pub fn new() -> Self {
        Self::default()
    }

    fn push<H>(
        &mut self,
        name: &str,
        var_type: VarType,
        description: &str,
    ) -> VariableBuilder<'_, H> {
        let t = var_type as usize;
        let slot = self.counts[t];
        self.counts[t] += 1;
        let index = self.variables.len();
        let variability = if var_type == VarType::Real {
            Variability::Continuous
        } else {
            Variability::Discrete
        };
        self.variables.push(Variable {
            name: name.to_string(),
            // Value references are unique across all types: one number names one variable.
            value_reference: index as u32,
            var_type,
            slot,
            causality: Causality::Local,
            variability,
            initial: None,
            start: None,
            min: None,
            max: None,
            unit: None,
            description: description.to_string(),
            feedthrough: Vec::new(),
            initial_dependencies: None,
            on_demand: false,
        });
        VariableBuilder {
            declaration: self,
            index,
            _handle: PhantomData,
        }
    }

    /// Declares a Real variable.
    pub fn real(&mut self, name: &str, description: &str) -> VariableBuilder<'_, Real> {
        self.push(name, VarType::Real, description)
    }
    /// Declares an Integer variable.
    pub fn integer(&mut self, name: &str, description: &str) -> VariableBuilder<'_, Integer> {
        self.push(name, VarType::Integer, description)
    }
    /// Declares a Boolean variable.
    pub fn boolean(&mut self, name: &str, description: &str) -> VariableBuilder<'_, Boolean> {
        self.push(name, VarType::Boolean, description)
    }
    /// Declares a String variable.
    pub fn string(&mut self, name: &str, description: &str) -> VariableBuilder<'_, Str> {
        self.push(name, VarType::String, description)
    }

    /// Declares a Real input for a pulling force [N] (an actuator's): at least 0, and 0 until a
    /// master sets it.
    pub fn pulling_force_input(&mut self, name: &str, description: &str) -> Real {
        self.real(name, description)
            .input()
            .unit("N")
            .min(0.0)
            .start(0.0)
            .into()
    }

    /// Declares a Real output in `unit` that `inputs` reach without a doStep: what a model that
    /// computes its outputs from its inputs in the same step declares for each of them.
    pub fn real_output(
        &mut self,
        name: &str,
        description: &str,
        unit: &str,
        inputs: &[VariableId],
    ) -> Real {
        self.real(name, description)
            .output()
            .unit(unit)
            .feedthrough(inputs)
            .into()
    }

    /// Declares a discrete Boolean output that `inputs` reach without a doStep: a status flag
    /// of what the step computed from them (feasible, saturated).
    pub fn flag_output(&mut self, name: &str, description: &str, inputs: &[VariableId]) -> Boolean {
        self.boolean(name, description)
            .output()
            .variability(Variability::Discrete)
            .feedthrough(inputs)
            .into()
    }

    /// Declares an integrator's tolerance parameters `rtol` (in [1e-12, 0.1]) and `atol` (in
    /// [1e-14, 0.1], described as `atol_applies_to`) with their start values.
    pub fn integrator_tolerances(
        &mut self,
        rtol: f64,
        atol: f64,
        atol_applies_to: &str,
    ) -> (Real, Real) {
        let relative: Real = self
            .real("rtol", "Relative tolerance of the integrator")
            .parameter()
            .unit("1")
            .range(1e-12, 0.1)
            .start(rtol)
            .into();
        let absolute: Real = self
            .real(
                "atol",
                &format!("Absolute tolerance of the integrator ({atol_applies_to})"),
            )
            .parameter()
            .unit("1")
            .range(1e-14, 0.1)
            .start(atol)
            .into();
        (relative, absolute)
    }

    /// The variable with this value reference.
    pub fn by_value_reference(&self, vr: u32) -> Option<&Variable> {
        self.variables.get(vr as usize)
    }

    /// The variable with this name.
    pub fn by_name(&self, name: &str) -> Option<&Variable> {
        self.variables.iter().find(|v| v.name == name)
    }

    /// The store filled with start values (zero, false or empty where none is declared).
    pub fn start_values(&self) -> Values {
        let mut values = Values {
            reals: vec![0.0; self.counts[0]],
            integers: vec![0; self.counts[1]],
            booleans: vec![false; self.counts[2]],
            strings: vec![String::new(); self.counts[3]],
        };
        for v in &self.variables {
            match &v.start {
                Some(StartValue::Real(x)) => values.reals[v.slot] = *x,
                Some(StartValue::Integer(x)) => values.integers[v.slot] = *x,
                Some(StartValue::Boolean(x)) => values.booleans[v.slot] = *x,
                Some(StartValue::String(x)) => values.strings[v.slot] = x.clone(),
                None => {}
            }
        }
        values
    }

    /// Checks the declaration against FMI 2.0's rules; the message names the variable.
    pub fn validate(&self) -> Result<(), String> {
        let mut names = std::collections::HashSet::new();
        for v in &self.variables {
            if v.name.is_empty() || !names.insert(v.name.as_str()) {
                return Err(format!("variable name '{}' is empty or repeated", v.name));
            }
            let needs_start = matches!(
                v.effective_initial(),
                Some(Initial::Exact | Initial::Approx)
            ) || v.causality == Causality::Input;
            if needs_start && v.start.is_none() {
                return Err(format!("variable '{}' needs a start value", v.name));
            }
            if v.effective_initial() == Some(Initial::Calculated) && v.start.is_some() {
                return Err(format!(
                    "variable '{}' is calculated and must not have a start value",
                    v.name
                ));
            }
            let continuous_ok = v.var_type == VarType::Real;
            if v.variability == Variability::Continuous && !continuous_ok {
                return Err(format!(
                    "variable '{}': only Real variables can be continuous",
                    v.name
                ));
            }
            if matches!(
                v.causality,
                Causality::Parameter | Causality::CalculatedParameter
            ) && !matches!(v.variability, Variability::Fixed | Variability::Tunable)
            {
                return Err(format!("parameter '{}' must be fixed or tunable", v.name));
            }
            if v.on_demand && v.causality != Causality::Output {
                return Err(format!(
                    "variable '{}' is computed on demand but is not an output",
                    v.name
                ));
            }
            if let (Some(lo), Some(hi)) = (v.min, v.max) {
                if lo > hi {
                    return Err(format!("variable '{}' has min {lo} > max {hi}", v.name));
                }
            }
            if let Some(StartValue::Real(x)) = v.start {
                if !x.is_finite()
                    || v.min.is_some_and(|lo| x < lo)
                    || v.max.is_some_and(|hi| x > hi)
                {
                    return Err(format!(
                        "variable '{}' has start {x} outside [{:?}, {:?}]",
                        v.name, v.min, v.max
                    ));
                }
            }
            for &d in v
                .feedthrough
                .iter()
                .chain(v.initial_dependencies.iter().flatten())
            {
                if d >= self.variables.len() {
                    return Err(format!(
                        "variable '{}' depends on an unknown variable",
                        v.name
                    ));
                }
            }
            for &d in &v.feedthrough {
                if self.variables[d].causality != Causality::Input {
                    return Err(format!(
                        "output '{}' can feed through only inputs, not '{}'",
                        v.name, self.variables[d].name
                    ));
                }
            }
        }
        Ok(())
    }
}

/// Sets the attributes of the variable just declared; converts into its handle.
pub struct VariableBuilder<'a, H> {
    declaration: &'a mut Declaration,
    index: usize,
    _handle: PhantomData<H>,
}

impl<H> VariableBuilder<'_, H> {
    fn var(&mut self) -> &mut Variable {
        &mut self.declaration.variables[self.index]
    }
    fn with(mut self, f: impl FnOnce(&mut Variable)) -> Self {
        f(self.var());
        self
    }
    /// A fixed parameter (set before initialization ends).
    pub fn parameter(self) -> Self {
        self.with(|v| {
            v.causality = Causality::Parameter;
            v.variability = Variability::Fixed;
        })
    }
    /// A tunable parameter (may also change between steps).
    pub fn tunable(self) -> Self {
        self.with(|v| {
            v.causality = Causality::Parameter;
            v.variability = Variability::Tunable;
        })
    }
    /// A parameter computed from other parameters during initialization.
    pub fn calculated_parameter(self) -> Self {
        self.with(|v| {
            v.causality = Causality::CalculatedParameter;
            v.variability = Variability::Fixed;
        })
    }
    pub fn input(self) -> Self {
        self.with(|v| v.causality = Causality::Input)
    }
    pub fn output(self) -> Self {
        self.with(|v| v.causality = Causality::Output)
    }
    pub fn local(self) -> Self {
        self.with(|v| v.causality = Causality::Local)
    }
    pub fn variability(self, variability: Variability) -> Self {
        self.with(|v| v.variability = variability)
    }
    pub fn initial(self, initial: Initial) -> Self {
        self.with(|v| v.initial = Some(initial))
    }
    /// The SI unit in Modelica notation: "m", "N.m", "rad/s", "kg.m2", "1".
    pub fn unit(self, unit: &str) -> Self {
        self.with(|v| v.unit = Some(unit.to_string()))
    }
    pub fn min(self, min: f64) -> Self {
        self.with(|v| v.min = Some(min))
    }
    pub fn max(self, max: f64) -> Self {
        self.with(|v| v.max = Some(max))
    }
    pub fn range(self, min: f64, max: f64) -> Self {
        self.min(min).max(max)
    }
    /// A quantity that must be > 0 (a length, a mass, a time constant). FMI 2.0 bounds are
    /// inclusive, so the exclusive bound is declared as `min` = [`POSITIVE_MIN`], the smallest
    /// positive normal double: fmi2SetReal refuses 0 and every negative value.
    pub fn positive(self) -> Self {
        self.min(POSITIVE_MIN)
    }
    /// A quantity that must be < 0: `max` = −[`POSITIVE_MIN`].
    pub fn negative(self) -> Self {
        self.max(-POSITIVE_MIN)
    }
    /// The bound a [`Sign`] implies (none for [`Sign::Any`]).
    pub fn sign(self, sign: Sign) -> Self {
        match sign {
            Sign::Positive => self.positive(),
            Sign::NonNegative => self.min(0.0),
            Sign::Negative => self.negative(),
            Sign::Any => self,
        }
    }
    /// A quantity that must stay below `bound` (an angle below π): `max` = the largest double
    /// below it.
    pub fn below(self, bound: f64) -> Self {
        self.max(bound.next_down())
    }
    /// Inputs whose values reach this output without a doStep.
    pub fn feedthrough(self, inputs: &[VariableId]) -> Self {
        let inputs = inputs.iter().map(|id| id.0).collect();
        self.with(|v| v.feedthrough = inputs)
    }
    /// An output computed only when an fmi2Get reads it, by
    /// [`crate::model::Model::compute_on_demand`]: for outputs that cost a model evaluation and
    /// that a master often does not read.
    pub fn on_demand(self) -> Self {
        self.with(|v| v.on_demand = true)
    }
    /// Known variables the initial value depends on.
    pub fn initial_dependencies(self, known: &[VariableId]) -> Self {
        let known = known.iter().map(|id| id.0).collect();
        self.with(|v| v.initial_dependencies = Some(known))
    }
}

impl VariableBuilder<'_, Real> {
    pub fn start(self, start: f64) -> Self {
        self.with(|v| v.start = Some(StartValue::Real(start)))
    }
}
impl VariableBuilder<'_, Integer> {
    pub fn start(self, start: i32) -> Self {
        self.with(|v| v.start = Some(StartValue::Integer(start)))
    }
}
impl VariableBuilder<'_, Boolean> {
    pub fn start(self, start: bool) -> Self {
        self.with(|v| v.start = Some(StartValue::Boolean(start)))
    }
}
impl VariableBuilder<'_, Str> {
    pub fn start(self, start: &str) -> Self {
        let start = start.to_string();
        self.with(|v| v.start = Some(StartValue::String(start)))
    }
}

macro_rules! builder_into {
    ($($t:ident),*) => {$(
        impl From<VariableBuilder<'_, $t>> for $t {
            fn from(b: VariableBuilder<'_, $t>) -> $t {
                let v = &b.declaration.variables[b.index];
                $t { slot: v.slot, index: b.index }
            }
        }
    )*};
}
builder_into!(Real, Integer, Boolean, Str);
