//! A fast surrogate of muscle path geometry: l_mt(q) and A(q) (free coordinates x muscles,
//! OpenSim's sign r = -dl/dq) as [`Musculoskeletal::muscle_geometry`] gives them, interpolated
//! on regular grids of samples of the exact geometry taken once by [`PathSurrogate::fit`].
//!
//! # Method
//!
//! - **Spanned coordinates.** A muscle spans a free coordinate where its moment arm about it
//!   exceeds 1e-9 m somewhere on a coarse probe grid (`probe_points` per coordinate over every
//!   free coordinate). Its length and its moment-arm rows about the spanned coordinates are
//!   functions of those coordinates only; its other rows are 0.
//! - **Grids.** Muscles that span the same set of coordinates share one regular grid over that
//!   set, from each coordinate's range (a range that is not finite or empty: the default ± 1
//!   rad), with points per coordinate from `spacing` (at least 4), the spacing widened evenly
//!   over the grid's coordinates until the grid has at most `max_samples` postures. Every
//!   posture of a grid is one `muscle_geometry` call (the coordinates off the grid at their
//!   defaults), spread over threads; the samples land in fixed slots, so a fit is
//!   deterministic (bit for bit, whatever the thread count).
//! - **Interpolant.** Each length and each spanned moment-arm row is interpolated separately by
//!   the tensor product of 4-point cubic Lagrange stencils (the cell's two points and one on
//!   each side, shifted inward at the grid's edges): exact for cubics, O(h⁴) where the path is
//!   smooth, continuous everywhere (C⁰: the slope jumps between cells by O(h³)). A local
//!   stencil rather than a global spline because OpenSim paths are not smooth everywhere: a
//!   wrap that flips sides, or engages only in a thin sliver of postures, makes the exact
//!   length jump by millimetres to centimetres, and a global (not-a-knot) spline spreads the
//!   ringing of such a jump over the grid, decaying only by a factor of about 0.27 per grid
//!   point; a local stencil keeps it within two cells. The samples of a grid are stored interleaved (all functions at
//!   one grid point together), so an evaluation computes 4 weights per coordinate once per grid
//!   and then runs 4^d contiguous multiply-adds over the grid's functions.
//! - **Storage.** Each function's samples are kept as f32 deviations from its sample at the
//!   grid's first node (an f64 base): the deviations are at most the path's excursion over the
//!   grid (centimetres), so their rounding stays below 1e-9 m, far below the interpolation
//!   error, and the samples take half the memory (arm26's exported surrogate 3.9 MB instead of
//!   7.8). [`PathSurrogate::write`] and [`PathSurrogate::read`] keep a surrogate in its own
//!   little-endian format (the samples raw), which loads at about the speed of a copy (arm26:
//!   2-3 ms, where bincode of the f64 samples took 7-9 ms); serde still works for other uses.
//! - **Outside the grid.** The moment arms are held at the grid's edge (each coordinate clamped
//!   into its grid range), and the length is continued linearly with those edge moment arms,
//!   l(q) = l(q_c) - Σ_k r_k(q_c) (q_k - q_c,k), so that it stays continuous and consistent
//!   with the held moment arms to first order.
//!
//! # Errors and costs
//!
//! Measured by `plant/tests/path_surrogate.rs` (release build; the MoBL test is `#[ignore]`d
//! for its fitting time, run it with `--ignored`; default settings: spacing 0.02
//! rad, at most 40 000 postures per grid, 2 threads): the largest errors and the 99th percentile
//! over (posture, muscle) at random postures off the fitting grid, and the largest errors
//! *away from transitions*, where the muscle's wrap set is the same at the posture and at every
//! grid sample the stencil combines and the exact geometry's third differences along the
//! stencil's grid lines stay below 2e-6 m (length) and 2e-5 m (moment arm). Costs per call;
//! `geometry` along a slow trajectory (as a plant steps) and at random postures (cache misses on
//! the larger grids).
//!
//! | model | grids, postures sampled, fit | largest length / moment arm | 99 % | away from transitions | `geometry` | exact |
//! | --- | --- | --- | --- | --- | --- | --- |
//! | shipped forearm (18 muscles, 4 coordinates) | 5, 95 874, 0.3 s | 3.4e-4 / 1.4e-2 m | 7.6e-6 / 1.4e-4 m | 7.8e-9 / 1.2e-7 m | 3.5 µs (6-7 µs random) | 3-6 µs |
//! | arm26 (6 muscles, 2 coordinates) | 2, 27 395, 1-2 s | 8.5e-3 / 2.4e-2 m | 5.1e-5 / 5.3e-5 m | 6.7e-7 / 8.0e-7 m | 0.3 µs | 55 µs |
//! | MoBL forearm (50 muscles, 4 coordinates) | 7, 92 567, 70-77 s | 0.86 / 0.24 m | 2.7e-3 / 1.0e-3 m | 3.1e-7 / 3.1e-6 m | 6.5-10 µs (13-16 µs random) | 600-1500 µs |
//!
//! The largest errors are where the exact path is discontinuous: arm26's TRIlong, whose
//! glenoid wrap engages in a sliver about 2 mrad wide (its length 8.5 mm longer there),
//! BIClong, whose humeral-head wrap flips sides near shoulder elevation -1.37 rad (its
//! shoulder moment arm jumps from -0.010 to +0.018 m within 5 mrad), and the MoBL wrist
//! extensors and flexors (ECRL, FCU, EDCM) whose exact paths jump by decimetres: ECRL's length
//! is about 0.57 m near full pronation (pro_sup -1.57 to -1.1 rad) but 0.88-0.90 m at postures
//! scattered among those (neighbouring grid samples differ by 0.3 m), a wrap solution that
//! fails there, which no interpolant of the samples can follow. Of the (posture, muscle) pairs
//! drawn, about 6 % are near transitions for arm26 (h = 0.02 rad) and 44 % for MoBL (whose
//! coarse 4-D grid makes the third-difference test stricter).
//! Where a wrap engages smoothly the length is C¹ and the moment arm has a kink; the stencil's
//! error there is of the order of the slope jump times the spacing. The MoBL muscles that span
//! all four coordinates get a coarse grid (16 x 22 x 5 x 17 within 40 000 postures, about 0.15
//! rad), which is where its 99th percentile comes from; a larger `max_samples` trades fitting
//! time (about 1 ms a posture there) for it. The shipped forearm's exact geometry is as cheap
//! as the surrogate: the surrogate pays off for OpenSim models.
use std::collections::BTreeMap;
use std::io::{Read, Write};

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use super::musculoskeletal::Musculoskeletal;

