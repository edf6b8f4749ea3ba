//! Fitting: the probe grid that finds the spanned coordinates, and the sampling of each grid.

use std::collections::BTreeMap;

use nalgebra::{DMatrix, DVector};

use super::{
    ranges_and_defaults, Grid, Musculoskeletal, PathSurrogate, SplitMix, SurrogateSettings, Target,
    MIN_POINTS, SPAN_THRESHOLD,
};

/// The seed of the random probe postures (any fixed one: a fit is deterministic).
const RANDOM_PROBE_SEED: u64 = 0x9e0b_5eed_0fa1_1e5d;

/// One exact evaluation: lengths and moment arms per path piece
/// ([`Musculoskeletal::piece_geometry`]).
type Sample = (DVector<f64>, DMatrix<f64>);

/// Evaluates the path pieces of `body`'s `muscles` at every posture, `threads` at a time, each
/// result in its own slot.
fn sample_all(
    body: &Musculoskeletal,
    muscles: &[usize],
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
                        .map(|q| body.piece_geometry(q, muscles))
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
        if !(self.line_spacing > 0.0 && self.line_spacing.is_finite()) {
            return Err(format!(
                "line_spacing must be positive, got {}",
                self.line_spacing
            ));
        }
        if self.probe_points < 2 {
            return Err("probe_points must be at least 2".into());
        }
        if let Some(limit) = self.exact_beyond {
            if !(limit >= 1.0 && limit.is_finite()) {
                return Err(format!(
                    "exact_beyond must be a finite number of at least 1, got {limit}"
                ));
            }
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

/// Per path piece: the free coordinates about which its moment arm exceeds
/// [`SPAN_THRESHOLD`] in some probe sample (of the grid or the random ones), or along which
/// its length changes by more than that between neighbouring probes of the grid (`grid` on
/// the probe grid of `points` per coordinate, first coordinate fastest). The lengths are
/// needed too: OpenSim's moment arm leaves out a segment with both ends on one body even where
/// an end is a moving path point, so a piece between a moving point and a point of its body
/// changes length with the point's coordinate at zero moment arm.
fn spanned_coordinates(
    grid: &[Sample],
    random: &[Sample],
    points: usize,
    n: usize,
    n_pieces: usize,
) -> Vec<Vec<usize>> {
    let mut spanned = vec![vec![false; n]; n_pieces];
    for (_, arms) in grid.iter().chain(random) {
        for m in 0..n_pieces {
            for k in 0..n {
                if arms[(k, m)].abs() > SPAN_THRESHOLD {
                    spanned[m][k] = true;
                }
            }
        }
    }
    for (index, (lengths, _)) in grid.iter().enumerate() {
        for k in 0..n {
            let stride = points.pow(k as u32);
            if (index / stride) % points + 1 < points {
                let next = &grid[index + stride].0;
                for (m, spans) in spanned.iter_mut().enumerate() {
                    if (next[m] - lengths[m]).abs() > SPAN_THRESHOLD {
                        spans[k] = true;
                    }
                }
            }
        }
    }
    spanned
        .iter()
        .map(|s| (0..n).filter(|&k| s[k]).collect())
        .collect()
}

/// A muscle's share of the surrogate: the sum of some of its path pieces, a function of the
/// coordinates `span` only.
struct Part {
    muscle: usize,
    span: Vec<usize>,
    /// The pieces' columns in a [`Sample`].
    pieces: Vec<usize>,
}

/// Each muscle's pieces gathered into parts: one per span that is not within another of
/// the muscle's piece spans, each piece added to the first part whose span holds its own.
/// (A muscle's pieces add up, so pieces far apart along the path share a part as readily as
/// neighbours.)
fn parts(pieces_per_muscle: &[usize], spans: &[Vec<usize>]) -> Vec<Part> {
    let mut parts = Vec::new();
    let mut column = 0;
    for (muscle, &count) in pieces_per_muscle.iter().enumerate() {
        let columns = column..column + count;
        column += count;
        let within = |a: &[usize], b: &[usize]| a.iter().all(|c| b.contains(c));
        let first = parts.len();
        for c in columns.clone() {
            let span = &spans[c];
            let covered = columns.clone().any(|o| {
                o != c && within(span, &spans[o]) && (spans[o].len() > span.len() || o < c)
            });
            if !covered {
                parts.push(Part {
                    muscle,
                    span: span.clone(),
                    pieces: Vec::new(),
                });
            }
        }
        for c in columns {
            let part = parts[first..]
                .iter_mut()
                .find(|p| within(&spans[c], &p.span))
                .expect("every piece's span is within a maximal one");
            part.pieces.push(c);
        }
    }
    parts
}

/// Points per grid coordinate from the settings' spacing (`line_spacing` for a grid over one
/// coordinate), the spacing widened by 2 % at a time until the grid has at most `max_samples`
/// postures (or every coordinate is at [`MIN_POINTS`]); with the factor the spacing was widened
/// by.
fn grid_points(
    coordinates: &[usize],
    ranges: &[[f64; 2]],
    settings: &SurrogateSettings,
) -> (Vec<usize>, f64) {
    let aimed = if coordinates.len() == 1 {
        settings.line_spacing
    } else {
        settings.spacing
    };
    let mut h = aimed;
    let points = loop {
        let points: Vec<usize> = coordinates
            .iter()
            .map(|&k| {
                let width = ranges[k][1] - ranges[k][0];
                // A float-to-integer cast saturates, so a tiny spacing gives usize::MAX here.
                ((width / h).ceil() as usize)
                    .saturating_add(1)
                    .max(MIN_POINTS)
            })
            .collect();
        let count = points.iter().try_fold(1usize, |a, &b| a.checked_mul(b));
        match count {
            Some(c) if c <= settings.max_samples.max(1) => break points,
            _ if points.iter().all(|&p| p == MIN_POINTS) => break points,
            _ => h *= 1.02,
        }
    };
    (points, h / aimed)
}

/// The muscles with a part on a grid that [`SurrogateSettings::exact_beyond`] finds too coarse
/// (ascending), taken out of `sets` with all their parts; none without that setting.
fn take_exact_muscles(
    sets: &mut BTreeMap<Vec<usize>, Vec<&Part>>,
    ranges: &[[f64; 2]],
    settings: &SurrogateSettings,
) -> Vec<usize> {
    let Some(limit) = settings.exact_beyond else {
        return Vec::new();
    };
    let mut exact: Vec<usize> = sets
        .iter()
        .filter(|(coordinates, _)| grid_points(coordinates, ranges, settings).1 > limit)
        .flat_map(|(_, parts)| parts.iter().map(|p| p.muscle))
        .collect();
    exact.sort_unstable();
    exact.dedup();
    for parts in sets.values_mut() {
        parts.retain(|p| exact.binary_search(&p.muscle).is_err());
    }
    sets.retain(|_, parts| !parts.is_empty());
    exact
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
    /// each function's base and its f32 deviations from it; `pieces` holds, per muscle of the
    /// grid (in the order of its `lengths`), the sample columns its functions sum.
    fn store(&mut self, results: &[Sample], pieces: &[&[usize]]) {
        let nf = self.targets.len();
        let mut part_of = vec![0; nf];
        for (part, (f, rows)) in self.lengths.iter().enumerate() {
            part_of[*f] = part;
            rows.iter().for_each(|&r| part_of[r] = part);
        }
        let sample = |node: usize, f: usize| -> f64 {
            let (l, a) = &results[node];
            let columns = pieces[part_of[f]].iter();
            match self.targets[f] {
                Target::Length { .. } => columns.map(|&c| l[c]).sum(),
                Target::MomentArm { coordinate, .. } => columns.map(|&c| a[(coordinate, c)]).sum(),
            }
        };
        let base: Vec<f64> = (0..nf).map(|f| sample(0, f)).collect();
        let mut values = vec![0.0f32; results.len() * nf];
        for node in 0..results.len() {
            for f in 0..nf {
                values[node * nf + f] = (sample(node, f) - base[f]) as f32;
            }
        }
        self.base = base;
        self.values = values;
    }
}

impl PathSurrogate {
    /// Samples `body` (free coordinates over their ranges; a range that is not finite or is
    /// empty: the default ± 1 rad) and fits, per part of each muscle's path, its length and
    /// each of its nonzero moment-arm rows as functions of only the coordinates the part spans
    /// (|r| > 1e-9 m at some probe, or a length change as large between neighbouring probes of
    /// the grid). See the module docs for the method.
    pub fn fit(body: &Musculoskeletal, settings: &SurrogateSettings) -> Result<Self, String> {
        settings.check()?;
        let threads = settings.thread_count();
        let n = body.n_coordinates();
        let n_muscles = body.n_muscles();
        let (ranges, defaults) = ranges_and_defaults(body);

        let probes = probe_postures(&ranges, settings.probe_points)?;
        let mut rng = SplitMix(RANDOM_PROBE_SEED);
        let random: Vec<Vec<f64>> = (0..settings.random_probes)
            .map(|_| {
                let draw = |r: &[f64; 2]| r[0] + (r[1] - r[0]) * rng.uniform();
                ranges.iter().map(draw).collect()
            })
            .collect();
        let pieces = body.path_pieces();
        let n_pieces = pieces.iter().sum();
        let all: Vec<usize> = (0..n_muscles).collect();
        let on_grid = sample_all(body, &all, &probes, threads)?;
        let at_random = sample_all(body, &all, &random, threads)?;
        let piece_spans =
            spanned_coordinates(&on_grid, &at_random, settings.probe_points, n, n_pieces);
        let parts = parts(&pieces, &piece_spans);
        let mut spans = vec![Vec::new(); n_muscles];
        let mut sets: BTreeMap<Vec<usize>, Vec<&Part>> = BTreeMap::new();
        for part in &parts {
            spans[part.muscle].extend(&part.span);
            sets.entry(part.span.clone()).or_default().push(part);
        }
        for span in &mut spans {
            span.sort_unstable();
            span.dedup();
        }
        let exact = take_exact_muscles(&mut sets, &ranges, settings);

        let mut grids = Vec::new();
        let mut samples = probes.len() + random.len();
        for (coordinates, parts) in sets {
            let d = coordinates.len();
            if d > 8 {
                return Err(format!(
                    "a muscle spans {d} coordinates; at most 8 are supported"
                ));
            }
            let (points, _) = grid_points(&coordinates, &ranges, settings);
            // A muscle has at most one part per span, so the grid's muscles are distinct; the
            // samples hold only their pieces, muscle after muscle, so a part's columns are its
            // pieces' less its muscle's first piece, from the columns of the muscles before.
            let muscles: Vec<usize> = parts.iter().map(|p| p.muscle).collect();
            let mut grid = Grid::layout(coordinates, &ranges, points, &muscles);
            let postures = grid.postures(&defaults);
            let results = sample_all(body, &muscles, &postures, threads)?;
            samples += postures.len();
            let mut column = 0;
            let columns: Vec<Vec<usize>> = parts
                .iter()
                .map(|p| {
                    let offset = column;
                    column += pieces[p.muscle];
                    let start = pieces[..p.muscle].iter().sum::<usize>();
                    p.pieces.iter().map(|c| offset + c - start).collect()
                })
                .collect();
            let columns: Vec<&[usize]> = columns.iter().map(Vec::as_slice).collect();
            grid.store(&results, &columns);
            grids.push(grid);
        }
        Ok(Self {
            n_coordinates: n,
            n_muscles,
            spans,
            grids,
            exact,
            samples,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pieces_gather_into_a_part_per_widest_span() {
        // One muscle of five pieces and one of a single piece that spans nothing.
        let spans = vec![vec![0, 1], vec![], vec![2, 3], vec![0], vec![2, 3], vec![]];
        let parts = parts(&[5, 1], &spans);
        let got: Vec<_> = parts
            .iter()
            .map(|p| (p.muscle, p.span.clone(), p.pieces.clone()))
            .collect();
        assert_eq!(
            got,
            vec![
                (0, vec![0, 1], vec![0, 1, 3]),
                (0, vec![2, 3], vec![2, 4]),
                (1, vec![], vec![5]),
            ]
        );
    }

    #[test]
    fn a_length_that_changes_without_a_moment_arm_spans_its_coordinate() {
        // Two coordinates, two probe points each (first coordinate fastest), two pieces: the
        // first's length changes along coordinate 1 only, at zero moment arm; the second has a
        // moment arm about coordinate 0 at one probe.
        let probes: Vec<Sample> = (0..4)
            .map(|i| {
                let lengths = DVector::from_vec(vec![0.1 + 0.01 * (i / 2) as f64, 0.2]);
                let mut arms = DMatrix::zeros(2, 2);
                if i == 3 {
                    arms[(0, 1)] = 0.02;
                }
                (lengths, arms)
            })
            .collect();
        assert_eq!(
            spanned_coordinates(&probes, &[], 2, 2, 2),
            vec![vec![1], vec![0]]
        );
        // A random probe's moment arm spans its coordinate; its length, off the grid, does not
        // count as a change.
        let mut arms = DMatrix::zeros(2, 2);
        arms[(1, 1)] = -0.01;
        let random = [(DVector::from_vec(vec![0.5, 0.2]), arms)];
        assert_eq!(
            spanned_coordinates(&probes, &random, 2, 2, 2),
            vec![vec![1], vec![0, 1]]
        );
    }
}
