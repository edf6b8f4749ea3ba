//! modelDescription.xml and documentation/index.html, generated from the declaration.

use crate::model::{Model, ModelInfo};
use crate::units;
use crate::variable::{
    Causality, Declaration, Initial, StartValue, VarType, Variability, Variable,
};
use quick_xml::escape::escape;
use std::fmt::Write;
use std::sync::Mutex;

/// The log categories every FMU of this layer understands (fmi2SetDebugLogging).
pub const LOG_CATEGORIES: [(&str, &str); 5] = [
    ("logStatusWarning", "Messages with status fmi2Warning"),
    ("logStatusDiscard", "Messages with status fmi2Discard"),
    ("logStatusError", "Messages with status fmi2Error"),
    ("logStatusFatal", "Messages with status fmi2Fatal"),
    ("logAll", "All messages, including calls and progress"),
];

const GUID_PLACEHOLDER: &str = "@GUID@";

fn number(x: f64) -> String {
    format!("{x:?}")
}

fn variability(v: Variability) -> &'static str {
    match v {
        Variability::Constant => "constant",
        Variability::Fixed => "fixed",
        Variability::Tunable => "tunable",
        Variability::Discrete => "discrete",
        Variability::Continuous => "continuous",
    }
}

fn initial(i: Initial) -> &'static str {
    match i {
        Initial::Exact => "exact",
        Initial::Approx => "approx",
        Initial::Calculated => "calculated",
    }
}

fn scalar_variable(xml: &mut String, v: &Variable) {
    let _ = write!(
        xml,
        "    <ScalarVariable name=\"{}\" valueReference=\"{}\" description=\"{}\" causality=\"{}\" variability=\"{}\"",
        escape(&v.name),
        v.value_reference,
        escape(&v.description),
        v.causality.name(),
        variability(v.variability)
    );
    if let Some(i) = v.initial {
        let _ = write!(xml, " initial=\"{}\"", initial(i));
    }
    xml.push_str(">\n      <");
    xml.push_str(v.var_type.name());
    if let Some(unit) = &v.unit {
        let _ = write!(xml, " unit=\"{}\"", escape(unit));
    }
    let bound = |x: f64| {
        if v.var_type == VarType::Integer {
            format!("{}", x as i64)
        } else {
            number(x)
        }
    };
    if let Some(min) = v.min {
        let _ = write!(xml, " min=\"{}\"", bound(min));
    }
    if let Some(max) = v.max {
        let _ = write!(xml, " max=\"{}\"", bound(max));
    }
    match &v.start {
        Some(StartValue::Real(x)) => {
            let _ = write!(xml, " start=\"{}\"", number(*x));
        }
        Some(StartValue::Integer(x)) => {
            let _ = write!(xml, " start=\"{x}\"");
        }
        Some(StartValue::Boolean(x)) => {
            let _ = write!(xml, " start=\"{x}\"");
        }
        Some(StartValue::String(x)) => {
            let _ = write!(xml, " start=\"{}\"", escape(x));
        }
        None => {}
    }
    xml.push_str("/>\n    </ScalarVariable>\n");
}

fn index_list(indices: &[usize]) -> String {
    let mut sorted: Vec<usize> = indices.iter().map(|i| i + 1).collect();
    sorted.sort_unstable();
    sorted.dedup();
    sorted
        .iter()
        .map(|i| i.to_string())
        .collect::<Vec<_>>()
        .join(" ")
}