/// How [`PathSurrogate::fit`] samples a body.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SurrogateSettings {
    /// The grid spacing aimed at (rad) (m for a translation).
    pub spacing: f64,
    /// The most postures one grid may have; the spacing is widened to stay within it.
    pub max_samples: usize,
    /// Points per coordinate of the probe grid that finds the spanned coordinates.
    pub probe_points: usize,
    /// Threads that sample (0: the machine's available parallelism).
    pub threads: usize,
}

impl Default for SurrogateSettings {
    fn default() -> Self {
        Self {
            spacing: 0.02,
            max_samples: 40_000,
            probe_points: 5,
            threads: 0,
        }
    }
}

/// The fewest points per grid coordinate (one 4-point stencil).
const MIN_POINTS: usize = 4;
/// A moment arm larger than this somewhere on the probe grid makes a coordinate spanned (m).
const SPAN_THRESHOLD: f64 = 1e-9;

/// What one fitted function gives: a muscle's length or one of its moment-arm rows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
enum Target {
    Length { muscle: usize },
    MomentArm { muscle: usize, coordinate: usize },
}

/// One regular grid over a set of free coordinates and the samples of the functions on it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Grid {
    /// The free coordinates (indices into q), ascending.
    coordinates: Vec<usize>,
    /// Per grid coordinate: the first point, the spacing and the number of points.
    lo: Vec<f64>,
    step: Vec<f64>,
    points: Vec<usize>,
    /// Strides of the sample array, in grid nodes.
    strides: Vec<usize>,
    /// The functions of this grid, in the order of the interleaved samples.
    targets: Vec<Target>,
    /// Per function: its sample at the grid's first node (m), which `values` are relative to.
    base: Vec<f64>,
    /// The samples less their function's `base`, node-major: values[node * targets.len() + f].
    /// In f32: the deviations are at most the path's excursion over the grid (centimetres),
    /// so their rounding (below 1e-9 m) stays far below the interpolation error, and the
    /// surrogate loads and caches in half the memory.
    values: Vec<f32>,
    /// Per muscle of the grid (by its length's position in `targets`): the positions in
    /// `targets` of its moment-arm rows, in the order of `coordinates`.
    lengths: Vec<(usize, Vec<usize>)>,
}

/// A surrogate of a body's muscle path geometry (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PathSurrogate {
    n_coordinates: usize,
    n_muscles: usize,
    /// Per muscle: the free coordinates it spans.
    spans: Vec<Vec<usize>>,
    grids: Vec<Grid>,
    /// The number of `muscle_geometry` calls the fit made.
    samples: usize,
}

