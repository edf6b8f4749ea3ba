"""Runs the exoskeleton paper's elbow flexion/extension (Ueda et al., Figs. 7 and 8, Tables I and
II) through cosim and writes, per setting, the CSV, a PNG like Fig. 8 and the time-averaged ratios:

    python examples/exo/run.py [--output results] [--step 0.01] [--cosim target/release/cosim]

Settings (examples/exo/make_systems.py): brachialis (BRA) and brachioradialis (BRD) x 0.5, the
others x 1 (Fig. 8, elbow 0 -> 90 deg -> 0 in 4 s), x 0 (Experiment 1, Table I) and x 2
(Experiment 2, Table II), both in the experiments' 2 s.

Writes <output>/exo_elbow_x<x>.csv (every output of the five components), exo_elbow_x<x>.png
(nominal f0, desired fd, controlled f of Step 3, and the forces under the torque the pneumatic
actuators deliver, of the muscles in Fig. 8's legend plus the pronator teres) and exo_ratios.csv.

Time-averaged ratio (Tables I and II: "the ratios between the time average of the nominal and
obtained muscle forces"): ratio = sum_k f(t_k) / sum_k f0(t_k) over the samples t_k where f0 is
not negligible, f0(t_k) >= 5 % of that muscle's largest f0 in the run; a muscle whose largest f0
is below 1 N carries no load in this motion and gets no ratio (printed as '-').
"""
import pathlib
import subprocess
import sys

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(1, str(HERE.parent))
import make_systems  # noqa: E402
from csv_ratios import example_arguments, load, time_averaged_ratio  # noqa: E402

MUSCLES = ["BRA", "BRD", "BIClong", "BICshort", "FCU", "FCR", "PT", "ECRL"]
FIGURE_MUSCLES = ["BIClong", "BICshort", "BRA", "BRD", "FCU", "FCR", "PT"]


def run_system(cosim, name, output, step):
    csv = output / f"exo_{name}.csv"
    command = [str(cosim), "run", str(HERE / f"{name}.ssd"), "--algorithm", "gauss-seidel",
               "--step", repr(step), "-o", str(csv)]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(command)} failed:\n{done.stderr}")
    return csv


def ratios(d, ratio):
    rows = []
    for m in make_systems_muscles(d):
        desired = ratio if m in make_systems.CONTROLLED else 1.0
        rows.append((m, desired, time_averaged_ratio(d[f"allocator.f0_{m}"], d[f"allocator.f_{m}"]),
                     time_averaged_ratio(d[f"allocator.f0_{m}"], d[f"delivered.f0_{m}"]),
                     float(np.max(d[f"allocator.f0_{m}"]))))
    return rows


def make_systems_muscles(d):
    return [k[len("allocator.f0_"):] for k in d if k.startswith("allocator.f0_")]


def plot(d, name, ratio, png):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    t = d["time"]
    panels = [("f0", "allocator.f0_", "(a) Step 1: nominal muscle force"),
              ("fd", "allocator.fd_", "(b) Step 2: desired muscle force"),
              ("f", "allocator.f_", "(c) Step 3: controlled muscle force"),
              ("delivered", "delivered.f0_", "(d) with the delivered actuator forces")]
    fig, axes = plt.subplots(1, 5, figsize=(19, 4.2), sharex=True)
    top = max(float(np.max(d[f"allocator.f0_{m}"])) for m in FIGURE_MUSCLES) * 1.1 * max(1.0, ratio)
    for ax, (_, prefix, title) in zip(axes, panels):
        for m in FIGURE_MUSCLES:
            ax.plot(t, d[prefix + m], label=m, lw=1.8 if m in make_systems.CONTROLLED else 1.0)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("Time [s]")
        ax.set_ylim(0, top)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("Muscle force [N]")
    axes[2].legend(fontsize=8, loc="upper right")
    ax = axes[4]
    ax.plot(t, np.degrees(d["motion.q_elbow_flexion"]), "k", label="elbow flexion [deg]")
    for a in ("exo_elbow_flexor", "exo_elbow_extensor"):
        ax.plot(t, d[f"allocator.p_{a}"], "--", label=f"p_d {a} [N]")
        ax.plot(t, d[f"pneumatics.F_{a}"], label=f"F {a} [N]")
    ax.set_title("motion, driving forces p_d and delivered F", fontsize=10)
    ax.set_xlabel("Time [s]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.suptitle(f"Elbow flexion/extension: brachialis and brachioradialis x {ratio:g}, others x 1")
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    plt.close(fig)


def main(argv=None):
    args = example_arguments(__doc__.split("\n\n")[0], 0.01, argv)
    args.output.mkdir(parents=True, exist_ok=True)
    for name, (ratio, period) in make_systems.SETTINGS.items():
        (HERE / f"{name}.ssd").write_text(make_systems.system(name, ratio, period))
    table = []
    for name, (ratio, period) in make_systems.SETTINGS.items():
        csv = run_system(args.cosim, name, args.output, args.step)
        d = load(csv)
        if not args.no_plot:
            plot(d, name, ratio, args.output / f"exo_{name}.png")
        saturated = sum(int(np.sum(d[k])) for k in d if k.startswith("pneumatics.saturated_"))
        infeasible = int(np.sum(d["allocator.feasible"] == 0))
        print(f"\n{name}: BRA, BRD x {ratio:g} ({csv}); samples with an infeasible step: {infeasible}, "
              f"saturated actuator samples: {saturated}")
        print(f"  {'muscle':9s} {'desired':>8s} {'step 3':>8s} {'delivered':>9s} {'max f0 [N]':>10s}")
        for m, desired, step3, delivered, largest in ratios(d, ratio):
            table.append((name, m, desired, step3, delivered, largest))
            if m in MUSCLES:
                fmt = lambda x: "-" if x is None else f"{x:.3f}"  # noqa: E731
                print(f"  {m:9s} {desired:8.2f} {fmt(step3):>8s} {fmt(delivered):>9s} {largest:10.1f}")
    with open(args.output / "exo_ratios.csv", "w") as out:
        out.write("setting,muscle,desired_ratio,step3_ratio,delivered_ratio,max_f0_N\n")
        for name, m, desired, step3, delivered, largest in table:
            cell = lambda x: "" if x is None else f"{x:.6g}"  # noqa: E731
            out.write(f"{name},{m},{desired:g},{cell(step3)},{cell(delivered)},{largest:.6g}\n")
    print(f"\nwrote {args.output / 'exo_ratios.csv'}")


if __name__ == "__main__":
    main()
