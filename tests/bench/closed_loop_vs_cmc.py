"""Benchmark (not a test): muscle-level tracking control in closed loop, against OpenSim 4.6's
computed muscle control (CMC) on the same motion, both measured in this run (issue 14).

1. arm26 tracking ../shared/models/opensim/arm26_InverseKinematics.mot for 1 s: plant and
   controller exported from arm26.osim (with the path surrogate), run by cosim (Python package,
   in this process) at 1 ms, Gauss-Seidel; the whole call as a user sees it, timed around
   cosim.run: the first in the process (the FMUs extracted and loaded) and the median of repeated
   ones (five before CMC runs and five after, as the host's speed drifts), with their parts (instantiation to the end, the step loop, each FMU's doSteps summed,
   timed from outside the FMU), against CMCTool.run() on the CMC setup of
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
        cmc = None
        if cmc_reference.have_opensim():
            cmc = cmc_reference.run_cmc(SHARED, cache=cmc_cache, isolate=True)
        # As many repeated calls again after CMC: the host's speed drifts over CMC's seconds.
        _, after = timed_runs(system, 1.0, reference)
    repeated = median(before + after)
    result = repeated[2]
    desired = cmc_reference.desired_trajectory(result["time"], shared_dir=SHARED)
    late = result["time"] >= 0.2
    error = max(float(np.max(np.abs(result[f"plant.q_{c}"][late] - desired["q"][c][late])))
                for c in coordinates)
    print("arm26 tracking its IK motion for 1 s at 1 ms (plant and controller FMUs, surrogate paths):")
    print(f"  ours, cosim.run timed from outside: first call {first[0] * 1e3:.1f} ms ({parts(first[1])}); "
          f"repeated (median of {2 * REPEATS}, half before CMC, half after) {repeated[0] * 1e3:.1f} ms "
          f"({parts(repeated[1])}); medians before CMC {median(before)[0] * 1e3:.1f} ms, after "
          f"{median(after)[0] * 1e3:.1f} ms; "
          f"max tracking error after 0.2 s {error:.2e} rad")
    if cmc is None:
        print("  OpenSim is not installed: no CMC reference")
        return
    note = " (from the cache: timed when it was made)" if cmc["cached"] else ""
    print(f"  OpenSim 4.6 CMC: CMCTool.run() {cmc['wall_time']:.2f} s{note}; max tracking error "
          f"after 0.2 s {cmc['max_tracking_error_overall']:.2e} rad")
    print(f"  CMC / ours: first call {cmc['wall_time'] / first[0]:.0f}x, repeated "
          f"{cmc['wall_time'] / repeated[0]:.0f}x, step loop {cmc['wall_time'] / repeated[1]['loop']:.0f}x"
          "   (goal 1000x, moonshot 10 000x)")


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