/// The sampling range of each free coordinate and the posture the off-grid ones are held at.
fn ranges_and_defaults(body: &Musculoskeletal) -> (Vec<[f64; 2]>, Vec<f64>) {
    body.free_coordinates()
        .iter()
        .map(|c| {
            let [lo, hi] = c.range;
            let range = if lo.is_finite() && hi.is_finite() && hi > lo {
                [lo, hi]
            } else {
                [c.default - 1.0, c.default + 1.0]
            };
            (range, c.default.clamp(range[0], range[1]))
        })
        .unzip()
}

/// One exact evaluation: lengths and moment arms.
type Sample = (DVector<f64>, DMatrix<f64>);

/// Evaluates `body` at every posture, `threads` at a time, each result in its own slot.
fn sample_all(
    body: &Musculoskeletal,
    postures: &[Vec<f64>],
    threads: usize,
) -> Result<Vec<Sample>, String> {
    let threads = threads.clamp(1, postures.len().max(1));
    let chunk = postures.len().div_ceil(threads).max(1);
    std::thread::scope(|scope| {
        let handles: Vec<_> = postures
            .chunks(chunk)
            .map(|part| {
                scope.spawn(move || {
                    part.iter()
                        .map(|q| body.muscle_geometry(q))
                        .collect::<Result<Vec<_>, String>>()
                })
            })
            .collect();
        let mut all = Vec::with_capacity(postures.len());
        for h in handles {
            all.extend(
                h.join()
                    .map_err(|_| "a sampling thread panicked".to_string())??,
            );
        }
        Ok(all)
    })
}

/// The four cubic Lagrange weights of the points at -1, 0, 1, 2 at position t.
#[inline]
fn weights(t: f64) -> [f64; 4] {
    let (a, b, c, d) = (t + 1.0, t, t - 1.0, t - 2.0);
    [
        -b * c * d / 6.0,
        a * c * d / 2.0,
        -a * b * d / 2.0,
        a * b * c / 6.0,
    ]
}

/// values[f] += Σ_i w[i] row[i nf + f] over the 4 nodes of a stencil row (nf = values.len()).
#[inline]
fn accumulate_row(values: &mut [f64], row: &[f32], w: &[f64; 4]) {
    let nf = values.len();
    let (c0, rest) = row.split_at(nf);
    let (c1, rest) = rest.split_at(nf);
    let (c2, c3) = rest.split_at(nf);
    let (c1, c2, c3) = (&c1[..nf], &c2[..nf], &c3[..nf]);
    for f in 0..nf {
        values[f] += w[0] * f64::from(c0[f])
            + w[1] * f64::from(c1[f])
            + w[2] * f64::from(c2[f])
            + w[3] * f64::from(c3[f]);
    }
}

impl Grid {
    /// The grid's points along grid coordinate `k`.
    fn point(&self, k: usize, i: usize) -> f64 {
        self.lo[k] + self.step[k] * i as f64
    }

    /// Adds this grid's functions at `q` to `lengths` and `arms`.
    fn evaluate(&self, q: &[f64], lengths: &mut DVector<f64>, arms: &mut DMatrix<f64>) {
        let d = self.coordinates.len();
        let nf = self.targets.len();
        // Per coordinate: the stencil's first sample, the weights, the clamped offset.
        let mut base = 0usize;
        let mut w = [[0.0; 4]; 8];
        let mut offset = [0.0; 8];
        assert!(d <= 8, "at most 8 coordinates per grid");
        for k in 0..d {
            let x = q[self.coordinates[k]];
            let hi = self.point(k, self.points[k] - 1);
            let xc = x.clamp(self.lo[k], hi);
            offset[k] = x - xc;
            let u = (xc - self.lo[k]) / self.step[k];
            let cell = u.floor().max(0.0) as usize;
            // The stencil's first point: the cell's left neighbour, shifted inward at the edges.
            let first = cell.saturating_sub(1).min(self.points[k] - 4);
            w[k] = weights(u - first as f64 - 1.0);
            base += first * self.strides[k];
        }
        let mut out = [0.0f64; 64];
        let mut heap;
        let values: &mut [f64] = if nf <= out.len() {
            &mut out[..nf]
        } else {
            heap = vec![0.0; nf];
            &mut heap
        };
        // Every corner of the 4^d stencil, as 4^(d-1) rows of 4 nodes along the first grid
        // coordinate, whose samples are contiguous (its stride is one node).
        let w0 = w[0];
        let rows = if d == 0 {
            // No coordinates: the one node.
            for (v, &c) in values.iter_mut().zip(&self.values[..nf]) {
                *v += f64::from(c);
            }
            0
        } else {
            1usize << (2 * (d - 1))
        };
        for row in 0..rows {
            let mut node = base;
            let mut weight = 1.0;
            for (k, (wk, stride)) in w[1..d].iter().zip(&self.strides[1..]).enumerate() {
                let i = (row >> (2 * k)) & 3;
                node += i * stride;
                weight *= wk[i];
            }
            let c = &self.values[node * nf..(node + 4) * nf];
            let w = [
                w0[0] * weight,
                w0[1] * weight,
                w0[2] * weight,
                w0[3] * weight,
            ];
            accumulate_row(values, c, &w);
        }
        // The weights sum to 1, so the bases add unweighted.
        for (v, b) in values.iter_mut().zip(&self.base) {
            *v += b;
        }
        for (f, target) in self.targets.iter().enumerate() {
            if let Target::MomentArm { muscle, coordinate } = *target {
                arms[(coordinate, muscle)] = values[f];
            }
        }
        for (f, rows) in &self.lengths {
            let Target::Length { muscle } = self.targets[*f] else {
                unreachable!("a grid's length entries point at lengths")
            };
            let mut l = values[*f];
            for (k, &r) in rows.iter().enumerate() {
                l -= values[r] * offset[k];
            }
            lengths[muscle] = l;
        }
    }
}

