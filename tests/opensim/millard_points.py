"""OpenSim 4.6's Millard2012EquilibriumMuscle at a grid of states, for plant/tests/millard_opensim.rs.

    python tests/opensim/millard_points.py MODEL.osim OUT.json COORDINATE=v1,v2,... [MUSCLE ...]
        [--undamped]

Loads MODEL.osim, and for every posture (the named coordinate set to each value with
Coordinate.setValue(..., enforceContraints=False): only the muscles' l_mt is used, which OpenSim
reports for whatever pose it holds) and the listed muscles (all Millard2012EquilibriumMuscles by
default) writes JSON with:

- "dynamics": activation (0..1.2, also outside [a_min, 1]) and fibre-length states (around the
  equilibrium, shorter and longer, at and below the minimum fibre length), set with
  setStateVariableValue so that OpenSim's clamps are its own, and OpenSim's fibre velocity, tendon,
  active and passive (elastic plus damping) fibre forces, pennation angle, tendon length and l_mt
  after realizing to Dynamics;
- "activation": excitations 0..1.3 and activations, with getActivationDerivative;
- "equilibrium": the fibre length Model.equilibrateMuscles leaves at an activation and posture
  (where it throws, counted in "equilibrium_failures", the grid is sampled around l_opt);
- "clamp": the "dynamics" quantities at and below the minimum fibre length in copies of the model
  whose tendon slack lengths (given per point) make the tendon slack or barely stretched there;
- "minimum_fiber_length", "fiber_damping" and the muscles' names.

With --undamped every Millard muscle's fiber_damping is set to 0 (the classic, undamped model:
the fibre velocity through the inverse force-velocity curve), its minimum_activation and
min_control to at least 0.01, as that model requires.

With --rigid the listed muscles (required) are given rigid tendons
(ignore_tendon_compliance = true, as the file may already have) and the JSON has instead, in
"rigid", at every posture, activation and coordinate speeds chosen per muscle so that the
normalised fibre velocity takes the values of NORM_SPEEDS (the speeds set with setSpeedValue),
OpenSim's fibre length, l_mt, lengthening speed, fibre velocity, forces, pennation angle and
tendon length after realizing to Dynamics; "rigid_clamp" the same in copies whose tendon slack
lengths put the fibre at and around its minimum length (given per point). A locked coordinate is
unlocked in the state first (only l_mt and its speed are used).

Needs `opensim` (pip install opensim==4.6).
"""
import json
import math
import sys

import opensim as osim

from muscle_points import velocity_forces_and_geometry

ACTIVATIONS = [0.0, 0.005, 0.01, 0.05, 0.2, 0.5, 0.8, 1.0, 1.2]
LENGTH_FACTORS = [0.55, 0.75, 0.9, 0.97, 1.0, 1.03, 1.1, 1.25, 1.5]
EXCITATIONS = [0.0, 0.005, 0.01, 0.2, 0.5, 1.0, 1.3]
RATE_ACTIVATIONS = [0.0, 0.005, 0.01, 0.05, 0.3, 0.7, 1.0, 1.2]
CLAMP_STRAINS = [-0.01, 0.0, 0.0005, 0.002, 0.01]
CLAMP_ACTIVATIONS = [0.01, 0.5, 1.0]


NORM_SPEEDS = [-1.3, -0.8, -0.3, -0.05, 0.0, 0.05, 0.3, 0.8, 1.3]
RIGID_ACTIVATIONS = [0.0, 0.01, 0.3, 1.0, 1.2]
# l_mt - l_s in units of the minimum fibre length along the tendon.
RIGID_CLAMP_ALONG = [0.9, 0.9999, 1.0001, 1.05]


def load(path, names, undamped, rigid=False):
    model = osim.Model(path)
    if rigid:
        for i in range(model.getMuscles().getSize()):
            m = osim.Millard2012EquilibriumMuscle.safeDownCast(model.getMuscles().get(i))
            if m is not None and m.getName() in names:
                m.set_ignore_tendon_compliance(True)
    if undamped:
        for i in range(model.getMuscles().getSize()):
            m = osim.Millard2012EquilibriumMuscle.safeDownCast(model.getMuscles().get(i))
            if m is not None and (not names or m.getName() in names):
                m.set_fiber_damping(0.0)
                m.set_minimum_activation(max(0.01, m.get_minimum_activation()))
                m.setMinControl(max(0.01, m.getMinControl()))
    state = model.initSystem()
    all_muscles = model.getMuscles()
    muscles = []
    for i in range(all_muscles.getSize()):
        m = osim.Millard2012EquilibriumMuscle.safeDownCast(all_muscles.get(i))
        if m is None or m.get_ignore_tendon_compliance() != rigid:
            continue
        if names and m.getName() not in names:
            continue
        muscles.append(m)
    return model, state, muscles


