//! Building a run: which variables each component reads after a step (connected or recorded
//! outputs), the flat store's layout (one contiguous range per component and type), the
//! recorded columns, the input file's signals, and the instances with their tables.
use super::record::Column;
use super::runtime::Runtime;
use super::RunOptions;
use crate::error::Result;
use crate::import::FmuInstance;
use crate::input_file::ComponentInputs;
use crate::model_description::{Causality, ScalarVariable, VarType};
use crate::system::{Link, System};
use std::ops::Range;

/// What `build` sets up.
pub(super) struct Built {
    pub(super) runtimes: Vec<Runtime>,
    /// Store sizes: reals, ints (Integer and Boolean), strings.
    pub(super) sizes: [usize; 3],
    pub(super) columns: Vec<Column>,
    pub(super) names: Vec<String>,
}

/// Builds the store layout and the per-component tables, and instantiates every component.
pub(super) fn build(system: &System, options: &RunOptions) -> Result<Built> {
    let recorded = recorded_variables(system, options)?;
    let layout = Layout::new(system, &recorded);
    let (columns, names) = columns(system, &recorded, &layout);
    let file_inputs = bind_input_file(system, options)?;
    let mut runtimes = Vec::with_capacity(system.components.len());
    for (i, inputs) in file_inputs.into_iter().enumerate() {
        runtimes.push(runtime(system, i, &layout, options, inputs)?);
    }
    Ok(Built {
        runtimes,
        sizes: layout.sizes(),
        columns,
        names,
    })
}

/// The variables to record: those named, or every output.
fn recorded_variables(
    system: &System,
    options: &RunOptions,
) -> Result<Vec<(usize, ScalarVariable)>> {
    let mut recorded = Vec::new();
    if options.settings.record.is_empty() {
        for (i, c) in system.components.iter().enumerate() {
            for v in &c.model().variables {
                if v.causality == Causality::Output {
                    recorded.push((i, v.clone()));
                }
            }
        }
    } else {
        for path in &options.settings.record {
            let (i, v) = system
                .find_variable(path)
                .map_err(|e| crate::err!("--record {}", e.0))?;
            recorded.push((i, v));
        }
    }
    Ok(recorded)
}

/// The connection that sets input `vr` of component `i`, if any.
fn link_into(system: &System, i: usize, vr: u32, t: VarType) -> Option<&Link> {
    system
        .links
        .iter()
        .find(|l| l.to_component == i && l.to.value_reference == vr && l.to.var_type == t)
}

/// Index of a type's lists: Real, Integer, Boolean, String.
fn kind(t: VarType) -> usize {
    match t {
        VarType::Real => 0,
        VarType::Integer => 1,
        VarType::Boolean => 2,
        VarType::String => 3,
    }
}

/// Per component and type: the value references it reads after each step, and where they
/// start in the store. Integers and Booleans share the `ints` store.
struct Layout {
    reads: Vec<[Vec<u32>; 4]>,
    base: Vec<[usize; 4]>,
    sizes: [usize; 3],
}

impl Layout {
    fn new(system: &System, recorded: &[(usize, ScalarVariable)]) -> Layout {
        let n = system.components.len();
        let mut reads: Vec<[Vec<u32>; 4]> = vec![Default::default(); n];
        let mut add = |i: usize, v: &ScalarVariable| {
            let list = &mut reads[i][kind(v.var_type)];
            if !list.contains(&v.value_reference) {
                list.push(v.value_reference);
            }
        };
        for l in &system.links {
            add(l.from_component, &l.from);
        }
        for (i, v) in recorded {
            // A connected input is recorded from its source.
            let connected = link_into(system, *i, v.value_reference, v.var_type).is_some();
            if !(v.causality == Causality::Input && connected) {
                add(*i, v);
            }
        }
        let mut base = vec![[0; 4]; n];
        let mut sizes = [0; 3];
        for i in 0..n {
            for (k, store) in [(0, 0), (1, 1), (2, 1), (3, 2)] {
                base[i][k] = sizes[store];
                sizes[store] += reads[i][k].len();
            }
        }
        Layout { reads, base, sizes }
    }

    fn sizes(&self) -> [usize; 3] {
        self.sizes
    }

    fn range(&self, i: usize, t: VarType) -> Range<usize> {
        let k = kind(t);
        self.base[i][k]..self.base[i][k] + self.reads[i][k].len()
    }

    fn slot(&self, i: usize, vr: u32, t: VarType) -> usize {
        let k = kind(t);
        let position = self.reads[i][k].iter().position(|&x| x == vr);
        self.base[i][k] + position.expect("slot allocated in Layout::new")
    }
}

