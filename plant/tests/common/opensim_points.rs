//! Comparing this crate's OpenSim muscles with reference points from OpenSim 4.6 itself: running
//! a `tests/opensim/*_points.py` script in the venv (skipped when it cannot import `opensim`),
//! reading its JSON, and recording the largest deviation per quantity against its tolerance.
use std::borrow::Cow;
use std::path::{Path, PathBuf};
use std::process::Command;

use plant::muscle::millard::MillardMuscle;
use plant::muscle::thelen::{FiberDynamics, ThelenMuscle};
use serde_json::Value;

/// The workspace's root.
pub fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// `v[key]` as a number (panics naming the key otherwise).
pub fn number(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} is not a number in {v}"))
}

/// The largest deviation seen per quantity, with where, and its tolerance.
#[derive(Default)]
pub struct Worst {
    rows: Vec<(&'static str, f64, f64, String)>,
}

impl Worst {
    /// Records `error` (NaN counts as infinite) if it is the largest of `what` so far.
    pub fn see(&mut self, what: &'static str, error: f64, tolerance: f64, at: impl Fn() -> String) {
        let error = if error.is_nan() { f64::INFINITY } else { error };
        match self.rows.iter_mut().find(|r| r.0 == what) {
            Some(r) if error > r.1 => {
                r.1 = error;
                r.3 = at();
            }
            Some(_) => {}
            None => self.rows.push((what, error, tolerance, at())),
        }
    }

    /// Prints every quantity's largest deviation, then fails on any above its tolerance.
    pub fn check(&self) {
        for (what, error, tolerance, at) in &self.rows {
            eprintln!("  {what}: largest deviation {error:e} (tolerance {tolerance:e}; {at})");
        }
        for (what, error, tolerance, at) in &self.rows {
            assert!(
                error <= tolerance,
                "{what}: deviation {error:e} > {tolerance:e} at {at}"
            );
        }
    }

    /// The forces (relative to F0), the pennation angle and the tendon length of `ours` against
    /// OpenSim's point `p`.
    pub fn see_forces_and_geometry(
        &mut self,
        ours: &FiberDynamics,
        p: &Value,
        f0: f64,
        force_tolerance: f64,
        geometry_tolerance: f64,
        at: impl Fn() -> String,
    ) {
        for (what, ours, key) in [
            ("tendon force [F0]", ours.tendon_force, "tendon_force"),
            (
                "active fibre force [F0]",
                ours.active_fiber_force,
                "active_fiber_force",
            ),
            (
                "passive fibre force [F0]",
                ours.passive_fiber_force,
                "passive_fiber_force",
            ),
        ] {
            self.see(
                what,
                (ours - number(p, key)).abs() / f0,
                force_tolerance,
                &at,
            );
        }
        self.see(
            "pennation angle [rad]",
            (ours.pennation_angle() - number(p, "pennation_angle")).abs(),
            geometry_tolerance,
            &at,
        );
        self.see(
            "tendon length [m]",
            (ours.tendon_length - number(p, "tendon_length")).abs(),
            geometry_tolerance,
            &at,
        );
    }

    /// `error_and_where(point)` for every point of `points[key]`, as `what`; returns how many.
    fn see_each(
        &mut self,
        points: &Value,
        key: &str,
        what: &'static str,
        tolerance: f64,
        error_and_where: impl Fn(&Value) -> (f64, String),
    ) -> usize {
        let samples = points[key].as_array().unwrap();
        for p in samples {
            let (error, at) = error_and_where(p);
            self.see(what, error, tolerance, || at.clone());
        }
        samples.len()
    }