def invalidate(state):
    """setStateVariableValue leaves the muscles' length, velocity and dynamics caches standing
    (they depend on Position and Velocity); invalidate them so that the new states are used."""
    state.invalidateAll(osim.Stage(osim.Stage.Position))


def realized(model, state):
    """Invalidates the caches after new states and realizes Dynamics; False where OpenSim throws
    (the sample is then counted as a failure and skipped)."""
    invalidate(state)
    try:
        model.realizeDynamics(state)
    except Exception:
        return False
    return True


def observe(state, m, a):
    return {
        "muscle": m.getName(),
        "activation": a,
        "fiber_length": m.getStateVariableValue(state, "fiber_length"),
        "muscle_tendon_length": m.getLength(state),
        **velocity_forces_and_geometry(state, m),
    }


def observe_rigid(state, m, a):
    return {
        "muscle": m.getName(),
        "activation": a,
        "fiber_length": m.getFiberLength(state),
        "muscle_tendon_length": m.getLength(state),
        "lengthening_speed": m.getLengtheningSpeed(state),
        **velocity_forces_and_geometry(state, m),
    }


def write_points(out_path, muscles, minimum, **samples):
    """The JSON: the OpenSim version, the muscles' names, minimum fibre lengths and damping, then
    the samples in the order given."""
    out = {
        "opensim": osim.GetVersion(),
        "muscles": [m.getName() for m in muscles],
        "minimum_fiber_length": minimum,
        "fiber_damping": [m.getFiberDamping() for m in muscles],
        **samples,
    }
    with open(out_path, "w") as f:
        json.dump(out, f)


def free(model, state, coordinate_name):
    coordinate = model.getCoordinateSet().get(coordinate_name)
    if coordinate.getLocked(state):
        coordinate.setLocked(state, False)
    return coordinate


def sample_rigid(model, state, muscles, coordinate, q, slack=None):
    """Every muscle at posture q, RIGID_ACTIVATIONS and the speeds giving NORM_SPEEDS."""
    points, failures = [], 0
    coordinate.setValue(state, q, False)
    coordinate.setSpeedValue(state, 1.0)
    model.realizeVelocity(state)
    per_unit = [m.getLengtheningSpeed(state) for m in muscles]
    for m, r in zip(muscles, per_unit):
        scale = m.getOptimalFiberLength() * m.getMaxContractionVelocity()
        for target in NORM_SPEEDS:
            speed = target * scale / r if abs(r) > 1e-9 else target
            for a in RIGID_ACTIVATIONS:
                for other in muscles:
                    other.setStateVariableValue(state, "activation", a)
                coordinate.setSpeedValue(state, speed)
                if not realized(model, state):
                    failures += 1
                    continue
                point = observe_rigid(state, m, a)
                point["q"] = q
                if slack is not None:
                    point["tendon_slack_length"] = slack[m.getName()]
                points.append(point)
    return points, failures


def main_rigid(path, out_path, coordinate_name, values, names, undamped):
    model, state, muscles = load(path, names, undamped, rigid=True)
    assert sorted(m.getName() for m in muscles) == sorted(names), "not Millard muscles"
    coordinate = free(model, state, coordinate_name)
    rigid, failures = [], 0
    for q in values:
        points, failed = sample_rigid(model, state, muscles, coordinate, q)
        rigid += points
        failures += failed
    minimum = [m.getMinimumFiberLength() for m in muscles]

    clamp = []
    coordinate.setValue(state, values[0], False)
    model.realizeVelocity(state)
    lengths = [m.getLength(state) for m in muscles]
    for factor in RIGID_CLAMP_ALONG:
        model, state, muscles = load(path, names, undamped, rigid=True)
        slack = {}
        for m, lmt, lmin in zip(muscles, lengths, minimum):
            phi = m.getPennationModel().calcPennationAngle(lmin)
            m.setTendonSlackLength(lmt - factor * lmin * math.cos(phi))
            slack[m.getName()] = m.getTendonSlackLength()
        state = model.initSystem()
        coordinate = free(model, state, coordinate_name)
        points, failed = sample_rigid(model, state, muscles, coordinate, values[0], slack)
        clamp += points
        failures += failed

    write_points(
        out_path, muscles, minimum, rigid=rigid, rigid_clamp=clamp, failures=failures
    )


