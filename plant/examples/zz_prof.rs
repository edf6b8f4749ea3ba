use plant::opensim::OsimModel;
fn main() {
    let m = OsimModel::from_file("../shared/models/opensim/reference/MOBL_ARMS_41_forearm.osim")
        .unwrap();
    let names: Vec<String> = m.muscles().iter().map(|x| x.name.clone()).collect();
    let idx: Vec<usize> = ["ECRL", "ECRB", "FCU", "EDCM"]
        .iter()
        .map(|n| names.iter().position(|x| x == n).unwrap())
        .collect();
    let ind: Vec<String> = m
        .independent_coordinates()
        .iter()
        .map(|c| c.name.clone())
        .collect();
    let coords: Vec<usize> = ["elbow_flexion", "pro_sup", "deviation", "flexion"]
        .iter()
        .map(|n| ind.iter().position(|x| x == n).unwrap())
        .collect();
    let mut q = m.default_posture();
    let n: usize = std::env::args().nth(1).map_or(200, |s| s.parse().unwrap());
    let mut acc = 0.0;
    for k in 0..n {
        let s = k as f64 / n as f64;
        q[coords[0]] = 0.3 + 1.5 * s;
        q[coords[1]] = 0.15 + 0.9 * (s * 7.0).sin().abs();
        q[coords[2]] = 0.0;
        q[coords[3]] = 0.0;
        let (l, r) = m
            .lengths_and_moment_arms_about(&q, &idx, &coords, false)
            .unwrap();
        acc += l.iter().sum::<f64>() + r.sum();
    }
    println!("{acc}");
}
