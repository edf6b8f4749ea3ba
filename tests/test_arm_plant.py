"""ArmPlant.fmu (the shipped forearm) and `cosim export plant`: the variables by coordinate and
muscle, the arm moving the way its muscles and an external torque pull it, the outputs computed
when read agreeing with each other, refusals of bad inputs by name, and exports of other models
(the project's TOML format; an OpenSim file with a muscle the plant does not simulate or a lock
of an unknown coordinate: refused in one line naming it)."""
import math
import pathlib
import subprocess

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException

from conftest import ROOT, SHARED, fmu_path
from fmi_helpers import LoggedSlave

COSIM = ROOT / "target" / "release" / "cosim"
FOREARM_TOML = ROOT / "plant" / "models" / "forearm.toml"
COORDINATES = ["elbow_flexion", "pronation", "wrist_flexion", "wrist_deviation"]
FLEXORS = ["BIClong", "BICshort", "BRA", "BRD"]
EXTENSORS = ["TRIlong", "TRIlat", "TRImed", "ANC"]


@pytest.fixture(scope="module")
def plant():
    return fmu_path("ArmPlant")


def names(path):
    return [v.name for v in read_model_description(str(path)).modelVariables]


def test_variables_are_declared_by_coordinate_and_muscle(plant):
    md = read_model_description(str(plant))
    by_name = {v.name: v for v in md.modelVariables}
    muscles = [n[2:] for n in by_name if n.startswith("u_")]
    assert len(muscles) == 18 and set(FLEXORS + EXTENSORS) <= set(muscles)
    for c in COORDINATES:
        for prefix, causality in [("tau_ext_", "input"), ("q0_", "parameter"),
                                  ("qd0_", "parameter"), ("q_", "output"), ("qd_", "output"),
                                  ("qdd_", "output"), ("tau_muscle_", "output")]:
            assert by_name[prefix + c].causality == causality, prefix + c
    for m in muscles:
        u = by_name[f"u_{m}"]
        assert (u.causality, float(u.min), float(u.max)) == ("input", 0.0, 1.0)
        assert float(by_name[f"a0_{m}"].start) == float(u.start)
        for prefix in ("a_", "f_", "l_m_", "v_m_", "l_mt_"):
            assert by_name[prefix + m].causality == "output"
        for c in COORDINATES:
            assert by_name[f"r_{c}_{m}"].unit == "m"
    assert by_name["q_elbow_flexion"].unit == "rad"
    assert by_name["tau_ext_elbow_flexion"].unit == "N.m"


def run(plant, stop=0.3, **start):
    outputs = ["q_elbow_flexion", "qd_elbow_flexion", "qdd_elbow_flexion",
               "tau_muscle_elbow_flexion", "r_elbow_flexion_BIClong", "f_BIClong", "a_BIClong",
               "l_m_BIClong", "v_m_BIClong", "l_mt_BIClong"]
    return simulate_fmu(str(plant), fmi_type="CoSimulation", stop_time=stop, output_interval=1e-3,
                        start_values=start, output=outputs)


def test_flexors_flex_the_elbow_and_extensors_extend_it(plant):
    mid = 1.0
    flexed = run(plant, q0_elbow_flexion=mid, **{f"u_{m}": 0.6 for m in FLEXORS},
                 **{f"a0_{m}": 0.6 for m in FLEXORS})
    extended = run(plant, q0_elbow_flexion=mid, **{f"u_{m}": 0.6 for m in EXTENSORS},
                   **{f"a0_{m}": 0.6 for m in EXTENSORS})
    assert flexed["q_elbow_flexion"][-1] > mid + 0.2
    assert extended["q_elbow_flexion"][-1] < mid - 0.2
    for r in (flexed, extended):
        for name in r.dtype.names:
            assert np.all(np.isfinite(r[name])), name
        assert np.all((r["a_BIClong"] >= 0) & (r["a_BIClong"] <= 1))
        assert np.all(r["f_BIClong"] >= 0) and np.all(r["l_m_BIClong"] > 0)
        # The fibre length's rate is its output velocity.
        dt = np.diff(r["time"])
        rate = np.diff(r["l_m_BIClong"]) / dt
        mean_velocity = 0.5 * (r["v_m_BIClong"][1:] + r["v_m_BIClong"][:-1])
        assert np.max(np.abs(rate - mean_velocity)[5:]) < 0.02


