//! Resolves an SSP system against its FMUs: every connection, parameter and recorded variable
//! becomes a checked reference to an FMU variable (value reference, type, unit conversion), and
//! the connection graph gives the Gauss-Seidel order and the algebraic loops.
use crate::error::Result;
use crate::import::Fmu;
use crate::model_description::{Causality, ModelDescription, ScalarVariable, VarType};
use crate::ssp::{Literal, SystemStructure};
use crate::units::{conversion, Linear};
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;

pub struct ResolvedComponent {
    pub name: String,
    pub fmu: Arc<Fmu>,
    /// Values to set before initialization, already in the variable's type and unit.
    pub parameters: Vec<(ScalarVariable, Literal, String)>,
}

impl ResolvedComponent {
    pub fn model(&self) -> &ModelDescription {
        &self.fmu.model_description
    }
}

/// A connection from an output of one component to an input of another.
#[derive(Debug, Clone)]
pub struct Link {
    pub from_component: usize,
    pub from: ScalarVariable,
    pub to_component: usize,
    pub to: ScalarVariable,
    /// Unit conversion or the SSP LinearTransformation (Real only).
    pub transform: Linear,
    pub description: String,
}

pub struct System {
    pub file: PathBuf,
    pub name: String,
    /// A single FMU: variables are named without the component's name.
    pub single_fmu: bool,
    pub components: Vec<ResolvedComponent>,
    pub links: Vec<Link>,
    pub start_time: Option<f64>,
    pub stop_time: Option<f64>,
    /// Findings that do not stop a run: algebraic loops.
    pub warnings: Vec<String>,
    /// Inputs no connection or parameter sets (they keep their start values).
    pub unconnected_inputs: Vec<String>,
    /// Component cycles that make Gauss-Seidel use some previous-step values.
    pub gauss_seidel_cycles: Vec<String>,
    /// Each loop as the chain of `Component.variable` names it runs through.
    pub algebraic_loops: Vec<Vec<String>>,
    /// Component indices in the order Gauss-Seidel steps them.
    pub gauss_seidel_order: Vec<usize>,
}

impl System {
    pub fn component_index(&self, name: &str) -> Option<usize> {
        self.components.iter().position(|c| c.name == name)
    }

    /// How results and messages name a variable: `Component.variable`, or the variable's own
    /// name for a single FMU.
    pub fn variable_name(&self, component: usize, variable: &str) -> String {
        if self.single_fmu {
            variable.to_string()
        } else {
            format!("{}.{variable}", self.components[component].name)
        }
    }

    /// Finds `Component.variable` (the component name is the longest matching prefix), or for
    /// a single FMU the variable by its own name.
    pub fn find_variable(&self, path: &str) -> Result<(usize, ScalarVariable)> {
        if self.single_fmu {
            let component = &self.components[0];
            return match component.model().variable(path) {
                Some(v) => Ok((0, v.clone())),
                None => bail!(
                    "'{path}': {} has no variable '{path}'",
                    component.fmu.path.display()
                ),
            };
        }
        let mut best: Option<usize> = None;
        for (i, c) in self.components.iter().enumerate() {
            if path.len() > c.name.len()
                && path.starts_with(&c.name)
                && path.as_bytes()[c.name.len()] == b'.'
                && !matches!(best, Some(b) if self.components[b].name.len() >= c.name.len())
            {
                best = Some(i);
            }
        }
        let Some(index) = best else {
            let names: Vec<&str> = self.components.iter().map(|c| c.name.as_str()).collect();
            bail!(
                "'{path}': expected Component.variable with a component of {} ({})",
                self.file.display(),
                names.join(", ")
            );
        };
        let component = &self.components[index];
        let variable_name = &path[component.name.len() + 1..];
        match component.model().variable(variable_name) {
            Some(v) => Ok((index, v.clone())),
            None => bail!(
                "'{path}': component '{}' ({}) has no variable '{variable_name}'",
                component.name,
                component.fmu.path.display()
            ),
        }
    }
}