/// The recorded columns and their names.
fn columns(
    system: &System,
    recorded: &[(usize, ScalarVariable)],
    layout: &Layout,
) -> (Vec<Column>, Vec<String>) {
    let mut columns = Vec::new();
    let mut names = Vec::new();
    for (i, v) in recorded {
        names.push(system.variable_name(*i, &v.name));
        let link = link_into(system, *i, v.value_reference, v.var_type);
        let column = match (v.causality, link) {
            (Causality::Input, Some(l)) => {
                let s = layout.slot(l.from_component, l.from.value_reference, l.from.var_type);
                match v.var_type {
                    VarType::Real => Column::Derived(s, l.transform.scale, l.transform.offset),
                    VarType::Integer => Column::Integer(s),
                    VarType::Boolean => Column::Boolean(s),
                    VarType::String => unreachable!("String links are refused in resolve"),
                }
            }
            _ => {
                let s = layout.slot(*i, v.value_reference, v.var_type);
                match v.var_type {
                    VarType::Real => Column::Real(s),
                    VarType::Integer => Column::Integer(s),
                    VarType::Boolean => Column::Boolean(s),
                    VarType::String => Column::Str(s),
                }
            }
        };
        columns.push(column);
    }
    (columns, names)
}

/// Component i's instance and tables.
fn runtime(
    system: &System,
    i: usize,
    layout: &Layout,
    options: &RunOptions,
    file_inputs: Option<ComponentInputs>,
) -> Result<Runtime> {
    let c = &system.components[i];
    let instance = FmuInstance::new(c.fmu.clone(), &c.name, options.settings.fmu_logging)?;
    let reads = &layout.reads[i];
    let mut rt = Runtime {
        index: i,
        instance,
        fmu_file: (c.fmu.path.file_name().unwrap_or_default())
            .to_string_lossy()
            .into_owned(),
        real_range: layout.range(i, VarType::Real),
        real_get_vrs: reads[0].clone(),
        int_range: layout.range(i, VarType::Integer),
        int_get_vrs: reads[1].clone(),
        bool_range: layout.range(i, VarType::Boolean),
        bool_get_vrs: reads[2].clone(),
        string_range: layout.range(i, VarType::String),
        string_get_vrs: reads[3].clone(),
        real_set_vrs: Vec::new(),
        real_set_from: Vec::new(),
        real_set_buf: Vec::new(),
        int_set_vrs: Vec::new(),
        int_set_from: Vec::new(),
        int_set_buf: Vec::new(),
        bool_set_vrs: Vec::new(),
        bool_set_from: Vec::new(),
        bool_set_buf: Vec::new(),
        file_inputs,
        step_ticks: 0,
        terminated_at: None,
    };
    for l in system.links.iter().filter(|l| l.to_component == i) {
        let s = layout.slot(l.from_component, l.from.value_reference, l.from.var_type);
        let vr = l.to.value_reference;
        match l.to.var_type {
            VarType::Real => {
                rt.real_set_vrs.push(vr);
                rt.real_set_from
                    .push((s, l.transform.scale, l.transform.offset));
            }
            VarType::Integer => {
                rt.int_set_vrs.push(vr);
                rt.int_set_from.push(s);
            }
            _ => {
                rt.bool_set_vrs.push(vr);
                rt.bool_set_from.push(s);
            }
        }
    }
    rt.real_set_buf = vec![0.0; rt.real_set_vrs.len()];
    rt.int_set_buf = vec![0; rt.int_set_vrs.len()];
    rt.bool_set_buf = vec![0; rt.bool_set_vrs.len()];
    Ok(rt)
}

/// Binds each column of the input file to the input it names, per component.
fn bind_input_file(system: &System, options: &RunOptions) -> Result<Vec<Option<ComponentInputs>>> {
    let mut bound: Vec<Option<ComponentInputs>> =
        (0..system.components.len()).map(|_| None).collect();
    let Some(file) = &options.settings.input_file else {
        return Ok(bound);
    };
    for (column, (name, _)) in file.columns.iter().enumerate() {
        let (i, v) = system
            .find_variable(name)
            .map_err(|e| crate::err!("--input-file {}: column {}", file.shown, e.0))?;
        if let Some(l) = link_into(system, i, v.value_reference, v.var_type) {
            bail!(
                "--input-file {}: column '{name}' names an input that connection {} already sets",
                file.shown,
                l.description
            );
        }
        let signal = file.signal(column, i, &v)?;
        bound[i]
            .get_or_insert_with(|| ComponentInputs::new(file.clone()))
            .add(signal);
    }
    Ok(bound)
}
