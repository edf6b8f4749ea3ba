"""MuscleAllocator.fmu through fmpy: the default forearm model's three steps, unreachable
requests, and allocator FMUs exported by `cosim export allocator` for OpenSim models, compared
with OpenSim 4.6's moment arms and static optimization (../shared, skipped where absent)."""
import csv
import math
import subprocess
import zipfile

import numpy as np
import pytest

from conftest import ROOT, SHARED, fmu_path
from fmi_helpers import LoggedSlave

REFERENCE = SHARED / "models" / "opensim" / "reference"
COSIM = ROOT / "target" / "release" / "cosim"


def names(slave, prefix):
    return [v.name for v in slave.md.modelVariables if v.name.startswith(prefix)]


@pytest.fixture
def default_allocator():
    s = LoggedSlave(fmu_path("MuscleAllocator"), "alloc")
    yield s
    s.close()


def solve(slave, **inputs):
    slave.set(**inputs)
    slave.slave.doStep(slave.t, 1e-3)
    slave.t += 1e-3


def test_default_model_balances_the_torque_in_every_step(default_allocator):
    s = default_allocator
    s.t = 0.0
    s.initialize(q_elbow_flexion=1.2, q_wrist_flexion=0.2)
    coords = [n[2:] for n in names(s, "q_")]
    muscles = [n[3:] for n in names(s, "f0_")]
    actuators = [n[2:] for n in names(s, "p_")]
    assert len(coords) == 4 and len(muscles) >= 18 and len(actuators) == 8
    tau = {"elbow_flexion": 3.0, "pronation": 0.3, "wrist_flexion": 0.5, "wrist_deviation": -0.2}
    solve(s, **{f"tau_{c}": v for c, v in tau.items()}, alpha_BRA=0.5, alpha_BRD=0.5)
    assert s.slave.getBoolean([s.vr["feasible"]])[0]
    A = np.array([[s.get(f"r_{c}_{m}") for m in muscles] for c in coords])
    f0 = np.array([s.get(f"f0_{m}") for m in muscles])
    f = np.array([s.get(f"f_{m}") for m in muscles])
    target = np.array([tau[c] for c in coords])
    np.testing.assert_allclose(A @ f0, target, atol=1e-6)  # Step 1: A f0 = tau0
    assert f0.min() >= -1e-9 and f.min() >= -1e-9
    # Step 3: A f + E p = tau0, E from the actuators' share: tau0 - A f must be what p delivers.
    assert np.linalg.norm(A @ f - target) > 1e-3  # the exoskeleton carries part of the load
    fd = np.array([s.get(f"fd_{m}") for m in muscles])
    j = muscles.index("BRA")
    assert fd[j] == pytest.approx(0.5 * f0[j], rel=1e-12)
    # The controlled brachialis moves from f0 towards the requested half.
    assert f[j] < f0[j]


def test_unreachable_torque_is_infeasible_with_a_residual_never_nan(default_allocator):
    s = default_allocator
    s.t = 0.0
    s.initialize(q_elbow_flexion=1.0)
    solve(s, tau_elbow_flexion=1e5)
    assert not s.slave.getBoolean([s.vr["feasible"]])[0]
    residual = s.get("residual")
    assert 1e4 < residual < 1e5 + 1
    values = s.slave.getReal([v.valueReference for v in s.md.modelVariables
                              if v.type == "Real" and v.causality == "output"])
    assert all(math.isfinite(x) for x in values)


def test_inverse_dynamics_supplies_the_torque(default_allocator):
    s = default_allocator
    s.t = 0.0
    s.slave.setupExperiment(startTime=0.0)
    s.slave.setBoolean([s.vr["inverse_dynamics"]], [True])
    s.set(q_elbow_flexion=math.pi / 2)
    s.slave.enterInitializationMode()
    s.slave.exitInitializationMode()
    solve(s)
    coords = [n[2:] for n in names(s, "q_")]
    muscles = [n[3:] for n in names(s, "f0_")]
    A = np.array([[s.get(f"r_{c}_{m}") for m in muscles] for c in coords])
    f0 = np.array([s.get(f"f0_{m}") for m in muscles])
    gravity = (A @ f0)[coords.index("elbow_flexion")]
    # Holding the forearm and hand horizontal against gravity takes a flexing torque of a few N m.
    assert 1.0 < gravity < 10.0


