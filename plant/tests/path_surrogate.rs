//! plant::models::path_surrogate against the exact path geometry (`muscle_geometry`) at random
//! postures off the fitting grid: the shipped forearm (always), arm26 and the MoBL forearm (with
//! ../shared; skipped with a message otherwise), with the errors near wrap transitions told
//! apart from those away from them for arm26; the cost of `geometry` against the exact call
//! (printed); a fit is deterministic and survives serde; a muscle's path pieces add up to it. The
//! MoBL test (26 s, most of it the exact evaluations of its check of transitions) is
//! `#[ignore]`d: `cargo test --release -p plant --test path_surrogate -- --ignored`.
//!
//! The bounds are those of a release build with the default settings; a debug build fits
//! coarser grids (so the tests stay quick) and checks looser bounds.
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use nalgebra::{DMatrix, DVector};
use plant::models::musculoskeletal::Musculoskeletal;
use plant::models::path_surrogate::{PathSurrogate, SplitMix, SurrogateErrors, SurrogateSettings};

fn shared(name: &str) -> Option<PathBuf> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/models/opensim")
        .join(name);
    if path.exists() {
        Some(path)
    } else {
        println!(
            "skipped: {} is absent (../shared is not in this checkout)",
            path.display()
        );
        None
    }
}

const RELEASE: bool = !cfg!(debug_assertions);

/// The default settings in a release build; in a debug build (where an exact MoBL call takes
/// tens of ms) grids of at most `debug_samples` postures.
fn settings(debug_samples: usize) -> SurrogateSettings {
    if RELEASE {
        SurrogateSettings::default()
    } else {
        SurrogateSettings {
            spacing: 0.1,
            line_spacing: 0.1,
            max_samples: debug_samples,
            random_probes: 200,
            ..SurrogateSettings::default()
        }
    }
}

