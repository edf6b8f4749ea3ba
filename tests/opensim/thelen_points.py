"""OpenSim 4.6's Thelen2003Muscle at a grid of states of arm26, for plant/tests/thelen_opensim.rs.

    python tests/opensim/thelen_points.py ARM26.osim [OUT.json]

Writes JSON (to OUT.json, or stdout) with three lists:

- "dynamics": for each of arm26's 6 muscles, posture (q, with nonzero speeds in some postures, to
  show that the fibre velocity does not depend on the path's lengthening speed), activation
  (0.003..1.15: below a_min and above 1 too) and fibre length (around the equilibrium, shorter and
  longer, and below the minimum fibre length of the pennate muscles), OpenSim's fibre velocity,
  tendon, active and passive fibre forces, pennation angle, tendon length, l_mt and v_mt after
  realizing to Dynamics.
- "activation": for excitations 0..1.3 and activations 0.003..1.2, the activation's derivative
  (excitations set through Model.setControls, derivatives realized to Acceleration).
- "equilibrium": the fibre lengths Model.equilibrateMuscles leaves at given activations and
  postures (speeds 0), with l_mt.
- "clamp": the "dynamics" quantities at and below the minimum fibre length (0 for the non-pennate
  muscles) in copies of arm26 whose tendon slack lengths (given per point) are set so that the
  tendon is slack or barely stretched there, where OpenSim clamps the fibre (velocity 0, no active
  force) unless the tendon pulls hard enough to lengthen it.

Needs `opensim` (pip install opensim==4.6).
"""
import json
import math
import sys

import opensim as osim

from muscle_points import velocity_forces_and_geometry

POSTURES = [
    # (shoulder, elbow) angles [rad], and their speeds [rad/s]
    ((0.0, 0.0), (0.0, 0.0)),
    ((0.6, 1.2), (0.8, -1.5)),
    ((-0.4, 2.1), (0.0, 0.0)),
    ((1.5, 0.4), (-0.5, 2.0)),
]
ACTIVATIONS = [0.003, 0.01, 0.03, 0.1, 0.3, 0.6, 1.0, 1.15]
LENGTH_FACTORS = [0.5, 0.75, 0.9, 0.97, 1.0, 1.02, 1.05, 1.1, 1.2, 1.4]
EXCITATIONS = [0.0, 0.005, 0.01, 0.2, 0.5, 0.8, 1.0, 1.3]
RATE_ACTIVATIONS = [0.003, 0.01, 0.05, 0.3, 0.7, 1.0, 1.2]
CLAMP_STRAINS = [-0.01, 0.0, 0.0005, 0.002, 0.005, 0.01, 0.02]
CLAMP_ACTIVATIONS = [0.01, 0.2, 1.0]


def observe(state, i, m, a):
    """The muscle's quantities at a state realized to Dynamics."""
    return {
        "muscle": i,
        "activation": a,
        "fiber_length": m.getStateVariableValue(state, "fiber_length"),
        "muscle_tendon_length": m.getLength(state),
        "lengthening_speed": m.getLengtheningSpeed(state),
        **velocity_forces_and_geometry(state, m),
    }


def clamp_points(path):
    """States at the minimum fibre length with the tendon slack or barely taut (see above)."""
    points = []
    for strain in CLAMP_STRAINS:
        model = osim.Model(path)
        state = model.initSystem()
        muscles = [
            osim.Thelen2003Muscle.safeDownCast(model.getMuscles().get(i))
            for i in range(model.getMuscles().getSize())
        ]
        minimum = [m.getMinimumFiberLength() for m in muscles]
        cos_max = [math.cos(m.getMaximumPennationAngle()) for m in muscles]
        model.realizePosition(state)
        along = [
            m.getLength(state) - (l * c if l > 0.0 else 0.0)
            for m, l, c in zip(muscles, minimum, cos_max)
        ]
        for m, tendon in zip(muscles, along):
            m.setTendonSlackLength(tendon / (1.0 + strain))
        state = model.initSystem()
        slack = [m.getTendonSlackLength() for m in muscles]
        for a in CLAMP_ACTIVATIONS:
            for k in range(4):
                for i, m in enumerate(muscles):
                    lmin = minimum[i]
                    lm = [0.9 * lmin if lmin > 0.0 else -1e-3, lmin, lmin + 1e-6,
                          lmin * 1.05 + 1e-4][k]
                    m.setActivation(state, a)
                    m.setFiberLength(state, lm)
                model.realizeDynamics(state)
                for i, m in enumerate(muscles):
                    point = observe(state, i, m, a)
                    point["tendon_slack_length"] = slack[i]
                    points.append(point)
    return points


