//! The parts of an FMI 2.0 modelDescription.xml that cosim needs, read tolerantly: unknown
//! elements and attributes (Annotations, vendor attributes) are ignored.
use crate::error::Result;
use crate::units::{BaseUnit, UnitTable};
use crate::xml::{self, XmlElement};
use std::collections::HashMap;
use std::path::Path;

pub use fmu_types::{Causality, Initial, VarType};

#[derive(Debug, Clone)]
pub struct ScalarVariable {
    pub name: String,
    pub value_reference: u32,
    pub var_type: VarType,
    pub causality: Causality,
    pub variability: String,
    pub unit: Option<String>,
    pub start: Option<String>,
    /// The `initial` attribute, or FMI 2.0's default for the causality and variability (none
    /// for inputs and the independent variable).
    pub initial: Option<Initial>,
    /// For an Enumeration (which travels as fmi2Integer): its items as (name, value).
    pub enumeration: Option<Vec<(String, i64)>>,
    pub description: Option<String>,
    /// 1-based index in ModelVariables (ModelStructure refers to variables by it).
    pub index: usize,
}

/// FMI 2.0's `initial`: the attribute's value, or the default of the causality and
/// variability (section 2.2.7): parameters and constants exact, calculated parameters, outputs
/// and locals calculated; inputs and the independent variable have none. `Err` for a value that
/// is not an FMI 2.0 `initial`.
fn initial_of(
    text: Option<&str>,
    causality: Causality,
    variability: &str,
) -> std::result::Result<Option<Initial>, ()> {
    Ok(Some(match text {
        Some("exact") => Initial::Exact,
        Some("approx") => Initial::Approx,
        Some("calculated") => Initial::Calculated,
        Some(_) => return Err(()),
        None => match causality {
            Causality::Input | Causality::Independent => return Ok(None),
            Causality::Parameter => Initial::Exact,
            _ if variability == "constant" => Initial::Exact,
            _ => Initial::Calculated,
        },
    }))
}

impl ScalarVariable {
    /// Whether fmi2SetXXX may set the variable before initialization (FMI 2.0 section 4.2.4,
    /// "Instantiated" and "Initialization Mode"): inputs, and non-constant variables whose start
    /// is exact or approx. The condition fmpy's `settable_in_instantiated` applies.
    pub fn settable_before_initialization(&self) -> std::result::Result<(), String> {
        if self.causality == Causality::Input {
            return Ok(());
        }
        if self.variability == "constant" {
            return Err(format!("'{}' is a constant", self.name));
        }
        match self.initial {
            Some(Initial::Exact | Initial::Approx) => Ok(()),
            _ => Err(format!(
                "'{}' has causality {} and a calculated start; only parameters, inputs and variables whose start is exact or approx can be set",
                self.name,
                self.causality.name()
            )),
        }
    }

    /// Whether the variable is an Enumeration (an fmi2Integer with named items).
    pub fn is_enumeration(&self) -> bool {
        self.enumeration.is_some()
    }
}

#[derive(Debug, Clone)]
pub struct ModelDescription {
    pub model_name: String,
    pub guid: String,
    pub model_identifier: String,
    pub variables: Vec<ScalarVariable>,
    pub units: UnitTable,
    pub default_step_size: Option<f64>,
    pub default_start_time: Option<f64>,
    pub default_stop_time: Option<f64>,
    /// Output variable index -> indices of the variables it depends on directly; `None` when the
    /// FMU does not list its dependencies (then every input may feed through).
    pub output_dependencies: HashMap<usize, Option<Vec<usize>>>,
    pub can_handle_variable_step: bool,
}

impl ModelDescription {
    pub fn variable(&self, name: &str) -> Option<&ScalarVariable> {
        self.variables.iter().find(|v| v.name == name)
    }

    /// Whether `output` depends directly (in the same instant) on `input`.
    pub fn output_depends_on(&self, output: &ScalarVariable, input: &ScalarVariable) -> bool {
        match self.output_dependencies.get(&output.index) {
            Some(Some(list)) => list.contains(&input.index),
            // Not listed or no dependencies attribute: FMI 2 says assume dependence on all inputs.
            _ => true,
        }
    }
}

fn parse_f64(element: &XmlElement, attr: &str, file: &Path) -> Result<Option<f64>> {
    match element.attr(attr) {
        None => Ok(None),
        Some(text) => text.trim().parse::<f64>().map(Some).map_err(|_| {
            crate::err!(
                "{}:{}: <{}> {attr}=\"{text}\" is not a number",
                file.display(),
                element.line,
                element.name
            )
        }),
    }
}