/// Fits `body`, prints the grids, the fitting time, the errors and the costs; returns the
/// surrogate and its largest (length, moment arm) errors.
fn fit_and_report(
    name: &str,
    body: &Musculoskeletal,
    settings: &SurrogateSettings,
    postures: usize,
) -> (PathSurrogate, SurrogateErrors) {
    let start = Instant::now();
    let surrogate = PathSurrogate::fit(body, settings).unwrap();
    let fit_time = start.elapsed().as_secs_f64();
    let coordinates = body.free_coordinates();
    let muscles = body.muscle_names();
    println!(
        "{name}: {} muscles, {} free coordinates, fit {fit_time:.2} s over {} postures",
        muscles.len(),
        coordinates.len(),
        surrogate.samples()
    );
    for (coords, points, ms) in surrogate.grids() {
        let names: Vec<&str> = coords
            .iter()
            .map(|&k| coordinates[k].name.as_str())
            .collect();
        println!("  grid {names:?} points {points:?}: {} muscles", ms.len());
    }
    let report = surrogate.errors(body, postures);
    assert_eq!(
        (report.exact_failures, report.surrogate_failures),
        (0, 0),
        "{name}: postures where the exact geometry or the surrogate's failed"
    );
    for (m, (el, ea)) in report.per_muscle.iter().enumerate() {
        println!(
            "  {:>12}: length {el:.2e} m, moment arm {ea:.2e} m",
            muscles[m]
        );
    }
    println!(
        "  largest: length {:.2e} m ({} at {:?}), moment arm {:.2e} m ({} at {:?})",
        report.length,
        muscles[report.length_at.0],
        report.length_at.1,
        report.moment_arm,
        muscles[report.moment_arm_at.0],
        report.moment_arm_at.1
    );

    println!(
        "  quantiles (median, 99 %, 99.9 %): length {:.1e} {:.1e} {:.1e} m, moment arm {:.1e} \
         {:.1e} {:.1e} m",
        report.length_quantiles[0],
        report.length_quantiles[1],
        report.length_quantiles[2],
        report.moment_arm_quantiles[0],
        report.moment_arm_quantiles[1],
        report.moment_arm_quantiles[2]
    );

    // Cost of one evaluation, surrogate and exact.
    let mut rng = SplitMix(7);
    let qs: Vec<Vec<f64>> = (0..256)
        .map(|_| {
            coordinates
                .iter()
                .map(|c| c.range[0] + (c.range[1] - c.range[0]) * rng.uniform())
                .collect()
        })
        .collect();
    let reps = if RELEASE { 40usize } else { 2 };
    let start = Instant::now();
    let mut sink = 0.0;
    for _ in 0..reps {
        for q in &qs {
            let (l, a) = surrogate.geometry(body, q).unwrap();
            sink += l[0] + a[(0, 0)];
        }
    }
    let surrogate_us = start.elapsed().as_secs_f64() / (reps * qs.len()) as f64 * 1e6;
    // Along a slow trajectory (as a plant steps): consecutive postures close together.
    let steps = if RELEASE { 20_000usize } else { 1000 };
    let start = Instant::now();
    for i in 0..steps {
        let phase = i as f64 / steps as f64 * std::f64::consts::TAU;
        let q: Vec<f64> = coordinates
            .iter()
            .enumerate()
            .map(|(k, c)| {
                let mid = 0.5 * (c.range[0] + c.range[1]);
                mid + 0.4 * (c.range[1] - c.range[0]) * (phase * (k + 1) as f64).sin()
            })
            .collect();
        let (l, a) = surrogate.geometry(body, &q).unwrap();
        sink += l[0] + a[(0, 0)];
    }
    let trajectory_us = start.elapsed().as_secs_f64() / steps as f64 * 1e6;
    let start = Instant::now();
    for q in qs.iter().take(50) {
        let (l, a) = body.muscle_geometry(q).unwrap();
        sink += l[0] + a[(0, 0)];
    }
    let exact_us = start.elapsed().as_secs_f64() / 50.0 * 1e6;
    println!(
        "  cost: geometry {surrogate_us:.2} µs at random postures, {trajectory_us:.2} µs along a \
         trajectory; muscle_geometry {exact_us:.1} µs ({}x) [{sink:.1}]",
        (exact_us / trajectory_us).round()
    );
    (surrogate, report)
}

#[test]
fn the_shipped_forearm() {
    let body = Musculoskeletal::forearm();
    let (s, r) = fit_and_report(
        "forearm",
        &body,
        &settings(1500),
        if RELEASE { 4000 } else { 300 },
    );
    let (away_l, away_a, _, _) = by_transitions(&body, &s, if RELEASE { 300 } else { 20 });
    check("forearm", &r, (away_l, away_a), FOREARM_BOUNDS);
}

/// Bounds on (largest length, largest moment arm, 99 % length, 99 % moment arm, away length,
/// away moment arm) [m], release and debug.
type Bounds = ([f64; 6], [f64; 6]);
const FOREARM_BOUNDS: Bounds = (
    [1e-3, 3e-2, 2e-5, 3e-4, 1e-7, 1e-6],
    [1e9, 1e9, 1e-2, 1e-2, 1e-3, 1e-3],
);
const ARM26_BOUNDS: Bounds = (
    [3e-2, 5e-2, 1e-6, 1e-6, 2e-6, 1e-5],
    [1e9, 1e9, 1e-2, 1e-2, 1e-3, 1e-3],
);
const MOBL_BOUNDS: Bounds = (
    [2.0, 0.5, 4e-3, 1.2e-3, 1e-6, 1e-5],
    [1e9, 1e9, 1e-1, 1e-1, 1e-2, 1e-2],
);

