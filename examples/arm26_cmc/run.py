"""arm26 tracking its inverse-kinematics motion with this project's muscle controller, compared with
OpenSim 4.6's computed muscle control (CMC) on the same motion:

    python examples/arm26_cmc/run.py [--output results] [--shared ../shared] [--no-cmc]
                                     [--cmc-cache FILE.npz] [--cosim target/release/cosim]

1. `cosim export plant` and `cosim export controller` of ../shared/models/opensim/arm26.osim
   (both with --path-surrogate), into <output>/arm26_cmc/.
2. The desired motion: ../shared/models/opensim/arm26_InverseKinematics.mot (1 s) through cubic
   splines (tests/opensim/cmc_reference.py: desired_trajectory; they agree with CMC's own
   quintic smoothing splines to 2e-6 rad), written at 1 ms as an input file for the controller's
   q_ref_, qd_ref_, qdd_ref_.
3. The system plant <-> controller (kp 100, kv 20, as the CMC setup's tasks) run by cosim at
   1 ms; the plant starts in the motion's first state (its posture clamped to the ranges, its
   speed), as CMC does, with its muscles at the controller's initial excitations (a0_from_u).
4. CMC with ../shared/models/opensim/reference/arm26_cmc_setup.xml (kp 100, kv 20, no
   reserves), unless --no-cmc; --cmc-cache keeps its results between runs.

Writes <output>/arm26_cmc.csv (time, per coordinate q_desired, q and error of both, per muscle
the tendon force of both, on CMC's time grid 0.03..0.99 s) and arm26_cmc.png, and prints the
largest tracking errors after 0.2 s, the per-muscle force differences and the wall times.
Needs ../shared (arm26 is test data there); CMC needs the opensim package.
"""
import argparse
import pathlib
import subprocess
import sys
import time

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parent.parent
sys.path.insert(0, str(ROOT / "examples"))
sys.path.insert(0, str(ROOT / "tests" / "opensim"))
import cmc_reference  # noqa: E402
from csv_ratios import load  # noqa: E402
from ssd_writer import component, system_document  # noqa: E402

STEP = 1e-3
STOP = 1.0
GAINS = {"kp": 100.0, "kv": 20.0}  # arm26_cmc_tasks.xml
ERROR_FROM = 0.2  # s


def export(cosim, kind, model, output):
    done = subprocess.run([str(cosim), "export", kind, "--model", str(model), "--output", str(output),
                           "--path-surrogate"], capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"cosim export {kind} failed:\n{done.stderr}")
    return output


def variables(fmu):
    from fmpy import read_model_description
    return {v.name: v for v in read_model_description(str(fmu)).modelVariables}


def write_reference(shared, coordinates, path):
    """The desired motion at 1 ms as a cosim input file for the controller."""
    times = np.arange(0.0, STOP + 0.5 * STEP, STEP)
    d = cmc_reference.desired_trajectory(times, shared_dir=shared)
    columns = {"time": times}
    for c in coordinates:
        for key, name in (("q", "q_ref"), ("qd", "qd_ref"), ("qdd", "qdd_ref")):
            columns[f"controller.{name}_{c}"] = d[key][c]
    np.savetxt(path, np.column_stack(list(columns.values())), delimiter=",",
               header=",".join(columns), comments="")
    return d


def write_system(folder, plant_fmu, controller_fmu, coordinates, muscles, start):
    states = [f"{k}_{c}" for c in coordinates for k in ("q", "qd")]
    states += [f"{k}_{m}" for m in muscles for k in ("a", "l_m")]
    references = [f"{k}_ref_{c}" for c in coordinates for k in ("q", "qd", "qdd")]
    connections = [("plant", v, "controller", v, None) for v in states]
    connections += [("controller", f"u_{m}", "plant", f"u_{m}", None) for m in muscles]
    lines = component("controller", controller_fmu.stem, [(v, "input") for v in references + states]
                      + [(f"u_{m}", "output") for m in muscles], GAINS)
    lines += component("plant", plant_fmu.stem, [(f"u_{m}", "input") for m in muscles]
                       + [(v, "output") for v in states],
                       {"a0_from_u": True, **{f"q0_{c}": q for c, (q, _) in start.items()},
                        **{f"qd0_{c}": qd for c, (_, qd) in start.items()}})
    text = system_document("arm26_cmc", lines, connections, STOP)
    ssd = folder / "arm26_cmc.ssd"
    # The FMUs lie beside the system.
    ssd.write_text(text.replace("../../target/fmu/", ""))
    return ssd