def need_reference(*files):
    missing = [f for f in files if not (REFERENCE / f).exists()]
    if missing:
        pytest.skip(f"{REFERENCE} lacks {', '.join(missing)} (../shared is not in this checkout)")


def export(model, tmp_path, name):
    out = tmp_path / f"{name}.fmu"
    subprocess.run([str(COSIM), "export", "allocator", "--model", str(model), "--output", str(out)],
                   check=True, capture_output=True, text=True)
    return out


def reference_rows(name):
    with open(REFERENCE / name, newline="") as f:
        return list(csv.DictReader(f))


def run_frames(path, rows, coords, muscles, f_min_ratio):
    s = LoggedSlave(path, "exported")
    try:
        s.slave.setupExperiment(startTime=0.0)
        s.set(f_min_ratio=f_min_ratio)
        s.slave.enterInitializationMode()
        s.slave.exitInitializationMode()
        out = []
        for k, row in enumerate(rows):
            s.set(**{f"q_{c}": float(row[f"q_{c}"]) for c in coords},
                  **{f"tau_{c}": float(row[f"tau_{c}"]) for c in coords})
            s.slave.doStep(k * 1e-3, 1e-3)
            r = np.array([[s.get(f"r_{c}_{m}") for m in muscles] for c in coords])
            f0 = np.array([s.get(f"f0_{m}") for m in muscles])
            out.append((r, f0, s.slave.getBoolean([s.vr["feasible"]])[0]))
        return out
    finally:
        s.close()


def test_arm26_allocator_against_opensim(tmp_path):
    need_reference("arm26_static_optimization.csv", "arm26_muscles.csv")
    model = SHARED / "models" / "opensim" / "arm26.osim"
    path = export(model, tmp_path, "arm26_Allocator")
    rows = reference_rows("arm26_static_optimization.csv")
    f_max = {r["muscle"]: float(r["max_isometric_force"]) for r in reference_rows("arm26_muscles.csv")}
    muscles = list(f_max)
    coords = ["r_shoulder_elev", "r_elbow_flex"]
    results = run_frames(path, rows, coords, muscles, 0.01)
    F0 = np.array([f_max[m] for m in muscles])
    worst_r, worst_f = 0.0, np.zeros(len(muscles))
    for row, (r, f0, feasible) in zip(rows, results):
        assert feasible
        r_ref = np.array([[float(row[f"r_{c}_{m}"]) for m in muscles] for c in coords])
        f_ref = np.array([float(row[f"f_{m}"]) for m in muscles])
        worst_r = max(worst_r, np.abs(r - r_ref).max())
        worst_f = np.maximum(worst_f, np.abs(f0 - f_ref))
        # Our forces minimise the same cost (sum (f/F0)^2) under the same constraints: never a
        # higher cost than OpenSim's, and by strict convexity |df_j| <= F0_j sqrt(cost gap).
        # The reference is OpenSim's SO at its default optimizer_convergence_criterion 1e-4,
        # loosely converged: we differ from it by up to 2.45 N (BRA) and 1.99 N (BICshort), but
        # by at most 0.00021 N from OpenSim's SO at 1e-10, which the 1 N test of issue 6 checks
        # (tests/opensim/test_static_optimization_tight.py, where OpenSim is installed).
        cost, cost_ref = np.sum((f0 / F0) ** 2), np.sum((f_ref / F0) ** 2)
        assert cost <= cost_ref * (1 + 1e-6)
        assert np.all(np.abs(f0 - f_ref) <= F0 * math.sqrt(max(cost_ref - cost, 0.0)) + 1e-3)
    print("arm26: largest moment-arm difference %.3g mm; largest force difference per muscle (N): %s"
          % (worst_r * 1e3, dict(zip(muscles, np.round(worst_f, 3)))))
    assert worst_r < 0.5e-3