fn check(name: &str, r: &SurrogateErrors, away: (f64, f64), bounds: Bounds) {
    let got = [
        r.length,
        r.moment_arm,
        r.length_quantiles[1],
        r.moment_arm_quantiles[1],
        away.0,
        away.1,
    ];
    let bound = if RELEASE { bounds.0 } else { bounds.1 };
    for (what, (g, b)) in [
        "largest length",
        "largest moment arm",
        "99 % length",
        "99 % moment arm",
        "length away from transitions",
        "moment arm away from transitions",
    ]
    .iter()
    .zip(got.iter().zip(bound))
    {
        assert!(*g <= b, "{name}: {what} error {g:.2e} m above {b:.1e} m");
    }
}

#[test]
fn a_fit_is_deterministic_and_serializable() {
    let body = Musculoskeletal::forearm();
    let coarse = SurrogateSettings {
        spacing: 0.2,
        max_samples: 500,
        ..SurrogateSettings::default()
    };
    let a = PathSurrogate::fit(&body, &coarse).unwrap();
    let b = PathSurrogate::fit(
        &body,
        &SurrogateSettings {
            threads: 1,
            ..coarse
        },
    )
    .unwrap();
    assert_eq!(a, b);
    let json = serde_json::to_string(&a).unwrap();
    let c: PathSurrogate = serde_json::from_str(&json).unwrap();
    assert_eq!(a, c);
    let q = [0.4, 0.1, 0.2, -0.1];
    assert_eq!(a.geometry(&body, &q), c.geometry(&body, &q));
    fn thread_safe<T: Clone + Send + Sync>() {}
    thread_safe::<PathSurrogate>();
}

/// The set of wrap objects a muscle's path touches at a posture.
fn wraps(body: &Musculoskeletal, q: &[f64], m: usize) -> Vec<String> {
    let Some(model) = body.osim() else {
        return Vec::new();
    };
    model
        .path_in_ground(&body.posture(q), m)
        .unwrap()
        .into_iter()
        .map(|(n, _)| n)
        .filter(|n| n.ends_with("/1") || n.ends_with("/2"))
        .collect()
}

/// Exact geometry by posture (its bits), shared by the muscles of a grid.
type Cache = HashMap<Vec<u64>, (DVector<f64>, DMatrix<f64>)>;

/// The largest third differences (length, moment arm) of muscle `m`'s exact geometry along
/// the grid lines of the stencil the surrogate combines at q [m]: about h³ f‴ where the path is
/// smooth, about the slope jump times h across a kink, the jump itself across a jump.
fn third_differences(
    body: &Musculoskeletal,
    s: &PathSurrogate,
    q: &[f64],
    m: usize,
    cache: &mut Cache,
) -> (f64, f64) {
    let (mut worst_l, mut worst_a) = (0.0f64, 0.0f64);
    for (coordinates, stencil) in s.stencils(m, q) {
        let exact: Vec<_> = stencil
            .iter()
            .map(|p| {
                let key: Vec<u64> = p.iter().map(|x| x.to_bits()).collect();
                let (l, a) = cache
                    .entry(key)
                    .or_insert_with(|| body.muscle_geometry(p).unwrap());
                (l[m], a.column(m).into_owned())
            })
            .collect();
        for k in 0..coordinates.len() {
            let stride = 1usize << (2 * k);
            for base in 0..stencil.len() {
                if (base >> (2 * k)) & 3 != 0 {
                    continue;
                }
                let at = |i: usize| &exact[base + i * stride];
                let diff_l = at(3).0 - 3.0 * at(2).0 + 3.0 * at(1).0 - at(0).0;
                let diff_a = &at(3).1 - &at(2).1 * 3.0 + &at(1).1 * 3.0 - &at(0).1;
                worst_l = worst_l.max(diff_l.abs());
                worst_a = worst_a.max(diff_a.amax());
            }
        }
    }
    (worst_l, worst_a)
}

