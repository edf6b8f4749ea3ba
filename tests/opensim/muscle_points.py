"""What millard_points.py and thelen_points.py record of an OpenSim muscle at a state realized to
Dynamics, and how they are imported beside each other (run as scripts, their folder is on the
path)."""


def velocity_forces_and_geometry(state, m):
    """The fibre velocity, the tendon, active and passive fibre forces, the pennation angle and
    the tendon length."""
    return {
        "fiber_velocity": m.getFiberVelocity(state),
        "tendon_force": m.getTendonForce(state),
        "active_fiber_force": m.getActiveFiberForce(state),
        "passive_fiber_force": m.getPassiveFiberForce(state),
        "pennation_angle": m.getPennationAngle(state),
        "tendon_length": m.getTendonLength(state),
    }
