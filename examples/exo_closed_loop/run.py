"""Runs the exoskeleton paper's elbow flexion/extension (Ueda et al., Figs. 7 and 8, Tables I and
II) in closed loop through cosim: the forward-dynamic forearm (ArmPlant) moved by its muscles,
whose excitations MuscleController computes, with the exoskeleton's pneumatic actuators taking
the share that alpha gives them. Writes, per setting, the CSV, a PNG like Fig. 8 and the
time-averaged force ratios beside the open-loop ones of examples/exo:

    python examples/exo_closed_loop/run.py [--output results] [--step 0.001] [--cosim target/release/cosim]

Settings (examples/exo_closed_loop/make_systems.py): alpha of the brachialis (BRA) and
brachioradialis (BRD) x = 1 (no assist) and 0.5 (Fig. 8) over 4 s, x = 0 (Table I) and 2
(Table II) over 2 s, every other alpha 1.

Writes <output>/exo_closed_loop_elbow_x<x>.csv (every output of the five components),
exo_closed_loop_elbow_x<x>.png (Step 1 f0, the forces the controller asks for, the tendon
forces the plant's muscles deliver, the tracking and the actuators) and
exo_closed_loop_ratios.csv with, per setting and muscle:
  open_loop_step3   sum f / sum f0 of MuscleAllocator on the same motion (examples/exo; for x = 1
                    it is 1 by definition),
  closed_loop       sum f_delivered / sum f0 of the same closed-loop run (the controller's
                    Step 1 f0 and the plant's tendon forces),
  over_x1           for x = 0.5 only: sum f_delivered / sum f_delivered of elbow_x1, the same
                    motion without assist,
each over the samples where the denominator's force is at least 5 % of its largest (a muscle
whose largest force is below 1 N gets no ratio, '-'), as examples/exo/run.py defines it.
"""
import pathlib
import subprocess
import sys

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parent.parent
sys.path.insert(0, str(HERE))
sys.path.insert(1, str(HERE.parent))
import make_systems  # noqa: E402
from csv_ratios import example_arguments, load, time_averaged_ratio  # noqa: E402



TABLE_MUSCLES = ["BRA", "BRD", "BIClong", "BICshort", "PT", "TRIlong", "TRIlat"]
FIGURE_MUSCLES = ["BIClong", "BICshort", "BRA", "BRD", "PT", "TRIlong", "TRIlat"]
OPEN_LOOP = ROOT / "examples" / "exo"


def cosim_run(cosim, ssd, csv, step):
    command = [str(cosim), "run", str(ssd), "--algorithm", "gauss-seidel", "--step", repr(step),
               "-o", str(csv)]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(command)} failed:\n{done.stderr}")
    return load(csv)


def tracking_error(d, after=0.2):
    """The largest |q - q_ref| over the coordinates after `after` seconds [rad]."""
    late = d["time"] >= after
    return max(float(np.max(np.abs(d[f"plant.q_{c}"][late] - d[f"motion.q_{c}"][late])))
               for c in make_systems.COORDINATES)


def plot(d, name, ratio, png):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    t = d["time"]
    panels = [("controller.f0_", "(a) Step 1: nominal muscle force"),
              ("controller.fd_", "(b) asked for (Step 3, delivered assist)"),
              ("plant.f_", "(c) delivered by the muscles (tendon force)")]
    fig, axes = plt.subplots(1, 5, figsize=(20, 4.2), sharex=True)
    top = max(float(np.max(d[f"{p}{m}"])) for p, _ in panels for m in FIGURE_MUSCLES) * 1.1
    for ax, (prefix, title) in zip(axes, panels):
        for m in FIGURE_MUSCLES:
            ax.plot(t, d[prefix + m], label=m, lw=1.8 if m in make_systems.CONTROLLED else 1.0)
        ax.set_title(title, fontsize=10)
        ax.set_ylim(0, top)
    axes[0].set_ylabel("Muscle force [N]")
    axes[2].legend(fontsize=8, loc="upper right")
    ax = axes[3]
    ax.plot(t, np.degrees(d["motion.q_elbow_flexion"]), "k--", label="elbow flexion, desired")
    ax.plot(t, np.degrees(d["plant.q_elbow_flexion"]), "k", lw=0.8, label="elbow flexion, plant")
    ax2 = ax.twinx()
    for c in make_systems.COORDINATES:
        ax2.plot(t, 1e3 * (d[f"plant.q_{c}"] - d[f"motion.q_{c}"]), lw=0.8, label=f"error {c}")
    ax.set_ylabel("Elbow flexion [deg]")
    ax2.set_ylabel("Tracking error [mrad]")
    ax2.legend(fontsize=7, loc="lower right")
    ax.set_title("(d) tracking", fontsize=10)
    ax = axes[4]
    for a in ("exo_elbow_flexor", "exo_elbow_extensor"):
        ax.plot(t, d[f"controller.pd_{a}"], "--", label=f"p_d {a} [N]")
        ax.plot(t, d[f"actuators.F_{a}"], label=f"F {a} [N]")
    ax.set_title("(e) driving forces p_d and delivered F", fontsize=10)
    ax.legend(fontsize=7)
    for ax in axes:
        ax.set_xlabel("Time [s]")
        ax.grid(alpha=0.3)
    fig.suptitle(f"Closed loop, elbow flexion/extension: brachialis and brachioradialis x {ratio:g}, "
                 f"others x 1 (forward-dynamic forearm)")
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    plt.close(fig)


