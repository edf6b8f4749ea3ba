"""The exoskeleton paper's elbow flexion/extension in closed loop (examples/exo_closed_loop): the
forward-dynamic forearm follows the motion under the excitations MuscleController computes, the
pneumatic actuators stay within their pressure, and with BRA and BRD x 0.5 the muscles deliver
what the open-loop Step 3 predicts for the same motion (examples/exo)."""
import importlib.util
import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT

sys.path.insert(0, str(ROOT / "examples"))
from csv_ratios import load, time_averaged_ratio  # noqa: E402

COSIM = ROOT / "target" / "release" / "cosim"
CLOSED = ROOT / "examples" / "exo_closed_loop"
OPEN = ROOT / "examples" / "exo"
COORDINATES = ["elbow_flexion", "pronation", "wrist_flexion", "wrist_deviation"]
MAX_PRESSURE = 0.4e6  # Pa (Ueda et al.)


def run(ssd, tmp_path, step):
    csv = tmp_path / f"{ssd.stem}.csv"
    done = subprocess.run([str(COSIM), "run", str(ssd), "--algorithm", "gauss-seidel",
                           "--step", repr(step), "-o", str(csv)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return load(csv)


@pytest.fixture(scope="module")
def closed(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("closed")
    return {name: run(CLOSED / f"{name}.ssd", tmp, 1e-3) for name in ("elbow_x1", "elbow_x0.5")}


def test_the_systems_on_disk_are_those_the_generator_writes():
    # Loaded under its own name: examples/exo has a make_systems module too.
    spec = importlib.util.spec_from_file_location("closed_loop_systems", CLOSED / "make_systems.py")
    closed_systems = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(closed_systems)
    for name, (ratio, period) in closed_systems.SETTINGS.items():
        assert (CLOSED / f"{name}.ssd").read_text() == closed_systems.system(name, ratio, period), name


@pytest.mark.parametrize("name", ["elbow_x1", "elbow_x0.5"])
def test_the_forearm_tracks_the_motion_with_bounded_excitations_and_pressures(closed, name):
    d = closed[name]
    late = d["time"] >= 0.2
    for c in COORDINATES:
        error = np.max(np.abs(d[f"plant.q_{c}"][late] - d[f"motion.q_{c}"][late]))
        assert error <= 0.005, (name, c, error)
    u = np.array([d[k] for k in d if k.startswith("controller.u_")])
    assert u.shape[0] == 18 and np.all((u >= 0.0) & (u <= 1.0))
    pressures = np.array([d[k] for k in d if k.startswith("actuators.P_")])
    assert np.all(pressures <= MAX_PRESSURE + 1e-6)
    assert np.all(d["controller.feasible"] == 1)


def test_halving_bra_and_brd_delivers_the_ratio_the_open_loop_step_3_predicts(closed, tmp_path):
    open_loop = run(OPEN / "elbow_x0.5.ssd", tmp_path, 0.01)
    x1, half = closed["elbow_x1"], closed["elbow_x0.5"]
    for m in ("BRA", "BRD"):
        predicted = time_averaged_ratio(open_loop[f"allocator.f0_{m}"], open_loop[f"allocator.f_{m}"])
        delivered = time_averaged_ratio(x1[f"plant.f_{m}"], half[f"plant.f_{m}"])
        assert abs(delivered - predicted) <= 0.1, (m, delivered, predicted)
        assert delivered < 0.9, (m, delivered)  # the exoskeleton does carry part of the load
    # With alpha = 1 the exoskeleton is asked for nothing.
    assert max(np.max(np.abs(x1[k])) for k in x1 if k.startswith("controller.pd_")) < 1e-6