def run_ours(cosim, folder, shared):
    """Exports, writes and runs the system; returns the results and the cosim run's wall time."""
    model = shared / "models" / "opensim" / "arm26.osim"
    plant = export(cosim, "plant", model, folder / "Arm26_Plant.fmu")
    controller = export(cosim, "controller", model, folder / "Arm26_Controller.fmu")
    v = variables(plant)
    coordinates = [n[len("q0_"):] for n in v if n.startswith("q0_")]
    muscles = [n[len("u_"):] for n in v if n.startswith("u_")]
    reference = folder / "arm26_reference.csv"
    desired = write_reference(shared, coordinates, reference)
    def bound(text, default):
        return default if text is None else float(text)

    # The plant starts in the desired state, as CMC does: posture (within the ranges) and speed.
    start = {c: (float(np.clip(desired["q"][c][0], bound(v[f"q0_{c}"].min, -np.inf),
                               bound(v[f"q0_{c}"].max, np.inf))), float(desired["qd"][c][0]))
             for c in coordinates}
    ssd = write_system(folder, plant, controller, coordinates, muscles, start)
    csv = folder / "arm26_ours.csv"
    command = [str(cosim), "run", str(ssd), "--algorithm", "gauss-seidel", "--step", repr(STEP),
               "--input-file", str(reference), "-o", str(csv)]
    begin = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True)
    wall = time.perf_counter() - begin
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(command)} failed:\n{done.stderr}")
    return load(csv), coordinates, muscles, wall, done.stdout + done.stderr


def max_error(t, q, q_desired):
    late = t >= ERROR_FROM
    return float(np.max(np.abs(q[late] - q_desired[late])))


