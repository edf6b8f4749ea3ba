"""MuscleController.fmu (the shipped forearm) and `cosim export controller`: its variables named as
Motion's and ArmPlant's outputs, the resting excitations it gives at initialization, an
unreachable request reported (feasible = false) with excitations still within [0, 1], bad inputs
refused by name, and an export for another model."""
import math
import subprocess

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException

from conftest import ROOT, SHARED, fmu_path
from fmi_helpers import LoggedSlave

COSIM = ROOT / "target" / "release" / "cosim"
COORDINATES = ["elbow_flexion", "pronation", "wrist_flexion", "wrist_deviation"]


@pytest.fixture(scope="module")
def controller():
    return fmu_path("MuscleController")


def by_name(path):
    return {v.name: v for v in read_model_description(str(path)).modelVariables}


def test_inputs_are_named_as_the_motion_and_the_plant_outputs(controller):
    variables = by_name(controller)
    plant = by_name(fmu_path("ArmPlant"))
    motion = by_name(fmu_path("Motion"))
    muscles = [n[2:] for n, v in plant.items() if n.startswith("u_") and v.causality == "input"]
    assert len(muscles) == 18
    for c in COORDINATES:
        for k in ("q", "qd", "qdd"):
            assert motion[f"{k}_{c}"].causality == "output"
            assert variables[f"{k}_ref_{c}"].causality == "input"
        for k in ("q", "qd"):
            assert plant[f"{k}_{c}"].causality == "output" and variables[f"{k}_{c}"].causality == "input"
            assert variables[f"{k}_{c}"].unit == plant[f"{k}_{c}"].unit
    for m in muscles:
        for k in ("a", "l_m"):
            assert plant[f"{k}_{m}"].causality == "output" and variables[f"{k}_{m}"].causality == "input"
        u = variables[f"u_{m}"]
        assert u.causality == "output" and u.unit == "1"
        assert variables[f"alpha_{m}"].causality == "input" and float(variables[f"alpha_{m}"].start) == 1.0
        assert variables[f"fd_{m}"].unit == "N"
    actuators = [n[3:] for n in variables if n.startswith("pd_")]
    assert len(actuators) == 8
    pneumatics = by_name(fmu_path("PneumaticActuators"))
    for a in actuators:
        assert pneumatics[f"pd_{a}"].causality == "input"
        assert variables[f"F_{a}"].causality == "input"
    for p, start in [("kp", 100.0), ("kv", 20.0), ("T_lookahead", 0.005)]:
        assert variables[p].causality == "parameter" and float(variables[p].start) == start
    assert variables["feasible"].type == "Boolean"


def test_initialization_gives_excitations_that_hold_the_posture(controller):
    """At initialization the excitations hold the start posture at rest; an ArmPlant started at
    those activations (a0_from_u) then stays where it is."""
    s = LoggedSlave(controller)
    try:
        s.initialize(stop=1.0)
        muscles = [n[2:] for n in s.vr if n.startswith("u_")]
        u = s.get(*[f"u_{m}" for m in muscles])
        assert all(0.0 <= x <= 1.0 for x in u)
        assert s.slave.getBoolean([s.vr["feasible"]])[0]
    finally:
        s.close()
    plant = LoggedSlave(fmu_path("ArmPlant"))
    try:
        plant.slave.setupExperiment(startTime=0.0, stopTime=1.0)
        plant.slave.setBoolean([plant.vr["a0_from_u"]], [True])
        plant.set(**{f"u_{m}": x for m, x in zip(muscles, u)})
        plant.slave.enterInitializationMode()
        plant.slave.exitInitializationMode()
        for k in range(50):
            plant.slave.doStep(k * 1e-3, 1e-3)
        drift = max(abs(x) for x in plant.get(*[f"q_{c}" for c in COORDINATES]))
        assert drift < 2e-3, drift
    finally:
        plant.close()


