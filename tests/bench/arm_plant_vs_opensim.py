"""Benchmark (not a test): the forward-dynamic arm plant against OpenSim 4.6's forward dynamics,
both measured in this run.

arm26 (6 Thelen muscles, 2 coordinates) for 1 s under the smooth excitations of
tests/opensim/forward_reference.py: OpenSim's Manager at integrator accuracy 1e-5 (its wall time
of `integrate`, and of the run with a 1 ms reporter), against the exported plant FMU run by cosim
at 1 ms communication steps (the FMU's doSteps timed from outside by cosim's timer, and the whole
run), each the least of five runs interleaved with the other side's (one of each per round:
the host's speed drifts over the benchmark's seconds), with its largest angle error against
OpenSim at accuracy 1e-10. The plant runs with
the exact paths and with the path surrogate (`--path-surrogate`), at rtol = atol = 1e-5 and at its
defaults (1e-6), recording every output; the surrogate at 1e-5 also recording the states alone
(q, q', a, l_m: what OpenSim's Manager stores at each of its steps, and what a controller reads). Then the shipped forearm (ArmPlant.fmu, 18
muscles, 4 coordinates) per 1 ms doStep under the demo's excitation pattern, and the MoBL forearm
(../shared's MOBL_ARMS_41_forearm.osim: 50 Millard2012EquilibriumMuscles, PECM1's tendon rigid,
4 free coordinates) exported with `cosim export plant --path-surrogate` (the export's fit timed),
1 s at 1 ms steps under smooth excitations (each muscle 0.05 + 0.1 (1 + sin 2π f_j t),
f_j = 1 + 0.1 j Hz), per doStep from outside the FMU, its states checked finite. OpenSim 4.6
cannot integrate that model here (its Manager reports "Matrix is singular", ../shared/NOTES.md),
so there is no OpenSim time beside it.

Issue 13's goals: arm26 at least 20x faster than OpenSim at 1e-5 at no worse accuracy (moonshot
100x); the MoBL forearm at least real time (at most 1 ms per 1 ms doStep; moonshot 10x).

Usage: python tests/bench/arm_plant_vs_opensim.py
"""
import pathlib
import subprocess
import sys
import tempfile
import time

import numpy as np

import cosim

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests" / "opensim"))
sys.path.insert(0, str(ROOT / "examples" / "arm_plant"))
import forward_reference as fr  # noqa: E402

COSIM = ROOT / "target" / "release" / "cosim"
MOBL = fr.MODELS / "reference" / "MOBL_ARMS_41_forearm.osim"
STEP = 1e-3
# Runs of each timing, the least taken on both sides (the host's speed varies from run to run).
REPEATS = 5
ARM26_MUSCLES = ["TRIlong", "TRIlat", "TRImed", "BIClong", "BICshort", "BRA"]


def write_inputs(path, columns):
    with open(path, "w") as out:
        out.write(",".join(f'"{n}"' for n in columns) + "\n")
        for row in zip(*columns.values()):
            out.write(",".join(repr(float(v)) for v in row) + "\n")


def plant_run(fmu, inputs, params, t_end, repeats=REPEATS, record=None):
    """The least of `repeats` runs by the whole run's time (instantiation to the end; the first
    instantiation in a process also reads the FMU's model and surrogate files, a few ms the
    later ones find in the FMU's cache), as OpenSim's figures are the least of as many runs:
    (doStep seconds summed, whole run seconds, seconds before the step loop (instantiation, the
    model's loading, initialization), result)."""
    spent = []
    for _ in range(repeats):
        timings = {}
        result = cosim.run(fmu, t_end, step=STEP, input_file=inputs, params=params, threads=1,
                           timings=timings, record=record)
        spent.append((timings[fmu.stem], timings["wall"], timings["wall"] - timings["loop"]))
    return min(spent, key=lambda r: r[1]) + (result,)


def export(work, name, *extra):
    fmu = work / f"{name}.fmu"
    subprocess.run([str(COSIM), "export", "plant", "--model", str(fr.ARM26), "--output",
                    str(fmu), *extra], check=True, capture_output=True)
    return fmu