pub fn parse_units(parent: Option<&XmlElement>, file: &Path) -> Result<UnitTable> {
    let mut table = UnitTable::default();
    let Some(parent) = parent else {
        return Ok(table);
    };
    for unit in parent.children_named("Unit") {
        let Some(name) = unit.attr("name") else {
            bail!(
                "{}:{}: <Unit> has no name attribute",
                file.display(),
                unit.line
            );
        };
        let base = match unit.child("BaseUnit") {
            None => None,
            Some(b) => {
                let mut exponents = [0i32; 8];
                for (i, key) in ["kg", "m", "s", "A", "K", "mol", "cd", "rad"]
                    .iter()
                    .enumerate()
                {
                    if let Some(text) = b.attr(key) {
                        exponents[i] = text.trim().parse().map_err(|_| {
                            crate::err!(
                                "{}:{}: <BaseUnit> {key}=\"{text}\" of unit '{name}' is not an integer",
                                file.display(),
                                b.line
                            )
                        })?;
                    }
                }
                Some(BaseUnit {
                    exponents,
                    factor: parse_f64(b, "factor", file)?.unwrap_or(1.0),
                    offset: parse_f64(b, "offset", file)?.unwrap_or(0.0),
                })
            }
        };
        table.insert(name.to_string(), base);
    }
    Ok(table)
}

/// Parses modelDescription.xml; `file` is named in errors.
pub fn parse(file: &Path) -> Result<ModelDescription> {
    let root = xml::parse_file(file)?;
    let where_ = |e: &XmlElement| format!("{}:{}", file.display(), e.line);
    if root.name != "fmiModelDescription" {
        bail!(
            "{}: root element is <{}>, expected <fmiModelDescription>",
            where_(&root),
            root.name
        );
    }
    let version = root.attr("fmiVersion").unwrap_or("");
    if !version.starts_with("2.") {
        bail!(
            "{}: fmiVersion=\"{version}\": cosim loads FMI 2.0 FMUs only",
            where_(&root)
        );
    }
    let guid = root.attr("guid").unwrap_or("").to_string();
    let model_name = root.attr("modelName").unwrap_or("").to_string();
    let Some(cs) = root.child("CoSimulation") else {
        bail!(
            "{}: no <CoSimulation> element: the FMU does not support FMI 2.0 Co-Simulation",
            file.display()
        );
    };
    let Some(model_identifier) = cs.attr("modelIdentifier") else {
        bail!("{}: <CoSimulation> has no modelIdentifier", where_(cs));
    };
    let can_handle_variable_step =
        cs.attr("canHandleVariableCommunicationStepSize") == Some("true");
    let units = parse_units(root.child("UnitDefinitions"), file)?;

    let types = TypeDefinitions::read(&root);
    let (mut default_step_size, mut default_start_time, mut default_stop_time) = (None, None, None);
    if let Some(experiment) = root.child("DefaultExperiment") {
        default_step_size = parse_f64(experiment, "stepSize", file)?;
        default_start_time = parse_f64(experiment, "startTime", file)?;
        default_stop_time = parse_f64(experiment, "stopTime", file)?;
    }

    let mut variables = Vec::new();
    if let Some(list) = root.child("ModelVariables") {
        for (i, sv) in list.children_named("ScalarVariable").enumerate() {
            variables.push(variable(sv, i + 1, &types, &where_)?);
        }
    }
    let output_dependencies = output_dependencies(&root, &where_)?;
    Ok(ModelDescription {
        model_name,
        guid,
        model_identifier: model_identifier.to_string(),
        variables,
        units,
        default_step_size,
        default_start_time,
        default_stop_time,
        output_dependencies,
        can_handle_variable_step,
    })
}

/// What the TypeDefinitions give variables that name a declaredType: the unit of a Real type
/// (used where the variable has none of its own) and the items of an Enumeration type.
struct TypeDefinitions {
    units: HashMap<String, String>,
    enumerations: HashMap<String, Vec<(String, i64)>>,
}

