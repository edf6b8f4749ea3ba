"""Section 3 of the elbow paper through the FMUs: ReferenceSignal -> controller -> ElbowPlant,
closed by a Python loop over fmpy FMU2Slave instances (controller stepped before the plant in
each 1 ms macro step, so the plant holds the excitations computed from its state at the step
start), and the same systems run by cosim from examples/elbow/*.ssd."""
import pathlib
import shutil
import subprocess

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from conftest import ROOT, fmu_path

STEP = 1e-3
STATES = ["q_f", "q_e", "alpha", "omega", "l_T_f", "l_T_e", "v_T_f", "v_T_e"]
REFERENCE = ["alpha_ref", "alpha_ref_d1", "alpha_ref_d2", "alpha_ref_d3"]
FIGURE_2 = {"shape": 0, "segments": 3, "t_0": 0.0, "t_1": 0.25, "t_2": 2.25,
            "level_0": 0.5, "level_1": 1.5, "level_2": 1.0}
FIGURE_4 = {"shape": 1, "segments": 5, "alpha_start": 0.5, "t_0": 0.0, "t_1": 0.25, "t_2": 1.25,
            "t_3": 1.5, "t_4": 2.25, "slope_0": 0.0, "slope_1": 1.0, "slope_2": 0.0,
            "slope_3": -1.0, "slope_4": 0.0}


class Slave:
    """An instantiated, initialised FMU2Slave with name-based access."""

    def __init__(self, identifier, tmp, parameters, stop_time):
        path = fmu_path(identifier)
        md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.types = {v.name: v.type for v in md.modelVariables}
        unzipped = extract(str(path), unzipdir=str(tmp / identifier))
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=identifier)
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0, stopTime=stop_time)
        for name, value in parameters.items():
            if self.types[name] == "Integer":
                self.fmu.setInteger([self.vr[name]], [int(value)])
            else:
                self.fmu.setReal([self.vr[name]], [float(value)])
        self.fmu.enterInitializationMode()

    def get(self, names):
        return self.fmu.getReal([self.vr[n] for n in names])

    def set(self, names, values):
        self.fmu.setReal([self.vr[n] for n in names], list(values))

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


def closed_loop(tmp, controller, reference_parameters, stop_time, alpha_start=0.5, controller_parameters=None):
    """Runs the loop; returns time, alpha, alpha_ref, u_f, u_e sampled at the step starts."""
    reference = Slave("ReferenceSignal", tmp, reference_parameters, stop_time)
    ctl = Slave(controller, tmp, controller_parameters or {}, stop_time)
    plant = Slave("ElbowPlant", tmp, {"alpha_start": alpha_start}, stop_time)
    ref_names = REFERENCE if controller == "OutputTracking" else REFERENCE[:1]
    for s in (reference, plant):
        s.fmu.exitInitializationMode()
    ctl.set(ref_names, reference.get(ref_names))
    ctl.set(STATES, plant.get(STATES))
    ctl.fmu.exitInitializationMode()
    rows = []
    for k in range(int(round(stop_time / STEP))):
        t = k * STEP
        r = reference.get(ref_names)
        x = plant.get(STATES)
        ctl.set(ref_names, r)
        ctl.set(STATES, x)
        ctl.fmu.doStep(t, STEP)
        u = ctl.get(["u_f", "u_e"])
        plant.set(["u_f", "u_e"], u)
        plant.fmu.doStep(t, STEP)
        reference.fmu.doStep(t, STEP)
        rows.append((t, x[2], r[0], u[0], u[1]))
    for s in (reference, ctl, plant):
        s.close()
    return np.array(rows)


def norms(run):
    """sqrt(integral of e^2 dt), sqrt(integral of (u_f^2 + u_e^2) dt) on the 1 ms samples."""
    e = run[:, 1] - run[:, 2]
    return np.sqrt(np.sum(e ** 2) * STEP), np.sqrt(np.sum(run[:, 3] ** 2 + run[:, 4] ** 2) * STEP)


def error_at(run, t):
    i = np.searchsorted(run[:, 0], t - 1e-9)
    return run[i, 1] - run[i, 2]


def settling_time(run, start, end, band=0.02):
    window = (run[:, 0] >= start) & (run[:, 0] < end)
    outside = window & (np.abs(run[:, 1] - run[:, 2]) >= band)
    return (run[outside, 0].max() + STEP - start) if outside.any() else 0.0


def overshoot(run, start, end, level, sign):
    window = (run[:, 0] >= start) & (run[:, 0] < end)
    return max(0.0, float(np.max(sign * (run[window, 1] - level))))


def inputs_ok(run):
    u = run[:, 3:5]
    return bool(np.all((u >= 0) & (u <= 1)) and np.all((u[:, 0] == 0) | (u[:, 1] == 0)))


@pytest.fixture(scope="module")
def figure_2_runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fig2")
    return {c: closed_loop(tmp, c, FIGURE_2, 4.0) for c in ("OutputTracking", "PolePlacementServo")}


def test_piecewise_constant_reference_table_1(figure_2_runs):
    tracking, servo = figure_2_runs["OutputTracking"], figure_2_runs["PolePlacementServo"]
    (te, tu), (se, su) = norms(tracking), norms(servo)
    print(f"\nTable 1 (fmpy, 4 s): tracking error {te:.4f} input {tu:.4f}; servo error {se:.4f} input {su:.4f}")
    for run in (tracking, servo):
        assert inputs_ok(run)
        for t_end in (2.249, 3.999):
            assert abs(error_at(run, t_end)) < 0.01
    assert te < se
    for start, end in ((0.25, 2.25), (2.25, 4.0)):
        assert settling_time(tracking, start, end) < settling_time(servo, start, end)
    assert overshoot(tracking, 0.25, 2.25, 1.5, 1.0) < 0.005
    assert overshoot(tracking, 2.25, 4.0, 1.0, -1.0) < 0.005
    assert overshoot(servo, 0.25, 2.25, 1.5, 1.0) > 0.05  # the linear servo overshoots


