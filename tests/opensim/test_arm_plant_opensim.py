"""ArmPlant FMUs exported with `cosim export plant` against OpenSim 4.6's forward dynamics
(forward_reference.py, Manager at integrator accuracy 1e-8): arm26 under smooth time-varying
excitations for 1 s (the issue asks for angles within 0.01 rad and tendon forces within 1 % of
F0; the plant is within 3e-6 rad and 5e-6 F0, so the test holds it to 1e-4 rad and 1e-3 F0), and
one Thelen
muscle on a block, isometric (the block's coordinate locked) and isotonic (the block hanging on
the muscle). The FMUs are driven by fmpy at 1 ms with the excitations sampled at each step's
midpoint (the hold that matches OpenSim's continuous u(t) to second order in the step) and start
from OpenSim's initial state. Skipped where OpenSim or ../shared is absent.
"""
import functools
import pathlib
import subprocess
import sys

import numpy as np
import pytest
from fmpy import simulate_fmu

sys.path.insert(0, str(pathlib.Path(__file__).parent))
opensim = pytest.importorskip("opensim",
                              reason="OpenSim is not installed (pip install opensim==4.6)")
if not hasattr(opensim, "Model"):  # this directory's name, not the OpenSim package
    pytest.skip("OpenSim is not installed (pip install opensim==4.6)", allow_module_level=True)

import forward_reference as fr  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[2]
COSIM = ROOT / "target" / "release" / "cosim"

pytestmark = pytest.mark.skipif(not fr.ARM26.exists(),
                                reason=f"{fr.ARM26} is absent (../shared is not in this checkout)")


def export_plant(model, out_dir, *options):
    out = pathlib.Path(out_dir) / f"{pathlib.Path(model).stem.replace('-', '_')}_Plant.fmu"
    command = [str(COSIM), "export", "plant", "--model", str(model), "--output", str(out),
               *options]
    subprocess.run(command, check=True, capture_output=True)
    return out


def run_plant(fmu, reference, excitations, t_end=1.0):
    inputs = fr.input_array(excitations, t_end=t_end, sample="midpoint")
    outputs = ([f"q_{c}" for c in reference["coordinates"] if c not in reference["locked"]]
               + [f"{k}_{m}" for m in reference["muscles"] for k in ("a", "f", "l_m")])
    return simulate_fmu(str(fmu), fmi_type="CoSimulation", stop_time=t_end, output_interval=1e-3,
                        input=inputs, start_values=reference["start_values"], output=outputs,
                        relative_tolerance=1e-7)


def max_isometric_force(model, muscle):
    # The Model must outlive its muscle set: OpenSim's bindings free it under a live reference.
    osim_model = opensim.Model(str(model))
    return osim_model.getMuscles().get(muscle).getMaxIsometricForce()


@functools.lru_cache(maxsize=None)
def arm26_reference():
    osim_model = opensim.Model(str(fr.ARM26))
    muscles = [m.getName() for m in osim_model.getMuscles()]
    excitations = fr.excitation_functions(muscles)
    return fr.simulate(fr.ARM26, excitations, accuracy=1e-8), excitations


def assert_tendon_forces_follow(model, result, reference, tolerance):
    """Every muscle's tendon force within `tolerance` x F0 of OpenSim's, all along the run."""
    for m in reference["muscles"]:
        f0 = max_isometric_force(model, m)
        error = np.max(np.abs(result[f"f_{m}"] - reference[f"f_{m}"])) / f0
        assert error < tolerance, f"{m}: tendon force {error:.2%} of F0 off OpenSim"


def coordinate_error(result, reference, c):
    return np.max(np.abs(result[f"q_{c}"] - reference[f"q_{c}"]))


def test_arm26_follows_opensim_forward_dynamics(tmp_path):
    reference, excitations = arm26_reference()
    result = run_plant(export_plant(fr.ARM26, tmp_path), reference, excitations)
    assert np.allclose(result["time"], reference["time"])
    for c in reference["coordinates"]:
        error = coordinate_error(result, reference, c)
        assert error < 1e-4, f"{c}: {error} rad off OpenSim"
    assert_tendon_forces_follow(fr.ARM26, result, reference, 1e-3)
    for m in reference["muscles"]:
        assert np.max(np.abs(result[f"a_{m}"] - reference[f"a_{m}"])) < 1e-3, m


@pytest.mark.parametrize("kind", ["isometric", "isotonic"])
def test_one_thelen_muscle_follows_opensim(tmp_path, kind):
    model = fr.single_muscle_model(tmp_path / f"single_{kind}.osim", kind)
    excitations = fr.excitation_functions(["muscle"])
    reference = fr.simulate(model, excitations, accuracy=1e-8)
    result = run_plant(export_plant(model, tmp_path), reference, excitations)
    f0 = max_isometric_force(model, "muscle")
    force_error = np.max(np.abs(result["f_muscle"] - reference["f_muscle"])) / f0
    assert force_error < 1e-3, f"{kind}: tendon force {force_error:.2%} of F0 off OpenSim"
    fiber_error = np.max(np.abs(result["l_m_muscle"] - reference["l_m_muscle"]))
    assert fiber_error < 1e-5, f"{kind}: fibre length {fiber_error} m off OpenSim"
    if kind == "isotonic":
        moved = np.ptp(reference["q_block_y"])
        assert moved > 0.05
        error = np.max(np.abs(result["q_block_y"] - reference["q_block_y"]))
        assert error < 1e-5, f"block {error} m off OpenSim"


def test_tug_of_war_millard_follows_opensim(tmp_path):
    model = fr.ARM26.parent / "Tug_of_War_Millard.osim"
    excitations = fr.excitation_functions(["RightMuscle", "LeftMuscle"])
    reference = fr.simulate(model, excitations, accuracy=1e-8)
    result = run_plant(export_plant(model, tmp_path), reference, excitations)
    for c in reference["coordinates"]:
        if c in reference["locked"]:
            continue
        moved = np.ptp(reference[f"q_{c}"])
        error = coordinate_error(result, reference, c)
        assert moved > 1e-3 and error < 1e-4, f"{c}: {error} m off OpenSim (moved {moved} m)"
    assert_tendon_forces_follow(model, result, reference, 1e-3)


def test_arm26_with_the_path_surrogate_follows_opensim(tmp_path):
    """`cosim export plant --path-surrogate`: the paths interpolated from a fit at export (6.8e-6
    rad and 3e-5 F0 off OpenSim here, the exact paths 2.3e-6 rad and 5e-6 F0)."""
    reference, excitations = arm26_reference()
    result = run_plant(export_plant(fr.ARM26, tmp_path, "--path-surrogate"), reference,
                       excitations)
    for c in reference["coordinates"]:
        error = coordinate_error(result, reference, c)
        assert error < 5e-5, f"{c}: {error} rad off OpenSim"
    assert_tendon_forces_follow(fr.ARM26, result, reference, 3e-4)
