"""Benchmark (not a test): the MuscleAllocator FMU's whole doStep as a user sees it, timed from
outside the FMU (cosim's timer around each fmi2DoStep, through the `cosim` Python package), with
the posture and the torques changing at every step, beside the allocation alone per frame
(`cargo bench -p controllers --bench allocation`, target/bench/allocation.json, when it exists;
measured on its own reference frames, so not subtracted) and, for the MoBL surrogate, the cost
of its four exact paths in this run (its whole doStep less the export that interpolates them
too).

Cases: the shipped forearm (MuscleAllocator.fmu, 18 muscles, 8 actuators) and, where ../shared
is present, the MoBL forearm exported from MOBL_ARMS_41_forearm.osim (50 muscles) three times:
on the exact paths ("mobl"), with `--path-surrogate` ("mobl-sur": the moment arms interpolated
from the surrogate fitted at export, but for ECRL, ECRB, FCU and EDCM, whose grid would be
coarse, on their exact paths; the export takes about 5 s for the fit), and with
`--path-surrogate --coarse-grids interpolate` ("mobl-sur-interpolated": every muscle
interpolated, those four on a grid about 0.15 rad apart; about 10 s), run the same way: 2000
steps of 1 ms, elbow 0.3..1.8 rad and pro_sup 0.15..1.05 rad moving smoothly (off pro_sup's
knot), the torques those of 30 N per muscle through the FMU's own moment arms at the same
posture (a reachable request). For the surrogate cases, the largest difference of their moment
arms from the exact case's at 50 postures along the motion is printed too.

Issue 15's goal: the MoBL allocator's whole doStep at most 50 us.

Usage: python tests/bench/allocator_dostep.py [--steps N]
"""
import argparse
import json
import os
import pathlib
import subprocess
import tempfile

import numpy as np

import cosim

ROOT = pathlib.Path(__file__).resolve().parents[2]
FMU_DIR = ROOT / "target" / "fmu"
COSIM = ROOT / "target" / "release" / "cosim"
SHARED = ROOT.parent / "shared" / "models" / "opensim" / "reference"
TARGET = pathlib.Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
ALLOCATION_JSON = TARGET / "bench" / "allocation.json"
STEP = 1e-3