impl PathSurrogate {
    /// Samples `body` (free coordinates over their ranges; a range that is not finite or is
    /// empty: the default ± 1 rad) and fits, per muscle, l_mt and each of its nonzero moment-arm
    /// rows as functions of only the coordinates the muscle spans (|r| > 1e-9 m somewhere on the
    /// probe grid). See the module docs for the method.
    pub fn fit(body: &Musculoskeletal, settings: &SurrogateSettings) -> Result<Self, String> {
        if !(settings.spacing > 0.0 && settings.spacing.is_finite()) {
            return Err(format!(
                "spacing must be positive, got {}",
                settings.spacing
            ));
        }
        if settings.probe_points < 2 {
            return Err("probe_points must be at least 2".into());
        }
        let threads = if settings.threads == 0 {
            std::thread::available_parallelism().map_or(1, |n| n.get())
        } else {
            settings.threads
        };
        let n = body.n_coordinates();
        let n_muscles = body.muscle_names().len();
        let (ranges, defaults) = ranges_and_defaults(body);

        // The probe grid over every free coordinate.
        let p = settings.probe_points;
        let total = p.checked_pow(n as u32).ok_or("probe grid too large")?;
        let probes: Vec<Vec<f64>> = (0..total)
            .map(|mut idx| {
                (0..n)
                    .map(|k| {
                        let i = idx % p;
                        idx /= p;
                        let [lo, hi] = ranges[k];
                        lo + (hi - lo) * i as f64 / (p - 1) as f64
                    })
                    .collect()
            })
            .collect();
        let mut spanned = vec![vec![false; n]; n_muscles];
        for (_, arms) in sample_all(body, &probes, threads)? {
            for m in 0..n_muscles {
                for k in 0..n {
                    if arms[(k, m)].abs() > SPAN_THRESHOLD {
                        spanned[m][k] = true;
                    }
                }
            }
        }
        let spans: Vec<Vec<usize>> = spanned
            .iter()
            .map(|s| (0..n).filter(|&k| s[k]).collect())
            .collect();
        let mut sets: BTreeMap<Vec<usize>, Vec<usize>> = BTreeMap::new();
        for (m, s) in spans.iter().enumerate() {
            sets.entry(s.clone()).or_default().push(m);
        }

        let mut grids = Vec::new();
        let mut samples = probes.len();
        for (coordinates, muscles) in sets {
            let d = coordinates.len();
            if d > 8 {
                return Err(format!(
                    "a muscle spans {d} coordinates; at most 8 are supported"
                ));
            }
            // Points per coordinate from the spacing, widened to stay within max_samples.
            let mut h = settings.spacing;
            let points = loop {
                let points: Vec<usize> = coordinates
                    .iter()
                    .map(|&k| {
                        let width = ranges[k][1] - ranges[k][0];
                        ((width / h).ceil() as usize + 1).max(MIN_POINTS)
                    })
                    .collect();
                let count = points.iter().try_fold(1usize, |a, &b| a.checked_mul(b));
                match count {
                    Some(c) if c <= settings.max_samples.max(1) => break points,
                    _ if points.iter().all(|&p| p == MIN_POINTS) => break points,
                    _ => h *= 1.02,
                }
            };
            let lo: Vec<f64> = coordinates.iter().map(|&k| ranges[k][0]).collect();
            let step: Vec<f64> = coordinates
                .iter()
                .zip(&points)
                .map(|(&k, &np)| (ranges[k][1] - ranges[k][0]) / (np - 1) as f64)
                .collect();
            let count: usize = points.iter().product();
            // Sample postures, first grid coordinate fastest.
            let postures: Vec<Vec<f64>> = (0..count)
                .map(|mut idx| {
                    let mut q = defaults.clone();
                    for (k, &c) in coordinates.iter().enumerate() {
                        let i = idx % points[k];
                        idx /= points[k];
                        q[c] = lo[k] + step[k] * i as f64;
                    }
                    q
                })
                .collect();
            let results = sample_all(body, &postures, threads)?;
            samples += count;

            let mut targets = Vec::new();
            let mut lengths = Vec::new();
            for &m in &muscles {
                let f = targets.len();
                targets.push(Target::Length { muscle: m });
                let rows: Vec<usize> = (0..d).map(|k| f + 1 + k).collect();
                for &c in &coordinates {
                    targets.push(Target::MomentArm {
                        muscle: m,
                        coordinate: c,
                    });
                }
                lengths.push((f, rows));
            }
            let nf = targets.len();
            let sample = |node: usize, t: &Target| {
                let (l, a) = &results[node];
                match *t {
                    Target::Length { muscle } => l[muscle],
                    Target::MomentArm { muscle, coordinate } => a[(coordinate, muscle)],
                }
            };
            let base: Vec<f64> = targets.iter().map(|t| sample(0, t)).collect();
            let mut values = vec![0.0f32; count * nf];
            for node in 0..count {
                for (f, t) in targets.iter().enumerate() {
                    values[node * nf + f] = (sample(node, t) - base[f]) as f32;
                }
            }
            let mut strides = vec![1usize; d];
            for k in 1..d {
                strides[k] = strides[k - 1] * points[k - 1];
            }
            grids.push(Grid {
                coordinates,
                lo,
                step,
                points,
                strides,
                targets,
                base,
                values,
                lengths,
            });
        }
        Ok(Self {
            n_coordinates: n,
            n_muscles,
            spans,
            grids,
            samples,
        })
    }

