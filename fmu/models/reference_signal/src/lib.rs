//! `ReferenceSignal.fmu`: the piecewise constant (Fig. 2) and piecewise linear (Fig. 4)
//! joint-angle references of the elbow paper, with their derivatives. See
//! [`controllers::reference`].

use controllers::reference::PiecewiseReference;
use fmu::{
    Context, Declaration, DefaultExperiment, Integer, Model, ModelError, ModelInfo, Real, Values,
};

/// Largest number of segments.
pub const MAX_SEGMENTS: usize = 8;

pub struct ReferenceSignal {
    shape: Integer,
    segments: Integer,
    start_value: Real,
    times: [Real; MAX_SEGMENTS],
    levels: [Real; MAX_SEGMENTS],
    slopes: [Real; MAX_SEGMENTS],
    outputs: [Real; 4],
    reference: Option<PiecewiseReference>,
}

const DOCUMENTATION: &str = "\
Joint-angle references of Fazekas, Szederkenyi and Hangos, 'Linear and nonlinear control of
musculoskeletal systems', section 3: piecewise constant (Fig. 2) and piecewise linear (Fig. 4).

Segment i (i = 0 .. segments-1) starts at t_i (increasing; before t_0 the first segment holds):
  shape = 0, piecewise constant: alpha_ref(t) = level_i                 t_i <= t < t_{i+1}
  shape = 1, piecewise linear:   alpha_ref(t) = alpha_ref(t_i) + slope_i (t - t_i),
                                 alpha_ref(t_0) = alpha_start (continuous polyline)
Outputs alpha_ref and its derivatives alpha_ref_d1 (0 or slope_i), alpha_ref_d2 = alpha_ref_d3
= 0 (the impulses at the corners are not represented), all at the FMU's current time: set at
initialization for the start time and after each doStep for its end.

Defaults (shape 0): 0.5 rad, a step to 1.5 rad at 0.25 s and to 1.0 rad at 2.25 s (the paper
gives Fig. 2 but not its numbers). Fig. 4 (shape 1): alpha_start = 0.5, t = 0, 0.25, 1.25, 1.5,
2.25 s, slopes 0, 1, 0, -1, 0 rad/s. Times, levels and slopes of segments beyond 'segments'
are ignored; bad ones (non-increasing times, NaN) are refused at initialization by name.
Levels and alpha_start are elbow angles: fmi2SetReal refuses them outside [0, pi).";

fn error(e: impl std::fmt::Display) -> ModelError {
    ModelError::Error(e.to_string())
}

impl ReferenceSignal {
    fn build(&self, v: &Values) -> Result<PiecewiseReference, ModelError> {
        let n = v[self.segments] as usize;
        let times: Vec<f64> = self.times[..n].iter().map(|h| v[*h]).collect();
        match v[self.shape] {
            0 => {
                let levels: Vec<f64> = self.levels[..n].iter().map(|h| v[*h]).collect();
                PiecewiseReference::constant(&times, &levels).map_err(error)
            }
            1 => {
                let slopes: Vec<f64> = self.slopes[..n].iter().map(|h| v[*h]).collect();
                PiecewiseReference::linear(v[self.start_value], &times, &slopes).map_err(error)
            }
            other => Err(ModelError::Error(format!(
                "shape = {other}: expected 0 (piecewise constant) or 1 (piecewise linear)"
            ))),
        }
    }

    fn write(&self, v: &mut Values, t: f64) {
        if let Some(r) = &self.reference {
            let d = r.evaluate(t);
            for (h, value) in self
                .outputs
                .iter()
                .zip([d.value, d.first, d.second, d.third])
            {
                v[*h] = value;
            }
        }
    }
}

impl Model for ReferenceSignal {
    type Snapshot = ();

    fn info() -> ModelInfo {
        ModelInfo::new(
            "ReferenceSignal",
            "Piecewise constant or piecewise linear joint-angle reference with its derivatives (Figs. 2 and 4)",
            DOCUMENTATION,
            DefaultExperiment::until(4.0, 1e-3),
        )
    }

    fn declare(d: &mut Declaration) -> Self {
        let shape: Integer = d
            .integer(
                "shape",
                "0: piecewise constant (Fig. 2), 1: piecewise linear (Fig. 4)",
            )
            .parameter()
            .range(0.0, 1.0)
            .start(0)
            .into();
        let segments: Integer = d
            .integer("segments", "Number of segments used")
            .parameter()
            .range(1.0, MAX_SEGMENTS as f64)
            .start(3)
            .into();
        // Levels are elbow angles: within the joint's range [0, pi).
        let start_value: Real = d
            .real(
                "alpha_start",
                "Value at t_0 of the piecewise linear reference",
            )
            .parameter()
            .unit("rad")
            .min(0.0)
            .below(std::f64::consts::PI)
            .start(0.5)
            .into();
        let default_times = [0.0, 0.25, 2.25, 3.0, 4.0, 5.0, 6.0, 7.0];
        let default_levels = [0.5, 1.5, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0];
        let default_slopes = [0.0; MAX_SEGMENTS];
        let times = std::array::from_fn(|i| {
            d.real(&format!("t_{i}"), &format!("Start time of segment {i}"))
                .parameter()
                .unit("s")
                .start(default_times[i])
                .into()
        });
        let levels = std::array::from_fn(|i| {
            d.real(
                &format!("level_{i}"),
                &format!("Level of segment {i} (piecewise constant)"),
            )
            .parameter()
            .unit("rad")
            .min(0.0)
            .below(std::f64::consts::PI)
            .start(default_levels[i])
            .into()
        });
        let slopes = std::array::from_fn(|i| {
            d.real(
                &format!("slope_{i}"),
                &format!("Slope of segment {i} (piecewise linear)"),
            )
            .parameter()
            .unit("rad/s")
            .start(default_slopes[i])
            .into()
        });
        let spec = [
            ("alpha_ref", "rad", "Reference joint angle"),
            (
                "alpha_ref_d1",
                "rad/s",
                "First time derivative of the reference",
            ),
            (
                "alpha_ref_d2",
                "rad/s2",
                "Second time derivative of the reference",
            ),
            (
                "alpha_ref_d3",
                "rad/s3",
                "Third time derivative of the reference",
            ),
        ];
        let outputs = std::array::from_fn(|i| {
            let (name, unit, what) = spec[i];
            d.real(name, what).output().unit(unit).into()
        });
        Self {
            shape,
            segments,
            start_value,
            times,
            levels,
            slopes,
            outputs,
            reference: None,
        }
    }

    fn initialize(&mut self, v: &mut Values, context: &Context) -> Result<(), ModelError> {
        self.reference = Some(self.build(v)?);
        self.write(v, context.start_time);
        Ok(())
    }

    fn do_step(&mut self, v: &mut Values, t: f64, h: f64, _: &Context) -> Result<(), ModelError> {
        self.write(v, t + h);
        Ok(())
    }

    fn snapshot(&self) {}

    fn restore(&mut self, v: &Values, _: &()) -> Result<(), ModelError> {
        self.reference = Some(self.build(v)?);
        Ok(())
    }
}

fmu::export_fmu!(ReferenceSignal);