/// True where muscle `m`'s path is smooth over what the surrogate combines at q: its wrap set at
/// q is the one at every grid posture of the stencil, and the third differences there stay below
/// 2e-6 m (length) and 2e-5 m (moment arm; see [`third_differences`]).
fn away_from_transitions(
    body: &Musculoskeletal,
    s: &PathSurrogate,
    q: &[f64],
    m: usize,
    cache: &mut Cache,
) -> bool {
    let here = wraps(body, q, m);
    s.stencils(m, q)
        .iter()
        .flat_map(|(_, postures)| postures)
        .all(|p| wraps(body, p, m) == here)
        && {
            let (l, a) = third_differences(body, s, q, m, cache);
            l < 2e-6 && a < 2e-5
        }
}

/// The largest errors at random postures away from wrap transitions and near them (see
/// [`away_from_transitions`]): (away length, away moment arm, near length, near moment arm).
fn by_transitions(
    body: &Musculoskeletal,
    s: &PathSurrogate,
    postures: usize,
) -> (f64, f64, f64, f64) {
    let mut rng = SplitMix(11);
    let coordinates = body.free_coordinates();
    let (mut away_l, mut away_a, mut near_l, mut near_a) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    let (mut n_away, mut n_near) = (0, 0);
    for _ in 0..postures {
        let q: Vec<f64> = coordinates
            .iter()
            .map(|c| c.range[0] + (c.range[1] - c.range[0]) * rng.uniform())
            .collect();
        let (l, a) = body.muscle_geometry(&q).unwrap();
        let (ls, as_) = s.geometry(body, &q).unwrap();
        let mut cache = Cache::new();
        for m in 0..l.len() {
            let e_l = (l[m] - ls[m]).abs();
            let e_a = (0..q.len())
                .map(|k| (a[(k, m)] - as_[(k, m)]).abs())
                .fold(0.0, f64::max);
            if away_from_transitions(body, s, &q, m, &mut cache) {
                n_away += 1;
                away_l = away_l.max(e_l);
                away_a = away_a.max(e_a);
            } else {
                n_near += 1;
                near_l = near_l.max(e_l);
                near_a = near_a.max(e_a);
            }
        }
    }
    println!(
        "  away from wrap transitions ({n_away} muscle postures): length {away_l:.2e} m, \
         moment arm {away_a:.2e} m; near them ({n_near}): length {near_l:.2e} m, moment arm \
         {near_a:.2e} m"
    );
    (away_l, away_a, near_l, near_a)
}

#[test]
fn arm26() {
    let Some(path) = shared("arm26.osim") else {
        return;
    };
    let body = Musculoskeletal::load(&path, &[]).unwrap();
    let (s, r) = fit_and_report(
        "arm26",
        &body,
        &settings(1500),
        if RELEASE { 4000 } else { 300 },
    );
    let (away_l, away_a, _, _) = by_transitions(&body, &s, if RELEASE { 1500 } else { 100 });
    check("arm26", &r, (away_l, away_a), ARM26_BOUNDS);
}

// The MoBL test takes about 26 s (a 5 s fit, then about 20 s of exact evaluations at the
// stencils' postures to tell transitions apart): kept out of `make test`'s time; run it with
// `cargo test --release -p plant --test path_surrogate -- --ignored`.
#[test]
#[ignore = "26 s: run with --ignored"]
fn mobl_forearm() {
    let Some(path) = shared("reference/MOBL_ARMS_41_forearm.osim") else {
        return;
    };
    let body = Musculoskeletal::load(&path, &[]).unwrap();
    let (s, r) = fit_and_report(
        "MoBL forearm",
        &body,
        &settings(300),
        if RELEASE { 2000 } else { 30 },
    );
    let (away_l, away_a, _, _) = by_transitions(&body, &s, if RELEASE { 100 } else { 1 });
    check("MoBL forearm", &r, (away_l, away_a), MOBL_BOUNDS);
}

