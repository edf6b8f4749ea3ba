"""ElbowPlant.fmu through fmpy: step excitations move the joint the right way, the communication
step does not change the result beyond the tolerance, states roll back bit-identically, parameters
are overridable by name and bad excitations are refused."""
import math

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.fmi1 import FMICallException

from conftest import fmu_path
from fmi_helpers import LoggedSlave


@pytest.fixture(scope="module")
def plant():
    return fmu_path("ElbowPlant")


def simulate(plant, stop=1.0, step=1e-3, **start):
    return simulate_fmu(str(plant), fmi_type="CoSimulation", stop_time=stop, output_interval=step,
                        start_values=start)


def test_flexor_flexes_and_extensor_extends(plant):
    start = math.pi / 2
    flex = simulate(plant, stop=0.3, u_f=0.3, alpha_start=start)
    ext = simulate(plant, stop=0.3, u_e=0.3, alpha_start=start)
    assert flex["alpha"][-1] > start + 0.5
    assert ext["alpha"][-1] < start - 0.5
    assert flex["F_f"][-1] > 100 and flex["M"][50] > 0
    assert ext["F_e"][-1] > 100 and ext["M"][50] < 0
    # The joint stays in its physical range against full excitation.
    full = simulate(plant, stop=1.0, u_f=1.0)
    assert 0 <= full["alpha"].min() and full["alpha"].max() < math.pi


def test_relaxed_arm_settles_where_gravity_meets_the_passive_forces(plant):
    r = simulate(plant, stop=8.0, step=1e-2, alpha_start=1.0)
    assert abs(r["omega"][-1]) < 1e-5
    assert 0 < r["alpha"][-1] < 1.0
    m, l_com, g = 2.0, 0.12, -9.81
    gravity = m * l_com * math.cos(r["alpha"][-1] - math.pi / 2) * g
    assert r["M_g"][-1] == pytest.approx(gravity, rel=1e-12)
    # Static balance: muscle torque + gravity torque (g < 0) + range-stop torque = 0.
    assert r["M"][-1] + r["M_g"][-1] + r["M_limit"][-1] == pytest.approx(0.0, abs=1e-4)


@pytest.mark.parametrize("integrator", [0, 1], ids=["bdf", "esdirk34"])
def test_communication_step_does_not_change_the_result(plant, integrator):
    fine = simulate(plant, stop=0.5, step=1e-3, u_f=0.4, rtol=1e-8, atol=1e-10,
                    integrator=integrator)
    coarse = simulate(plant, stop=0.5, step=1e-2, u_f=0.4, rtol=1e-8, atol=1e-10,
                      integrator=integrator)
    common = np.intersect1d(np.round(fine["time"], 9), np.round(coarse["time"], 9))
    f = np.interp(common, fine["time"], fine["alpha"])
    c = np.interp(common, coarse["time"], coarse["alpha"])
    assert np.max(np.abs(f - c)) < 1e-5


def test_parameters_are_overridable_by_name(plant):
    light = simulate(plant, stop=0.06, u_f=0.15, m=1.0)
    heavy = simulate(plant, stop=0.06, u_f=0.15, m=4.0)
    assert light["alpha"][-1] > heavy["alpha"][-1]


