"""Passive forward dynamics of an OpenSim model with OpenSim 4.6: every force removed (the
ForceSet emptied, so no muscle, limit or spring acts), some coordinates locked, integrated from
a given posture and velocity under gravity alone. The reference for `plant::multibody`'s forward
dynamics (plant/tests/multibody.rs runs this with /work/main/.venv/bin/python).

    passive_motion.py MODEL.osim --lock r_x,r_y --q elbow_flexion=1.0,pro_sup=0.3 \
        --qd elbow_flexion=-2.0 --times 0.1,0.2,...,1.0 [--accuracy 1e-10]

The free coordinates named in --q and --qd are set (the others stay at their defaults, speed 0);
the coupled (dependent) coordinates are set from their CoordinateCouplerConstraints, value and
speed (q_dep = s g(q), q_dep' = s g'(q) q'), so the state starts on the constraint manifold and
the integrator's projection does not change the given velocities. Prints JSON:
{"times": [...], "q": {name: [...]}, "u": {name: [...]}, "seconds": wall time of integrate,
"welded": [joints]} (see weld_locked_joints).
"""

import argparse
import json
import sys
import time

import opensim as osim


def pairs(text):
    """`a=1,b=2` as {"a": 1.0, "b": 2.0}."""
    out = {}
    for item in filter(None, (text or "").split(",")):
        name, value = item.split("=")
        out[name.strip()] = float(value)
    return out


def set_dependent_coordinates(model, state):
    """Each enforced coupler's dependent coordinate (value and speed) from its independent one,
    repeated until chains of couplers have settled."""
    coordinates = model.getCoordinateSet()
    couplers = []
    for c in model.getConstraintSet():
        coupler = osim.CoordinateCouplerConstraint.safeDownCast(c)
        if coupler is not None and coupler.isEnforced(state):
            couplers.append(coupler)
    for _ in range(len(couplers) + 1):
        for coupler in couplers:
            independent = coordinates.get(coupler.getIndependentCoordinateNames().get(0))
            dependent = coordinates.get(coupler.getDependentCoordinateName())
            function = coupler.getFunction()
            scale = osim.PropertyHelper.getValueDouble(
                coupler.getPropertyByName("scale_factor")
            )
            x = osim.Vector(1, independent.getValue(state))
            value = scale * function.calcValue(x)
            slope = scale * function.calcDerivative(osim.StdVectorInt([0]), x)
            dependent.setValue(state, value, False)
            dependent.setSpeedValue(state, slope * independent.getSpeedValue(state))


def weld_locked_joints(model, state):
    """Each joint whose coordinates are all locked and drive no coupler, replaced by a WeldJoint
    holding its child where the lock holds it. The locked joint does not move, so the dynamics
    of the free coordinates is the same; but OpenSim's solve meets the locked joint's mobilizer,
    and MoBL's thorax (body-fixed X-Y-Z rotations at r_y = -pi/2, gimbal lock, on a massless
    body) makes it fail with "Matrix is singular" even with the thorax locked. Returns the
    names of the joints welded; `model` needs initSystem again."""
    coupled = set()
    for c in model.getConstraintSet():
        coupler = osim.CoordinateCouplerConstraint.safeDownCast(c)
        if coupler is not None:
            coupled.add(coupler.getIndependentCoordinateNames().get(0))
    replacements = []
    for joint in model.getJointSet():
        names = [joint.get_coordinates(i).getName() for i in range(joint.numCoordinates())]
        locked = [joint.get_coordinates(i).getDefaultLocked() for i in range(len(names))]
        if not names or not all(locked) or coupled.intersection(names):
            continue
        parent, child = joint.getParentFrame(), joint.getChildFrame()
        in_parent = parent.findTransformInBaseFrame().compose(
            parent.findTransformBetween(state, child)
        )
        in_child = child.findTransformInBaseFrame()
        replacements.append(
            (
                joint.getName(),
                parent.findBaseFrame().getName(),
                in_parent,
                child.findBaseFrame().getName(),
                in_child,
            )
        )
    frame = lambda name: (
        model.getGround() if name == "ground" else model.getBodySet().get(name)
    )
    for name, parent, in_parent, child, in_child in replacements:
        model.updJointSet().remove(model.getJointSet().get(name))
        model.addJoint(
            osim.WeldJoint(
                name + "_welded",
                frame(parent),
                in_parent.p(),
                in_parent.R().convertRotationToBodyFixedXYZ(),
                frame(child),
                in_child.p(),
                in_child.R().convertRotationToBodyFixedXYZ(),
            )
        )
    welded = [r[0] for r in replacements]
    return welded


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("model")
    parser.add_argument("--lock", default="")
    parser.add_argument("--q", default="")
    parser.add_argument("--qd", default="")
    parser.add_argument("--times", required=True)
    parser.add_argument("--accuracy", type=float, default=1e-10)
    args = parser.parse_args()

    osim.Logger.setLevelString("error")
    model = osim.Model(args.model)
    model.updForceSet().clearAndDestroy()
    coordinates = model.updCoordinateSet()
    for name in filter(None, args.lock.split(",")):
        coordinates.get(name).setDefaultLocked(True)
    welded = weld_locked_joints(model, model.initSystem())
    state = model.initSystem()
    for name, value in pairs(args.q).items():
        coordinates.get(name).setValue(state, value, False)
    for name, speed in pairs(args.qd).items():
        coordinates.get(name).setSpeedValue(state, speed)
    set_dependent_coordinates(model, state)
    model.realizeVelocity(state)

    names = [coordinates.get(i).getName() for i in range(coordinates.getSize())]
    times = [float(t) for t in args.times.split(",")]
    result = {"times": [], "q": {n: [] for n in names}, "u": {n: [] for n in names}}
    manager = osim.Manager(model)
    manager.setIntegratorAccuracy(args.accuracy)
    manager.initialize(state)
    start = time.perf_counter()
    for t in times:
        state = manager.integrate(t)
        result["times"].append(state.getTime())
        for i, n in enumerate(names):
            c = coordinates.get(i)
            result["q"][n].append(c.getValue(state))
            result["u"][n].append(c.getSpeedValue(state))
    result["seconds"] = time.perf_counter() - start
    result["welded"] = welded
    json.dump(result, sys.stdout)


if __name__ == "__main__":
    main()
