//! `Motion.fmu`: a smooth periodic joint motion with its velocity and acceleration, for the
//! inverse dynamics of the three-step algorithm: by default the elbow flexion and extension of
//! Fig. 7 of Ueda et al. (0 -> 90 deg -> 0 in 4 s), the other coordinates of the right-forearm
//! model held.

use std::f64::consts::PI;

use fmu::{Context, Declaration, DefaultExperiment, Model, ModelError, ModelInfo, Real, Values};
use plant::arm::ArmModel;

struct CoordinateVars {
    name: String,
    range: [f64; 2],
    /// q0_<c> [rad]: the angle at t = 0 (and at every multiple of the period).
    start_angle: Real,
    /// amplitude_<c> [rad]: the excursion reached at half the period.
    amplitude: Real,
    angle: Real,
    velocity: Real,
    acceleration: Real,
}

pub struct Motion {
    coordinates: Vec<CoordinateVars>,
    period: Real,
}

const DOCUMENTATION: &str = "\
A raised-cosine motion of every coordinate of the right-forearm model
(plant/models/forearm.toml: elbow_flexion, pronation, wrist_flexion, wrist_deviation):

  q(t)   = q0 + A (1 - cos(w t)) / 2,   w = 2 pi / T
  qd(t)  = A w sin(w t) / 2
  qdd(t) = A w^2 cos(w t) / 2

per coordinate with its own q0_<c> and amplitude_<c> (A), one period T for all. It goes from q0
to q0 + A at T/2 and back at T, and repeats: smooth (every derivative continuous), as the
inverse dynamics tau0 = M(q) qdd + C(q, qd) qd + G(q) of the three-step algorithm needs (a
piecewise-linear reference has impulsive accelerations). The paper's Fig. 7 shows the elbow
flexion and extension without numbers; the defaults are elbow 0 -> 90 deg -> 0 in T = 4 s (the
time axis of Fig. 8), the other coordinates at 0 (neutral forearm, straight wrist); the
experiments of section V.B did one flexion and extension in 2 s (set period = 2).
The raised cosine starts at rest (qd = 0) but with qdd = A w^2 / 2, not 0: a choice; a
minimum-jerk profile would start at rest in acceleration too.

Outputs are the values at the FMU's current time: at initialization for the start time and after
each doStep for its end. q0 and q0 + A must lie in the coordinate's range (refused at
initialization, by name).";

impl Motion {
    fn evaluate(&self, v: &mut Values, t: f64) {
        let w = 2.0 * PI / v[self.period];
        for c in &self.coordinates {
            let a = v[c.amplitude];
            v[c.angle] = v[c.start_angle] + 0.5 * a * (1.0 - (w * t).cos());
            v[c.velocity] = 0.5 * a * w * (w * t).sin();
            v[c.acceleration] = 0.5 * a * w * w * (w * t).cos();
        }
    }
}

impl Model for Motion {
    type Snapshot = ();

    fn info() -> ModelInfo {
        ModelInfo::new(
            "Motion",
            "Raised-cosine joint motion with velocities and accelerations (default: elbow flexion 0 -> 90 deg -> 0 in 4 s, Fig. 7 of Ueda et al.)",
            DOCUMENTATION,
            DefaultExperiment::until(4.0, 1e-2),
        )
    }

    fn declare(d: &mut Declaration) -> Self {
        let model = ArmModel::default_forearm();
        let period: Real = d
            .real("period", "Period T of the motion (flexion and extension)")
            .parameter()
            .unit("s")
            .min(1e-3)
            .start(4.0)
            .into();
        let coordinates = model
            .coordinate_names()
            .iter()
            .zip(model.coordinate_ranges())
            .map(|(name, range)| {
                let default_amplitude = if *name == "elbow_flexion" {
                    PI / 2.0
                } else {
                    0.0
                };
                let start_angle: Real = d
                    .real(&format!("q0_{name}"), &format!("Angle of {name} at t = 0"))
                    .parameter()
                    .unit("rad")
                    .range(range[0], range[1])
                    .start(0.0f64.clamp(range[0], range[1]))
                    .into();
                // q0 + amplitude must lie in the range (checked at initialization), so the
                // excursion is at most the range's width either way.
                let width = range[1] - range[0];
                let amplitude: Real = d
                    .real(
                        &format!("amplitude_{name}"),
                        &format!("Excursion of {name} at half the period"),
                    )
                    .parameter()
                    .unit("rad")
                    .range(-width, width)
                    .start(default_amplitude)
                    .into();
                let angle: Real = d
                    .real(&format!("q_{name}"), &format!("Angle of {name}"))
                    .output()
                    .unit("rad")
                    .into();
                let velocity: Real = d
                    .real(&format!("qd_{name}"), &format!("Velocity of {name}"))
                    .output()
                    .unit("rad/s")
                    .into();
                let acceleration: Real = d
                    .real(&format!("qdd_{name}"), &format!("Acceleration of {name}"))
                    .output()
                    .unit("rad/s2")
                    .into();
                CoordinateVars {
                    name: name.to_string(),
                    range,
                    start_angle,
                    amplitude,
                    angle,
                    velocity,
                    acceleration,
                }
            })
            .collect();
        Self {
            coordinates,
            period,
        }
    }

    fn initialize(&mut self, v: &mut Values, ctx: &Context) -> Result<(), ModelError> {
        for c in &self.coordinates {
            let far = v[c.start_angle] + v[c.amplitude];
            if !(c.range[0]..=c.range[1]).contains(&far) {
                return Err(ModelError::Error(format!(
                    "q0_{0} + amplitude_{0} = {far} rad is outside the range [{1}, {2}] of {0}",
                    c.name, c.range[0], c.range[1]
                )));
            }
        }
        self.evaluate(v, ctx.start_time);
        Ok(())
    }

    fn do_step(&mut self, v: &mut Values, t: f64, h: f64, _: &Context) -> Result<(), ModelError> {
        self.evaluate(v, t + h);
        Ok(())
    }

    fn snapshot(&self) {}

    fn restore(&mut self, _: &Values, _: &()) -> Result<(), ModelError> {
        Ok(())
    }
}

fmu::export_fmu!(Motion);