    /// (l_mt, A) at free coordinates q, the shapes of [`Musculoskeletal::muscle_geometry`]:
    /// lengths (m) per muscle, moment arms (m) free coordinates x muscles. Outside a grid the
    /// moment arms are those at its edge and the lengths continue linearly (module docs).
    ///
    /// # Panics
    /// If `q` does not have one value per free coordinate.
    pub fn geometry(&self, q: &[f64]) -> (DVector<f64>, DMatrix<f64>) {
        let mut lengths = DVector::zeros(self.n_muscles);
        let mut arms = DMatrix::zeros(self.n_coordinates, self.n_muscles);
        self.geometry_into(q, &mut lengths, &mut arms);
        (lengths, arms)
    }

    /// [`PathSurrogate::geometry`] into existing storage (its shapes: n_muscles, and
    /// n_coordinates x n_muscles), which it overwrites.
    pub fn geometry_into(&self, q: &[f64], lengths: &mut DVector<f64>, arms: &mut DMatrix<f64>) {
        assert_eq!(q.len(), self.n_coordinates, "one value per free coordinate");
        assert_eq!(lengths.len(), self.n_muscles);
        assert_eq!(arms.shape(), (self.n_coordinates, self.n_muscles));
        arms.fill(0.0);
        for grid in &self.grids {
            grid.evaluate(q, lengths, arms);
        }
    }

    /// The free coordinates muscle `m` spans (indices into q).
    pub fn spanned(&self, m: usize) -> &[usize] {
        &self.spans[m]
    }

    /// The grid spacing of muscle `m` along each coordinate it spans (in [`Self::spanned`]'s
    /// order) (rad).
    pub fn spacing(&self, m: usize) -> Vec<f64> {
        self.grid_of(m).map_or(Vec::new(), |g| g.step.clone())
    }

    /// The number of `muscle_geometry` calls the fit made (probes and grids).
    pub fn samples(&self) -> usize {
        self.samples
    }

    /// The grids: per distinct spanned set, its coordinates, points per coordinate and muscles.
    pub fn grids(&self) -> Vec<(Vec<usize>, Vec<usize>, Vec<usize>)> {
        self.grids
            .iter()
            .map(|g| {
                let muscles = g
                    .lengths
                    .iter()
                    .map(|(f, _)| match g.targets[*f] {
                        Target::Length { muscle } => muscle,
                        Target::MomentArm { muscle, .. } => muscle,
                    })
                    .collect();
                (g.coordinates.clone(), g.points.clone(), muscles)
            })
            .collect()
    }