    /// OpenSim's activation rates (`points["activation"]`) against `rate(point, u, a)`,
    /// relative above 1/s, and its equilibrium fibre lengths (`points["equilibrium"]`) against
    /// `equilibrium(point, a, l_mt)`, to `tolerances` (rates, lengths); `name(point)` says
    /// where. Returns how many rates and equilibria.
    pub fn see_activation_rates_and_equilibria(
        &mut self,
        points: &Value,
        tolerances: (f64, f64),
        name: impl Fn(&Value) -> String,
        rate: impl Fn(&Value, f64, f64) -> f64,
        equilibrium: impl Fn(&Value, f64, f64) -> f64,
    ) -> (usize, usize) {
        let what = "activation rate (relative above 1/s)";
        let rates = self.see_each(points, "activation", what, tolerances.0, |p| {
            let (u, a) = (number(p, "excitation"), number(p, "activation"));
            let expected = number(p, "rate");
            let error = (rate(p, u, a) - expected).abs() / expected.abs().max(1.0);
            (error, format!("{} u {u} a {a}", name(p)))
        });
        let what = "equilibrium fibre length [m]";
        let equilibria = self.see_each(points, "equilibrium", what, tolerances.1, |p| {
            let (a, lmt) = (number(p, "activation"), number(p, "muscle_tendon_length"));
            let error = (equilibrium(p, a, lmt) - number(p, "fiber_length")).abs();
            (error, format!("{} a {a} l_mt {lmt}", name(p)))
        });
        (rates, equilibria)
    }
}

/// A point's (a, l_m, l_mt).
pub fn state(p: &Value) -> (f64, f64, f64) {
    (
        number(p, "activation"),
        number(p, "fiber_length"),
        number(p, "muscle_tendon_length"),
    )
}

/// A muscle rebuilt with another tendon slack length (the clamp samples' copies of the model).
pub trait WithTendonSlackLength: Clone {
    fn with_tendon_slack_length(&self, slack: f64) -> Self;
}

impl WithTendonSlackLength for ThelenMuscle {
    fn with_tendon_slack_length(&self, slack: f64) -> Self {
        let mut parameters = self.parameters().clone();
        parameters.tendon_slack_length = slack;
        ThelenMuscle::new(parameters).unwrap()
    }
}

impl WithTendonSlackLength for MillardMuscle {
    fn with_tendon_slack_length(&self, slack: f64) -> Self {
        let mut parameters = self.parameters().clone();
        parameters.tendon_slack_length = slack;
        MillardMuscle::new(parameters).unwrap()
    }
}

/// `muscle` itself, or with the tendon slack length `slack` when one is given.
pub fn at_slack_length<M: WithTendonSlackLength>(muscle: &M, slack: Option<f64>) -> Cow<'_, M> {
    match slack {
        None => Cow::Borrowed(muscle),
        Some(slack) => Cow::Owned(muscle.with_tendon_slack_length(slack)),
    }
}

/// The sampled states, `points["dynamics"]` at the file's tendon slack lengths, then
/// `points["clamp"]` each with the slack length it was sampled at.
pub fn states_and_slack_lengths(points: &Value) -> impl Iterator<Item = (&Value, Option<f64>)> {
    let dynamics = points["dynamics"].as_array().unwrap();
    let clamp = points["clamp"].as_array().unwrap();
    dynamics.iter().map(|p| (p, None)).chain(
        clamp
            .iter()
            .map(|p| (p, Some(number(p, "tendon_slack_length")))),
    )
}

/// The venv's python, or `None` (with a message) when it cannot import opensim.
fn opensim_python(root: &Path) -> Option<PathBuf> {
    let python = root.join(".venv/bin/python");
    let has_opensim = Command::new(&python)
        .args(["-c", "import opensim"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !has_opensim {
        eprintln!(
            "SKIPPED: {} cannot import opensim (pip install opensim==4.6)",
            python.display()
        );
        return None;
    }
    Some(python)
}

/// Runs `tests/opensim/<script> <model> <output file> <trailing…>` in the venv and returns the
/// JSON it wrote (the file named after `output`, unique per test process); `None` (with a
/// message) when the venv cannot import opensim.
pub fn run_points_script(
    script: &str,
    model: &Path,
    output: &str,
    trailing: &[&str],
) -> Option<Value> {
    let root = workspace_root();
    let python = opensim_python(&root)?;
    let out = std::env::temp_dir().join(format!("{output}_{}.json", std::process::id()));
    let status = Command::new(&python)
        .arg(root.join("tests/opensim").join(script))
        .arg(model)
        .arg(&out)
        .args(trailing)
        .status()
        .unwrap_or_else(|e| panic!("run {script}: {e}"));
    assert!(status.success(), "{script} failed: {status}");
    let text = std::fs::read_to_string(&out).unwrap();
    std::fs::remove_file(&out).ok();
    Some(serde_json::from_str(&text).unwrap())
}
