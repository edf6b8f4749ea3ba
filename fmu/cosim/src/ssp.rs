//! SSP 1.0 system structure files: `.ssp` archives or `.ssd` files with their resources. Only the
//! parts cosim runs are read; parts it cannot honour (nested systems, parameter mappings,
//! non-linear transformations) are refused by name rather than silently ignored.
use crate::error::Result;
use crate::import::{unzip, TempDir};
use crate::model_description::{parse_units, VarType};
use crate::units::{Linear, UnitTable};
use crate::xml::{self, XmlElement};
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, PartialEq)]
pub enum Literal {
    Real(f64),
    Integer(i64),
    Boolean(bool),
    String(String),
}

impl Literal {
    pub fn type_name(&self) -> &'static str {
        match self {
            Literal::Real(_) => "Real",
            Literal::Integer(_) => "Integer",
            Literal::Boolean(_) => "Boolean",
            Literal::String(_) => "String",
        }
    }
}

impl std::fmt::Display for Literal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Literal::Real(v) => write!(f, "{v}"),
            Literal::Integer(v) => write!(f, "{v}"),
            Literal::Boolean(v) => write!(f, "{v}"),
            Literal::String(v) => write!(f, "\"{v}\""),
        }
    }
}

/// A parameter value to apply before initialization.
#[derive(Debug, Clone)]
pub struct Parameter {
    /// Variable name inside its component.
    pub name: String,
    pub value: Literal,
    pub unit: Option<String>,
    /// Units defined where the value came from (an .ssv or the .ssd).
    pub units: UnitTable,
    /// `file:line` of the value, for error messages.
    pub origin: String,
}

#[derive(Debug, Clone)]
pub struct Connector {
    pub name: String,
    pub kind: String,
    pub var_type: Option<VarType>,
    pub unit: Option<String>,
    pub line: usize,
}

#[derive(Debug, Clone)]
pub struct Component {
    pub name: String,
    pub source: String,
    /// Absolute path of the FMU.
    pub fmu_path: PathBuf,
    pub connectors: Vec<Connector>,
    pub parameters: Vec<Parameter>,
    pub line: usize,
}

#[derive(Debug, Clone)]
pub struct Connection {
    pub start_element: String,
    pub start_connector: String,
    pub end_element: String,
    pub end_connector: String,
    pub transformation: Option<Linear>,
    pub suppress_unit_conversion: bool,
    pub line: usize,
}

impl Connection {
    pub fn describe(&self) -> String {
        format!(
            "{}.{} -> {}.{}",
            self.start_element, self.start_connector, self.end_element, self.end_connector
        )
    }
}

#[derive(Debug)]
pub struct SystemStructure {
    /// The .ssp or .ssd the user named.
    pub file: PathBuf,
    /// How the .ssd is named in messages (`x.ssp/SystemStructure.ssd` inside an archive).
    pub shown: String,
    /// The .ssd actually read (inside the unzipped archive for an .ssp).
    pub ssd_path: PathBuf,
    pub name: String,
    pub components: Vec<Component>,
    pub connections: Vec<Connection>,
    pub units: UnitTable,
    pub start_time: Option<f64>,
    pub stop_time: Option<f64>,
    /// A single FMU run as a system of one component: its variables are named without the
    /// component's name (`h`, not `BouncingBall.h`), as fmpy names them.
    pub single_fmu: bool,
    _unzipped: Option<TempDir>,
}

impl SystemStructure {
    /// One FMU as a system of one component named after the file (`BouncingBall.fmu` gives
    /// `BouncingBall`), with no connections and no parameters.
    pub fn single_fmu(path: &Path) -> SystemStructure {
        let name = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "fmu".into());
        let source = path
            .file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        SystemStructure {
            file: path.to_path_buf(),
            shown: path.display().to_string(),
            ssd_path: path.to_path_buf(),
            name: name.clone(),
            components: vec![Component {
                name,
                source,
                fmu_path: path.to_path_buf(),
                connectors: Vec::new(),
                parameters: Vec::new(),
                line: 0,
            }],
            connections: Vec::new(),
            units: UnitTable::default(),
            start_time: None,
            stop_time: None,
            single_fmu: true,
            _unzipped: None,
        }
    }

    pub fn component(&self, name: &str) -> Option<&Component> {
        self.components.iter().find(|c| c.name == name)
    }
}

struct Ctx<'a> {
    /// Name shown in messages for the file being read.
    shown: String,
    file: &'a Path,
    base_dir: &'a Path,
}

impl Ctx<'_> {
    fn at(&self, e: &XmlElement) -> String {
        format!("{}:{}", self.shown, e.line)
    }
}