    /// The grid postures (free coordinates, the others of q kept) whose samples
    /// [`Self::geometry`] combines for muscle `m` at q: the 4^d stencil around q clamped into
    /// the grid.
    pub fn stencil(&self, m: usize, q: &[f64]) -> Vec<Vec<f64>> {
        let Some(g) = self.grid_of(m) else {
            return vec![q.to_vec()];
        };
        let d = g.coordinates.len();
        let firsts: Vec<usize> = (0..d)
            .map(|k| {
                let hi = g.point(k, g.points[k] - 1);
                let u = (q[g.coordinates[k]].clamp(g.lo[k], hi) - g.lo[k]) / g.step[k];
                (u.floor().max(0.0) as usize)
                    .saturating_sub(1)
                    .min(g.points[k] - 4)
            })
            .collect();
        (0..1usize << (2 * d))
            .map(|corner| {
                let mut p = q.to_vec();
                for k in 0..d {
                    p[g.coordinates[k]] = g.point(k, firsts[k] + ((corner >> (2 * k)) & 3));
                }
                p
            })
            .collect()
    }

    /// The largest third differences (length, moment arm) of muscle `m`'s fitted samples along
    /// the grid lines of the stencil [`Self::geometry`] combines at q (m), from the stored
    /// samples (no exact evaluation): about h³ f‴ where the path is smooth over the stencil,
    /// about the slope jump times h across a kink and the jump itself across a jump, so a
    /// bound on them tells postures where the geometry is smooth from wrap transitions. Zeros
    /// for a muscle that spans no coordinate.
    pub fn stencil_third_differences(&self, m: usize, q: &[f64]) -> (f64, f64) {
        let Some(g) = self.grid_of(m) else {
            return (0.0, 0.0);
        };
        let d = g.coordinates.len();
        let nf = g.targets.len();
        let Some((f, rows)) = g
            .lengths
            .iter()
            .find(|(f, _)| g.targets[*f] == Target::Length { muscle: m })
        else {
            return (0.0, 0.0);
        };
        let firsts: Vec<usize> = (0..d)
            .map(|k| {
                let hi = g.point(k, g.points[k] - 1);
                let u = (q[g.coordinates[k]].clamp(g.lo[k], hi) - g.lo[k]) / g.step[k];
                (u.floor().max(0.0) as usize)
                    .saturating_sub(1)
                    .min(g.points[k] - 4)
            })
            .collect();
        let sample = |node: usize, t: usize| f64::from(g.values[node * nf + t]);
        let (mut worst_l, mut worst_a) = (0.0f64, 0.0f64);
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
        (worst_l, worst_a)
    }

    fn grid_of(&self, m: usize) -> Option<&Grid> {
        self.grids
            .iter()
            .find(|g| g.targets.contains(&Target::Length { muscle: m }))
    }

    /// The largest errors (length (m), moment arm (m)) against `body` at `postures` postures
    /// drawn uniformly (a fixed pseudo-random sequence) over the fitted ranges, which are almost
    /// surely off the fitting grid.
    pub fn validate(&self, body: &Musculoskeletal, postures: usize) -> (f64, f64) {
        let report = self.errors(body, postures);
        (report.length, report.moment_arm)
    }

    /// [`PathSurrogate::validate`] with the largest errors per muscle and where they are.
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
                continue;
            };
            let (ls, as_) = self.geometry(&q);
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

/// The first bytes of [`PathSurrogate::write`]'s format.
const MAGIC: &[u8; 8] = b"PATHSUR2";
/// The most items a length in that format may announce (a guard against a corrupt file).
const MAX_ITEMS: usize = 1 << 34;

/// Writes the little-endian fields of [`PathSurrogate::write`].
struct Writer<W: Write>(W);

impl<W: Write> Writer<W> {
    fn usize(&mut self, v: usize) -> std::io::Result<()> {
        self.0.write_all(&(v as u64).to_le_bytes())
    }
    fn usizes(&mut self, v: &[usize]) -> std::io::Result<()> {
        self.usize(v.len())?;
        v.iter().try_for_each(|&x| self.usize(x))
    }
    fn f64s(&mut self, v: &[f64]) -> std::io::Result<()> {
        self.usize(v.len())?;
        v.iter()
            .try_for_each(|x| self.0.write_all(&x.to_le_bytes()))
    }
    fn f32s(&mut self, v: &[f32]) -> std::io::Result<()> {
        self.usize(v.len())?;
        for chunk in v.chunks(8192) {
            let bytes: Vec<u8> = chunk.iter().flat_map(|x| x.to_le_bytes()).collect();
            self.0.write_all(&bytes)?;
        }
        Ok(())
    }
}

/// Reads what [`Writer`] wrote.
struct Reader<R: Read>(R);

fn read_error(e: std::io::Error) -> String {
    if e.kind() == std::io::ErrorKind::UnexpectedEof {
        "the path surrogate ends early".into()
    } else {
        format!("reading the path surrogate: {e}")
    }
}