/// A muscle's path pieces add up to its length and moment arms, and the pieces of some muscles
/// are those muscles' columns of all the pieces, at random postures of arm26 and the MoBL
/// forearm (which cut their paths into 2-10 pieces).
#[test]
fn path_pieces_add_up_to_their_muscles() {
    for name in ["arm26.osim", "reference/MOBL_ARMS_41_forearm.osim"] {
        let Some(path) = shared(name) else {
            return;
        };
        let body = Musculoskeletal::load(&path, &[]).unwrap();
        let pieces = body.path_pieces();
        let n_muscles = pieces.len();
        assert!(pieces.iter().any(|&p| p > 1), "{name}: no path is cut");
        let coordinates = body.free_coordinates();
        let mut rng = SplitMix(3);
        let all: Vec<usize> = (0..n_muscles).collect();
        let some: Vec<usize> = (0..n_muscles).filter(|m| m % 3 == 1).collect();
        for _ in 0..if RELEASE { 20 } else { 2 } {
            let q: Vec<f64> = coordinates
                .iter()
                .map(|c| c.range[0] + (c.range[1] - c.range[0]) * rng.uniform())
                .collect();
            let (l, a) = body.muscle_geometry(&q).unwrap();
            let (pl, pa) = body.piece_geometry(&q, &all).unwrap();
            let (sl, sa) = body.piece_geometry(&q, &some).unwrap();
            let (wl, wa) = body.muscle_geometry_of(&q, &some).unwrap();
            for (i, &m) in some.iter().enumerate() {
                assert_eq!(wl[i].to_bits(), l[m].to_bits(), "{name} muscle {m} alone");
                assert_eq!(wa.column(i), a.column(m), "{name} muscle {m} alone");
            }
            let mut column = 0;
            let mut some_column = 0;
            for m in 0..n_muscles {
                let range = column..column + pieces[m];
                let length: f64 = range.clone().map(|c| pl[c]).sum();
                assert!(
                    (length - l[m]).abs() < 1e-12,
                    "{name} muscle {m}: {length} vs {}",
                    l[m]
                );
                for k in 0..q.len() {
                    let arm: f64 = range.clone().map(|c| pa[(k, c)]).sum();
                    assert!((arm - a[(k, m)]).abs() < 1e-12, "{name} muscle {m} row {k}");
                }
                if some.contains(&m) {
                    for c in range.clone() {
                        assert_eq!(sl[some_column].to_bits(), pl[c].to_bits());
                        assert_eq!(sa.column(some_column), pa.column(c));
                        some_column += 1;
                    }
                }
                column = range.end;
            }
            assert_eq!((column, some_column), (pl.len(), sl.len()));
        }
        assert!(body
            .piece_geometry(&vec![0.0; coordinates.len()], &[n_muscles])
            .is_err());
        assert!(body
            .muscle_geometry_of(&vec![0.0; coordinates.len()], &[n_muscles])
            .is_err());
    }
}