@pytest.mark.parametrize("integrator", [0, 1], ids=["bdf", "esdirk34"])
def test_rollback_and_serialized_state_are_bit_identical(plant, integrator):
    s = LoggedSlave(plant, "p")
    try:
        # ESDIRK34 restarts from (t, x, h) at every step; BDF's policy 1 restarts when an input
        # changes, as every step below does: the rolled-back runs then equal the uninterrupted
        # one bit for bit.
        s.slave.setInteger([s.vr["integrator"]], [integrator])
        s.slave.setInteger([s.vr["history_policy"]], [1])
        s.initialize(u_f=0.2)
        for k in range(30):
            s.slave.doStep(k * 1e-3, 1e-3)
        state = s.slave.getFMUstate()
        data = s.slave.serializeFMUstate(state)

        def run():
            out = []
            for k in range(30, 80):
                s.set(u_f=0.1 + 0.5 * (k % 7) / 7, u_e=0.05 * (k % 3))
                s.slave.doStep(k * 1e-3, 1e-3)
                out.append(s.get("alpha", "omega", "F_f", "l_T_e"))
            return out

        first = run()
        s.slave.setFMUstate(state)
        assert run() == first
        restored = s.slave.deSerializeFMUstate(data)
        s.slave.setFMUstate(restored)
        assert run() == first
        s.slave.freeFMUstate(state)
        s.slave.freeFMUstate(restored)
    finally:
        s.close()


def test_on_demand_outputs_follow_the_state_however_rarely_they_are_read(plant):
    """Forces, torques, velocities and moment arms are computed only when read: reading them
    every step, every seventh step, or after a saved state is restored gives the same values."""
    derived = ("F_f", "F_e", "M", "v_CE_f", "v_CE_e", "d_f", "d_e", "M_g", "M_limit")

    def run(read_every, roll_back_at=None):
        s = LoggedSlave(plant, "p")
        try:
            s.initialize(u_f=0.3, alpha_start=1.0)
            seen, saved = {}, None
            for k in range(40):
                s.set(u_f=0.1 + 0.4 * (k % 5) / 5, u_e=0.05 * (k % 3))
                s.slave.doStep(k * 1e-3, 1e-3)
                if k == roll_back_at:
                    saved = s.slave.getFMUstate()  # taken without reading the outputs first
                if k % read_every == 0:
                    seen[k] = s.get(*derived)
            if saved is not None:
                s.slave.setFMUstate(saved)
                seen["restored"] = s.get(*derived)
                s.slave.freeFMUstate(saved)
            return seen
        finally:
            s.close()

    every = run(1)
    rarely = run(7, roll_back_at=22)
    assert all(rarely[k] == every[k] for k in rarely if k != "restored")
    assert rarely["restored"] == every[22]
    # The torque balance of eq. (2) holds for what is read.
    for f_f, f_e, m, _, _, d_f, d_e, _, _ in every.values():
        assert m == pytest.approx(f_f * d_f - f_e * d_e, rel=1e-12, abs=1e-12)
    assert len({v[0] for v in every.values()}) > 30  # F_f moves from step to step


@pytest.mark.parametrize("value", [1.01, -0.5, math.nan])
def test_excitation_outside_its_range_is_refused(plant, value):
    s = LoggedSlave(plant, "bad")
    try:
        s.initialize(u_f=0.3)
        s.slave.doStep(0.0, 1e-3)
        with pytest.raises(FMICallException):
            s.set(u_f=value)
        assert "'u_f' = " in s.log_text()
        assert s.get("u_f") == 0.3
    finally:
        s.close()


def test_bad_parameters_are_reported_at_initialization(plant):
    # A value outside its declared range (a mass must be > 0): fmi2SetReal refuses it by name.
    s = LoggedSlave(plant, "badparam")
    try:
        s.slave.setupExperiment(startTime=0.0)
        with pytest.raises(FMICallException):
            s.set(m=-1.0)
        assert "'m' = -1 is outside its range (0, inf)" in s.log_text(), s.log_text()
    finally:
        s.close()
    # Values each in range that only the plant can judge together (the stops in the wrong
    # order): initialization fails, naming the parameter.
    s = LoggedSlave(plant, "badcombination")
    try:
        s.slave.setupExperiment(startTime=0.0)
        s.set(alpha_min=2.0, alpha_max=1.0)
        s.slave.enterInitializationMode()
        with pytest.raises(FMICallException):
            s.slave.exitInitializationMode()
        assert "initialization failed" in s.log_text() and "lower_angle" in s.log_text()
    finally:
        s.close()
