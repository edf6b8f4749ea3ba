"""Benchmark (not a test): ElbowPlant.fmu's whole doStep, timed from outside the FMU (cosim's
timer around fmi2DoStep), at 1 ms for 2 s under three excitation patterns held over each step:

- constant (flexor 0.3, extensor 0.15);
- changing by +-3 % every step (around the same values);
- jumping every step as a switching controller's: flexor 0.2/0.4, extensor 0.1/0.2 (issue 15).

Each with its largest angle error against the same FMU at rtol 1e-11, atol 1e-13 on the same
inputs, at the FMU's defaults (ESDIRK34, rtol 1e-5, atol 3e-7). The inputs reach the FMU from an
input file whose rows repeat each time (events), so each step sees its value exactly. Median of
--repeats runs in this one process. Issue 15's goal: at most 3 us per doStep with jumping
excitations, at unchanged accuracy.

Usage: python tests/bench/elbow_jumping.py [--repeats N] [--fmu PATH ...]  (--fmu: other builds
of ElbowPlant.fmu to time in the same run, e.g. before a change)
"""
import argparse
import pathlib
import statistics
import tempfile

import numpy as np

import cosim

ROOT = pathlib.Path(__file__).resolve().parents[2]
FMU = ROOT / "target" / "fmu" / "ElbowPlant.fmu"
STEP, STEPS = 1e-3, 2000


def patterns():
    k = np.arange(STEPS)
    wobble = np.where(k % 2 == 0, 1.0, -1.0) * 0.03
    return {
        "constant": (np.full(STEPS, 0.3), np.full(STEPS, 0.15)),
        "+-3 % every step": (0.3 * (1 + wobble), 0.15 * (1 - wobble)),
        "jumping every step": (np.where(k % 2 == 0, 0.2, 0.4), np.where(k % 2 == 0, 0.1, 0.2)),
    }


def write_events(path, u_f, u_e):
    """Each step's values from its start: rows at every step time, written twice (an event),
    so that the value after the event holds over the step."""
    with open(path, "w") as out:
        out.write("time,u_f,u_e\n")
        rows = list(zip(u_f.tolist(), u_e.tolist()))
        for k, (f, e) in enumerate(rows):
            t = k * STEP
            if k > 0:
                out.write(f"{t!r},{rows[k - 1][0]!r},{rows[k - 1][1]!r}\n")
            out.write(f"{t!r},{f!r},{e!r}\n")


def run(fmu, inputs, params):
    timings = {}
    result = cosim.run(fmu, STEPS * STEP, step=STEP, input_file=inputs, params=params,
                       record=["alpha"], threads=1, timings=timings)
    return timings["ElbowPlant"] / STEPS, result["alpha"]


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--fmu", action="append", default=[], type=pathlib.Path)
    args = parser.parse_args()
    if not FMU.exists():
        raise SystemExit(f"{FMU} is missing: run `make fmus` first")
    print(f"ElbowPlant.fmu, {STEPS} doSteps of 1 ms, ESDIRK34 at its defaults (rtol 1e-5, "
          f"atol 3e-7), doStep timed from outside the FMU, median of {args.repeats}:")
    with tempfile.TemporaryDirectory() as work:
        for name, (u_f, u_e) in patterns().items():
            inputs = pathlib.Path(work) / f"{len(name)}.csv"
            write_events(inputs, u_f, u_e)
            _, tight = run(FMU, inputs, {"rtol": 1e-11, "atol": 1e-13})
            for fmu in [FMU] + args.fmu:
                times = []
                for _ in range(args.repeats):
                    per_step, alpha = run(fmu, inputs, {})
                    times.append(per_step)
                error = float(np.max(np.abs(alpha - tight)))
                shown = "" if fmu == FMU else f" [{fmu}]"
                print(f"  {name:20s}: {statistics.median(times) * 1e6:6.2f} us per doStep "
                      f"(best {min(times) * 1e6:.2f}); largest angle error {error:.2e} rad{shown}")
    print("  goal (issue 15): at most 3 us per doStep with jumping excitations, at unchanged "
          "accuracy")


if __name__ == "__main__":
    main()