def test_piecewise_linear_reference(tmp_path):
    run = closed_loop(tmp_path, "OutputTracking", FIGURE_4, 2.5)
    assert inputs_ok(run)
    up, down = overshoot(run, 1.25, 1.5, 1.5, 1.0), overshoot(run, 2.25, 2.5, 0.75, -1.0)
    print(f"\nFig. 4 overshoots: {up:.4f} rad after the rise, {down:.4f} rad after the fall")
    assert up < 0.05 and down < 0.05
    for t in (0.6, 1.0, 1.9, 2.2):
        assert abs(error_at(run, t)) < 0.02


def test_four_radians_per_second_slope(tmp_path):
    ramp = {"shape": 1, "segments": 3, "alpha_start": 0.5, "t_0": 0.0, "t_1": 0.2, "t_2": 0.7,
            "slope_0": 0.0, "slope_1": 4.0, "slope_2": 0.0}
    run = closed_loop(tmp_path, "OutputTracking", ramp, 1.5)
    assert inputs_ok(run)
    assert abs(error_at(run, 0.69)) < 0.03
    assert overshoot(run, 0.7, 1.5, 2.5, 1.0) < 0.2
    assert abs(error_at(run, 1.499)) < 0.005


def test_four_radians_per_second_slope_with_fast_gains_lags_by_the_bound(tmp_path):
    """No admissible excitation keeps the elbow within 0.05 rad of this ramp (the fully excited
    flexor lags by 0.0504 rad: controllers/tests/closed_loop.rs); with a triple pole of the error
    dynamics at -150 rad/s OutputTracking.fmu lags by about that much."""
    ramp = {"shape": 1, "segments": 3, "alpha_start": 0.5, "t_0": 0.0, "t_1": 0.2, "t_2": 0.7,
            "slope_0": 0.0, "slope_1": 4.0, "slope_2": 0.0}
    gains = {"c0": 150.0 ** 3, "c1": 3 * 150.0 ** 2, "c2": 3 * 150.0}
    run = closed_loop(tmp_path, "OutputTracking", ramp, 0.9, controller_parameters=gains)
    assert inputs_ok(run)
    during = (run[:, 0] >= 0.2) & (run[:, 0] < 0.9)
    assert np.max(np.abs(run[during, 2] - run[during, 1])) < 0.055


@pytest.mark.parametrize("alpha_start", [0.3, 1.6, 2.8])
def test_stability_from_initial_angles(tmp_path, alpha_start):
    constant = {"shape": 0, "segments": 1, "t_0": 0.0, "level_0": 1.2}
    for controller, stop in (("OutputTracking", 2.0), ("PolePlacementServo", 4.0)):
        run = closed_loop(tmp_path / controller, controller, constant, stop, alpha_start=alpha_start)
        assert inputs_ok(run), controller
        assert abs(error_at(run, stop - STEP)) < 0.01, controller


def test_bad_gains_are_refused(tmp_path):
    from fmpy.fmi1 import FMICallException
    with pytest.raises(FMICallException):
        closed_loop(tmp_path, "OutputTracking", FIGURE_2, 0.01, controller_parameters={"c0": 1e9})


def cosim_binary():
    path = ROOT / "target" / "release" / "cosim"
    if not path.exists():
        subprocess.run(["cargo", "build", "--release", "-p", "cosim"], cwd=ROOT, check=True)
    return path


@pytest.mark.parametrize("system,stop", [("servo_piecewise_constant", 4.0),
                                         ("tracking_piecewise_constant", 4.0),
                                         ("tracking_piecewise_linear", 2.5)])
def test_cosim_runs_the_examples_like_the_fmpy_loop(tmp_path, system, stop):
    out = tmp_path / f"{system}.csv"
    subprocess.run([str(cosim_binary()), "run", str(ROOT / "examples" / "elbow" / f"{system}.ssd"),
                    "--algorithm", "gauss-seidel", "--step", str(STEP), "--stop-time", str(stop),
                    "--output", str(out), "--record", "plant.alpha", "reference.alpha_ref",
                    "controller.u_f", "controller.u_e", "--quiet"], check=True)
    data = np.genfromtxt(out, delimiter=",", names=True)
    names = data.dtype.names
    alpha, ref = data[names[1]], data[names[2]]
    u = np.column_stack([data[names[3]], data[names[4]]])
    assert np.all((u >= 0) & (u <= 1))
    assert abs(alpha[-1] - ref[-1]) < 0.03
    controller = "PolePlacementServo" if system.startswith("servo") else "OutputTracking"
    reference = FIGURE_4 if system.endswith("linear") else FIGURE_2
    loop = closed_loop(tmp_path, controller, reference, stop)
    # Same system: cosim and the fmpy loop agree. cosim's Gauss-Seidel order steps the reference
    # first, so its controller sees each reference change one 1 ms step earlier than the loop's.
    n = min(len(loop), len(alpha))
    assert np.max(np.abs(np.interp(loop[:n, 0], data["time"], alpha) - loop[:n, 1])) < 1e-2
