//! A fast surrogate of muscle path geometry: l_mt(q) and A(q) (free coordinates x muscles,
//! OpenSim's sign r = -dl/dq) as [`Musculoskeletal::muscle_geometry`] gives them, interpolated
//! on regular grids of samples of the exact geometry taken once by [`PathSurrogate::fit`].
//!
//! # Method
//!
//! - **Pieces and parts.** An OpenSim path is cut at its interior points that are always on
//!   it (fixed and moving points; [`Musculoskeletal::piece_geometry`]), so that every wrap
//!   tangent point falls in one piece and a muscle's length and moment arms are the sums of
//!   its pieces'. A piece depends only on the coordinates that move its points' and wrap
//!   objects' bodies relative to each other: a wrist extensor's piece from the humerus to the
//!   radius on the elbow and forearm coordinates, its piece from the radius to the hand on the
//!   wrist's. A piece spans a free coordinate where its moment arm about it exceeds 1e-9 m at
//!   some point of a coarse probe grid (`probe_points` per coordinate over every free
//!   coordinate) or of `random_probes` postures drawn over the ranges (a wrap that engages a
//!   piece only over part of the ranges can miss the grid: MoBL's EDCM wraps over the proximal
//!   row from its humerus piece at some postures), or its length changes by as much between
//!   neighbouring probes of the grid (OpenSim's moment arm leaves out a segment with both ends
//!   on one body even where one end is a moving point, whose length still changes with the
//!   point's coordinate). A muscle's pieces are
//!   gathered into parts, one per span that is not within another of its pieces' spans, each
//!   piece added to the first part whose span holds its own; a part is a function of its
//!   span's coordinates only. So a muscle over four coordinates becomes two functions of two,
//!   which a grid samples at a fine spacing within a budget where one 4-D grid is coarse. A
//!   project (TOML) model's muscle is one piece. Where a wrap object engages segments on both
//!   sides of a cut somewhere over the ranges (MoBL's ECRL, ECRB, FCU and EDCM, whose wraps
//!   over the elbow or the proximal row may take any segment of their range), the pieces span
//!   what the muscle spans and the part is the whole muscle.
//! - **Grids.** Parts that span the same set of coordinates share one regular grid over that
//!   set, from each coordinate's range (a range that is not finite or empty: the default ± 1
//!   rad), with points per coordinate from `spacing` (`line_spacing` for a grid over one
//!   coordinate, whose samples are few; at least 4 points), the spacing widened evenly
//!   over the grid's coordinates until the grid has at most `max_samples` postures. Every
//!   posture of a grid is one `piece_geometry` call for the grid's muscles only (the
//!   coordinates off the grid at their defaults), spread over threads; the samples land in
//!   fixed slots, so a fit is deterministic (bit for bit, whatever the thread count).
//! - **Coarse grids on the exact paths.** Where the budget widens a grid's spacing beyond
//!   [`SurrogateSettings::exact_beyond`] times the spacing aimed at, its muscles are left to
//!   their exact paths: the fit samples no part of them, and [`PathSurrogate::geometry`]
//!   evaluates them on the body ([`Musculoskeletal::muscle_geometry_of`], the same bits as the
//!   exact geometry). A coarse grid misses a wrap's kink by about the slope jump times its
//!   spacing, and cannot follow a path that jumps: MoBL's ECRL, ECRB, FCU and EDCM, whose wraps
//!   make each one function of the four coordinates on a grid about 0.15 rad apart (7.6 times
//!   the spacing aimed at), were off by up to 124 mm at random postures near their transitions
//!   and by 1.8 mm along the forearm motion. Their exact paths cost about 285k instructions
//!   per posture together, where the 46 interpolated muscles take about 1.3 µs. The allocator
//!   export asks for this by default (twice the spacing); a plant's export, which evaluates its
//!   geometry several times a step, does not by default (`None`: every muscle interpolated),
//!   and does with `--coarse-grids exact`.
//! - **Interpolant.** Each part's length and each of its moment-arm rows is interpolated
//!   separately by the tensor product of 4-point cubic Lagrange stencils (the cell's two
//!   points and one on each side, shifted inward at the grid's edges): exact for cubics, O(h⁴)
//!   where the path is smooth, continuous everywhere (C⁰: the slope jumps between cells by
//!   O(h³)). A local
//!   stencil rather than a global spline because OpenSim paths are not smooth everywhere: a
//!   wrap that flips sides, or engages only in a thin sliver of postures, makes the exact
//!   length jump by millimetres to centimetres, and a global (not-a-knot) spline spreads the
//!   ringing of such a jump over the grid, decaying only by a factor of about 0.27 per grid
//!   point; a local stencil keeps it within two cells. The samples of a grid are stored interleaved (all functions at
//!   one grid point together), so an evaluation computes 4 weights per coordinate once per grid
//!   and then runs 4^d contiguous multiply-adds over the grid's functions, which it adds to
//!   their muscles' lengths and moment arms.
//! - **Storage.** Each function's samples are kept as f32 deviations from its sample at the
//!   grid's first node (an f64 base): the deviations are at most the path's excursion over the
//!   grid (centimetres), so their rounding stays below 1e-9 m, far below the interpolation
//!   error, and the samples take half the memory (the MoBL allocator's surrogate 6 MB instead
//!   of 12; arm26's exported plant's 90 kB). [`PathSurrogate::write`] and
//!   [`PathSurrogate::read`] keep a surrogate in its own little-endian format (the samples
//!   raw), which loads at about the speed of a copy; serde still works for other uses.
//! - **Outside the grid.** The moment arms are held at the grid's edge (each coordinate clamped
//!   into its grid range), and the length is continued linearly with those edge moment arms,
//!   l(q) = l(q_c) - Σ_k r_k(q_c) (q_k - q_c,k), so that it stays continuous and consistent
//!   with the held moment arms to first order.
//!
//! # Errors and costs
//!
//! Measured by `plant/tests/path_surrogate.rs` (release build; the MoBL test is `#[ignore]`d
//! for the exact evaluations its check of transitions makes (26 s), run it with `--ignored`;
//! default settings: spacing 0.02 rad, 0.0025 rad over one coordinate, at most 40 000 postures
//! per grid, 2 threads): the
//! largest errors and the 99th percentile over (posture, muscle) at random postures off the
//! fitting grid, and the largest errors *away from transitions*, where the muscle's wrap set is
//! the same at the posture and at every grid sample the stencils combine and the exact
//! geometry's third differences along the stencils' grid lines stay below 2e-6 m (length) and
//! 2e-5 m (moment arm). Costs per call; `geometry` along a slow trajectory (as a plant steps)
//! and at random postures (cache misses on the larger grids).
//!
//! | model | grids, postures sampled, fit | largest length / moment arm | 99 % | away from transitions | `geometry` | exact |
//! | --- | --- | --- | --- | --- | --- | --- |
//! | shipped forearm (18 muscles, 4 coordinates) | 5, 99 769, 0.2 s | 3.4e-4 / 1.4e-2 m | 7.6e-6 / 1.4e-4 m | 6.1e-9 / 5.3e-8 m | 1.8 µs (2.5 µs random) | 1.9 µs |
//! | arm26 (6 muscles, 2 coordinates) | 2 (one per coordinate), 4 820, 0.3 s | 1.9e-2 / 1.8e-2 m | 5.8e-8 / 9.8e-8 m | 7.2e-7 / 2.2e-6 m | 0.15 µs | 64 µs |
//! | MoBL forearm (50 muscles, 4 coordinates) | 6, 56 966, 4.0 s | 0.86 / 0.24 m | 2.7e-3 / 7.9e-4 m | 8.1e-7 / 6.2e-6 m | 1.5 µs (1.8 µs random) | 530 µs |
//!
//! The largest errors are where the exact path is discontinuous: arm26's TRIlong, whose
//! glenoid wrap engages in a sliver about 2 mrad wide (its length 8.5 mm longer there),
//! BIClong, whose length jumps by 19 mm in a band of shoulder elevation 0.515-0.546 rad and
//! whose humeral-head wrap flips sides near -1.37 rad (its shoulder moment arm jumps from
//! -0.010 to +0.018 m within 5 mrad), and the MoBL wrist
//! extensors and flexors (ECRL, FCU, EDCM) whose exact paths jump by decimetres: ECRL's length
//! is about 0.57 m near full pronation (pro_sup -1.57 to -1.1 rad) but 0.88-0.90 m at postures
//! scattered among those (neighbouring grid samples differ by 0.3 m), a wrap solution that
//! fails there, which no interpolant of the samples can follow. Of the (posture, muscle) pairs
//! drawn, about 1 % are near transitions for arm26 (h = 0.0025 rad) and 15 % for MoBL. EDCM's
//! path jumps at the wrist's neutral posture itself: its length is 0.531 m at deviation and
//! flexion 0 but 0.445 m at deviation 0.02 rad or flexion 0.01 rad.
//! Where a wrap engages smoothly the length is C¹ and the moment arm has a kink; the stencil's
//! error there is of the order of the slope jump times the spacing. The MoBL muscles whose
//! wraps engage pieces on both sides of a cut (ECRL, ECRB, FCU, EDCM) get a coarse 4-D grid
//! (16 x 22 x 5 x 17 within 40 000 postures, about 0.15 rad), which is where its 99th
//! percentiles come from; a larger `max_samples` trades fitting time for them (160 000: a 25 s
//! fit, 7.3e-5 m (length) and 2.6e-4 m (moment arm) instead of 2.7e-3 and 7.9e-4). The
//! shipped forearm's exact geometry is as cheap as the surrogate: the surrogate pays off for
//! OpenSim models.
mod checks;
mod fit;
mod format;
mod grid;