impl<R: Read> Reader<R> {
    fn usize(&mut self) -> Result<usize, String> {
        let mut bytes = [0u8; 8];
        self.0.read_exact(&mut bytes).map_err(read_error)?;
        usize::try_from(u64::from_le_bytes(bytes)).map_err(|e| e.to_string())
    }
    fn len(&mut self) -> Result<usize, String> {
        let n = self.usize()?;
        if n > MAX_ITEMS {
            return Err(format!("the path surrogate announces {n} items"));
        }
        Ok(n)
    }
    fn usizes(&mut self) -> Result<Vec<usize>, String> {
        let n = self.len()?;
        (0..n).map(|_| self.usize()).collect()
    }
    fn f64s(&mut self) -> Result<Vec<f64>, String> {
        let n = self.len()?;
        (0..n)
            .map(|_| {
                let mut bytes = [0u8; 8];
                self.0.read_exact(&mut bytes).map_err(read_error)?;
                Ok(f64::from_le_bytes(bytes))
            })
            .collect()
    }
    /// Read in chunks through a small buffer into the one allocation they end in.
    fn f32s(&mut self) -> Result<Vec<f32>, String> {
        let n = self.len()?;
        let mut out = Vec::with_capacity(n.min(1 << 24));
        let mut buffer = vec![0u8; 1 << 16];
        let mut left = n;
        while left > 0 {
            let take = left.min(buffer.len() / 4);
            let bytes = &mut buffer[..4 * take];
            self.0.read_exact(bytes).map_err(read_error)?;
            out.extend(
                bytes
                    .chunks_exact(4)
                    .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes"))),
            );
            left -= take;
        }
        Ok(out)
    }
}

impl PathSurrogate {
    /// Writes the surrogate: a magic, then every field little-endian, the samples as raw f32,
    /// which [`PathSurrogate::read`] reads back bit for bit at about the speed of a copy
    /// (arm26's exported surrogate: 3.9 MB, about 2 ms, where bincode of the f64 samples took
    /// 7-9 ms).
    pub fn write(&self, writer: impl Write) -> std::io::Result<()> {
        let mut w = Writer(writer);
        w.0.write_all(MAGIC)?;
        w.usize(self.n_coordinates)?;
        w.usize(self.n_muscles)?;
        w.usize(self.samples)?;
        w.usize(self.spans.len())?;
        self.spans.iter().try_for_each(|s| w.usizes(s))?;
        w.usize(self.grids.len())?;
        for g in &self.grids {
            w.usizes(&g.coordinates)?;
            w.f64s(&g.lo)?;
            w.f64s(&g.step)?;
            w.usizes(&g.points)?;
            w.usizes(&g.strides)?;
            w.usize(g.targets.len())?;
            for t in &g.targets {
                let (kind, muscle, coordinate) = match *t {
                    Target::Length { muscle } => (0, muscle, 0),
                    Target::MomentArm { muscle, coordinate } => (1, muscle, coordinate),
                };
                w.usize(kind)?;
                w.usize(muscle)?;
                w.usize(coordinate)?;
            }
            w.usize(g.lengths.len())?;
            for (f, rows) in &g.lengths {
                w.usize(*f)?;
                w.usizes(rows)?;
            }
            w.f64s(&g.base)?;
            w.f32s(&g.values)?;
        }
        w.0.flush()
    }

    /// [`PathSurrogate::write`] into bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut bytes = Vec::new();
        self.write(&mut bytes).expect("writing to memory");
        bytes
    }

    /// The surrogate [`PathSurrogate::write`] wrote, its shapes checked (an error, not a
    /// panic, for a truncated, foreign or inconsistent file).
    pub fn read(reader: impl Read) -> Result<Self, String> {
        let mut r = Reader(reader);
        let mut magic = [0u8; 8];
        r.0.read_exact(&mut magic).map_err(read_error)?;
        if &magic != MAGIC {
            return Err("not a path surrogate of this version (its magic differs)".into());
        }
        let n_coordinates = r.usize()?;
        let n_muscles = r.usize()?;
        let samples = r.usize()?;
        let n_spans = r.len()?;
        let spans = (0..n_spans)
            .map(|_| r.usizes())
            .collect::<Result<Vec<_>, _>>()?;
        let n_grids = r.len()?;
        let mut grids = Vec::new();
        for _ in 0..n_grids {
            let coordinates = r.usizes()?;
            let lo = r.f64s()?;
            let step = r.f64s()?;
            let points = r.usizes()?;
            let strides = r.usizes()?;
            let n_targets = r.len()?;
            let targets = (0..n_targets)
                .map(|_| {
                    let (kind, muscle, coordinate) = (r.usize()?, r.usize()?, r.usize()?);
                    match kind {
                        0 => Ok(Target::Length { muscle }),
                        1 => Ok(Target::MomentArm { muscle, coordinate }),
                        k => Err(format!("the path surrogate has a target of kind {k}")),
                    }
                })
                .collect::<Result<Vec<_>, String>>()?;
            let n_lengths = r.len()?;
            let lengths = (0..n_lengths)
                .map(|_| Ok((r.usize()?, r.usizes()?)))
                .collect::<Result<Vec<_>, String>>()?;
            let base = r.f64s()?;
            let values = r.f32s()?;
            let grid = Grid {
                coordinates,
                lo,
                step,
                points,
                strides,
                targets,
                base,
                values,
                lengths,
            };
            grid.check(n_coordinates, n_muscles)?;
            grids.push(grid);
        }
        let mut rest = [0u8; 1];
        if r.0.read(&mut rest).map_err(read_error)? != 0 {
            return Err("the path surrogate has bytes after its end".into());
        }
        if spans.len() != n_muscles || spans.iter().flatten().any(|&c| c >= n_coordinates) {
            return Err("the path surrogate's spans are not one per muscle".into());
        }
        Ok(Self {
            n_coordinates,
            n_muscles,
            spans,
            grids,
            samples,
        })
    }

    /// [`PathSurrogate::read`] from bytes.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, String> {
        Self::read(bytes)
    }
}