def arm26(work):
    exact = export(work, "Arm26_Plant")
    surrogate = export(work, "Arm26s_Plant", "--path-surrogate")
    excitations = fr.excitation_functions(ARM26_MUSCLES)
    tight = fr.simulate(fr.ARM26, excitations, accuracy=fr.TIGHT_ACCURACY)
    samples = fr.input_array(excitations, sample="midpoint")
    inputs = work / "arm26_excitations.csv"
    write_inputs(inputs, {name: samples[name] for name in samples.dtype.names})
    # Every output recorded, and the states alone (q, q', a, l_m: what OpenSim's Manager stores
    # at each of its steps, and what a controller reads).
    states = [f"{k}_{c}" for k in ("q", "qd") for c in tight["coordinates"]] + \
        [f"{k}_{m}" for m in ARM26_MUSCLES for k in ("a", "l_m")]
    configurations = [(p, t, r) for p in (("exact", exact), ("surrogate", surrogate))
                      for t in (1e-5, 1e-6) for r in ("every output", "the states")
                      if r == "every output" or (p[0], t) == ("surrogate", 1e-5)]
    # The two sides interleaved, one run of each in every round, the least of the rounds taken
    # on each side: the host's speed drifts over a benchmark's seconds, and so both sides meet
    # the same drift.
    opensim_runs, plant_runs = [], {c: [] for c in configurations}
    for _ in range(REPEATS):
        opensim_runs.append(fr.timing(fr.ARM26, excitations, accuracy=1e-5, reference=tight))
        for (paths, fmu), tolerance, recorded in configurations:
            params = dict(tight["start_values"], rtol=tolerance, atol=tolerance)
            record = None if recorded == "every output" else states
            plant_runs[((paths, fmu), tolerance, recorded)].append(
                plant_run(fmu, inputs, params, 1.0, repeats=1, record=record))
    opensim = opensim_runs[0]
    reference_seconds = min(r["bare_wall_seconds"] for r in opensim_runs)
    reporter_seconds = min(r["wall_seconds"] for r in opensim_runs)
    print("arm26, 1 s at 1 ms steps (6 Thelen muscles), errors against OpenSim at accuracy "
          f"{fr.TIGHT_ACCURACY:g}, each side the least of {REPEATS} interleaved runs:")
    print(f"  OpenSim 4.6, accuracy 1e-5: integrate {reference_seconds * 1e3:7.1f} ms "
          f"({opensim['steps']} steps), with a 1 ms reporter {reporter_seconds * 1e3:7.1f} "
          f"ms; angle error {opensim['max_error']:.2e} rad")
    for ((paths, fmu), tolerance, recorded), runs in plant_runs.items():
        steps, wall, before, r = min(runs, key=lambda run: run[1])
        error = max(np.max(np.abs(r[f"q_{c}"] - tight[f"q_{c}"])) for c in tight["coordinates"])
        print(f"  plant, {paths} paths, rtol = atol = {tolerance:g}, recording {recorded}: whole "
              f"run {wall * 1e3:7.1f} ms (doSteps "
              f"{steps * 1e3:7.1f} ms, {steps * 1e6 / 1000:6.1f} us each; before the step loop "
              f"{before * 1e3:5.1f} ms); angle error "
              f"{error:.2e} rad; OpenSim's integrate / plant's whole run = "
              f"{reference_seconds / wall:5.2f}")
    print("  goal: the plant 20x faster than OpenSim at 1e-5 at no worse accuracy (moonshot 100x)")


def forearm(work):
    import run as demo  # examples/arm_plant/run.py
    from fmpy import read_model_description
    fmu = ROOT / "target" / "fmu" / "ArmPlant.fmu"
    md = read_model_description(str(fmu))
    muscles = [v.name[2:] for v in md.modelVariables if v.name.startswith("u_")]
    t, u = demo.excitation_pattern(muscles)
    inputs = work / "forearm_excitations.csv"
    write_inputs(inputs, {"time": t, **{f"u_{m}": u[m] for m in muscles}})
    steps, wall, _, _ = plant_run(fmu, inputs, {}, demo.T_END)
    n = int(round(demo.T_END / STEP))
    print(f"shipped forearm (ArmPlant.fmu, 18 muscles, 4 coordinates), {demo.T_END:g} s of the "
          f"demo's pattern: whole doStep {steps * 1e6 / n:.1f} us per 1 ms step ({1e-3 * n / steps:.1f}x "
          f"real time), whole run {wall * 1e3:.1f} ms")


