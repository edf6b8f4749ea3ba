"""What `make fuzz` (tests/fuzz/fmi2_fuzz.c: random calls into every FMU's C ABI) found, as
regression tests through fmpy: a hang, a panic and a NaN output, each now an fmi2Error that
names its cause."""
import math
import os
import subprocess
import sys
import textwrap

import pytest
from fmpy.fmi1 import FMICallException

from conftest import fmu_path
from fmi_helpers import LoggedSlave

HERE = os.path.dirname(os.path.abspath(__file__))


def run_isolated(code, timeout=120):
    """Runs `code` in a fresh interpreter (tests/ on the path) and returns its stdout; a hang
    fails the test instead of stopping the run."""
    try:
        done = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=HERE,
                              capture_output=True, text=True, timeout=timeout,
                              env={**os.environ, "PYTHONPATH": HERE})
    except subprocess.TimeoutExpired:
        pytest.fail(f"no answer within {timeout} s (the hang make fuzz found is back)")
    assert done.returncode == 0, done.stderr
    return done.stdout


def test_servo_refuses_a_tendon_constant_its_eigenvalues_cannot_handle_instead_of_hanging():
    # fmi2ExitInitializationMode (and fmi2DoStep) never returned: nalgebra's
    # complex_eigenvalues iterates its Schur decomposition without a bound, and z_T_e = 2.2e-308
    # (its declared minimum) gives the linearised model non-finite entries. Initialization
    # falls back to zero excitations when the design fails; the step reports why.
    out = run_isolated(f"""
        from fmpy.fmi1 import FMICallException
        from fmi_helpers import LoggedSlave
        s = LoggedSlave({str(fmu_path("PolePlacementServo"))!r})
        s.initialize(z_T_e=2.2250738585072014e-308)
        try:
            s.slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)
            print("accepted")
        except FMICallException:
            print("refused:", s.log_text())
        s.close()
    """)
    assert out.startswith("refused:"), out
    assert "non-finite" in out or "did not converge" in out, out
    assert "panic" not in out, out


def test_output_tracking_refuses_a_step_too_small_for_its_gains_without_a_panic():
    # The sample-and-hold gains for h = 1e-200 (h^3 underflows) panicked at an expect().
    s = LoggedSlave(fmu_path("OutputTracking"))
    try:
        s.initialize()
        with pytest.raises(FMICallException):
            s.slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-200)
        text = s.log_text()
        assert "sampling interval" in text and "panic" not in text, text
    finally:
        s.close()


def test_output_tracking_reports_a_nan_command_by_name():
    # z_T_e at its declared minimum (with a measured extensor tendon shorter than its slack
    # length) made the jerk demand v NaN: it was returned as an output, and the FMU's own
    # serialized state could not be deserialized ("'v' = NaN is not a finite value").
    s = LoggedSlave(fmu_path("OutputTracking"))
    try:
        with pytest.raises(FMICallException):
            s.initialize(z_T_e=2.2250738585072014e-308, l_T_e=0.0977)
        assert "the model computed 'v' = NaN" in s.log_text(), s.log_text()
    finally:
        s.close()


@pytest.mark.parametrize("name", ["Motion", "ReferenceSignal", "Activation"])
def test_a_step_past_the_largest_double_is_refused(name):
    # Two steps of 1e308 took the FMU's time to inf (Motion then computed NaN outputs).
    s = LoggedSlave(fmu_path(name))
    try:
        s.initialize()
        s.slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e308)
        with pytest.raises(FMICallException):
            s.slave.doStep(currentCommunicationPoint=1e308, communicationStepSize=1e308)
        assert "not a finite time" in s.log_text()
        # The error phase keeps what the first step computed readable.
        reals = [v.valueReference for v in s.md.modelVariables if v.type == "Real"]
        assert all(math.isfinite(x) for x in s.slave.getReal(reals))
    finally:
        s.close()


def test_elbow_plant_refuses_a_step_out_of_its_domain_so_that_saved_states_restore():
    # Weak stops, a light forearm and a strong flexor carry α past π in one step: doStep
    # returned fmi2OK, and fmi2SetFMUstate then refused the state fmi2GetFMUstate had saved
    # ("invalid state x[2] (joint angle α) = 3.147").
    s = LoggedSlave(fmu_path("ElbowPlant"))
    try:
        s.initialize(K_limit=1e-6, D_limit=1e-6, alpha_start=3.0, F_max_f=1e6, Theta=1e-5,
                     m=1e-3)
        before = s.slave.getFMUstate()
        s.set(u_f=1.0)
        with pytest.raises(FMICallException):
            s.slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)
        assert "left the model's domain" in s.log_text() and "angle" in s.log_text()
        s.slave.setFMUstate(before)  # from the error phase, as FMI 2.0 allows
        assert s.get("alpha") == pytest.approx(3.0)
        s.set(u_f=0.0)
        s.slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)
        s.slave.freeFMUstate(before)
    finally:
        s.close()