fn required<'e>(ctx: &Ctx, e: &'e XmlElement, attr: &str) -> Result<&'e str> {
    e.attr(attr)
        .ok_or_else(|| crate::err!("{}: <{}> has no {attr} attribute", ctx.at(e), e.name))
}

fn parse_number(ctx: &Ctx, e: &XmlElement, attr: &str) -> Result<Option<f64>> {
    match e.attr(attr) {
        None => Ok(None),
        Some(text) => text.trim().parse().map(Some).map_err(|_| {
            crate::err!(
                "{}: <{}> {attr}=\"{text}\" is not a number",
                ctx.at(e),
                e.name
            )
        }),
    }
}

fn connector_type(e: &XmlElement) -> (Option<VarType>, Option<String>) {
    for child in &e.children {
        let t = match child.name.as_str() {
            "Real" => VarType::Real,
            "Integer" | "Enumeration" => VarType::Integer,
            "Boolean" => VarType::Boolean,
            "String" => VarType::String,
            _ => continue,
        };
        return (Some(t), child.attr("unit").map(str::to_string));
    }
    (None, None)
}

/// Reads the `<ssv:Parameter>` entries of a ParameterSet element.
fn read_parameter_set(
    ctx: &Ctx,
    set: &XmlElement,
    ssv_units: &UnitTable,
) -> Result<Vec<Parameter>> {
    let mut parameters = Vec::new();
    let Some(list) = set.child("Parameters") else {
        return Ok(parameters);
    };
    for p in list.children_named("Parameter") {
        let name = required(ctx, p, "name")?;
        let Some(typed) = p.children.first() else {
            bail!("{}: parameter '{name}' has no value element", ctx.at(p));
        };
        let text = typed.attr("value").ok_or_else(|| {
            crate::err!(
                "{}: parameter '{name}': <{}> has no value attribute",
                ctx.at(typed),
                typed.name
            )
        })?;
        let bad = |expected: &str| {
            crate::err!(
                "{}: parameter '{name}': value=\"{text}\" is not {expected}",
                ctx.at(typed)
            )
        };
        let value = match typed.name.as_str() {
            "Real" => Literal::Real(text.trim().parse().map_err(|_| bad("a Real number"))?),
            "Integer" => Literal::Integer(text.trim().parse().map_err(|_| bad("an Integer"))?),
            "Boolean" => Literal::Boolean(match text.trim() {
                "true" | "1" => true,
                "false" | "0" => false,
                _ => return Err(bad("a Boolean (true, false, 1, 0)")),
            }),
            "String" => Literal::String(text.to_string()),
            other => bail!(
                "{}: parameter '{name}': <{other}> values are not supported (Real, Integer, Boolean, String are)",
                ctx.at(typed)
            ),
        };
        parameters.push(Parameter {
            name: name.to_string(),
            value,
            unit: typed.attr("unit").map(str::to_string),
            units: ssv_units.clone(),
            origin: ctx.at(typed),
        });
    }
    Ok(parameters)
}

/// Reads `<ssd:ParameterBindings>`: inline values or `.ssv` files; applies `prefix`.
fn read_bindings(ctx: &Ctx, owner: &XmlElement) -> Result<Vec<Parameter>> {
    let mut all = Vec::new();
    let Some(bindings) = owner.child("ParameterBindings") else {
        return Ok(all);
    };
    for binding in bindings.children_named("ParameterBinding") {
        if binding.child("ParameterMapping").is_some() {
            bail!(
                "{}: <ssd:ParameterMapping> is not supported by cosim; bind parameters by name",
                ctx.at(binding)
            );
        }
        if let Some(kind) = binding.attr("type") {
            if kind != "application/x-ssp-parameter-set" {
                bail!(
                    "{}: <ssd:ParameterBinding type=\"{kind}\">: only application/x-ssp-parameter-set is supported",
                    ctx.at(binding)
                );
            }
        }
        let mut parameters = match binding.attr("source") {
            Some(source) => {
                let path = ctx.base_dir.join(source);
                if !path.is_file() {
                    bail!(
                        "{}: <ssd:ParameterBinding source=\"{source}\">: file not found",
                        ctx.at(binding)
                    );
                }
                let root = xml::parse_file(&path)?;
                let ssv_ctx = Ctx {
                    shown: format!("{} ({source})", ctx.shown),
                    file: &path,
                    base_dir: ctx.base_dir,
                };
                if root.name != "ParameterSet" {
                    bail!(
                        "{}: root element is <{}>, expected <ssv:ParameterSet>",
                        ssv_ctx.at(&root),
                        root.name
                    );
                }
                let units = parse_units(root.child("Units"), &path)?;
                read_parameter_set(&ssv_ctx, &root, &units)?
            }
            None => {
                let Some(set) = binding
                    .child("ParameterValues")
                    .and_then(|v| v.child("ParameterSet"))
                else {
                    bail!(
                        "{}: <ssd:ParameterBinding> has neither a source attribute nor inline <ssd:ParameterValues><ssv:ParameterSet>",
                        ctx.at(binding)
                    );
                };
                let units = parse_units(set.child("Units"), ctx.file)?;
                read_parameter_set(ctx, set, &units)?
            }
        };
        if let Some(prefix) = binding.attr("prefix").filter(|p| !p.is_empty()) {
            // SSP: only parameters carrying the prefix apply, with the prefix removed.
            parameters.retain(|p| p.name.starts_with(prefix));
            for p in &mut parameters {
                p.name = p.name[prefix.len()..].to_string();
            }
        }
        all.extend(parameters);
    }
    Ok(all)
}

