"""The OpenSim forward-dynamics references themselves (forward_reference.py), not the plant: arm26
under the smooth excitations at accuracy 1e-8 against 1e-10, inside its ranges and clear of
OpenSim's TRIlong path-length glitch, moving; the one-muscle isotonic block moving, the isometric
one held; the start values, locks and input samples. Skipped where OpenSim or ../shared is absent.
About 10 s here (the 1e-10 run, 4 s, is most of it).
"""
import functools
import pathlib
import sys

import numpy as np
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).parent))
opensim = pytest.importorskip("opensim",
                              reason="OpenSim is not installed (pip install opensim==4.6)")
if not hasattr(opensim, "Model"):  # this directory's name, not the OpenSim package
    pytest.skip("OpenSim is not installed (pip install opensim==4.6)", allow_module_level=True)

import forward_reference as fr  # noqa: E402

pytestmark = pytest.mark.skipif(not fr.ARM26.exists(),
                                reason=f"{fr.ARM26} is absent (../shared is not in this checkout)")

ARM26_MUSCLES = ["TRIlong", "TRIlat", "TRImed", "BIClong", "BICshort", "BRA"]


@functools.lru_cache(maxsize=None)
def arm26(accuracy):
    return fr.simulate(fr.ARM26, fr.excitation_functions(ARM26_MUSCLES), accuracy=accuracy)


@functools.lru_cache(maxsize=None)
def block(kind, tmp=None):
    folder = pathlib.Path(tmp)
    path = fr.single_muscle_model(folder / f"single_muscle_{kind}.osim", kind)
    return fr.simulate(path, fr.excitation_functions(["muscle"]), accuracy=1e-8)


@pytest.fixture(scope="module")
def models_dir(tmp_path_factory):
    return str(tmp_path_factory.mktemp("forward_reference"))


def test_excitations_are_the_opensim_functions_and_in_range():
    t = np.linspace(0.0, 1.0, 1001)
    for kind in ("smooth", "step", "constant"):
        for muscle, u in fr.excitation_functions(ARM26_MUSCLES + ["other"], kind).items():
            f = u.function()
            theirs = np.array([f.calcValue(opensim.Vector(1, float(x))) for x in t])
            assert np.max(np.abs(theirs - u(t))) < 1e-14, (kind, muscle)
            if kind == "smooth":
                assert 0.02 <= u(t).min() and u(t).max() <= 0.9, (muscle, u.formula)


def test_input_array_samples_the_excitations():
    excitations = fr.excitation_functions(ARM26_MUSCLES)
    start = fr.input_array(excitations)
    mid = fr.input_array(excitations, sample="midpoint")
    assert start.dtype.names == ("time",) + tuple(f"u_{m}" for m in ARM26_MUSCLES)
    assert len(start) == 1001 and start["time"][-1] == 1.0
    assert start["u_BIClong"][10] == excitations["BIClong"](0.01)
    assert mid["u_BIClong"][10] == excitations["BIClong"](0.0105)


def test_arm26_reports_on_the_grid_from_an_equilibrated_start():
    r = arm26(1e-8)
    assert np.array_equal(r["time"], np.arange(1001) * 1e-3)
    assert r["coordinates"] == ["r_shoulder_elev", "r_elbow_flex"] and r["locked"] == []
    excitations = fr.excitation_functions(ARM26_MUSCLES)
    for m in ARM26_MUSCLES:
        assert r["start_values"][f"a0_{m}"] == pytest.approx(float(excitations[m](0.0)), abs=1e-15)
        assert r[f"a_{m}"][0] == pytest.approx(r["initial"][f"a0_{m}"], abs=1e-12)
        assert r[f"l_m_{m}"][0] == pytest.approx(r["initial"][f"l_m0_{m}"], abs=1e-12)
        assert r[f"f_{m}"][0] == pytest.approx(r["initial"][f"f0_{m}"], rel=1e-9)
    assert set(r["start_values"]) == {f"q0_{c}" for c in r["coordinates"]} | {
        f"qd0_{c}" for c in r["coordinates"]} | {f"a0_{m}" for m in ARM26_MUSCLES}
    assert r["wall_seconds"] > 0 and r["total_seconds"] >= r["wall_seconds"]