pub use checks::{SplitMix, SurrogateErrors};

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use super::musculoskeletal::Musculoskeletal;

/// How [`PathSurrogate::fit`] samples a body.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SurrogateSettings {
    /// The grid spacing aimed at (rad) (m for a translation).
    pub spacing: f64,
    /// The spacing aimed at on a grid over one coordinate, whose samples are few (rad) (m for a
    /// translation): a kink where a wrap engages costs an error of about the slope jump times
    /// the spacing.
    #[serde(default = "default_line_spacing")]
    pub line_spacing: f64,
    /// The most postures one grid may have; the spacing is widened to stay within it.
    pub max_samples: usize,
    /// Points per coordinate of the probe grid that finds the spanned coordinates.
    pub probe_points: usize,
    /// Postures drawn at random over the ranges (a fixed sequence) whose moment arms also
    /// find them: a wrap that engages a piece over part of the ranges only (MoBL's EDCM over
    /// the proximal row, from the humerus) can miss the probe grid's points.
    #[serde(default = "default_random_probes")]
    pub random_probes: usize,
    /// Threads that sample (0: the machine's available parallelism).
    pub threads: usize,
    /// A grid whose spacing the `max_samples` budget widens to more than this many times the
    /// spacing aimed at leaves its muscles to their exact paths: the fit does not sample them,
    /// and [`PathSurrogate::geometry`] evaluates them on the body (see the module docs). `None`
    /// interpolates every muscle, however coarse its grid.
    #[serde(default)]
    pub exact_beyond: Option<f64>,
}