def open_loop_step3(cosim, name, output):
    """Step 3's f / f0 per muscle of the open-loop system of the same setting (examples/exo)."""
    ssd = OPEN_LOOP / f"{name}.ssd"
    if not ssd.exists():
        return {}
    d = cosim_run(cosim, ssd, output / f"exo_closed_loop_open_{name}.csv", 0.01)
    return {m: time_averaged_ratio(d[f"allocator.f0_{m}"], d[f"allocator.f_{m}"])
            for m in make_systems.MUSCLES}


def main(argv=None):
    args = example_arguments(__doc__.split("\n\n")[0], 0.001, argv)
    args.output.mkdir(parents=True, exist_ok=True)
    runs = {}
    for name, (ratio, period) in make_systems.SETTINGS.items():
        ssd = HERE / f"{name}.ssd"
        ssd.write_text(make_systems.system(name, ratio, period))
        runs[name] = cosim_run(args.cosim, ssd, args.output / f"exo_closed_loop_{name}.csv", args.step)
    rows = []
    fmt = lambda x: "-" if x is None else f"{x:.3f}"  # noqa: E731
    for name, (ratio, period) in make_systems.SETTINGS.items():
        d = runs[name]
        if not args.no_plot:
            plot(d, name, ratio, args.output / f"exo_closed_loop_{name}.png")
        open_loop = open_loop_step3(args.cosim, name, args.output)
        pressure = max(float(np.max(d[k])) for k in d if k.startswith("actuators.P_"))
        infeasible = int(np.sum(d["controller.feasible"] == 0))
        print(f"\n{name}: BRA, BRD x {ratio:g}; max tracking error after 0.2 s "
              f"{tracking_error(d):.2e} rad; samples with an unreachable request: {infeasible}; "
              f"largest pressure {pressure / 1e6:.3f} MPa")
        print(f"  {'muscle':9s} {'desired':>8s} {'open loop':>9s} {'closed':>8s} {'over x1':>8s}")
        for m in make_systems.MUSCLES:
            desired = ratio if m in make_systems.CONTROLLED else 1.0
            closed = time_averaged_ratio(d[f"controller.f0_{m}"], d[f"plant.f_{m}"])
            over_x1 = None
            if name == "elbow_x0.5":
                x1 = runs["elbow_x1"][f"plant.f_{m}"]
                over_x1 = time_averaged_ratio(x1, d[f"plant.f_{m}"])
            rows.append((name, m, desired, open_loop.get(m), closed, over_x1))
            if m in TABLE_MUSCLES:
                print(f"  {m:9s} {desired:8.2f} {fmt(open_loop.get(m)):>9s} {fmt(closed):>8s} "
                      f"{fmt(over_x1):>8s}")
    with open(args.output / "exo_closed_loop_ratios.csv", "w") as out:
        out.write("setting,muscle,desired_ratio,open_loop_step3,closed_loop,over_x1\n")
        cell = lambda x: "" if x is None else f"{x:.6g}"  # noqa: E731
        for name, m, desired, open_loop, closed, over_x1 in rows:
            out.write(f"{name},{m},{desired:g},{cell(open_loop)},{cell(closed)},{cell(over_x1)}\n")
    print(f"\nwrote {args.output / 'exo_closed_loop_ratios.csv'}")


if __name__ == "__main__":
    main()