def test_arm26_at_1e8_agrees_with_1e10():
    # Measured: 4.0e-8 rad (elbow), 1.1e-8 rad (shoulder); 1e-10 is 2.8e-9 rad from 1e-12.
    loose, tight = arm26(1e-8), arm26(1e-10)
    for c in loose["coordinates"]:
        difference = np.max(np.abs(loose[f"q_{c}"] - tight[f"q_{c}"]))
        print(f"{c}: 1e-8 vs 1e-10 max |dq| = {difference:.3g} rad")
        assert difference < 1e-4, (c, difference)


def test_arm26_moves_inside_its_ranges_and_clear_of_the_triceps_glitch():
    r = arm26(1e-8)
    model = opensim.Model(str(fr.ARM26))
    for c in r["coordinates"]:
        q = r[f"q_{c}"]
        coordinate = model.getCoordinateSet().get(c)
        assert coordinate.getRangeMin() <= q.min() and q.max() <= coordinate.getRangeMax(), c
    elbow, shoulder = r["q_r_elbow_flex"], r["q_r_shoulder_elev"]
    assert elbow.max() - elbow.min() > 0.3 + 0.5  # tens of degrees
    assert shoulder.max() - shoulder.min() > 0.1
    # OpenSim's TRIlong path is 8.56 mm longer for r_shoulder_elev in (-0.28966, -0.28826) at any
    # elbow angle (its TRIlongglen cylinder; also jumps at 0.726 and, with BIClong, 0.515-0.546):
    # a trajectory through it takes a spurious tendon-force impulse no smooth plant reproduces.
    assert -0.28 < shoulder.min() and shoulder.max() < 0.5
    for m in ARM26_MUSCLES:
        assert np.all(r[f"f_{m}"] > 0), m  # no tendon went slack


def test_isotonic_block_shortens_and_lengthens(models_dir):
    r = block("isotonic", models_dir)
    assert r["coordinates"] == ["block_y"]
    y = r["q_block_y"]
    assert y.max() > 0.02 and y.min() < -0.02  # lifted and lowered by centimetres
    assert -0.2 < y.min() and y.max() < 0.2
    # Starts in equilibrium: the tendon holds the block's weight at a0 = u(0) = 0.3.
    assert abs(y[:5]).max() < 1e-5
    lengths = r["l_m_muscle"]
    assert lengths.min() < 0.9 * lengths[0] and lengths.max() > 1.1 * lengths[0]


def test_isometric_block_is_held(models_dir):
    r = block("isometric", models_dir)
    assert r["coordinates"] == [] and r["locked"] == ["block_y"]
    assert "q_block_y" not in r and "q0_block_y" not in r["start_values"]
    f = r["f_muscle"]
    assert f.max() > 1.5 * f[0] and f.min() < 0.5 * f[0]  # the force follows the excitation
    # Only the tendon's stretch lets the fibre move: a few millimetres.
    assert np.ptp(r["l_m_muscle"]) < 0.005


def test_arm26_from_a_given_start_with_the_shoulder_locked():
    excitations = fr.excitation_functions(ARM26_MUSCLES)
    r = fr.simulate(fr.ARM26, excitations, t_end=0.2, accuracy=1e-6,
                    initial={"q0_r_shoulder_elev": 0.1, "q0_r_elbow_flex": 0.5,
                             "qd0_r_elbow_flex": 0.2, "a0_BRA": 0.3},
                    locked=("r_shoulder_elev",))
    assert r["coordinates"] == ["r_elbow_flex"] and r["locked"] == ["r_shoulder_elev"]
    assert "q_r_shoulder_elev" not in r and r["initial"]["q0_r_shoulder_elev"] == 0.1
    assert r["q_r_elbow_flex"][0] == 0.5 and r["qd_r_elbow_flex"][0] == pytest.approx(0.2)
    assert r["a_BRA"][0] == pytest.approx(0.3) and len(r["time"]) == 201