/// With `exact_beyond`, the muscles on grids widened past it take their exact paths: their
/// columns are `muscle_geometry`'s to the bit, the others' those of the fit that interpolates
/// every muscle, and the fit samples fewer postures (the shipped forearm, on a budget of 300
/// postures per grid that widens most of its grids).
#[test]
fn muscles_on_coarse_grids_take_their_exact_paths() {
    let body = Musculoskeletal::forearm();
    let n_muscles = body.muscle_names().len();
    let interpolated = SurrogateSettings {
        spacing: 0.3,
        max_samples: 300,
        ..SurrogateSettings::default()
    };
    let hybrid = SurrogateSettings {
        exact_beyond: Some(1.5),
        ..interpolated.clone()
    };
    let a = PathSurrogate::fit(&body, &interpolated).unwrap();
    let b = PathSurrogate::fit(&body, &hybrid).unwrap();
    assert!(a.exact_muscles().is_empty());
    let exact = b.exact_muscles().to_vec();
    println!(
        "on their exact paths: {exact:?} of {n_muscles}; {} and {} postures sampled",
        a.samples(),
        b.samples()
    );
    assert!(!exact.is_empty() && exact.len() < n_muscles);
    for &m in &exact {
        assert_eq!(a.spanned(m), b.spanned(m));
    }
    assert!(b.samples() < a.samples());
    let coordinates = body.free_coordinates();
    let mut rng = SplitMix(5);
    for _ in 0..50 {
        let q: Vec<f64> = coordinates
            .iter()
            .map(|c| c.range[0] + (c.range[1] - c.range[0]) * rng.uniform())
            .collect();
        let (l, r) = body.muscle_geometry(&q).unwrap();
        let (la, ra) = a.geometry(&body, &q).unwrap();
        let (lb, rb) = b.geometry(&body, &q).unwrap();
        for m in 0..n_muscles {
            let (wl, wr) = if exact.contains(&m) {
                (&l, &r)
            } else {
                (&la, &ra)
            };
            assert_eq!(lb[m].to_bits(), wl[m].to_bits(), "muscle {m}");
            assert_eq!(rb.column(m), wr.column(m), "muscle {m}");
        }
    }
    // A limit no grid reaches is the fit that interpolates every muscle.
    let lenient = SurrogateSettings {
        exact_beyond: Some(1e6),
        ..interpolated.clone()
    };
    assert_eq!(PathSurrogate::fit(&body, &lenient).unwrap(), a);
    let bad = SurrogateSettings {
        exact_beyond: Some(0.5),
        ..interpolated
    };
    assert!(PathSurrogate::fit(&body, &bad)
        .unwrap_err()
        .contains("exact_beyond"));
}

/// A path whose first point is off (a ConditionalPathPoint) numbers its pieces as the whole
/// path does: its first piece is then empty and the others keep their places (arm26's TRIlong
/// with its origin made conditional on the elbow).
#[test]
fn a_path_whose_first_point_is_off_keeps_its_pieces_in_place() {
    let Some(path) = shared("arm26.osim") else {
        return;
    };
    let text = std::fs::read_to_string(&path).unwrap();
    let start = text.find(r#"<PathPoint name="TRIlong-P1">"#).unwrap();
    let end = start + text[start..].find("</PathPoint>").unwrap() + "</PathPoint>".len();
    let origin = text[start..end]
        .replace("<PathPoint ", "<ConditionalPathPoint ")
        .replace(
            "</PathPoint>",
            "<socket_coordinate>/jointset/r_elbow/r_elbow_flex</socket_coordinate>\
             <range>0.5 2</range></ConditionalPathPoint>",
        );
    let edited = format!("{}{}{}", &text[..start], origin, &text[end..]);
    let model = plant::models::opensim::OsimModel::from_str(&edited).unwrap();
    let body = Musculoskeletal::from_osim(model, &[]).unwrap();
    let triceps = body
        .muscle_names()
        .iter()
        .position(|m| m == "TRIlong")
        .unwrap();
    assert_eq!(
        body.path_pieces()[triceps],
        4,
        "TRIlong is cut at P2, P3 and P4"
    );
    for (elbow, origin_on) in [(1.0, true), (0.2, false)] {
        let q = [0.1, elbow];
        let (lengths, arms) = body.piece_geometry(&q, &[triceps]).unwrap();
        let (l, a) = body.muscle_geometry(&q).unwrap();
        assert!((lengths.sum() - l[triceps]).abs() < 1e-12);
        for k in 0..2 {
            assert!((arms.row(k).sum() - a[(k, triceps)]).abs() < 1e-12);
        }
        // The piece from the origin to P2 is there only while the origin is on.
        assert_eq!(lengths[0] > 0.0, origin_on, "elbow {elbow}: {lengths:?}");
        assert!(
            lengths.iter().skip(1).all(|&x| x > 0.0),
            "elbow {elbow}: {lengths:?}"
        );
    }
}