def mobl_run(work, name, flags):
    """Exports the MoBL plant with `flags`, runs 1 s of smooth excitations; returns (per doStep
    (s), whole run (s), before the loop (s), export (s), result, muscles, coordinates)."""
    from fmpy import read_model_description
    fmu = work / f"MoBL{''.join(w.capitalize() for w in name.split())}_Plant.fmu"
    start = time.perf_counter()
    subprocess.run([str(COSIM), "export", "plant", "--model", str(MOBL), "--output", str(fmu),
                    *flags], check=True, capture_output=True)
    exported = time.perf_counter() - start
    md = read_model_description(str(fmu))
    muscles = [v.name[2:] for v in md.modelVariables if v.name.startswith("u_")]
    coordinates = [v.name[2:] for v in md.modelVariables if v.name.startswith("q_")]
    t = np.arange(0.0, 1.0 + STEP / 2, STEP)
    columns = {"time": t}
    for j, m in enumerate(muscles):
        columns[f"u_{m}"] = 0.05 + 0.1 * (1.0 + np.sin(2 * np.pi * (1.0 + 0.1 * j) * t))
    inputs = work / "mobl_excitations.csv"
    write_inputs(inputs, columns)
    steps, wall, before, r = plant_run(fmu, inputs, {}, 1.0)
    return steps / 1000, wall, before, exported, r, muscles, coordinates


def mobl(work):
    """The MoBL forearm with the path surrogate (the default), with its coarse grids' muscles on
    their exact paths, and on every exact path, against which the other two's angles are
    compared."""
    runs = {name: mobl_run(work, name, flags) for name, flags in (
        ("surrogate", ["--path-surrogate"]),
        ("exact coarse grids", ["--path-surrogate", "--coarse-grids", "exact"]),
        ("exact paths", []))}
    per_step, wall, before, exported, r, muscles, coordinates = runs["surrogate"]
    states = [f"q_{c}" for c in coordinates] + [f"qd_{c}" for c in coordinates] + \
        [f"{k}_{m}" for m in muscles for k in ("a", "l_m")]
    finite = all(np.all(np.isfinite(r[name])) for name in states)
    moved = max(np.max(np.abs(r[f"q_{c}"] - r[f"q_{c}"][0])) for c in coordinates)
    print(f"MoBL forearm (MoBL_Plant.fmu with --path-surrogate, {len(muscles)} Millard muscles, "
          f"{len(coordinates)} coordinates), 1 s of smooth excitations: whole doStep "
          f"{per_step * 1e6:.0f} us per 1 ms step ({1e-3 / per_step:.2f}x real time), whole run "
          f"{wall * 1e3:.0f} ms (before the step loop {before * 1e3:.0f} ms); export with the "
          f"surrogate's fit {exported:.0f} s; states finite: {finite}; largest angle change "
          f"{moved:.3f} rad")
    exact = runs["exact paths"][4]
    for name, (per_step, _, _, exported, r, _, _) in runs.items():
        apart = max(np.max(np.abs(r[f"q_{c}"] - exact[f"q_{c}"])) for c in coordinates)
        print(f"  {name:18s}: whole doStep {per_step * 1e6:7.0f} us (export {exported:.0f} s); "
              f"largest angle difference from the exact paths' run {apart:.3f} rad")
    print("  goal: at most 1 ms per 1 ms step (moonshot 10x real time); OpenSim 4.6 cannot "
          "integrate this model (it reports a singular matrix). The excitations drive the elbow "
          "and the wrist a few mrad into their range stops, where BRA's exact path jumps (at "
          "elbow flexion 0) and the surrogate holds its grid's edge: there the runs part")


def main():
    with tempfile.TemporaryDirectory() as tmp:
        work = pathlib.Path(tmp)
        if fr.have_opensim() and fr.ARM26.exists():
            arm26(work)
        else:
            print("OpenSim or ../shared is absent: the arm26 comparison is skipped")
        forearm(work)
        if MOBL.exists():
            mobl(work)
        else:
            print(f"MoBL forearm: skipped, {MOBL} is absent")


if __name__ == "__main__":
    main()
