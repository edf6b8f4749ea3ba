//! What the arm-plant examples share: arm26's smooth test excitations (the sines of
//! tests/opensim/forward_reference.py) and the path-surrogate settings ArmPlant.fmu's export
//! fits with.
use plant::models::path_surrogate::SurrogateSettings;

/// Per muscle, u(t) = offset + amplitude sin(2π frequency t + phase).
pub struct Excitations {
    /// (offset, amplitude, frequency (Hz), phase (rad)) per muscle.
    sines: Vec<(f64, f64, f64, f64)>,
}

impl Excitations {
    /// The sines of arm26's muscles by name; any other muscle held at 0.3.
    pub fn arm26(muscles: &[String]) -> Self {
        let sines = muscles
            .iter()
            .map(|m| match m.as_str() {
                "BIClong" => (0.19, 0.145, 1.0, 0.0),
                "BICshort" => (0.19, 0.145, 0.9, 0.25),
                "BRA" => (0.19, 0.145, 1.1, -0.25),
                "TRIlong" => (0.065, 0.045, 1.0, -1.3),
                "TRIlat" => (0.21, 0.16, 0.9, -1.05),
                "TRImed" => (0.21, 0.16, 1.1, -1.55),
                _ => (0.3, 0.0, 1.0, 0.0),
            })
            .collect();
        Self { sines }
    }

    /// The excitations at time t (s).
    pub fn at(&self, t: f64) -> Vec<f64> {
        self.sines
            .iter()
            .map(|(o, a, f, p)| o + a * (2.0 * std::f64::consts::PI * f * t + p).sin())
            .collect()
    }
}

/// The settings ArmPlant.fmu's export fits its path surrogate with.
pub fn export_surrogate_settings() -> SurrogateSettings {
    SurrogateSettings {
        spacing: 0.01,
        max_samples: 160_000,
        ..Default::default()
    }
}