/// Converts a parameter literal to the variable's type and unit.
pub fn convert_literal(
    value: &Literal,
    unit: Option<&str>,
    units: &crate::units::UnitTable,
    variable: &ScalarVariable,
    model: &ModelDescription,
) -> std::result::Result<Literal, String> {
    let mismatch = || {
        format!(
            "a {} value cannot be set on {} variable '{}'",
            value.type_name(),
            variable.var_type.name(),
            variable.name
        )
    };
    Ok(match (variable.var_type, value) {
        (VarType::Real, Literal::Real(v)) => {
            let c = conversion(unit, units, variable.unit.as_deref(), &model.units)?;
            Literal::Real(c.scale * v + c.offset)
        }
        (VarType::Real, Literal::Integer(v)) => Literal::Real(*v as f64),
        (VarType::Integer, Literal::Integer(v)) => {
            if i32::try_from(*v).is_err() {
                return Err(format!("{v} does not fit an fmi2Integer"));
            }
            value.clone()
        }
        (VarType::Boolean, Literal::Boolean(_)) | (VarType::String, Literal::String(_)) => {
            value.clone()
        }
        _ => return Err(mismatch()),
    })
}

/// Parses a `--param` value as the variable's type.
pub fn parse_literal(
    text: &str,
    variable: &ScalarVariable,
) -> std::result::Result<Literal, String> {
    let bad = |expected: &str| format!("'{text}' is not {expected}");
    Ok(match variable.var_type {
        VarType::Real => Literal::Real(text.trim().parse().map_err(|_| bad("a Real number"))?),
        VarType::Integer => match (&variable.enumeration, text.trim().parse()) {
            (_, Ok(v)) => Literal::Integer(v),
            (Some(items), Err(_)) => match items.iter().find(|(name, _)| name == text.trim()) {
                Some(&(_, v)) => Literal::Integer(v),
                None => {
                    let names: Vec<String> = items
                        .iter()
                        .map(|(name, v)| format!("{v} ({name})"))
                        .collect();
                    return Err(bad(&format!(
                        "an item of the enumeration: {}",
                        names.join(", ")
                    )));
                }
            },
            (None, Err(_)) => return Err(bad("an Integer")),
        },
        VarType::Boolean => Literal::Boolean(match text.trim() {
            "true" | "1" => true,
            "false" | "0" => false,
            _ => return Err(bad("a Boolean (true, false, 1, 0)")),
        }),
        VarType::String => Literal::String(text.to_string()),
    })
}

/// A value to set before initialization, given on the command line (or through the API) by
/// name: `flag` names where it came from in messages (`--param`, `--start-value`).
#[derive(Debug, Clone)]
pub struct Override {
    pub flag: String,
    pub name: String,
    pub value: String,
}

/// Opens every FMU of the system (each file once) and checks connections and parameters; no
/// binary is loaded.
pub fn resolve(ssp: &SystemStructure, overrides: &[Override]) -> Result<System> {
    resolve_with(ssp, overrides, &load_fmus(ssp)?)
}

/// Opens the FMU of each component, each file once (components that name the same file share
/// one): unzipped and described; each binary is opened by its first instance.
pub fn load_fmus(ssp: &SystemStructure) -> Result<Vec<Arc<Fmu>>> {
    let mut loaded: HashMap<PathBuf, Arc<Fmu>> = HashMap::new();
    let mut fmus = Vec::with_capacity(ssp.components.len());
    for c in &ssp.components {
        let key = c
            .fmu_path
            .canonicalize()
            .unwrap_or_else(|_| c.fmu_path.clone());
        let fmu = match loaded.get(&key) {
            Some(f) => f.clone(),
            None => {
                let f =
                    Arc::new(Fmu::open(&c.fmu_path).map_err(|e| {
                        crate::err!("{}: component '{}': {}", ssp.shown, c.name, e.0)
                    })?);
                loaded.insert(key, f.clone());
                f
            }
        };
        fmus.push(fmu);
    }
    Ok(fmus)
}

