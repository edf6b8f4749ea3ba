//! Probing a fitted surrogate: the stencil it combines at a posture, the third differences
//! of its samples there, and its errors against the exact geometry.

use super::{ranges_and_defaults, Grid, Musculoskeletal, PathSurrogate};

impl Grid {
    /// Per grid coordinate: the first point of the stencil [`PathSurrogate::geometry`]
    /// combines at q.
    fn stencil_firsts(&self, q: &[f64]) -> Vec<usize> {
        (0..self.coordinates.len())
            .map(|k| self.locate(k, q[self.coordinates[k]]).2)
            .collect()
    }
}

impl PathSurrogate {
    /// The grid postures (free coordinates, the others of q kept) whose samples
    /// [`Self::geometry`] combines for muscle `m` at q: per grid that holds a part of it, the
    /// grid's coordinates and the 4^d stencil around q clamped into the grid (corner c's
    /// offset along the grid's k-th coordinate is bits 2k and 2k + 1 of c). Empty for a muscle
    /// that spans no coordinate and for one on its exact path ([`Self::exact_muscles`]).
    pub fn stencils(&self, m: usize, q: &[f64]) -> Vec<(Vec<usize>, Vec<Vec<f64>>)> {
        self.grids_of(m)
            .filter(|(g, _)| !g.coordinates.is_empty())
            .map(|(g, _)| {
                let d = g.coordinates.len();
                let firsts = g.stencil_firsts(q);
                let postures = (0..1usize << (2 * d))
                    .map(|corner| {
                        let mut p = q.to_vec();
                        for k in 0..d {
                            p[g.coordinates[k]] = g.point(k, firsts[k] + ((corner >> (2 * k)) & 3));
                        }
                        p
                    })
                    .collect();
                (g.coordinates.clone(), postures)
            })
            .collect()
    }

    /// The largest third differences (length, moment arm) of muscle `m`'s fitted samples along
    /// the grid lines of the stencils [`Self::geometry`] combines at q (m), from the stored
    /// samples (no exact evaluation): about h³ f‴ where the path is smooth over the stencil,
    /// about the slope jump times h across a kink and the jump itself across a jump, so a
    /// bound on them tells postures where the geometry is smooth from wrap transitions. The
    /// largest over the muscle's parts, each on its own grid (not the third differences of
    /// their sum). Zeros for a muscle that spans no coordinate and for one on its exact path
    /// ([`Self::exact_muscles`]), which has no samples: such a muscle is not interpolated, so
    /// the bound does not apply to it.
    pub fn stencil_third_differences(&self, m: usize, q: &[f64]) -> (f64, f64) {
        let (mut worst_l, mut worst_a) = (0.0f64, 0.0f64);
        for (g, (f, rows)) in self.grids_of(m) {
            let d = g.coordinates.len();
            let nf = g.targets.len();
            let firsts = g.stencil_firsts(q);
            let sample = |node: usize, t: usize| f64::from(g.values[node * nf + t]);
            for k in 0..d {
                for corner in 0..1usize << (2 * d) {
                    if (corner >> (2 * k)) & 3 != 0 {
                        continue;
                    }
                    let node0: usize = (0..d)
                        .map(|j| (firsts[j] + ((corner >> (2 * j)) & 3)) * g.strides[j])
                        .sum();
                    let third = |t: usize| {
                        let at = |i: usize| sample(node0 + i * g.strides[k], t);
                        (at(3) - 3.0 * at(2) + 3.0 * at(1) - at(0)).abs()
                    };
                    worst_l = worst_l.max(third(*f));
                    for &r in rows {
                        worst_a = worst_a.max(third(r));
                    }
                }
            }
        }
        (worst_l, worst_a)
    }

    /// The largest errors (length (m), moment arm (m)) against `body` at `postures` postures
    /// drawn uniformly (a fixed pseudo-random sequence) over the fitted ranges, which are almost
    /// surely off the fitting grid.
    pub fn validate(&self, body: &Musculoskeletal, postures: usize) -> (f64, f64) {
        let report = self.errors(body, postures);
        (report.length, report.moment_arm)
    }

    /// [`PathSurrogate::validate`] with the largest errors per muscle and where they are, and
    /// the postures left out where the exact or the surrogate geometry failed.
    pub fn errors(&self, body: &Musculoskeletal, postures: usize) -> SurrogateErrors {
        let (ranges, _) = ranges_and_defaults(body);
        let mut rng = SplitMix(0x5eed_cafe_f00d_0001);
        let mut report = SurrogateErrors {
            per_muscle: vec![(0.0, 0.0); self.n_muscles],
            ..SurrogateErrors::default()
        };
        let (mut all_l, mut all_a) = (Vec::new(), Vec::new());
        for _ in 0..postures {
            let q: Vec<f64> = ranges
                .iter()
                .map(|r| r[0] + (r[1] - r[0]) * rng.uniform())
                .collect();
            let Ok((l, a)) = body.muscle_geometry(&q) else {
                report.exact_failures += 1;
                continue;
            };
            let Ok((ls, as_)) = self.geometry(body, &q) else {
                report.surrogate_failures += 1;
                continue;
            };
            for m in 0..self.n_muscles {
                let el = (l[m] - ls[m]).abs();
                let ea = (0..self.n_coordinates)
                    .map(|k| (a[(k, m)] - as_[(k, m)]).abs())
                    .fold(0.0, f64::max);
                all_l.push(el);
                all_a.push(ea);
                let e = &mut report.per_muscle[m];
                e.0 = e.0.max(el);
                e.1 = e.1.max(ea);
                if el > report.length {
                    report.length = el;
                    report.length_at = (m, q.clone());
                }
                if ea > report.moment_arm {
                    report.moment_arm = ea;
                    report.moment_arm_at = (m, q.clone());
                }
            }
        }
        report.length_quantiles = quantiles(all_l);
        report.moment_arm_quantiles = quantiles(all_a);
        report
    }
}

/// The median, 99th and 99.9th percentiles of `v`.
fn quantiles(mut v: Vec<f64>) -> [f64; 3] {
    if v.is_empty() {
        return [0.0; 3];
    }
    v.sort_by(f64::total_cmp);
    let at = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
    [at(0.5), at(0.99), at(0.999)]
}

/// The largest errors of a surrogate against the exact geometry ([`PathSurrogate::errors`]).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SurrogateErrors {
    /// The largest length error (m) and the muscle and posture where it is.
    pub length: f64,
    pub length_at: (usize, Vec<f64>),
    /// The largest moment-arm error (m) and the muscle and posture where it is.
    pub moment_arm: f64,
    pub moment_arm_at: (usize, Vec<f64>),
    /// Per muscle: (length, moment arm) largest errors (m).
    pub per_muscle: Vec<(f64, f64)>,
    /// The median, 99th and 99.9th percentiles over (posture, muscle) of the length error and
    /// of the largest moment-arm error of a muscle (m).
    pub length_quantiles: [f64; 3],
    pub moment_arm_quantiles: [f64; 3],
    /// Postures drawn where the exact geometry failed (left out: nothing to compare with).
    pub exact_failures: usize,
    /// Postures where the exact geometry succeeded and the surrogate's failed.
    pub surrogate_failures: usize,
}

/// SplitMix64: a fixed, dependency-free pseudo-random sequence for the validation postures.
pub struct SplitMix(pub u64);

impl SplitMix {
    /// The next value, uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
}
