//! The inputs of the elbow benchmarks (`benches/elbow.rs`, `examples/tol_sweep.rs` and
//! `cvode_bench`), one generator so that their figures are of the same movement.

/// A reaching movement of `steps` communication steps of `step` s for `muscles` muscles:
/// alternating flexor and extensor bursts at 1 Hz plus a deterministic per-step jitter, so the
/// inputs change at every communication point.
pub fn excitations(steps: usize, step: f64, muscles: usize) -> Vec<Vec<f64>> {
    let mut seed: u64 = 0x2545_f491_4f6c_dd1d;
    (0..steps)
        .map(|k| {
            let t = k as f64 * step;
            let wave = (2.0 * std::f64::consts::PI * t).sin();
            (0..muscles)
                .map(|i| {
                    seed = seed
                        .wrapping_mul(6_364_136_223_846_793_005)
                        .wrapping_add(1_442_695_040_888_963_407);
                    let jitter = ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.04;
                    let sign = if i % 2 == 0 { 1.0 } else { -1.0 };
                    (0.06 + 0.04 * sign * wave + jitter * 0.25).clamp(0.0, 1.0)
                })
                .collect()
        })
        .collect()
}