/// Checks connections and parameters against FMUs already opened (one per component, in the
/// order of `ssp.components`), so that many runs of one system open its FMUs once.
pub fn resolve_with(
    ssp: &SystemStructure,
    overrides: &[Override],
    fmus: &[Arc<Fmu>],
) -> Result<System> {
    let components = (ssp.components.iter().zip(fmus))
        .map(|(c, fmu)| resolve_component(ssp, c, fmu.clone()))
        .collect::<Result<Vec<_>>>()?;
    let mut system = System {
        file: ssp.file.clone(),
        name: ssp.name.clone(),
        single_fmu: ssp.single_fmu,
        components,
        links: Vec::new(),
        start_time: ssp.start_time,
        stop_time: ssp.stop_time,
        warnings: Vec::new(),
        unconnected_inputs: Vec::new(),
        gauss_seidel_cycles: Vec::new(),
        algebraic_loops: Vec::new(),
        gauss_seidel_order: Vec::new(),
    };
    apply_overrides(&mut system, overrides)?;
    let mut input_sources: HashMap<(usize, u32, VarType), String> = HashMap::new();
    for c in &ssp.connections {
        let link = resolve_connection(&system, ssp, c, &mut input_sources)?;
        system.links.push(link);
    }
    note_unconnected_inputs(&mut system, &input_sources);
    crate::graph::analyse(&mut system);
    Ok(system)
}

/// A component's connectors checked against its FMU, and its parameters converted to their
/// variables' types and units.
fn resolve_component(
    ssp: &SystemStructure,
    c: &crate::ssp::Component,
    fmu: Arc<Fmu>,
) -> Result<ResolvedComponent> {
    let shown = &ssp.shown;
    let model = &fmu.model_description;
    for connector in &c.connectors {
        let Some(v) = model.variable(&connector.name) else {
            bail!(
                "{shown}:{}: component '{}': connector '{}' is not a variable of {}",
                connector.line,
                c.name,
                connector.name,
                c.source
            );
        };
        if let Some(t) = connector.var_type {
            if t != v.var_type {
                bail!(
                    "{shown}:{}: component '{}': connector '{}' is declared {} but {} has it as {}",
                    connector.line,
                    c.name,
                    connector.name,
                    t.name(),
                    c.source,
                    v.var_type.name()
                );
            }
        }
    }
    let mut parameters = Vec::new();
    for p in &c.parameters {
        let Some(v) = model.variable(&p.name) else {
            bail!(
                "{}: parameter '{}' of component '{}': {} has no such variable",
                p.origin,
                p.name,
                c.name,
                c.source
            );
        };
        v.settable_before_initialization()
            .map_err(|e| crate::err!("{}: parameter of component '{}': {e}", p.origin, c.name))?;
        let mut units = p.units.clone();
        units.merge(&ssp.units);
        let value =
            convert_literal(&p.value, p.unit.as_deref(), &units, v, model).map_err(|e| {
                crate::err!(
                    "{}: parameter '{}' of component '{}': {e}",
                    p.origin,
                    p.name,
                    c.name
                )
            })?;
        parameters.push((v.clone(), value, p.origin.clone()));
    }
    Ok(ResolvedComponent {
        name: c.name.clone(),
        fmu,
        parameters,
    })
}

/// `--param` and `--start-value` (or the API's params): they replace a binding of the same
/// variable.
fn apply_overrides(system: &mut System, overrides: &[Override]) -> Result<()> {
    for o in overrides {
        let at = || format!("{} {}={}", o.flag, o.name, o.value);
        let (index, v) = system
            .find_variable(&o.name)
            .map_err(|e| crate::err!("{}: {}", at(), e.0))?;
        v.settable_before_initialization()
            .map_err(|e| crate::err!("{}: {e}", at()))?;
        let value = parse_literal(&o.value, &v).map_err(|e| crate::err!("{}: {e}", at()))?;
        let component = &mut system.components[index];
        component.parameters.retain(|(p, _, _)| p.name != v.name);
        component.parameters.push((v, value, o.flag.clone()));
    }
    Ok(())
}