impl Grid {
    /// That the shapes agree, so that `evaluate` cannot index out of bounds.
    fn check(&self, n_coordinates: usize, n_muscles: usize) -> Result<(), String> {
        let d = self.coordinates.len();
        let bad = |what: &str| Err(format!("the path surrogate's grid is inconsistent: {what}"));
        if d > 8
            || [
                self.lo.len(),
                self.step.len(),
                self.points.len(),
                self.strides.len(),
            ] != [d; 4]
        {
            return bad("its coordinates");
        }
        if self.coordinates.iter().any(|&c| c >= n_coordinates)
            || self.points.iter().any(|&p| p < MIN_POINTS)
        {
            return bad("a coordinate or its points");
        }
        let nodes = self
            .points
            .iter()
            .try_fold(1usize, |a, &b| a.checked_mul(b));
        let mut stride = 1;
        for (k, &s) in self.strides.iter().enumerate() {
            if s != stride {
                return bad("its strides");
            }
            stride *= self.points[k];
        }
        let nf = self.targets.len();
        if self.base.len() != nf {
            return bad("its bases");
        }
        if nodes.and_then(|n| n.checked_mul(nf)) != Some(self.values.len()) {
            return bad("its samples");
        }
        for t in &self.targets {
            match *t {
                Target::Length { muscle } if muscle < n_muscles => {}
                Target::MomentArm { muscle, coordinate }
                    if muscle < n_muscles && coordinate < n_coordinates => {}
                _ => return bad("a target"),
            }
        }
        for (f, rows) in &self.lengths {
            if !matches!(self.targets.get(*f), Some(Target::Length { .. }))
                || rows.len() != d
                || rows.iter().any(|&r| r >= nf)
            {
                return bad("a length's moment arms");
            }
        }
        Ok(())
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_binary_format_reads_back_bit_for_bit_and_refuses_damage() {
        let body = Musculoskeletal::forearm();
        let coarse = SurrogateSettings {
            spacing: 0.3,
            max_samples: 300,
            ..SurrogateSettings::default()
        };
        let a = PathSurrogate::fit(&body, &coarse).unwrap();
        let bytes = a.to_bytes();
        let b = PathSurrogate::from_bytes(&bytes).unwrap();
        assert_eq!(a, b);
        let q = [0.4, 0.1, 0.2, -0.1];
        assert_eq!(a.geometry(&q), b.geometry(&q));
        for cut in [0, 7, 8, 100, bytes.len() - 1] {
            assert!(
                PathSurrogate::from_bytes(&bytes[..cut]).is_err(),
                "cut at {cut}"
            );
        }
        let mut longer = bytes.clone();
        longer.push(0);
        assert!(PathSurrogate::from_bytes(&longer).is_err());
        let mut foreign = bytes.clone();
        foreign[0] ^= 1;
        assert!(PathSurrogate::from_bytes(&foreign).is_err());
        // A grid's point count that does not match its samples.
        let mut inconsistent = a.clone();
        inconsistent.grids[0].points[0] += 1;
        assert!(PathSurrogate::from_bytes(&inconsistent.to_bytes()).is_err());
    }

    #[test]
    fn the_stencil_reproduces_cubics() {
        let f = |x: f64| 0.3 - 1.2 * x + 0.7 * x * x - 0.25 * x * x * x;
        for t in [-1.0, -0.3, 0.0, 0.37, 1.0, 1.5, 2.0] {
            let w = weights(t);
            let s: f64 = (0..4).map(|i| w[i] * f(i as f64 - 1.0)).sum();
            assert!((s - f(t)).abs() < 1e-12, "t {t}: {s} vs {}", f(t));
        }
    }
}
