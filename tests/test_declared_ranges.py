"""Declared physical ranges: for every FMU in target/fmu, every Real input and settable parameter
with a declared min or max refuses, through fmi2SetReal, a value just outside it (fmi2Error,
with the variable named in the log) and accepts its start value; and the variables of issue 15
declare the ranges they need (activations and excitations in [0, 1], tendon lengths > 0)."""
import math

import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException

from conftest import all_fmus, fmu_path
from fmi_helpers import LoggedSlave

FMUS = all_fmus()


def _outside(bound, side):
    """A value just beyond `bound` (below a min, above a max)."""
    step = max(abs(bound) * 1e-6, 1e-9)
    return bound - step if side == "min" else bound + step


@pytest.mark.parametrize("path", FMUS, ids=lambda p: p.stem)
def test_values_outside_declared_ranges_are_refused_by_name(path):
    md = read_model_description(str(path))
    settable = [v for v in md.modelVariables if v.type == "Real"
                and (v.causality == "input" or (v.causality == "parameter" and v.variability != "constant"))]
    checked = 0
    s = LoggedSlave(path, "ranges")
    try:
        s.slave.setupExperiment(startTime=0.0)
        for v in settable:
            for side in ("min", "max"):
                bound = getattr(v, side)
                if bound is None:
                    continue
                value = _outside(float(bound), side)
                s.messages.clear()
                with pytest.raises(FMICallException):
                    s.slave.setReal([v.valueReference], [value])
                assert f"'{v.name}' = " in s.log_text() and "outside its range" in s.log_text(), s.log_text()
                s.slave.reset()  # leaves the error phase; the start values are back
                checked += 1
            s.slave.setReal([v.valueReference], [float(v.start)])
    finally:
        s.close()
    assert checked > 0 or not any(v.min is not None or v.max is not None for v in settable)


@pytest.mark.parametrize("identifier", ["OutputTracking", "PolePlacementServo"])
def test_controllers_refuse_inadmissible_measurements_at_once(identifier):
    # Issue 15: q_e = -0.002 used to be accepted and fail the next doStep.
    md = read_model_description(str(fmu_path(identifier)))
    by_name = {v.name: v for v in md.modelVariables}
    for name in ("q_f", "q_e"):
        assert (float(by_name[name].min), float(by_name[name].max)) == (0.0, 1.0)
    for name in ("l_T_f", "l_T_e"):
        assert 0.0 < float(by_name[name].min) < 1e-300
    assert float(by_name["alpha"].max) < math.pi
    for name, value in (("q_e", -0.002), ("l_T_f", 0.0), ("alpha", math.pi)):
        s = LoggedSlave(fmu_path(identifier), "bad")
        try:
            s.slave.setupExperiment(startTime=0.0)
            with pytest.raises(FMICallException):
                s.set(**{name: value})
            assert f"'{name}' = " in s.log_text(), s.log_text()
        finally:
            s.close()


def test_excitations_of_the_plant_are_bounded():
    md = read_model_description(str(fmu_path("ElbowPlant")))
    by_name = {v.name: v for v in md.modelVariables}
    for name in ("u_f", "u_e"):
        assert (float(by_name[name].min), float(by_name[name].max)) == (0.0, 1.0)