def motion_csv(path, fmu, steps):
    """Postures moving every step, and the torques of 0.3 F0 per muscle there."""
    from fmpy import read_model_description
    md = read_model_description(str(fmu))
    names = [v.name for v in md.modelVariables]
    coordinates = [n[2:] for n in names if n.startswith("q_") and f"tau_{n[2:]}" in names]
    t = np.arange(steps + 1) * STEP
    phase = 0.5 - 0.5 * np.cos(2 * np.pi * t / t[-1])
    posture = {c: np.zeros_like(t) for c in coordinates}
    if "elbow_flexion" in posture:
        posture["elbow_flexion"] = 0.3 + 1.5 * phase
    if "pro_sup" in posture:
        posture["pro_sup"] = 0.15 + 0.9 * phase
    # Torques: tau = R f with f = 30 N per muscle, R from the FMU's own moment-arm outputs at
    # postures along the motion (interpolated between them).
    muscles = [n[3:] for n in names if n.startswith("f0_")]
    f = {m: 30.0 for m in muscles}
    columns = {"time": t}
    for c in coordinates:
        columns[f"q_{c}"] = posture[c]
    torque = {c: np.zeros_like(t) for c in coordinates}
    for k in range(0, len(t), max(1, len(t) // 50)):
        rk = cosim.run(fmu, STEP, step=STEP,
                       params={f"q_{c}": float(posture[c][k]) for c in coordinates})
        for c in coordinates:
            torque[c][k] = sum(float(rk[f"r_{c}_{m}"][0]) * f[m] for m in muscles)
    for c in coordinates:
        known = np.flatnonzero(torque[c] != 0.0) if np.any(torque[c]) else np.array([0])
        columns[f"tau_{c}"] = np.interp(t, t[known], torque[c][known])
    with open(path, "w") as out:
        out.write(",".join(f'"{n}"' for n in columns) + "\n")
        for row in zip(*columns.values()):
            out.write(",".join(repr(float(v)) for v in row) + "\n")
    return coordinates


def moment_arms_along(fmu, steps):
    """The FMU's moment arms at 50 postures along the motion, one row per posture."""
    from fmpy import read_model_description
    names = [v.name for v in read_model_description(str(fmu)).modelVariables]
    coordinates = [n[2:] for n in names if n.startswith("q_") and f"tau_{n[2:]}" in names]
    arms = [n for n in names if n.startswith("r_")]
    t = np.arange(steps + 1) * STEP
    phase = 0.5 - 0.5 * np.cos(2 * np.pi * t / t[-1])
    rows = []
    for k in range(0, len(t), max(1, len(t) // 50)):
        q = {c: 0.0 for c in coordinates}
        q["elbow_flexion"], q["pro_sup"] = 0.3 + 1.5 * phase[k], 0.15 + 0.9 * phase[k]
        r = cosim.run(fmu, STEP, step=STEP, params={f"q_{c}": v for c, v in q.items()})
        rows.append([float(r[a][0]) for a in arms])
    return np.array(rows)


def whole_dostep(fmu, steps, work):
    inputs = work / f"{fmu.stem}_inputs.csv"
    motion_csv(inputs, fmu, steps)
    per_step = []
    for _ in range(3):
        timings = {}
        r = cosim.run(fmu, steps * STEP, step=STEP, input_file=inputs, record=["feasible"],
                      threads=1, timings=timings)
        per_step.append(timings[fmu.stem] / steps)
    return float(np.median(per_step)), float(np.mean(r["feasible"]))


def allocation_alone():
    if not ALLOCATION_JSON.exists():
        return {}
    cases = json.loads(ALLOCATION_JSON.read_text())["cases"]
    return {c["key"]: c["dual_newton"]["median_us"] for c in cases
            if "key" in c and "dual_newton" in c}


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--steps", type=int, default=2000)
    args = parser.parse_args()
    cases = [("forearm", FMU_DIR / "MuscleAllocator.fmu")]
    with tempfile.TemporaryDirectory() as tmp:
        work = pathlib.Path(tmp)
        mobl = SHARED / "MOBL_ARMS_41_forearm.osim"
        if mobl.exists():
            out = work / "MoBL_Allocator.fmu"
            subprocess.run([str(COSIM), "export", "allocator", "--model", str(mobl), "--output",
                            str(out)], check=True, capture_output=True)
            cases.append(("mobl", out))
            out = work / "MoBLs_Allocator.fmu"
            subprocess.run([str(COSIM), "export", "allocator", "--model", str(mobl), "--output",
                            str(out), "--path-surrogate"], check=True, capture_output=True)
            cases.append(("mobl-sur", out))
            out = work / "MoBLi_Allocator.fmu"
            subprocess.run([str(COSIM), "export", "allocator", "--model", str(mobl), "--output",
                            str(out), "--path-surrogate", "--coarse-grids", "interpolate"],
                           check=True, capture_output=True)
            cases.append(("mobl-sur-interpolated", out))
        else:
            print(f"{mobl} is absent: the MoBL case is skipped")
        alone = allocation_alone()
        print(f"MuscleAllocator whole doStep at {STEP * 1e3:g} ms, postures and torques changing "
              f"every step, {args.steps} steps, median of 3 runs (cosim's timer around fmi2DoStep)")
        wholes = {}
        for key, fmu in cases:
            whole, feasible = whole_dostep(fmu, args.steps, work)
            wholes[key] = whole
            part = alone.get(key.split("-")[0])
            parts = (f"; the allocation alone {part:.1f} us per frame on its reference frames "
                     f"(cargo bench, other frames than these)" if part else "")
            print(f"  {key:21s} whole doStep {whole * 1e6:8.1f} us ({feasible:.0%} of the frames "
                  f"feasible){parts}")
        if "mobl-sur" in wholes:
            print(f"  mobl-sur less mobl-sur-interpolated (the exact paths of ECRL, ECRB, FCU and "
                  f"EDCM, in this run): {(wholes['mobl-sur'] - wholes['mobl-sur-interpolated']) * 1e6:.1f} us")
        paths = dict(cases)
        if "mobl" in paths:
            exact = moment_arms_along(paths["mobl"], args.steps)
            for key in ("mobl-sur", "mobl-sur-interpolated"):
                diff = np.abs(moment_arms_along(paths[key], args.steps) - exact)
                print(f"  {key} moment arms against mobl's at 50 postures along the motion: "
                      f"largest difference {diff.max() * 1e3:.3f} mm, median "
                      f"{np.median(diff) * 1e3:.2g} mm")
        print("goal (issue 15): the MoBL allocator's whole doStep at most 50 us")


if __name__ == "__main__":
    main()