def test_mobl_allocator_against_the_crowninshield_reference(tmp_path):
    # The forearm motion off pro_sup's knots (0.15..1.05 rad, elbow and pro_sup moving together):
    # at pro_sup = 0 the biceps' insertion functions break and OpenSim's moment arm there is a
    # one-sided limit chosen by its round-off, which no deterministic rule reproduces.
    need_reference("mobl_forearm_static_optimization.csv", "mobl_muscles.csv",
                   "MOBL_ARMS_41_forearm.osim")
    path = export(REFERENCE / "MOBL_ARMS_41_forearm.osim", tmp_path, "mobl_Allocator")
    rows = reference_rows("mobl_forearm_static_optimization.csv")[::5]
    muscles = [r["muscle"] for r in reference_rows("mobl_muscles.csv")]
    coords = ["elbow_flexion", "pro_sup", "deviation", "flexion"]
    results = run_frames(path, rows, coords, muscles, 0.01)
    worst_r, worst_f = 0.0, 0.0
    for row, (r, f0, feasible) in zip(rows, results):
        assert feasible
        r_ref = np.array([[float(row[f"r_{c}_{m}"]) for m in muscles] for c in coords])
        f_ref = np.array([float(row[f"f_{m}"]) for m in muscles])
        worst_r = max(worst_r, np.abs(r - r_ref).max())
        worst_f = max(worst_f, np.abs(f0 - f_ref).max())
    print(f"MoBL forearm: largest moment-arm difference {worst_r * 1e3:.3g} mm, largest Step 1 "
          f"force difference {worst_f:.3g} N over {len(rows)} frames")
    assert worst_r < 0.5e-3
    assert worst_f < 1.0


def test_export_refuses_bad_requests(tmp_path):
    bad_model = tmp_path / "model.txt"
    bad_model.write_text("not a model")
    r = subprocess.run([str(COSIM), "export", "allocator", "--model", str(bad_model), "--output",
                        str(tmp_path / "x.fmu")], capture_output=True, text=True)
    assert r.returncode != 0 and "expected an OpenSim .osim file" in r.stderr
    broken = tmp_path / "broken.osim"
    broken.write_text("<OpenSimDocument><Model name='x'><BodySet>")
    r = subprocess.run([str(COSIM), "export", "allocator", "--model", str(broken), "--output",
                        str(tmp_path / "broken_Allocator.fmu")], capture_output=True, text=True)
    assert r.returncode != 0 and "broken.osim" in r.stderr or "model.osim" in r.stderr
    assert not (tmp_path / "broken_Allocator.fmu").exists()
    r = subprocess.run([str(COSIM), "export", "allocator", "--model", str(broken), "--output",
                        str(tmp_path / "1-bad.fmu")], capture_output=True, text=True)
    assert r.returncode != 0 and "modelIdentifier" in r.stderr


def test_coarse_grids_is_a_path_surrogate_option(tmp_path):
    """`--coarse-grids` needs `--path-surrogate` and takes exact or interpolate; an exported
    model keeps the choice in its settings (here a plant of the shipped forearm, whose fit takes
    a fraction of a second)."""
    model = ROOT / "plant" / "models" / "forearm.toml"
    r = subprocess.run([str(COSIM), "export", "allocator", "--model", str(model), "--output",
                        str(tmp_path / "A.fmu"), "--coarse-grids", "exact"],
                       capture_output=True, text=True)
    assert r.returncode != 0 and "--path-surrogate" in r.stderr, r.stderr
    r = subprocess.run([str(COSIM), "export", "plant", "--model", str(model), "--output",
                        str(tmp_path / "P.fmu"), "--path-surrogate", "--coarse-grids", "often"],
                       capture_output=True, text=True)
    assert r.returncode != 0 and "exact" in r.stderr and "interpolate" in r.stderr, r.stderr
    assert not (tmp_path / "A.fmu").exists() and not (tmp_path / "P.fmu").exists()
    # The fit says how it treated the coarse grids: the forearm's muscles over its four
    # coordinates are on grids the plant's budget makes coarse.
    for flags, treated in (([], "every muscle interpolated, however coarse its grid"),
                           (["--coarse-grids", "exact"], "on their exact paths (their grid would "
                            "be more than 2 times the spacing aimed at): FCR, FCU, PL")):
        out = tmp_path / "Forearm_Plant.fmu"
        r = subprocess.run([str(COSIM), "export", "plant", "--model", str(model), "--output",
                            str(out), "--path-surrogate", *flags], check=True,
                           capture_output=True, text=True)
        assert treated in r.stderr, r.stderr
        with zipfile.ZipFile(out) as z:
            settings = z.read("resources/plant.toml").decode()
        assert ('coarse_grids = "exact"' in settings) == bool(flags), settings
