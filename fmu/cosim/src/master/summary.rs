//! What a run reports: steps, times, each component's doStep time, the recorded columns.
use super::runtime::{termination, Runtime};
use super::{Algorithm, Looping, RunOptions, Store};
use crate::model_description::VarType;
use crate::system::System;
use std::io::Write;
use std::time::{Duration, Instant};

pub struct ComponentTiming {
    pub name: String,
    pub do_step: Duration,
}

pub struct Summary {
    pub steps: u64,
    pub start_time: f64,
    pub stop_time: f64,
    pub step_size: f64,
    pub algorithm: Algorithm,
    pub threads: usize,
    pub wall: Duration,
    pub loop_wall: Duration,
    pub components: Vec<ComponentTiming>,
    pub columns: Vec<String>,
    /// Each column's type (Enumerations are Integer).
    pub column_types: Vec<VarType>,
    /// Column-major recorded values (only with `keep_results`), time first; NaN for Strings.
    pub results: Vec<Vec<f64>>,
    /// With `keep_results`: each String column's values, by its index in `columns`.
    pub string_results: Vec<(usize, Vec<String>)>,
    /// The last recorded row: time, then each column (NaN for a String column).
    pub last_row: Vec<f64>,
    /// Each column's last value as the CSV writes it (Strings as their text).
    pub last_text: Vec<String>,
    /// A component that ended the simulation early (fmi2Discard with fmi2Terminated), and when.
    pub terminated: Option<(String, f64)>,
}

impl Summary {
    /// The summary of a finished run; `times` are the run's start, the step loop's wall time and
    /// the clock's seconds per tick.
    pub(super) fn new(
        system: &System,
        options: &RunOptions,
        runtimes: &[Runtime],
        store: &Store,
        mut looping: Looping,
        threads: usize,
        (wall_begin, loop_wall, seconds_per_tick): (Instant, Duration, f64),
    ) -> Summary {
        let terminated = termination(runtimes).map(|(i, t)| (system.components[i].name.clone(), t));
        let recorder = &mut looping.recorder;
        Summary {
            steps: looping.completed,
            start_time: options.start_time,
            stop_time: terminated.as_ref().map_or(options.stop_time, |&(_, t)| t),
            step_size: options.step_size,
            algorithm: options.settings.algorithm,
            threads,
            wall: wall_begin.elapsed(),
            loop_wall,
            components: runtimes
                .iter()
                .map(|r| ComponentTiming {
                    name: r.instance.name.clone(),
                    do_step: Duration::from_secs_f64(r.step_ticks as f64 * seconds_per_tick),
                })
                .collect(),
            column_types: recorder.columns.iter().map(|c| c.var_type()).collect(),
            last_text: recorder.texts(&store.reals, &store.ints, &store.strings),
            columns: std::mem::take(&mut recorder.names),
            results: recorder.kept.take().unwrap_or_default(),
            string_results: std::mem::take(&mut recorder.kept_strings),
            last_row: std::mem::take(&mut recorder.last_row),
            terminated,
        }
    }

    /// Prints the summary to stdout; a closed stdout (e.g. `| head`) is not an error.
    pub fn print(&self, output: Option<&std::path::Path>) {
        let _ = std::io::stdout().write_all(self.text(output).as_bytes());
    }

    pub fn text(&self, output: Option<&std::path::Path>) -> String {
        use std::fmt::Write as _;
        let mut s = String::new();
        let per_step = self.loop_wall.as_secs_f64() / self.steps.max(1) as f64;
        let _ = writeln!(
            s,
            "{} steps of {} s from {} to {} s ({}, {} thread{}) in {:.3} s wall, {:.3} us per step",
            self.steps,
            self.step_size,
            self.start_time,
            self.stop_time,
            self.algorithm.name(),
            self.threads,
            if self.threads == 1 { "" } else { "s" },
            self.wall.as_secs_f64(),
            per_step * 1e6
        );
        if let Some((component, time)) = &self.terminated {
            let _ = writeln!(
                s,
                "  component '{component}' asked to end the simulation at t={time} (fmi2Discard with fmi2Terminated)"
            );
        }
        let total_fmu: Duration = self.components.iter().map(|c| c.do_step).sum();
        for c in &self.components {
            let _ = writeln!(
                s,
                "  {:<24} doStep {:>10.3} ms  ({:>5.1} % of the step loop)",
                c.name,
                c.do_step.as_secs_f64() * 1e3,
                100.0 * c.do_step.as_secs_f64() / self.loop_wall.as_secs_f64().max(1e-12)
            );
        }
        let overhead = self.loop_wall.saturating_sub(total_fmu);
        let _ = writeln!(
            s,
            "  master (transfer, recording) {:.3} ms, {:.3} us per step",
            overhead.as_secs_f64() * 1e3,
            overhead.as_secs_f64() * 1e6 / self.steps.max(1) as f64
        );
        match output {
            Some(p) => {
                let _ = writeln!(
                    s,
                    "results: {} ({} columns)",
                    p.display(),
                    self.columns.len() + 1
                );
            }
            None => {
                let _ = writeln!(s, "final values at t={}:", self.last_row[0]);
                for (name, v) in self.columns.iter().zip(&self.last_text) {
                    let _ = writeln!(s, "  {name} = {v}");
                }
            }
        }
        s
    }
}