/// A connection as a checked link between two variables with its unit conversion or
/// transformation; `input_sources` remembers which connection sets each input.
fn resolve_connection(
    system: &System,
    ssp: &SystemStructure,
    c: &crate::ssp::Connection,
    input_sources: &mut HashMap<(usize, u32, VarType), String>,
) -> Result<Link> {
    let shown = &ssp.shown;
    let at = format!("{shown}:{}: connection {}", c.line, c.describe());
    let from_component = system
        .component_index(&c.start_element)
        .expect("checked by ssp");
    let to_component = system
        .component_index(&c.end_element)
        .expect("checked by ssp");
    let lookup = |index: usize, name: &str| -> Result<ScalarVariable> {
        let comp = &system.components[index];
        comp.model().variable(name).cloned().ok_or_else(|| {
            crate::err!(
                "{at}: component '{}' ({}) has no variable '{name}'",
                comp.name,
                comp.fmu
                    .path
                    .file_name()
                    .unwrap_or_default()
                    .to_string_lossy()
            )
        })
    };
    let from = lookup(from_component, &c.start_connector)?;
    let to = lookup(to_component, &c.end_connector)?;
    if !matches!(
        from.causality,
        Causality::Output | Causality::CalculatedParameter
    ) {
        bail!(
            "{at}: start '{}.{}' has causality {}, expected output or calculatedParameter",
            c.start_element,
            from.name,
            from.causality.name()
        );
    }
    if to.causality != Causality::Input {
        bail!(
            "{at}: end '{}.{}' has causality {}, expected input",
            c.end_element,
            to.name,
            to.causality.name()
        );
    }
    if from.var_type != to.var_type {
        bail!(
            "{at}: type mismatch: '{}.{}' is {} but '{}.{}' is {}",
            c.start_element,
            from.name,
            from.var_type.name(),
            c.end_element,
            to.name,
            to.var_type.name()
        );
    }
    if from.var_type == VarType::String {
        bail!("{at}: String connections are not supported");
    }
    if c.transformation.is_some() && from.var_type != VarType::Real {
        bail!(
            "{at}: ssc:LinearTransformation needs Real connectors, these are {}",
            from.var_type.name()
        );
    }
    let key = (to_component, to.value_reference, to.var_type);
    if let Some(previous) = input_sources.insert(key, c.describe()) {
        bail!(
            "{at}: input '{}.{}' is already connected by {previous}",
            c.end_element,
            to.name
        );
    }
    let transform = match c.transformation {
        // An explicit transformation maps source values to target values itself.
        Some(t) => t,
        None if c.suppress_unit_conversion || from.var_type != VarType::Real => Linear::IDENTITY,
        None => {
            let mut from_units = system.components[from_component].model().units.clone();
            from_units.merge(&ssp.units);
            let mut to_units = system.components[to_component].model().units.clone();
            to_units.merge(&ssp.units);
            conversion(
                from.unit.as_deref(),
                &from_units,
                to.unit.as_deref(),
                &to_units,
            )
            .map_err(|e| {
                crate::err!("{at}: {e}; add an ssc:LinearTransformation or fix the units")
            })?
        }
    };
    Ok(Link {
        from_component,
        from,
        to_component,
        to,
        transform,
        description: c.describe(),
    })
}

/// Notes each input that neither a connection nor a parameter sets.
fn note_unconnected_inputs(
    system: &mut System,
    input_sources: &HashMap<(usize, u32, VarType), String>,
) {
    let mut unconnected = Vec::new();
    for (i, c) in system.components.iter().enumerate() {
        for v in &c.model().variables {
            if v.causality == Causality::Input
                && !input_sources.contains_key(&(i, v.value_reference, v.var_type))
                && !c.parameters.iter().any(|(p, _, _)| p.name == v.name)
            {
                unconnected.push(format!(
                    "input '{}' is not connected; it keeps its start value {}",
                    system.variable_name(i, &v.name),
                    v.start.as_deref().unwrap_or("(none given)")
                ));
            }
        }
    }
    system.unconnected_inputs = unconnected;
}