/// Reads an `.ssp` archive or an `.ssd` file, or an FMU as a system of that one component;
/// what the file is comes from its content ([`crate::source::detect`]), not its name.
pub fn load(path: &Path) -> Result<SystemStructure> {
    if !path.exists() {
        bail!("{}: file not found", path.display());
    }
    let (ssd_path, unzipped, shown) = match crate::source::detect(path)? {
        crate::source::Kind::Fmu => return Ok(SystemStructure::single_fmu(path)),
        crate::source::Kind::Ssp => {
            let dir = unzip(path, "SSP")?;
            let ssd = dir.path.join("SystemStructure.ssd");
            if !ssd.is_file() {
                bail!(
                    "{}: the archive has no SystemStructure.ssd at its root",
                    path.display()
                );
            }
            let shown = format!("{}/SystemStructure.ssd", path.display());
            (ssd, Some(dir), shown)
        }
        crate::source::Kind::Ssd => (path.to_path_buf(), None, path.display().to_string()),
    };
    let base_dir = match ssd_path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() => dir.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let ctx = Ctx {
        shown,
        file: &ssd_path,
        base_dir: &base_dir,
    };
    let root = read_root(&ctx)?;
    let Some(system) = root.child("System") else {
        bail!("{}: no <ssd:System> element", ctx.at(&root));
    };
    let system_name = system.attr("name").unwrap_or("").to_string();
    let mut units = parse_units(root.child("Units"), &ssd_path)?;
    units.merge(&parse_units(system.child("Units"), &ssd_path)?);
    let mut components = read_components(&ctx, system)?;
    if components.is_empty() {
        bail!(
            "{}: system '{system_name}' has no <ssd:Component>",
            ctx.at(system)
        );
    }
    bind_system_parameters(&ctx, system, &mut components)?;
    let connections = read_connections(&ctx, system, &components, &system_name)?;
    let (mut start_time, mut stop_time) = (None, None);
    if let Some(experiment) = root.child("DefaultExperiment") {
        start_time = parse_number(&ctx, experiment, "startTime")?;
        stop_time = parse_number(&ctx, experiment, "stopTime")?;
    }
    Ok(SystemStructure {
        file: path.to_path_buf(),
        shown: ctx.shown.clone(),
        ssd_path,
        name: system_name,
        components,
        connections,
        units,
        start_time,
        stop_time,
        single_fmu: false,
        _unzipped: unzipped,
    })
}

/// The SSD's root element, checked to be an SSP 1.0 SystemStructureDescription.
fn read_root(ctx: &Ctx) -> Result<XmlElement> {
    let root = xml::parse_file(ctx.file).map_err(|e| {
        crate::err!(
            "{}",
            e.0.replace(&ctx.file.display().to_string(), &ctx.shown)
        )
    })?;
    if root.name != "SystemStructureDescription" {
        bail!(
            "{}: root element is <{}>, expected <ssd:SystemStructureDescription>",
            ctx.at(&root),
            root.name
        );
    }
    let version = root.attr("version").unwrap_or("");
    if !(version.starts_with("1.0") || version.starts_with("1.")) {
        bail!(
            "{}: SSP version=\"{version}\": cosim reads SSP 1.0",
            ctx.at(&root)
        );
    }
    Ok(root)
}

