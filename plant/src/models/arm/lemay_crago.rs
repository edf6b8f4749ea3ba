//! Published moment-arm regressions of Lemay and Crago 1996 ("A dynamic model for simulating
//! movements of the elbow, forearm, and wrist", J Biomech 29(10):1319-1330), as tabulated by the
//! MotCo project (the page Ueda et al. cite as ref. [8]): fifth-order polynomials in the joint
//! angle, moment arm in cm. Used to check the forearm model (Ueda et al. Fig. 3 makes the same
//! comparison); positive values are flexor moment arms, as in [`crate::models::arm::kinematics`].

/// A muscle's regression: `r(θ) = Σ c_k θ^k` [cm], θ in `angle_unit`.
#[derive(Debug, Clone, Copy)]
pub struct Regression {
    /// Muscle name as in `plant/models/forearm.toml`.
    pub muscle: &'static str,
    /// Coefficients c_0 ... c_5.
    pub coefficients: [f64; 6],
    /// True if θ is in degrees (the anconeus regression), false for radians.
    pub degrees: bool,
}

impl Regression {
    /// Moment arm [m] at joint angle `angle` [rad].
    pub fn moment_arm(&self, angle: f64) -> f64 {
        let x = if self.degrees {
            angle.to_degrees()
        } else {
            angle
        };
        let r_cm = self
            .coefficients
            .iter()
            .rev()
            .fold(0.0, |acc, c| acc * x + c);
        r_cm * 0.01
    }
}

/// Elbow flexion moment arms (θ = elbow flexion from full extension).
pub const ELBOW_FLEXION: [Regression; 11] = [
    Regression {
        muscle: "BRD",
        coefficients: [2.015, -0.458, 3.058, -1.081, 0.159, -0.0187],
        degrees: false,
    },
    Regression {
        muscle: "BIC",
        coefficients: [1.963, -1.44, 3.031, 0.887, -1.418, 0.285],
        degrees: false,
    },
    Regression {
        muscle: "BRA",
        coefficients: [1.554, 0.0813, -1.689, 3.523, -1.811, 0.276],
        degrees: false,
    },
    Regression {
        muscle: "ECRL",
        coefficients: [1.195, 0.17, -1.318, 2.49, -1.207, 0.177],
        degrees: false,
    },
    Regression {
        muscle: "PT",
        coefficients: [0.682, -0.459, 1.266, -0.356, -0.149, 0.0468],
        degrees: false,
    },
    Regression {
        muscle: "FCR",
        coefficients: [0.0987, 0.415, -0.446, 0.343, -0.145, 0.0212],
        degrees: false,
    },
    Regression {
        muscle: "ECRB",
        coefficients: [0.0463, -0.281, 0.182, -0.114, 0.0474, -0.0072],
        degrees: false,
    },
    Regression {
        muscle: "FDS",
        coefficients: [-0.405, -0.357, 1.084, -0.91, 0.303, -0.0356],
        degrees: false,
    },
    Regression {
        muscle: "ECU",
        coefficients: [-0.245, -0.898, 0.395, -0.251, 0.179, -0.0346],
        degrees: false,
    },
    Regression {
        muscle: "ANC",
        coefficients: [
            -0.5345,
            -0.22841e-1,
            0.84297e-3,
            -1.4329e-5,
            1.0448e-7,
            -0.27306e-9,
        ],
        degrees: true,
    },
    Regression {
        muscle: "TRI",
        coefficients: [-2.365, -1.015, 1.92, -1.035, 0.257, -0.0262],
        degrees: false,
    },
];

/// Wrist flexion moment arms (θ = wrist flexion, extension negative).
pub const WRIST_FLEXION: [Regression; 6] = [
    Regression {
        muscle: "PL",
        coefficients: [2.17, 0.91, -0.31, -0.26, 0.07, 0.04],
        degrees: false,
    },
    Regression {
        muscle: "FDS",
        coefficients: [1.48, 1.149, 0.31, -0.86, -0.15, 0.25],
        degrees: false,
    },
    Regression {
        muscle: "ECRB",
        coefficients: [-1.37, 0.18, 0.21, -0.11, -0.08, 0.04],
        degrees: false,
    },
    Regression {
        muscle: "FCR",
        coefficients: [1.77, -0.081, -0.24, 0.05, 0.07, -0.02],
        degrees: false,
    },
    Regression {
        muscle: "ECRL",
        coefficients: [-1.02, 0.31, 0.12, -0.12, -0.03, 0.03],
        degrees: false,
    },
    Regression {
        muscle: "ECU",
        coefficients: [-0.57, 0.28, 0.04, -0.14, -0.02, 0.03],
        degrees: false,
    },
];

/// The model muscles a regression stands for (the biceps and triceps curves cover each head).
pub fn model_muscles(regression_muscle: &str) -> &'static [&'static str] {
    match regression_muscle {
        "BIC" => &["BIClong", "BICshort"],
        "TRI" => &["TRIlong", "TRIlat", "TRImed"],
        "BRD" => &["BRD"],
        "BRA" => &["BRA"],
        "ECRL" => &["ECRL"],
        "PT" => &["PT"],
        "FCR" => &["FCR"],
        "ECRB" => &["ECRB"],
        "FDS" => &["FDS"],
        "ECU" => &["ECU"],
        "ANC" => &["ANC"],
        "PL" => &["PL"],
        _ => &[],
    }
}

/// Elbow angles [rad] of the comparison: 0 to 130 degrees.
pub const ELBOW_RANGE: [f64; 2] = [0.0, 130.0 * std::f64::consts::PI / 180.0];
/// Wrist angles [rad] of the comparison: -60 to 60 degrees.
pub const WRIST_RANGE: [f64; 2] = [
    -60.0 * std::f64::consts::PI / 180.0,
    60.0 * std::f64::consts::PI / 180.0,
];