/// The GUID: a hash of the description itself, so it changes whenever a variable does. Two
/// FNV-1a 64-bit hashes (different offset bases) give its 128 bits: it only has to tell builds
/// apart, and every fmi2Instantiate computes it, so it must be cheap (a cryptographic hash
/// would be a visible part of a short co-simulation).
fn guid_of(xml_without_guid: &str) -> String {
    let fnv1a = |offset: u64| {
        xml_without_guid.bytes().fold(offset, |hash, b| {
            (hash ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
        })
    };
    let (high, low) = (fnv1a(0xcbf2_9ce4_8422_2325), fnv1a(0x6c62_272e_07bb_0142));
    let h = format!("{high:016x}{low:016x}");
    format!(
        "{{{}-{}-{}-{}-{}}}",
        &h[0..8],
        &h[8..12],
        &h[12..16],
        &h[16..20],
        &h[20..32]
    )
}

fn render(info: &ModelInfo, declaration: &Declaration) -> Result<String, String> {
    declaration
        .validate()
        .map_err(|e| format!("{}: {e}", info.model_identifier))?;
    let mut xml = String::with_capacity(16 * 1024);
    let _ = write!(
        xml,
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<fmiModelDescription fmiVersion=\"2.0\" modelName=\"{id}\" guid=\"{GUID_PLACEHOLDER}\" description=\"{}\" generationTool=\"musculoskeletal-fmu {}\" variableNamingConvention=\"structured\">\n",
        escape(info.description.as_ref()),
        env!("CARGO_PKG_VERSION"),
        id = escape(info.model_identifier.as_ref()),
    );
    let _ = writeln!(
        xml,
        "  <CoSimulation modelIdentifier=\"{}\" needsExecutionTool=\"false\" canHandleVariableCommunicationStepSize=\"true\" canInterpolateInputs=\"false\" maxOutputDerivativeOrder=\"0\" canRunAsynchronuously=\"false\" canBeInstantiatedOnlyOncePerProcess=\"false\" canNotUseMemoryManagementFunctions=\"true\" canGetAndSetFMUstate=\"true\" canSerializeFMUstate=\"true\" providesDirectionalDerivative=\"false\"/>",
        escape(info.model_identifier.as_ref())
    );

    let mut unit_names: Vec<&str> = declaration
        .variables
        .iter()
        .filter_map(|v| v.unit.as_deref())
        .collect();
    unit_names.sort_unstable();
    unit_names.dedup();
    if !unit_names.is_empty() {
        xml.push_str("  <UnitDefinitions>\n");
        for name in unit_names {
            let base = units::parse(name).map_err(|e| format!("{}: {e}", info.model_identifier))?;
            let _ = write!(xml, "    <Unit name=\"{}\">\n      <BaseUnit", escape(name));
            for (e, n) in base.exponents.iter().zip(units::BASE_UNIT_NAMES) {
                if *e != 0 {
                    let _ = write!(xml, " {n}=\"{e}\"");
                }
            }
            if base.factor != 1.0 {
                let _ = write!(xml, " factor=\"{}\"", number(base.factor));
            }
            xml.push_str("/>\n    </Unit>\n");
        }
        xml.push_str("  </UnitDefinitions>\n");
    }

    xml.push_str("  <LogCategories>\n");
    for (name, description) in LOG_CATEGORIES {
        let _ = writeln!(
            xml,
            "    <Category name=\"{name}\" description=\"{description}\"/>"
        );
    }
    xml.push_str("  </LogCategories>\n");

    let e = &info.default_experiment;
    let _ = write!(
        xml,
        "  <DefaultExperiment startTime=\"{}\" stopTime=\"{}\" stepSize=\"{}\"",
        number(e.start_time),
        number(e.stop_time),
        number(e.step_size)
    );
    if let Some(t) = e.tolerance {
        let _ = write!(xml, " tolerance=\"{}\"", number(t));
    }
    xml.push_str("/>\n");

    xml.push_str("  <ModelVariables>\n");
    for (i, v) in declaration.variables.iter().enumerate() {
        let _ = writeln!(xml, "    <!-- index {} -->", i + 1);
        scalar_variable(&mut xml, v);
    }
    xml.push_str("  </ModelVariables>\n  <ModelStructure>\n");

    let outputs: Vec<(usize, &Variable)> = declaration
        .variables
        .iter()
        .enumerate()
        .filter(|(_, v)| v.causality == Causality::Output)
        .collect();
    if !outputs.is_empty() {
        xml.push_str("    <Outputs>\n");
        for (i, v) in &outputs {
            let _ = writeln!(
                xml,
                "      <Unknown index=\"{}\" dependencies=\"{}\"/>",
                i + 1,
                index_list(&v.feedthrough)
            );
        }
        xml.push_str("    </Outputs>\n");
    }
    let initial_unknowns: Vec<(usize, &Variable)> = declaration
        .variables
        .iter()
        .enumerate()
        .filter(|(_, v)| {
            (v.causality == Causality::Output
                && matches!(
                    v.effective_initial(),
                    Some(Initial::Approx | Initial::Calculated)
                ))
                || v.causality == Causality::CalculatedParameter
        })
        .collect();
    if !initial_unknowns.is_empty() {
        xml.push_str("    <InitialUnknowns>\n");
        for (i, v) in &initial_unknowns {
            let _ = write!(xml, "      <Unknown index=\"{}\"", i + 1);
            if let Some(deps) = &v.initial_dependencies {
                let _ = write!(xml, " dependencies=\"{}\"", index_list(deps));
            }
            xml.push_str("/>\n");
        }
        xml.push_str("    </InitialUnknowns>\n");
    }
    xml.push_str("  </ModelStructure>\n</fmiModelDescription>\n");
    Ok(xml)
}

/// The modelDescription.xml of a model.
pub fn model_description<M: Model>() -> Result<String, String> {
    let (info, declaration, _) = M::configure(None)?;
    model_description_of(&info, &declaration)
}

/// The modelDescription.xml of a model given by its info and declaration.
pub fn model_description_of(info: &ModelInfo, declaration: &Declaration) -> Result<String, String> {
    let xml = render(info, declaration)?;
    let guid = guid_of(&xml);
    Ok(xml.replacen(GUID_PLACEHOLDER, &guid, 1))
}

/// The GUID of a model (the one in its modelDescription.xml).
pub fn guid(info: &ModelInfo, declaration: &Declaration) -> Result<String, String> {
    // Every fmi2Instantiate checks the GUID: the last model's is kept, so that a repeated
    // instantiation compares the declaration instead of rendering and hashing its XML again.
    type Kept = Option<(ModelInfo, Declaration, String)>;
    static LAST: Mutex<Kept> = Mutex::new(None);
    let mut last = LAST.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((i, d, g)) = last.as_ref() {
        if i == info && d == declaration {
            return Ok(g.clone());
        }
    }
    let guid = render(info, declaration).map(|xml| guid_of(&xml))?;
    *last = Some((info.clone(), declaration.clone(), guid.clone()));
    Ok(guid)
}

/// documentation/index.html: the equations and a table of the variables.
pub fn documentation_of(info: &ModelInfo, declaration: &Declaration) -> String {
    let mut html = String::new();
    let _ = write!(
        html,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head><meta charset=\"utf-8\"><title>{id}</title>\n<style>body{{font-family:sans-serif;max-width:60em;margin:2em auto}}table{{border-collapse:collapse}}td,th{{border:1px solid #999;padding:2px 6px;text-align:left}}pre{{background:#f4f4f4;padding:1em;white-space:pre-wrap}}</style></head>\n<body>\n<h1>{id}</h1>\n<p>{}</p>\n<h2>Equations and choices</h2>\n<pre>{}</pre>\n<h2>Variables</h2>\n<table>\n<tr><th>name</th><th>causality</th><th>variability</th><th>type</th><th>unit</th><th>start</th><th>min</th><th>max</th><th>description</th></tr>\n",
        escape(info.description.as_ref()),
        escape(info.documentation.as_ref()),
        id = escape(info.model_identifier.as_ref()),
    );
    let opt = |x: Option<f64>| x.map(number).unwrap_or_default();
    for v in &declaration.variables {
        let start = match &v.start {
            Some(StartValue::Real(x)) => number(*x),
            Some(StartValue::Integer(x)) => x.to_string(),
            Some(StartValue::Boolean(x)) => x.to_string(),
            Some(StartValue::String(x)) => x.clone(),
            None => String::new(),
        };
        let _ = writeln!(
            html,
            "<tr><td><code>{}</code></td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            escape(&v.name),
            v.causality.name(),
            variability(v.variability),
            v.var_type.name(),
            escape(v.unit.as_deref().unwrap_or("")),
            escape(&start),
            opt(v.min),
            opt(v.max),
            escape(&v.description)
        );
    }
    html.push_str("</table>\n</body>\n</html>\n");
    html
}