def plot(rows, coordinates, muscles, png):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    t = rows["time"]
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.4))
    for c in coordinates:
        axes[0].plot(t, np.degrees(rows[f"q_desired_{c}"]), "k--", lw=0.8)
        axes[0].plot(t, np.degrees(rows[f"q_ours_{c}"]), label=f"{c}, ours")
        axes[1].plot(t, 1e3 * rows[f"error_ours_{c}"], label=f"{c}, ours")
        if f"error_cmc_{c}" in rows:
            axes[1].plot(t, 1e3 * rows[f"error_cmc_{c}"], "--", label=f"{c}, CMC")
    axes[0].set_title("(a) joint angles (dashed: desired)")
    axes[0].set_ylabel("[deg]")
    axes[1].set_title("(b) tracking error q - q_desired")
    axes[1].set_ylabel("[mrad]")
    for i, m in enumerate(muscles):
        color = f"C{i}"
        axes[2].plot(t, rows[f"f_ours_{m}"], color=color, label=f"{m}, ours")
        if f"f_cmc_{m}" in rows:
            axes[2].plot(t, rows[f"f_cmc_{m}"], "--", color=color, label=f"{m}, CMC")
    axes[2].set_title("(c) tendon forces (dashed: CMC)")
    axes[2].set_ylabel("[N]")
    for ax in axes:
        ax.set_xlabel("Time [s]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("arm26 tracking its IK motion: MuscleController + ArmPlant (cosim, 1 ms) vs OpenSim CMC")
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    plt.close(fig)


def compare(ours, cmc, coordinates, muscles):
    """Both runs on CMC's time grid (ours on the whole grid without CMC)."""
    t = cmc["time"] if cmc else ours["time"]
    rows = {"time": t}
    desired = cmc_reference.desired_trajectory(t)
    for c in coordinates:
        rows[f"q_desired_{c}"] = desired["q"][c]
        rows[f"q_ours_{c}"] = np.interp(t, ours["time"], ours[f"plant.q_{c}"])
        rows[f"error_ours_{c}"] = rows[f"q_ours_{c}"] - rows[f"q_desired_{c}"]
        if cmc:
            rows[f"q_cmc_{c}"] = cmc["q"][c]
            rows[f"error_cmc_{c}"] = cmc["q"][c] - rows[f"q_desired_{c}"]
    for m in muscles:
        rows[f"f_ours_{m}"] = np.interp(t, ours["time"], ours[f"plant.f_{m}"])
        if cmc:
            rows[f"f_cmc_{m}"] = cmc["forces"][m]
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--output", type=pathlib.Path, default=ROOT / "results")
    parser.add_argument("--shared", type=pathlib.Path, default=ROOT.parent / "shared")
    parser.add_argument("--cosim", type=pathlib.Path, default=ROOT / "target/release/cosim")
    parser.add_argument("--no-cmc", action="store_true", help="skip OpenSim's CMC")
    parser.add_argument("--cmc-cache", type=pathlib.Path, help=".npz to keep CMC's results in")
    args = parser.parse_args(argv)
    if not (args.shared / "models" / "opensim" / "arm26.osim").exists():
        print(f"skipped: {args.shared}/models/opensim/arm26.osim is absent (arm26 is test data in ../shared)")
        return None
    folder = args.output / "arm26_cmc"
    folder.mkdir(parents=True, exist_ok=True)
    ours, coordinates, muscles, wall, log = run_ours(args.cosim, folder, args.shared)
    cmc = None
    if not args.no_cmc and cmc_reference.have_opensim():
        cmc = cmc_reference.run_cmc(args.shared, cache=args.cmc_cache, isolate=True)
    elif not args.no_cmc:
        print("OpenSim is not installed: CMC skipped")
    rows = compare(ours, cmc, coordinates, muscles)
    t = rows["time"]
    np.savetxt(args.output / "arm26_cmc.csv", np.column_stack(list(rows.values())), delimiter=",",
               header=",".join(rows), comments="")
    plot(rows, coordinates, muscles, args.output / "arm26_cmc.png")
    print(f"arm26, 1 s at {STEP * 1e3:g} ms: cosim run {wall:.3f} s wall"
          + (f"; CMC {cmc['wall_time']:.1f} s wall (CMCTool.run)" if cmc else ""))
    print(f"  largest |q - q_desired| after {ERROR_FROM} s (on CMC's grid):")
    for c in coordinates:
        line = f"    {c:16s} ours {max_error(t, rows[f'q_ours_{c}'], rows[f'q_desired_{c}']):.2e} rad"
        if cmc:
            line += f"   CMC {max_error(t, rows[f'q_cmc_{c}'], rows[f'q_desired_{c}']):.2e} rad"
        print(line)
    if cmc:
        print("  tendon forces: largest and RMS difference ours - CMC [N], largest force of each")
        for m in muscles:
            diff = rows[f"f_ours_{m}"] - rows[f"f_cmc_{m}"]
            print(f"    {m:9s} max {np.max(np.abs(diff)):7.1f}  rms {np.sqrt(np.mean(diff ** 2)):7.1f}"
                  f"   ours {np.max(rows[f'f_ours_{m}']):6.1f}  CMC {np.max(rows[f'f_cmc_{m}']):6.1f}")
    print(f"wrote {args.output / 'arm26_cmc.csv'} and {args.output / 'arm26_cmc.png'}")
    return {"rows": rows, "ours": ours, "cmc": cmc, "wall": wall, "log": log,
            "coordinates": coordinates, "muscles": muscles}


if __name__ == "__main__":
    main()
