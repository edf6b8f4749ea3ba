//! Fitting: the probe grid that finds the spanned coordinates, and the sampling of each grid.

use std::collections::BTreeMap;

use nalgebra::{DMatrix, DVector};

use super::{
    ranges_and_defaults, Grid, Musculoskeletal, PathSurrogate, SurrogateSettings, Target,
    MIN_POINTS, SPAN_THRESHOLD,
};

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

impl SurrogateSettings {
    /// That the settings can make a fit.
    fn check(&self) -> Result<(), String> {
        if !(self.spacing > 0.0 && self.spacing.is_finite()) {
            return Err(format!("spacing must be positive, got {}", self.spacing));
        }
        if self.probe_points < 2 {
            return Err("probe_points must be at least 2".into());
        }
        Ok(())
    }

    /// The threads that sample (0 asks for the machine's available parallelism).
    fn thread_count(&self) -> usize {
        if self.threads == 0 {
            std::thread::available_parallelism().map_or(1, |n| n.get())
        } else {
            self.threads
        }
    }
}

/// The probe grid: `p` points per free coordinate over its range, first coordinate fastest.
fn probe_postures(ranges: &[[f64; 2]], p: usize) -> Result<Vec<Vec<f64>>, String> {
    let n = ranges.len();
    let total = p.checked_pow(n as u32).ok_or("probe grid too large")?;
    Ok((0..total)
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
        .collect())
}

/// Per muscle: the free coordinates about which its moment arm exceeds [`SPAN_THRESHOLD`]
/// in some probe sample.
fn spanned_coordinates(probes: &[Sample], n: usize, n_muscles: usize) -> Vec<Vec<usize>> {
    let mut spanned = vec![vec![false; n]; n_muscles];
    for (_, arms) in probes {
        for m in 0..n_muscles {
            for k in 0..n {
                if arms[(k, m)].abs() > SPAN_THRESHOLD {
                    spanned[m][k] = true;
                }
            }
        }
    }
    spanned
        .iter()
        .map(|s| (0..n).filter(|&k| s[k]).collect())
        .collect()
}

/// Points per grid coordinate from the settings' spacing, the spacing widened by 2 % at a
/// time until the grid has at most `max_samples` postures (or every coordinate is at
/// [`MIN_POINTS`]).
fn grid_points(
    coordinates: &[usize],
    ranges: &[[f64; 2]],
    settings: &SurrogateSettings,
) -> Vec<usize> {
    let mut h = settings.spacing;
    loop {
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
    }
}

impl Grid {
    /// A grid over `coordinates` (their `ranges` spread over `points`) for `muscles`: each
    /// muscle's length followed by its moment-arm rows about the grid's coordinates, the
    /// samples not taken yet.
    fn layout(
        coordinates: Vec<usize>,
        ranges: &[[f64; 2]],
        points: Vec<usize>,
        muscles: &[usize],
    ) -> Self {
        let d = coordinates.len();
        let lo: Vec<f64> = coordinates.iter().map(|&k| ranges[k][0]).collect();
        let step: Vec<f64> = coordinates
            .iter()
            .zip(&points)
            .map(|(&k, &np)| (ranges[k][1] - ranges[k][0]) / (np - 1) as f64)
            .collect();
        let mut strides = vec![1usize; d];
        for k in 1..d {
            strides[k] = strides[k - 1] * points[k - 1];
        }
        let mut targets = Vec::new();
        let mut lengths = Vec::new();
        for &m in muscles {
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
        Self {
            coordinates,
            lo,
            step,
            points,
            strides,
            targets,
            base: Vec::new(),
            values: Vec::new(),
            lengths,
        }
    }

    /// The grid's postures (the free coordinates off the grid at `defaults`), first grid
    /// coordinate fastest: node i's posture is the i-th.
    fn postures(&self, defaults: &[f64]) -> Vec<Vec<f64>> {
        let count: usize = self.points.iter().product();
        (0..count)
            .map(|mut idx| {
                let mut q = defaults.to_vec();
                for (k, &c) in self.coordinates.iter().enumerate() {
                    let i = idx % self.points[k];
                    idx /= self.points[k];
                    q[c] = self.point(k, i);
                }
                q
            })
            .collect()
    }

    /// Keeps the exact samples at the grid's nodes (in the order of [`Grid::postures`]) as
    /// each function's base and its f32 deviations from it.
    fn store(&mut self, results: &[Sample]) {
        let nf = self.targets.len();
        let sample = |node: usize, t: &Target| {
            let (l, a) = &results[node];
            match *t {
                Target::Length { muscle } => l[muscle],
                Target::MomentArm { muscle, coordinate } => a[(coordinate, muscle)],
            }
        };
        let base: Vec<f64> = self.targets.iter().map(|t| sample(0, t)).collect();
        let mut values = vec![0.0f32; results.len() * nf];
        for node in 0..results.len() {
            for (f, t) in self.targets.iter().enumerate() {
                values[node * nf + f] = (sample(node, t) - base[f]) as f32;
            }
        }
        self.base = base;
        self.values = values;
    }
}

impl PathSurrogate {
    /// Samples `body` (free coordinates over their ranges; a range that is not finite or is
    /// empty: the default ± 1 rad) and fits, per muscle, l_mt and each of its nonzero moment-arm
    /// rows as functions of only the coordinates the muscle spans (|r| > 1e-9 m somewhere on the
    /// probe grid). See the module docs for the method.
    pub fn fit(body: &Musculoskeletal, settings: &SurrogateSettings) -> Result<Self, String> {
        settings.check()?;
        let threads = settings.thread_count();
        let n = body.n_coordinates();
        let n_muscles = body.muscle_names().len();
        let (ranges, defaults) = ranges_and_defaults(body);

        let probes = probe_postures(&ranges, settings.probe_points)?;
        let spans = spanned_coordinates(&sample_all(body, &probes, threads)?, n, n_muscles);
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
            let points = grid_points(&coordinates, &ranges, settings);
            let mut grid = Grid::layout(coordinates, &ranges, points, &muscles);
            let postures = grid.postures(&defaults);
            let results = sample_all(body, &postures, threads)?;
            samples += postures.len();
            grid.store(&results);
            grids.push(grid);
        }
        Ok(Self {
            n_coordinates: n,
            n_muscles,
            spans,
            grids,
            samples,
        })
    }
}
