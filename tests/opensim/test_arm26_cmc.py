"""arm26 tracking its inverse-kinematics motion for 1 s with plant and controller exported from
../shared/models/opensim/arm26.osim (examples/arm26_cmc), against OpenSim 4.6's CMC on the same
motion (kp 100, kv 20, no reserves): both track within 0.005 rad after 0.2 s, and our tendon
forces follow CMC's. Skips without ../shared; the CMC half skips without OpenSim."""
import importlib.util
import sys

import numpy as np
import pytest

from conftest import ROOT, SHARED

sys.path.insert(0, str(ROOT / "tests" / "opensim"))
import cmc_reference  # noqa: E402

MODEL = SHARED / "models" / "opensim" / "arm26.osim"
TOLERANCE = 0.005  # rad, after 0.2 s


@pytest.fixture(scope="module")
def example():
    if not MODEL.exists():
        pytest.skip(f"{MODEL} is absent (../shared is not in this checkout)")
    spec = importlib.util.spec_from_file_location("arm26_cmc_run", ROOT / "examples" / "arm26_cmc" / "run.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def results(example, tmp_path_factory):
    out = tmp_path_factory.mktemp("arm26_cmc")
    no_cmc = not cmc_reference.have_opensim()
    return example.main(["--output", str(out), "--shared", str(SHARED)] + (["--no-cmc"] if no_cmc else []))


def test_our_controller_tracks_the_motion(results):
    rows = results["rows"]
    late = rows["time"] >= 0.2
    for c in results["coordinates"]:
        error = np.max(np.abs(rows[f"error_ours_{c}"][late]))
        assert error <= TOLERANCE, (c, error)
    u = np.array([results["ours"][k] for k in results["ours"] if k.startswith("controller.u_")])
    assert u.shape[0] == 6 and np.all((u >= 0) & (u <= 1))


def test_cmc_tracks_as_well_and_the_forces_agree(results):
    if results["cmc"] is None:
        pytest.skip("OpenSim is not installed: no CMC reference")
    rows = results["rows"]
    late = rows["time"] >= 0.2
    for c in results["coordinates"]:
        assert np.max(np.abs(rows[f"error_cmc_{c}"][late])) <= TOLERANCE, c
    largest = max(np.max(rows[f"f_cmc_{m}"]) for m in results["muscles"])
    for m in results["muscles"]:
        rms = np.sqrt(np.mean((rows[f"f_ours_{m}"] - rows[f"f_cmc_{m}"]) ** 2))
        assert rms <= 0.1 * largest, (m, rms, largest)