impl Default for SurrogateSettings {
    fn default() -> Self {
        Self {
            spacing: 0.02,
            line_spacing: DEFAULT_LINE_SPACING,
            max_samples: 40_000,
            probe_points: 5,
            random_probes: DEFAULT_RANDOM_PROBES,
            threads: 0,
            exact_beyond: None,
        }
    }
}

/// [`SurrogateSettings::line_spacing`] by default (rad): a grid over elbow flexion (2.27 rad)
/// then has 909 points.
pub const DEFAULT_LINE_SPACING: f64 = 0.0025;

fn default_line_spacing() -> f64 {
    DEFAULT_LINE_SPACING
}

/// [`SurrogateSettings::random_probes`] by default.
pub const DEFAULT_RANDOM_PROBES: usize = 2000;

fn default_random_probes() -> usize {
    DEFAULT_RANDOM_PROBES
}

/// The fewest points per grid coordinate (one 4-point stencil).
const MIN_POINTS: usize = 4;
/// A moment arm larger than this at some probe (of the grid or the random ones), or a length
/// change as large between neighbouring probes of the grid, makes a coordinate spanned (m).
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
    /// The muscles on their exact paths (ascending), whose grids would have been too coarse
    /// ([`SurrogateSettings::exact_beyond`]); no grid holds them.
    #[serde(default)]
    exact: Vec<usize>,
    /// The number of postures the fit evaluated (probes and grids).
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

