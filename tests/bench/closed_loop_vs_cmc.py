"""Benchmark (not a test): muscle-level tracking control in closed loop, against OpenSim 4.6's
computed muscle control (CMC) on the same motion, both measured in this run (issue 14).

1. arm26 tracking ../shared/models/opensim/arm26_InverseKinematics.mot for 1 s: plant and
   controller exported from arm26.osim (with the path surrogate), run by cosim (Python package,
   in this process) at 1 ms, Gauss-Seidel; the whole call as a user sees it, timed around
   cosim.run: the first in the process (the FMUs extracted and loaded) and the least and median
   of repeated ones (five before CMC's first run, five between its two runs, five after: the
   host's speed drifts over CMC's seconds), with their parts (instantiation to the end, the step
   loop, each FMU's doSteps summed, timed from outside the FMU), against CMCTool.run() (its
   least and median of two runs; one from a cache) on the CMC setup of
   ../shared/models/opensim/reference (kp 100, kv 20, no reserves), each with its largest
   tracking error after 0.2 s. Goal: at least 1000x faster than CMC; moonshot 10 000x.
2. The shipped forearm with the exoskeleton, examples/exo_closed_loop/elbow_x0.5.ssd (4 s, BRA and
   BRD x 0.5): the whole run against real time. Goal: at least 10x faster than real time;
   moonshot 100x.

Usage: python tests/bench/closed_loop_vs_cmc.py [--cmc-cache FILE.npz]
"""
import argparse
import importlib.util
import pathlib
import sys
import tempfile
import time

import numpy as np

import cosim

ROOT = pathlib.Path(__file__).resolve().parents[2]
SHARED = ROOT.parent / "shared"
sys.path.insert(0, str(ROOT / "tests" / "opensim"))
import cmc_reference  # noqa: E402

REPEATS = 5


def example():
    spec = importlib.util.spec_from_file_location("arm26_cmc_run", ROOT / "examples" / "arm26_cmc" / "run.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def timed_runs(system, stop, input_file=None):
    """The first run in this process (the FMUs extracted and loaded, as a user's one call) and
    REPEATS more: (first, [repeated...]), each as (call seconds, timings, results), the call
    timed from outside cosim.run."""
    runs = []
    for _ in range(1 + REPEATS):
        timings = {}
        begin = time.perf_counter()
        result = cosim.run(system, stop, step=1e-3, algorithm="gauss-seidel", input_file=input_file,
                           threads=1, timings=timings)
        runs.append((time.perf_counter() - begin, timings, result))
    return runs[0], runs[1:]


def median(runs):
    """The run of median call time."""
    ordered = sorted(runs, key=lambda r: r[0])
    return ordered[(len(ordered) - 1) // 2]


def parts(timings):
    """The parts of a run: instantiation to the end ("wall"), the step loop, each FMU's doSteps."""
    named = {"wall": "instantiate to end", "loop": "step loop"}
    return ", ".join(f"{named.get(k, k)} {v * 1e3:.1f} ms" for k, v in timings.items())


def arm26(cmc_cache):
    if not (SHARED / "models" / "opensim" / "arm26.osim").exists():
        print(f"arm26: skipped ({SHARED} is absent)")
        return
    ex = example()
    with tempfile.TemporaryDirectory() as tmp:
        folder = pathlib.Path(tmp)
        ours, coordinates, _, _, _ = ex.run_ours(ex.ROOT / "target/release/cosim", folder, SHARED)
        system, reference = folder / "arm26_cmc.ssd", folder / "arm26_reference.csv"
        first, before = timed_runs(system, 1.0, reference)
        # CMC twice (once from a cache), with as many repeated calls of ours between and after:
        # the host's speed drifts over CMC's seconds, so each side's least and median come from
        # runs spread over the same stretch of time.
        cmcs, between = [], []
        if cmc_reference.have_opensim():
            cmcs.append(cmc_reference.run_cmc(SHARED, cache=cmc_cache, isolate=True))
            _, between = timed_runs(system, 1.0, reference)
            if not cmcs[0]["cached"]:
                cmcs.append(cmc_reference.run_cmc(SHARED, isolate=True))
        _, after = timed_runs(system, 1.0, reference)
    runs = before + between + after
    repeated = median(runs)
    least = min(runs, key=lambda r: r[0])
    cmc = cmcs[0] if cmcs else None
    result = repeated[2]
    desired = cmc_reference.desired_trajectory(result["time"], shared_dir=SHARED)
    late = result["time"] >= 0.2
    error = max(float(np.max(np.abs(result[f"plant.q_{c}"][late] - desired["q"][c][late])))
                for c in coordinates)
    print("arm26 tracking its IK motion for 1 s at 1 ms (plant and controller FMUs, surrogate paths):")
    groups = ", ".join(f"{name} {median(g)[0] * 1e3:.1f} ms"
                       for name, g in (("before CMC", before), ("between", between),
                                       ("after", after)) if g)
    print(f"  ours, cosim.run timed from outside: first call {first[0] * 1e3:.1f} ms ({parts(first[1])}); "
          f"repeated (median of {len(runs)}) {repeated[0] * 1e3:.1f} ms ({parts(repeated[1])}), "
          f"least {least[0] * 1e3:.1f} ms; medians {groups}; "
          f"max tracking error after 0.2 s {error:.2e} rad")
    if cmc is None:
        print("  OpenSim is not installed: no CMC reference")
        return
    note = " (from the cache: timed when it was made)" if cmc["cached"] else ""
    times = sorted(c["wall_time"] for c in cmcs)
    cmc_least, cmc_median = times[0], float(np.median(times))
    print(f"  OpenSim 4.6 CMC: CMCTool.run() {', '.join(f'{t:.2f}' for t in times)} s{note}; max "
          f"tracking error after 0.2 s {cmc['max_tracking_error_overall']:.2e} rad")
    print(f"  CMC / ours: least over least {cmc_least / least[0]:.0f}x, median over median "
          f"{cmc_median / repeated[0]:.0f}x, first call {cmc_least / first[0]:.0f}x, step loop "
          f"{cmc_median / repeated[1]['loop']:.0f}x   (goal 1000x, moonshot 10 000x)")


def forearm():
    ssd = ROOT / "examples" / "exo_closed_loop" / "elbow_x0.5.ssd"
    first, runs = timed_runs(ssd, 4.0)
    call, timings, result = median(runs)
    late = result["time"] >= 0.2
    error = max(float(np.max(np.abs(result[f"plant.q_{c}"][late] - result[f"motion.q_{c}"][late])))
                for c in ["elbow_flexion", "pronation", "wrist_flexion", "wrist_deviation"])
    print("forearm (18 muscles) with the exoskeleton, elbow_x0.5, 4 s at 1 ms, five FMUs:")
    print(f"  cosim.run timed from outside: first call {first[0] * 1e3:.1f} ms; repeated (median) "
          f"{call * 1e3:.1f} ms ({parts(timings)}); max tracking error after 0.2 s {error:.2e} rad")
    wall = first[0]
    print(f"  real time / first call: {4.0 / wall:.1f}x, / repeated: {4.0 / call:.1f}x   "
          "(goal 10x, moonshot 100x)")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cmc-cache", type=pathlib.Path,
                        help="keep CMC's results (and its timing) between runs")
    args = parser.parse_args(argv)
    arm26(args.cmc_cache)
    forearm()


if __name__ == "__main__":
    main()