def main():
    osim.Logger.setLevelString("error")
    model = osim.Model(sys.argv[1])
    state = model.initSystem()
    coordinates = [model.getCoordinateSet().get(i) for i in range(2)]
    muscles = [
        osim.Thelen2003Muscle.safeDownCast(model.getMuscles().get(i))
        for i in range(model.getMuscles().getSize())
    ]
    minimum = [m.getMinimumFiberLength() for m in muscles]

    def set_posture(q, u):
        for c, value, speed in zip(coordinates, q, u):
            c.setValue(state, value, False)
            c.setSpeedValue(state, speed)

    dynamics, equilibrium = [], []
    for q, u in POSTURES:
        for a in ACTIVATIONS:
            set_posture(q, (0.0, 0.0))
            for m in muscles:
                m.setActivation(state, a)
            model.equilibrateMuscles(state)
            model.realizeVelocity(state)
            eq = [m.getFiberLength(state) for m in muscles]
            for i, m in enumerate(muscles):
                equilibrium.append(
                    {
                        "muscle": i,
                        "q": list(q),
                        "activation": a,
                        "muscle_tendon_length": m.getLength(state),
                        "fiber_length": m.getStateVariableValue(state, "fiber_length"),
                    }
                )
            set_posture(q, u)
            lengths = [[f * l for f in LENGTH_FACTORS] for l in eq]
            for i in range(len(muscles)):
                if minimum[i] > 0.0:
                    lengths[i] += [0.9 * minimum[i], minimum[i]]
            for k in range(max(len(l) for l in lengths)):
                for i, m in enumerate(muscles):
                    m.setFiberLength(state, lengths[i][min(k, len(lengths[i]) - 1)])
                model.realizeDynamics(state)
                for i, m in enumerate(muscles):
                    if k >= len(lengths[i]):
                        continue
                    point = observe(state, i, m, a)
                    point["q"], point["u"] = list(q), list(u)
                    dynamics.append(point)

    activation = []
    set_posture(POSTURES[0][0], (0.0, 0.0))
    controls = osim.Vector(model.getNumControls(), 0.0)
    for e in EXCITATIONS:
        for a in RATE_ACTIVATIONS:
            for m in muscles:
                m.setActivation(state, a)
            model.realizeVelocity(state)
            for i in range(model.getNumControls()):
                controls.set(i, e)
            model.setControls(state, controls)
            model.realizeAcceleration(state)
            for i, m in enumerate(muscles):
                assert m.getExcitation(state) == e
                activation.append(
                    {
                        "muscle": i,
                        "excitation": e,
                        "activation": a,
                        "rate": m.getStateVariableDerivativeValue(state, "activation"),
                    }
                )

    out = {
        "opensim": osim.GetVersion(),
        "muscles": [m.getName() for m in muscles],
        "minimum_fiber_length": minimum,
        "dynamics": dynamics,
        "activation": activation,
        "equilibrium": equilibrium,
        "clamp": clamp_points(sys.argv[1]),
    }
    text = json.dumps(out)
    if len(sys.argv) > 2:
        with open(sys.argv[2], "w") as f:
            f.write(text)
    else:
        print(text)


if __name__ == "__main__":
    main()