/// The system's components with their connectors and own parameter bindings.
fn read_components(ctx: &Ctx, system: &XmlElement) -> Result<Vec<Component>> {
    let mut components: Vec<Component> = Vec::new();
    if let Some(elements) = system.child("Elements") {
        for e in &elements.children {
            match e.name.as_str() {
                "Component" => {}
                "System" => bail!(
                    "{}: nested <ssd:System> '{}' is not supported: flatten the system",
                    ctx.at(e),
                    e.attr("name").unwrap_or("")
                ),
                "SignalDictionaryReference" => bail!(
                    "{}: <ssd:SignalDictionaryReference> is not supported",
                    ctx.at(e)
                ),
                _ => continue,
            }
            let name = required(ctx, e, "name")?;
            let source = required(ctx, e, "source")?;
            if let Some(kind) = e.attr("type") {
                if kind != "application/x-fmu-sharedlibrary" {
                    bail!(
                        "{}: component '{name}' has type=\"{kind}\"; cosim runs application/x-fmu-sharedlibrary (FMUs) only",
                        ctx.at(e)
                    );
                }
            }
            if components.iter().any(|c| c.name == name) {
                bail!("{}: a second component named '{name}'", ctx.at(e));
            }
            let fmu_path = ctx.base_dir.join(source);
            if !fmu_path.is_file() {
                bail!(
                    "{}: component '{name}': source=\"{source}\" not found (looked for {})",
                    ctx.at(e),
                    fmu_path.display()
                );
            }
            let mut connectors = Vec::new();
            if let Some(list) = e.child("Connectors") {
                for c in list.children_named("Connector") {
                    let (var_type, unit) = connector_type(c);
                    connectors.push(Connector {
                        name: required(ctx, c, "name")?.to_string(),
                        kind: required(ctx, c, "kind")?.to_string(),
                        var_type,
                        unit,
                        line: c.line,
                    });
                }
            }
            components.push(Component {
                name: name.to_string(),
                source: source.to_string(),
                fmu_path,
                connectors,
                parameters: read_bindings(ctx, e)?,
                line: e.line,
            });
        }
    }
    Ok(components)
}

/// System-level bindings name variables as Component.variable: each goes to its component.
fn bind_system_parameters(
    ctx: &Ctx,
    system: &XmlElement,
    components: &mut [Component],
) -> Result<()> {
    for p in read_bindings(ctx, system)? {
        let Some((component, variable)) = components
            .iter_mut()
            .find(|c| p.name.starts_with(&format!("{}.", c.name)))
            .map(|c| {
                let v = p.name[c.name.len() + 1..].to_string();
                (c, v)
            })
        else {
            bail!(
                "{}: system parameter '{}' does not start with the name of a component and a dot",
                p.origin,
                p.name
            );
        };
        component.parameters.push(Parameter {
            name: variable,
            ..p
        });
    }

    Ok(())
}

/// The connections between components, with their transformations.
fn read_connections(
    ctx: &Ctx,
    system: &XmlElement,
    components: &[Component],
    system_name: &str,
) -> Result<Vec<Connection>> {
    let mut connections = Vec::new();
    if let Some(list) = system.child("Connections") {
        for c in list.children_named("Connection") {
            let start_connector = required(ctx, c, "startConnector")?.to_string();
            let end_connector = required(ctx, c, "endConnector")?.to_string();
            let (Some(start_element), Some(end_element)) =
                (c.attr("startElement"), c.attr("endElement"))
            else {
                bail!(
                    "{}: connection to the system-level connector '{}' is not supported: connect components directly",
                    ctx.at(c),
                    if c.attr("startElement").is_none() {
                        &start_connector
                    } else {
                        &end_connector
                    }
                );
            };
            for element in [start_element, end_element] {
                if !components.iter().any(|k| k.name == element) {
                    bail!(
                        "{}: connection names element '{element}', which is not a component of system '{system_name}'",
                        ctx.at(c)
                    );
                }
            }
            let mut transformation = None;
            for child in &c.children {
                match child.name.as_str() {
                    "LinearTransformation" => {
                        transformation = Some(Linear {
                            scale: parse_number(ctx, child, "factor")?.unwrap_or(1.0),
                            offset: parse_number(ctx, child, "offset")?.unwrap_or(0.0),
                        })
                    }
                    "BooleanMappingTransformation"
                    | "IntegerMappingTransformation"
                    | "EnumerationMappingTransformation" => bail!(
                        "{}: <ssc:{}> is not supported (ssc:LinearTransformation is)",
                        ctx.at(child),
                        child.name
                    ),
                    _ => {}
                }
            }
            connections.push(Connection {
                start_element: start_element.to_string(),
                start_connector,
                end_element: end_element.to_string(),
                end_connector,
                transformation,
                suppress_unit_conversion: c.attr("suppressUnitConversion") == Some("true"),
                line: c.line,
            });
        }
    }

    Ok(connections)
}