def test_an_external_torque_accelerates_the_elbow(plant):
    slave = LoggedSlave(plant)
    try:
        slave.initialize(q0_elbow_flexion=1.2)
        for k in range(5):
            slave.slave.doStep(k * 1e-3, 1e-3)
        base = slave.get("qdd_elbow_flexion")
        slave.set(tau_ext_elbow_flexion=2.0)
        slave.slave.doStep(5e-3, 1e-3)
        pushed = slave.get("qdd_elbow_flexion")
        assert pushed > base + 5.0, (base, pushed)
        tau, r, f = slave.get("tau_muscle_elbow_flexion", "r_elbow_flexion_BIClong", "f_BIClong")
        assert math.isfinite(tau) and r > 0 and f > 0
    finally:
        slave.close()


@pytest.mark.parametrize("name, value", [("u_BIClong", math.nan), ("u_BRA", 1.5),
                                          ("tau_ext_pronation", math.inf)])
def test_bad_inputs_are_refused_by_name(plant, name, value):
    slave = LoggedSlave(plant)
    try:
        slave.initialize()
        slave.slave.doStep(0.0, 1e-3)
        with pytest.raises(FMICallException):
            slave.slave.setReal([slave.vr[name]], [value])
        assert f"'{name}' = " in slave.log_text(), slave.log_text()
    finally:
        slave.close()


def export(model, out, *extra):
    return subprocess.run([str(COSIM), "export", "plant", "--model", str(model), "--output",
                           str(out), *extra], capture_output=True, text=True)


def test_export_plant_of_the_toml_forearm_matches_the_shipped_fmu(plant, tmp_path):
    out = tmp_path / "Forearm_Plant.fmu"
    r = export(FOREARM_TOML, out)
    assert r.returncode == 0, r.stderr
    assert names(out) == names(plant)
    mine = simulate_fmu(str(out), fmi_type="CoSimulation", stop_time=0.05, output_interval=1e-3)
    shipped = simulate_fmu(str(plant), fmi_type="CoSimulation", stop_time=0.05,
                           output_interval=1e-3)
    for n in shipped.dtype.names:
        assert np.array_equal(mine[n], shipped[n]), n


def test_export_plant_refusals_name_what_is_wrong(tmp_path):
    r = export(FOREARM_TOML, tmp_path / "bad name.fmu")
    assert r.returncode != 0 and "modelIdentifier" in r.stderr
    r = export(FOREARM_TOML, tmp_path / "Locked.fmu", "--lock", "elbow_flexion")
    assert r.returncode != 0 and "OpenSim models only" in r.stderr
    arm26 = SHARED / "models" / "opensim" / "arm26.osim"
    if not arm26.exists():
        pytest.skip(f"{arm26} is absent (../shared is not in this checkout)")
    # A muscle class the reader knows but the plant does not simulate is refused by name.
    text = arm26.read_text()
    start = text.index('<Thelen2003Muscle name="BRA">')
    end = text.index("</Thelen2003Muscle>", start) + len("</Thelen2003Muscle>")
    schutte = text[start:end].replace("Thelen2003Muscle", "Schutte1993Muscle_Deprecated")
    (tmp_path / "schutte.osim").write_text(text[:start] + schutte + text[end:])
    r = export(tmp_path / "schutte.osim", tmp_path / "Schutte_Plant.fmu")
    assert r.returncode != 0
    assert "muscle BRA" in r.stderr and "Schutte1993" in r.stderr, r.stderr
    r = export(arm26, tmp_path / "Arm26_Plant.fmu", "--lock", "no_such_coordinate")
    assert r.returncode != 0 and "no_such_coordinate" in r.stderr, r.stderr
    r = export(arm26, tmp_path / "Arm26_Plant.fmu", "--lock", "r_shoulder_elev")
    assert r.returncode == 0, r.stderr
    assert "q_r_shoulder_elev" not in names(tmp_path / "Arm26_Plant.fmu")
    assert "q_r_elbow_flex" in names(tmp_path / "Arm26_Plant.fmu")
