//! Initialization: the experiment and the parameters in the instantiated state, then, in
//! initialization mode, values propagated through the connections once per component (enough
//! for any acyclic chain), the input file applied at the start time, and the first outputs read.
use super::runtime::{set_parameter, Failure, Runtime};
use super::{Algorithm, RunOptions, Stop, Store};
use crate::import::CallError;
use crate::system::System;

pub(super) fn initialize(
    system: &System,
    options: &RunOptions,
    runtimes: &mut [Runtime],
    store: &mut Store,
) -> Result<(), Stop> {
    let t0 = options.start_time;
    let at = |component: usize, phase: &'static str| {
        move |error: CallError| Failure {
            component,
            time: t0,
            phase,
            error,
        }
    };
    for (rt, component) in runtimes.iter_mut().zip(&system.components) {
        let failed = at(rt.index, "setup");
        rt.instance
            .setup_experiment(t0, Some(options.stop_time))
            .map_err(failed)?;
        for (v, value, origin) in &component.parameters {
            if let Err(error) = set_parameter(&mut rt.instance, v.value_reference, value) {
                return Err(Stop::Error(crate::err!(
                    "component '{}': setting {}={value} ({origin}) failed: {}",
                    component.name,
                    v.name,
                    error.describe()
                )));
            }
        }
    }
    for rt in runtimes.iter_mut() {
        let failed = at(rt.index, "initialization");
        rt.instance.enter_initialization_mode().map_err(failed)?;
    }
    let order = &system.gauss_seidel_order;
    // Outputs first, so that no input is ever set from an output not yet read (in a cycle the
    // first component's inputs would otherwise receive the store's zeros).
    for &i in order {
        read_outputs(&mut runtimes[i], store, t0)?;
    }
    for _ in 0..runtimes.len() {
        for &i in order {
            set_inputs(&mut runtimes[i], store, t0)?;
            read_outputs(&mut runtimes[i], store, t0)?;
        }
    }
    for rt in runtimes.iter_mut() {
        let failed = at(rt.index, "initialization");
        rt.instance.exit_initialization_mode().map_err(failed)?;
    }
    for &i in order {
        if options.settings.algorithm == Algorithm::GaussSeidel {
            set_inputs(&mut runtimes[i], store, t0)?;
        }
        read_outputs(&mut runtimes[i], store, t0)?;
    }
    Ok(())
}

/// Inputs at the start time: the input file's values before an event there.
fn set_inputs(rt: &mut Runtime, store: &Store, t0: f64) -> Result<(), Failure> {
    rt.set_inputs(&store.reals, &store.ints, t0, false)
        .map_err(|error| Failure {
            component: rt.index,
            time: t0,
            phase: "initialization",
            error,
        })
}

fn read_outputs(rt: &mut Runtime, store: &mut Store, t0: f64) -> Result<(), Failure> {
    rt.get_outputs(&mut store.reals, &mut store.ints, &mut store.strings)
        .map_err(|error| Failure {
            component: rt.index,
            time: t0,
            phase: "initialization",
            error,
        })
}
