"""Bit-exact continuation for every FMU in target/fmu: after some steps with varying inputs the
state is saved (fmi2GetFMUstate, and fmi2SerializeFMUstate); N further steps with varying inputs
are recorded; the state is restored and the same N steps rerun, and the serialized bytes are
deserialized into a second instance and the N steps rerun there. Every output (Real, Integer,
Boolean) after every step must be bit-identical in all three runs.

Inputs vary within their declared ranges: each Real input moves about its start value by up to
5 % of max(|start|, 1) (at most a tenth of its range), clamped to [min, max]. An FMU without
inputs is still stepped, saved, restored and compared."""
import random
import struct

import pytest
from fmpy import read_model_description

from conftest import FMU_DIR, all_fmus
from fmi_helpers import LoggedSlave

FMUS = all_fmus()
WARM_UP_STEPS = 10
RECORDED_STEPS = 25


def test_there_are_fmus_to_check():
    assert FMUS, f"no FMU in {FMU_DIR}: run `make fmus`"


def _bound(text):
    return None if text is None else float(text)


class Plan:
    """The inputs of one FMU and a reproducible sequence of values for them."""

    def __init__(self, md, seed):
        self.inputs = [v for v in md.modelVariables if v.causality == "input" and v.type == "Real"]
        self.rng = random.Random(seed)

    def values(self, steps):
        sequence = []
        for _ in range(steps):
            row = []
            for v in self.inputs:
                start = float(v.start)
                lo, hi = _bound(v.min), _bound(v.max)
                amplitude = 0.05 * max(abs(start), 1.0)
                if lo is not None and hi is not None:
                    amplitude = min(amplitude, 0.1 * (hi - lo))
                x = start + amplitude * self.rng.uniform(-1.0, 1.0)
                if lo is not None:
                    x = max(x, lo)
                if hi is not None:
                    x = min(x, hi)
                row.append(x)
            sequence.append(row)
        return sequence


class Outputs:
    """Value references of every output, by type."""

    def __init__(self, md):
        outputs = [v for v in md.modelVariables if v.causality == "output"]
        self.reals = [v.valueReference for v in outputs if v.type == "Real"]
        self.integers = [v.valueReference for v in outputs if v.type in ("Integer", "Enumeration")]
        self.booleans = [v.valueReference for v in outputs if v.type == "Boolean"]
        self.names = {v.valueReference: v.name for v in outputs}

    def read(self, slave):
        """Every output: Reals as their 8 bytes, so that equality is bit equality."""
        reals = slave.getReal(self.reals) if self.reals else []
        return (
            [struct.pack("<d", x) for x in reals],
            list(slave.getInteger(self.integers)) if self.integers else [],
            list(slave.getBoolean(self.booleans)) if self.booleans else [],
        )


def _run(s, plan, outputs, values, t0, h):
    vrs = [v.valueReference for v in plan.inputs]
    recorded = []
    for k, row in enumerate(values):
        try:
            if vrs:
                s.slave.setReal(vrs, row)
            s.slave.doStep(t0 + k * h, h)
            recorded.append(outputs.read(s.slave))
        except Exception as e:  # fmpy raises on fmi2Error: report what the FMU logged
            pytest.fail(f"step {k} from t = {t0 + k * h}: {e}\n{s.log_text()}")
    return recorded


def _first_difference(reference, other, outputs):
    for k, (a, b) in enumerate(zip(reference, other)):
        for vrs, xs, ys in zip((outputs.reals, outputs.integers, outputs.booleans), a, b):
            for vr, x, y in zip(vrs, xs, ys):
                if x != y:
                    if isinstance(x, bytes):
                        x, y = struct.unpack("<d", x)[0], struct.unpack("<d", y)[0]
                        return f"step {k}: {outputs.names[vr]} = {x!r} vs {y!r} (difference {abs(x - y):.3e})"
                    return f"step {k}: {outputs.names[vr]} = {x!r} vs {y!r}"
    return None


@pytest.mark.parametrize("path", FMUS, ids=lambda p: p.stem)
def test_restored_and_deserialized_states_continue_bit_identically(path):
    md = read_model_description(str(path))
    h = float(md.defaultExperiment.stepSize) if md.defaultExperiment and md.defaultExperiment.stepSize else 1e-3
    plan = Plan(md, seed=sum(path.stem.encode()))
    outputs = Outputs(md)
    warm_up = plan.values(WARM_UP_STEPS)
    recorded_inputs = plan.values(RECORDED_STEPS)
    s = LoggedSlave(path, "first")
    try:
        s.initialize(start=0.0)
        _run(s, plan, outputs, warm_up, 0.0, h)
        t_saved = WARM_UP_STEPS * h
        state = s.slave.getFMUstate()
        data = s.slave.serializeFMUstate(state)
        first = _run(s, plan, outputs, recorded_inputs, t_saved, h)
        assert len(first) == RECORDED_STEPS
        s.slave.setFMUstate(state)
        again = _run(s, plan, outputs, recorded_inputs, t_saved, h)
        s.slave.freeFMUstate(state)
        difference = _first_difference(first, again, outputs)
        assert difference is None, f"after fmi2SetFMUstate: {difference}\n{s.log_text()}"

        other = LoggedSlave(path, "second", unzipdir=s.unzipdir)
        try:
            restored = other.slave.deSerializeFMUstate(data)
            other.slave.setFMUstate(restored)
            elsewhere = _run(other, plan, outputs, recorded_inputs, t_saved, h)
            other.slave.freeFMUstate(restored)
        finally:
            other.close()
        difference = _first_difference(first, elsewhere, outputs)
        assert difference is None, f"after deserializing into a second instance: {difference}"
    finally:
        s.close()