def test_an_unreachable_request_is_reported_and_the_excitations_stay_bounded(controller):
    """A reference far from the measured posture asks for more than the muscles can give in one
    horizon: feasible becomes false, no error, excitations within [0, 1]."""
    s = LoggedSlave(controller)
    try:
        s.initialize(stop=1.0)
        s.set(q_ref_elbow_flexion=2.0, qd_ref_elbow_flexion=20.0, qdd_ref_wrist_flexion=-500.0)
        s.slave.doStep(0.0, 1e-3)
        assert not s.slave.getBoolean([s.vr["feasible"]])[0]
        assert s.get("residual") > 0
        u = s.get(*[n for n in s.vr if n.startswith("u_")])
        assert all(0.0 <= x <= 1.0 for x in u) and all(math.isfinite(x) for x in u)
    finally:
        s.close()


@pytest.mark.parametrize("name,value", [("q_elbow_flexion", float("nan")),
                                        ("l_m_BRA", -0.01), ("alpha_BRA", -1.0),
                                        ("F_exo_elbow_flexor", -5.0)])
def test_bad_inputs_are_refused_by_name(controller, name, value):
    s = LoggedSlave(controller)
    try:
        s.initialize(stop=1.0)
        with pytest.raises(FMICallException):
            s.set(**{name: value})
        assert name in s.log_text(), s.log_text()
    finally:
        s.close()


def test_a_huge_communication_step_is_predicted_over_the_longest_horizon(controller):
    """A step of 1e5 s (found by the C-ABI fuzzer, where it hung in the prediction's substeps)
    returns at once with bounded excitations and finite forces: the forces are predicted 1 s
    ahead, T_lookahead's longest, as for a 1 s step."""
    def step(h):
        s = LoggedSlave(controller)
        try:
            s.initialize(stop=2e5)
            s.set(q_ref_elbow_flexion=0.3)
            s.slave.doStep(0.0, h)
            return s.get(*[n for n in s.vr if n.startswith(("u_", "fd_"))])
        finally:
            s.close()
    huge = step(1e5)
    assert all(math.isfinite(x) for x in huge)
    assert huge == step(1.0)


def test_a_fibre_at_zero_length_is_clamped_by_the_muscle_not_an_error(controller):
    """l_m_ >= 0 is declared: a zero fibre length is admissible input (the muscle clamps it to the
    shortest fibre its pennation model allows, as the plant does), and the outputs stay finite."""
    s = LoggedSlave(controller)
    try:
        s.initialize(stop=1.0)
        s.set(l_m_BRA=0.0)
        s.slave.doStep(0.0, 1e-3)
        out = s.get(*[n for n in s.vr if n.startswith(("u_", "fd_"))])
        assert all(math.isfinite(x) for x in out)
    finally:
        s.close()


def test_export_for_an_opensim_model_names_its_coordinates_and_muscles(tmp_path):
    model = SHARED / "models" / "opensim" / "arm26.osim"
    if not model.exists():
        pytest.skip(f"{model} is absent (../shared is not in this checkout)")
    out = tmp_path / "Arm26_Controller.fmu"
    done = subprocess.run([str(COSIM), "export", "controller", "--model", str(model), "--output", str(out)],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    variables = by_name(out)
    for c in ("r_shoulder_elev", "r_elbow_flex"):
        assert variables[f"q_ref_{c}"].causality == "input"
    assert {n[2:] for n in variables if n.startswith("u_")} == {
        "TRIlong", "TRIlat", "TRImed", "BIClong", "BICshort", "BRA"}
    assert not any(n.startswith(("pd_", "F_")) for n in variables)  # no exoskeleton
    s = LoggedSlave(out)
    try:
        s.initialize(stop=1.0)
        s.slave.doStep(0.0, 1e-3)
        assert np.all(np.isfinite(s.get(*[n for n in s.vr if n.startswith("u_")])))
    finally:
        s.close()