def main():
    osim.Logger.setLevelString("error")
    path, out_path, posture = sys.argv[1], sys.argv[2], sys.argv[3]
    names = [a for a in sys.argv[4:] if a not in ("--undamped", "--rigid")]
    undamped = "--undamped" in sys.argv[4:]
    coordinate_name, values = posture.split("=")
    values = [float(v) for v in values.split(",")]
    if "--rigid" in sys.argv[4:]:
        main_rigid(path, out_path, coordinate_name, values, names, undamped)
        return
    model, state, muscles = load(path, names, undamped)
    coordinate = model.getCoordinateSet().get(coordinate_name)
    minimum = [m.getMinimumFiberLength() for m in muscles]

    dynamics, equilibrium, failures, equilibrium_failures = [], [], 0, 0
    for q in values:
        coordinate.setValue(state, q, False)
        for a in ACTIVATIONS:
            for m in muscles:
                m.setStateVariableValue(state, "activation", a)
            invalidate(state)
            try:
                model.equilibrateMuscles(state)
                equilibrated = True
            except Exception:
                # OpenSim cannot equilibrate some muscle here: sample around l_opt instead.
                equilibrium_failures += 1
                equilibrated = False
                for m in muscles:
                    m.setStateVariableValue(state, "fiber_length", m.getOptimalFiberLength())
                invalidate(state)
            model.realizeVelocity(state)
            eq = [m.getStateVariableValue(state, "fiber_length") for m in muscles]
            for m, lm in zip(muscles, eq if equilibrated else []):
                equilibrium.append(
                    {
                        "muscle": m.getName(),
                        "q": q,
                        "activation": a,
                        "muscle_tendon_length": m.getLength(state),
                        "fiber_length": lm,
                    }
                )
            lengths = [[f * l for f in LENGTH_FACTORS] + [0.9 * lmin, lmin]
                       for l, lmin in zip(eq, minimum)]
            for k in range(len(lengths[0])):
                for i, m in enumerate(muscles):
                    m.setStateVariableValue(state, "fiber_length", lengths[i][k])
                if not realized(model, state):
                    failures += 1
                    continue
                for m in muscles:
                    point = observe(state, m, a)
                    point["q"] = q
                    dynamics.append(point)

    activation = []
    coordinate.setValue(state, values[0], False)
    controls = osim.Vector(model.getNumControls(), 0.0)
    for e in EXCITATIONS:
        for i in range(model.getNumControls()):
            controls.set(i, e)
        for a in RATE_ACTIVATIONS:
            for m in muscles:
                m.setStateVariableValue(state, "activation", a)
            invalidate(state)
            model.realizeVelocity(state)
            model.setControls(state, controls)
            for m in muscles:
                assert m.getExcitation(state) == e
                activation.append(
                    {
                        "muscle": m.getName(),
                        "excitation": e,
                        "activation": a,
                        "rate": m.getActivationDerivative(state),
                    }
                )

    clamp = []
    for strain in CLAMP_STRAINS:
        model, state, muscles = load(path, names, undamped)
        coordinate = model.getCoordinateSet().get(coordinate_name)
        coordinate.setValue(state, values[0], False)
        model.realizeVelocity(state)
        along = []
        for m, lmin in zip(muscles, minimum):
            phi = m.getPennationModel().calcPennationAngle(lmin)
            along.append(m.getLength(state) - lmin * math.cos(phi))
        for m, tendon in zip(muscles, along):
            m.setTendonSlackLength(tendon / (1.0 + strain))
        state = model.initSystem()
        coordinate.setValue(state, values[0], False)
        slack = [m.getTendonSlackLength() for m in muscles]
        for a in CLAMP_ACTIVATIONS:
            for k in range(4):
                for m, lmin in zip(muscles, minimum):
                    lm = [0.9 * lmin, lmin, lmin + 1e-6, lmin * 1.05 + 1e-4][k]
                    m.setStateVariableValue(state, "activation", a)
                    m.setStateVariableValue(state, "fiber_length", lm)
                if not realized(model, state):
                    failures += 1
                    continue
                for m, s in zip(muscles, slack):
                    point = observe(state, m, a)
                    point["tendon_slack_length"] = s
                    clamp.append(point)

    write_points(
        out_path,
        muscles,
        minimum,
        dynamics=dynamics,
        activation=activation,
        equilibrium=equilibrium,
        clamp=clamp,
        failures=failures,
        equilibrium_failures=equilibrium_failures,
    )


if __name__ == "__main__":
    main()
