use plant::opensim::OsimModel;
fn main() {
    let mut seed: u64 = 12345;
    let mut rnd = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    for file in [
        "../shared/models/opensim/reference/MOBL_ARMS_41_forearm.osim",
        "../shared/models/opensim/arm26.osim",
        "../shared/models/opensim/wrist.osim",
        "../shared/models/opensim/MOBL_ARMS_41.osim",
    ] {
        let Ok(m) = OsimModel::from_file(file) else {
            eprintln!("skip {file}");
            continue;
        };
        let ranges: Vec<(f64, f64)> = m
            .independent_coordinates()
            .iter()
            .map(|c| (c.range.0.max(-3.0), c.range.1.min(3.0)))
            .collect();
        let all: Vec<usize> = (0..m.muscles().len()).collect();
        for _ in 0..60 {
            let q: Vec<f64> = ranges
                .iter()
                .map(|&(lo, hi)| if hi > lo { lo + (hi - lo) * rnd() } else { lo })
                .collect();
            let (l, r) = m.lengths_and_moment_arms(&q).unwrap();
            let (pl, pr) = m.piece_lengths_and_moment_arms(&q, &all).unwrap();
            let h = l
                .iter()
                .chain(r.iter())
                .chain(pl.iter())
                .chain(pr.iter())
                .fold(0u64, |h, x| h.rotate_left(5) ^ x.to_bits());
            println!("{h:016x} {}", l.iter().sum::<f64>());
        }
    }
}