impl PathSurrogate {
    /// (l_mt, A) at free coordinates q, the shapes of [`Musculoskeletal::muscle_geometry`]:
    /// lengths (m) per muscle, moment arms (m) free coordinates x muscles. Outside a grid the
    /// moment arms are those at its edge and the lengths continue linearly (module docs). The
    /// muscles on their exact paths ([`Self::exact_muscles`]) come from `body`, the body the
    /// surrogate was fitted to; its errors are theirs.
    ///
    /// # Panics
    /// If `q` does not have one value per free coordinate.
    pub fn geometry(
        &self,
        body: &Musculoskeletal,
        q: &[f64],
    ) -> Result<(DVector<f64>, DMatrix<f64>), String> {
        let mut lengths = DVector::zeros(self.n_muscles);
        let mut arms = DMatrix::zeros(self.n_coordinates, self.n_muscles);
        self.geometry_into(body, q, &mut lengths, &mut arms)?;
        Ok((lengths, arms))
    }

    /// [`PathSurrogate::geometry`] into existing storage (its shapes: n_muscles, and
    /// n_coordinates x n_muscles), which it overwrites.
    pub fn geometry_into(
        &self,
        body: &Musculoskeletal,
        q: &[f64],
        lengths: &mut DVector<f64>,
        arms: &mut DMatrix<f64>,
    ) -> Result<(), String> {
        assert_eq!(q.len(), self.n_coordinates, "one value per free coordinate");
        assert_eq!(lengths.len(), self.n_muscles);
        assert_eq!(arms.shape(), (self.n_coordinates, self.n_muscles));
        lengths.as_mut_slice().fill(0.0);
        arms.as_mut_slice().fill(0.0);
        for grid in &self.grids {
            grid.evaluate(q, lengths, arms);
        }
        if !self.exact.is_empty() {
            let muscles = body.n_muscles();
            if muscles != self.n_muscles {
                return Err(format!(
                    "the body has {muscles} muscles, the path surrogate {}",
                    self.n_muscles
                ));
            }
            let (exact_lengths, exact_arms) = body.muscle_geometry_of(q, &self.exact)?;
            for (i, &m) in self.exact.iter().enumerate() {
                lengths[m] = exact_lengths[i];
                arms.column_mut(m).copy_from(&exact_arms.column(i));
            }
        }
        Ok(())
    }

    /// The muscles whose lengths and moment arms come from their exact paths (ascending): those
    /// whose grid [`SurrogateSettings::exact_beyond`] found too coarse.
    pub fn exact_muscles(&self) -> &[usize] {
        &self.exact
    }

    /// The free coordinates muscle `m` spans (indices into q): those its parts span.
    pub fn spanned(&self, m: usize) -> &[usize] {
        &self.spans[m]
    }

    /// The grid spacing of muscle `m` along each coordinate it spans (in [`Self::spanned`]'s
    /// order), the widest of its parts' grids over that coordinate (rad); zeros for a muscle on
    /// its exact path, which has no grid.
    pub fn spacing(&self, m: usize) -> Vec<f64> {
        self.spans[m]
            .iter()
            .map(|c| {
                self.grids_of(m)
                    .filter_map(|(g, _)| {
                        g.coordinates.iter().position(|x| x == c).map(|k| g.step[k])
                    })
                    .fold(0.0, f64::max)
            })
            .collect()
    }

    /// The number of postures the fit evaluated (probes and grids).
    pub fn samples(&self) -> usize {
        self.samples
    }

    /// The grids: per distinct spanned set, its coordinates, points per coordinate and the
    /// muscles with a part there.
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

    /// The grids that hold a part of muscle `m`, each with the part's length entry (its
    /// position in the grid's targets and its moment-arm rows').
    fn grids_of(&self, m: usize) -> impl Iterator<Item = (&Grid, &(usize, Vec<usize>))> {
        self.grids.iter().filter_map(move |g| {
            g.lengths
                .iter()
                .find(|(f, _)| g.targets[*f] == Target::Length { muscle: m })
                .map(|entry| (g, entry))
        })
    }
}