impl TypeDefinitions {
    fn read(root: &XmlElement) -> TypeDefinitions {
        let mut units: HashMap<String, String> = HashMap::new();
        let mut enumerations: HashMap<String, Vec<(String, i64)>> = HashMap::new();
        let simple_types = root.child("TypeDefinitions").into_iter();
        for simple in simple_types.flat_map(|d| d.children_named("SimpleType")) {
            let Some(name) = simple.attr("name") else {
                continue;
            };
            if let Some(unit) = simple.child("Real").and_then(|r| r.attr("unit")) {
                units.insert(name.to_string(), unit.to_string());
            }
            if let Some(enumeration) = simple.child("Enumeration") {
                let items = enumeration
                    .children_named("Item")
                    .filter_map(|item| {
                        let value = item.attr("value")?.trim().parse().ok()?;
                        Some((item.attr("name")?.to_string(), value))
                    })
                    .collect();
                enumerations.insert(name.to_string(), items);
            }
        }
        TypeDefinitions {
            units,
            enumerations,
        }
    }
}

/// One ScalarVariable (`index` is its 1-based position, as ModelStructure counts).
fn variable(
    sv: &XmlElement,
    index: usize,
    types: &TypeDefinitions,
    where_: &dyn Fn(&XmlElement) -> String,
) -> Result<ScalarVariable> {
    let Some(name) = sv.attr("name") else {
        bail!("{}: <ScalarVariable> has no name", where_(sv));
    };
    let vr_text = sv.attr("valueReference").unwrap_or("");
    let value_reference: u32 = vr_text.trim().parse().map_err(|_| {
        crate::err!(
            "{}: variable '{name}': valueReference=\"{vr_text}\" is not an unsigned integer",
            where_(sv)
        )
    })?;
    let causality_text = sv.attr("causality").unwrap_or("local");
    let Some(causality) = Causality::parse(causality_text) else {
        bail!(
            "{}: variable '{name}': causality=\"{causality_text}\" is not an FMI 2.0 causality",
            where_(sv)
        );
    };
    let typed = sv.children.iter().find(|c| {
        matches!(
            c.name.as_str(),
            "Real" | "Integer" | "Boolean" | "String" | "Enumeration"
        )
    });
    let Some(typed) = typed else {
        bail!(
            "{}: variable '{name}' has no Real, Integer, Boolean, String or Enumeration element",
            where_(sv)
        );
    };
    let var_type = match typed.name.as_str() {
        "Real" => VarType::Real,
        "Boolean" => VarType::Boolean,
        "String" => VarType::String,
        // Enumerations travel as fmi2Integer.
        _ => VarType::Integer,
    };
    let unit = typed.attr("unit").map(str::to_string).or_else(|| {
        typed
            .attr("declaredType")
            .and_then(|t| types.units.get(t).cloned())
    });
    let variability = sv.attr("variability").unwrap_or("continuous").to_string();
    let initial_text = sv.attr("initial");
    let Ok(initial) = initial_of(initial_text, causality, &variability) else {
        bail!(
            "{}: variable '{name}': initial=\"{}\" is not exact, approx or calculated",
            where_(sv),
            initial_text.unwrap_or("")
        );
    };
    let enumeration = (typed.name == "Enumeration").then(|| {
        typed
            .attr("declaredType")
            .and_then(|t| types.enumerations.get(t).cloned())
            .unwrap_or_default()
    });
    Ok(ScalarVariable {
        name: name.to_string(),
        value_reference,
        var_type,
        causality,
        variability,
        initial,
        enumeration,
        unit: if var_type == VarType::Real {
            unit
        } else {
            None
        },
        start: typed.attr("start").map(str::to_string),
        description: sv.attr("description").map(str::to_string),
        index,
    })
}

/// ModelStructure's Outputs: each output's direct dependencies (None where not listed).
fn output_dependencies(
    root: &XmlElement,
    where_: &dyn Fn(&XmlElement) -> String,
) -> Result<HashMap<usize, Option<Vec<usize>>>> {
    let mut output_dependencies = HashMap::new();
    if let Some(outputs) = root
        .child("ModelStructure")
        .and_then(|m| m.child("Outputs"))
    {
        for unknown in outputs.children_named("Unknown") {
            let Some(index) = unknown
                .attr("index")
                .and_then(|t| t.trim().parse::<usize>().ok())
            else {
                bail!("{}: <Unknown> without a valid index", where_(unknown));
            };
            let deps = match unknown.attr("dependencies") {
                None => None,
                Some(text) => {
                    let mut list = Vec::new();
                    for word in text.split_whitespace() {
                        list.push(word.parse::<usize>().map_err(|_| {
                            crate::err!(
                                "{}: <Unknown index=\"{index}\"> dependencies contain \"{word}\", not an index",
                                where_(unknown)
                            )
                        })?);
                    }
                    Some(list)
                }
            };
            output_dependencies.insert(index, deps);
        }
    }

    Ok(output_dependencies)
}
