"""OpenSim 4.6 forward-dynamics references for the forward-dynamic arm plant (ArmPlant FMU).

Importable from the tests (``sys.path.insert(0, <this folder>)`` as the other tests here do, then
``import forward_reference``); OpenSim is imported only inside the functions, so importing this
module works without it (``have_opensim()`` says whether the real package is there).

The functions:

- ``excitation_functions(muscles, kind="smooth") -> {muscle: Excitation}``: a deterministic
  excitation per muscle. An ``Excitation`` is a numpy-callable ``u(t)`` and makes the OpenSim
  ``Function`` of the same formula (``.function()``, a fresh one per call, since a
  PrescribedController adopts the function it is given). ``input_array`` samples them into an
  fmpy input (a structured array with ``time`` and ``u_<muscle>``).
- ``simulate(model_path, excitations, t_end=1.0, accuracy=1e-8, report_step=1e-3, initial=None,
  locked=()) -> dict``: OpenSim's forward dynamics, sampled at ``t_k = k report_step``.
- ``single_muscle_model(path, kind)``: writes a one-muscle ``.osim`` (``"isometric"`` or
  ``"isotonic"``) with arm26's BIClong parameters.
- ``timing(model_path, excitations, accuracy=1e-5)``: OpenSim's wall time of a run and its
  coordinate error against a tight (1e-10) run.

Excitation formulas (t in s, u dimensionless), checked against OpenSim's sources
(OpenSim/Common/Sine.h, StepFunction.cpp -> SimTK::Function::Step, SimTKcommon's stepUp) and by
evaluating the OpenSim functions (the test does):

- ``"smooth"``: ``u(t) = offset + amplitude sin(2 pi frequency t + phase)``, which is
  ``opensim.Sine(amplitude, omega=2 pi frequency, phase, offset)`` (Sine computes
  ``amplitude sin(omega t + phase) + offset``).
- ``"step"``: ``u(t) = offset + amplitude S((t - 0.1) / 0.05)`` with
  ``S(x) = 10 x^3 - 15 x^4 + 6 x^5`` on [0, 1] (0 before, 1 after), which is
  ``opensim.StepFunction(0.1, 0.15, offset, offset + amplitude)``.
- ``"constant"``: ``u(t) = offset``, ``opensim.Constant(offset)``.

Parameters of ``"smooth"`` for arm26's six muscles (``ARM26_SMOOTH``: offset, amplitude,
frequency, phase): BIClong, BICshort, BRA 0.19 + 0.145 sin(.) (u in [0.045, 0.335]) at 1.0, 0.9,
1.1 Hz with phases 0, +0.25, -0.25 rad; TRIlat, TRImed 0.21 + 0.16 sin(.) (u in [0.05, 0.37]) at
0.9, 1.1 Hz, phases -1.05, -1.55; TRIlong 0.065 + 0.045 sin(.) (u in [0.02, 0.11]) at 1 Hz, phase
-1.3. From arm26's default pose (both coordinates 0, at rest; the elbow starts at its range's
lower end) the elbow flexes at once to 0.886 rad (51 deg) at 0.50 s, extends back to 0.215 rad at
0.88 s and ends at 0.378; the shoulder swings between -0.129 and +0.009 rad (ranges: shoulder
-1.571..3.142, elbow 0..2.269). The shoulder is kept small on purpose: OpenSim 4.6's TRIlong path
is 8.56 mm longer for r_shoulder_elev in (-0.28966, -0.28826) at any elbow angle (its TRIlongglen
WrapCylinder; more jumps at 0.726 and 1.08 (TRIlonghh), BIClong's at 0.515..0.546), and a
trajectory through that band takes a spurious tendon-force impulse (at 1e-5 a 2680 N TRIlong
spike, at 1e-9 a slack tendon for 6 ms) that no smooth plant reproduces; the elbow flexion swings
the shoulder negative (the forearm's weight), so larger motions cross it. The margins here are
0.1 rad or more (elbow from its lower end after 50 ms, shoulder from the band). Any other muscle
(the i-th of n): offset 0.3, amplitude 0.25 (u in [0.05, 0.55]), 1 Hz, phase 2 pi i / n, with no
claim about the motion.

Driving the plant with the same signal: a co-simulation FMU holds an input over each doStep.
Held at u(t_k) over [t_k, t_k + 1 ms) (``input_array(..., sample="start")``) arm26 ends up 8.7e-3
rad (elbow) from the continuous-u run at 1e-8 (measured in OpenSim with that staircase as a
PiecewiseConstantFunction); held at the midpoint value u(t_k + 0.5 ms) (``sample="midpoint"``)
7.2e-6 rad. Compare a plant driven at 1 ms with the midpoint hold, or give OpenSim the staircase.

Report times. ``Manager`` (OpenSim/Simulation/Manager/Manager.cpp) integrates with a
RungeKuttaMerson integrator under a SimTK::TimeStepper; ``integrate(t)`` records one row per
internal step (with storage or analyses on, it sets ``setReturnEveryInternalStep(true)``), so its
states table has the integrator's own times, not a grid. ``simulate`` instead adds a
``TableReporter`` with ``report_time_interval = report_step`` and calls ``integrate(t_end)`` once
(storage and analyses off, so the integrator is not asked to return after each step). Simbody's
PeriodicEventReporter reports at ``t_k = k * report_step`` (count times interval, as fmpy's grid);
the integrator allows interpolation (its default), so report times do not end or shorten steps
(AbstractIntegratorRep::stepTo / takeOneStep limit a step only by the final time and scheduled
events): the state at ``t_k`` is the cubic Hermite interpolant (y and ydot at both ends of the step
that crosses ``t_k``), realized to Report stage for the outputs. Only the last step is shortened,
to end exactly at ``t_end``. Integrating in ``report_step`` chunks would instead end a step at
every chunk (and the step-size controller does not grow after an artificially limited step), which
changes both the error and the cost. A reporter does not change the integration: the final state
with and without one agrees to the last bit. The interpolation is inside the 1e-8 vs 1e-10
agreement: on arm26 under ``"smooth"``, max |dq| 4.0e-8 rad (elbow) and 1.1e-8 rad (shoulder),
|dqd| 2.6e-6 rad/s, |da| 7.4e-8, |df| 1.3e-3 N, |dl_m| 7.1e-9 m; 1e-10 is 2.8e-9 rad from 1e-12,
and 1e-5 is 1.25e-5 rad from 1e-10.
"""
import contextlib
import dataclasses
import math
import pathlib
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]
SHARED = ROOT.parent / "shared"
MODELS = SHARED / "models" / "opensim"
ARM26 = MODELS / "arm26.osim"

TIGHT_ACCURACY = 1e-10

# (offset, amplitude, frequency in Hz, phase in rad) of arm26's "smooth" excitations.
ARM26_SMOOTH = {
    "BIClong": (0.19, 0.145, 1.0, 0.0),
    "BICshort": (0.19, 0.145, 0.9, 0.25),
    "BRA": (0.19, 0.145, 1.1, -0.25),
    "TRIlong": (0.065, 0.045, 1.0, -1.3),
    "TRIlat": (0.21, 0.16, 0.9, -1.3 + 0.25),
    "TRImed": (0.21, 0.16, 1.1, -1.3 - 0.25),
}
GENERIC_SMOOTH = (0.3, 0.25, 1.0)  # offset, amplitude, frequency; phase 2 pi i / n
STEP_TIMES = (0.1, 0.15)  # the "step" excitation's rise, s

# The Thelen2003Muscle properties single_muscle_model copies from arm26's BIClong.
THELEN_PROPERTIES = (
    "max_isometric_force", "optimal_fiber_length", "tendon_slack_length",
    "pennation_angle_at_optimal", "max_contraction_velocity", "FmaxTendonStrain",
    "FmaxMuscleStrain", "KshapeActive", "KshapePassive", "Af", "Flen",
    "fv_linear_extrap_threshold", "maximum_pennation_angle", "activation_time_constant",
    "deactivation_time_constant", "minimum_activation",
)


def have_opensim():
    """True where the real OpenSim package imports (not the tests' folder also named `opensim`,
    which imports as an empty namespace package where OpenSim is absent)."""
    try:
        import opensim
    except ImportError:
        return False
    return hasattr(opensim, "Model")


def _opensim():
    import opensim

    if not hasattr(opensim, "Model"):
        raise ImportError("OpenSim is not installed (pip install opensim==4.6)")
    return opensim


@contextlib.contextmanager
def _quiet(osim):
    """OpenSim's log at errors only: model loading warns of every missing .vtp and the Manager
    logs each run at info. Left so afterwards (restoring the level logs a line of its own)."""
    if osim.Logger.getLevelString() != "Error":
        osim.Logger.setLevelString("error")
    yield


@dataclasses.dataclass(frozen=True)
class Excitation:
    """One muscle's excitation u(t): callable on numpy arrays, and as an OpenSim Function
    (``function()``) of exactly the same formula (see the module's docstring)."""

    kind: str  # "sine", "step" or "constant"
    offset: float
    amplitude: float = 0.0
    frequency: float = 0.0  # Hz (sine)
    phase: float = 0.0  # rad (sine)
    start_time: float = 0.0  # s (step)
    end_time: float = 0.0  # s (step)

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        if self.kind == "sine":
            omega = 2 * math.pi * self.frequency
            return self.offset + self.amplitude * np.sin(omega * t + self.phase)
        if self.kind == "step":
            x = np.clip((t - self.start_time) / (self.end_time - self.start_time), 0.0, 1.0)
            return self.offset + self.amplitude * x**3 * (10 + x * (6 * x - 15))
        if self.kind == "constant":
            return np.full_like(t, self.offset)
        raise ValueError(f"unknown excitation kind {self.kind!r}")

    def function(self):
        """A new OpenSim Function of this formula (PrescribedController adopts what it gets)."""
        osim = _opensim()
        if self.kind == "sine":
            return osim.Sine(self.amplitude, 2 * math.pi * self.frequency, self.phase, self.offset)
        if self.kind == "step":
            return osim.StepFunction(self.start_time, self.end_time, self.offset,
                                     self.offset + self.amplitude)
        if self.kind == "constant":
            return osim.Constant(self.offset)
        raise ValueError(f"unknown excitation kind {self.kind!r}")

    @property
    def formula(self):
        if self.kind == "sine":
            return (f"{self.offset:g} + {self.amplitude:g} sin(2 pi {self.frequency:g} t "
                    f"+ {self.phase:.6g})")
        if self.kind == "step":
            return (f"{self.offset:g} + {self.amplitude:g} S((t - {self.start_time:g}) / "
                    f"{self.end_time - self.start_time:g}), S(x) = 10x^3 - 15x^4 + 6x^5 on [0, 1]")
        return f"{self.offset:g}"


def excitation_functions(muscles, kind="smooth"):
    """{muscle: Excitation} for the given muscle names, in their order.

    kind "smooth": sines (arm26's six muscles from ARM26_SMOOTH, chosen so that arm26 moves tens
    of degrees inside its ranges for 1 s from its default pose; any other muscle, the i-th of n,
    0.3 + 0.25 sin(2 pi t + 2 pi i / n)). "step": from the smooth offset up by the smooth
    amplitude, a quintic smooth step over 0.1..0.15 s (OpenSim's StepFunction). "constant": the
    smooth offset."""
    muscles = list(muscles)
    n = len(muscles)
    out = {}
    for i, name in enumerate(muscles):
        if name in ARM26_SMOOTH:
            offset, amplitude, frequency, phase = ARM26_SMOOTH[name]
        else:
            offset, amplitude, frequency = GENERIC_SMOOTH
            phase = 2 * math.pi * i / n
        if kind == "smooth":
            out[name] = Excitation("sine", offset, amplitude, frequency, phase)
        elif kind == "step":
            out[name] = Excitation("step", offset, amplitude, start_time=STEP_TIMES[0],
                                   end_time=STEP_TIMES[1])
        elif kind == "constant":
            out[name] = Excitation("constant", offset)
        else:
            raise ValueError(f"unknown excitation kind {kind!r} (smooth, step or constant)")
    return out


def input_array(excitations, t_end=1.0, step=1e-3, sample="start"):
    """The excitations as an fmpy input: a structured array with ``time`` (t_k = k step, k = 0..N)
    and ``u_<muscle>``. fmpy sets an input at each communication point and a co-simulation FMU
    holds it over the step, so the plant sees a staircase where OpenSim sees the continuous u(t).
    ``sample="start"`` puts u(t_k) in row t_k; ``"midpoint"`` puts u(t_k + step / 2) there, the
    hold that matches the continuous signal to second order in ``step``."""
    n = int(round(t_end / step))
    times = np.arange(n + 1) * step
    at = times + (0.5 * step if sample == "midpoint" else 0.0)
    if sample not in ("start", "midpoint"):
        raise ValueError(f"sample is 'start' or 'midpoint', not {sample!r}")
    columns = [("time", times)] + [(f"u_{m}", np.asarray(u(at), dtype=float))
                                   for m, u in excitations.items()]
    array = np.zeros(n + 1, dtype=[(name, np.float64) for name, _ in columns])
    for name, values in columns:
        array[name] = values
    return array


def _function_for(osim, excitation):
    if isinstance(excitation, Excitation):
        return excitation.function()
    if isinstance(excitation, (int, float)):
        return osim.Constant(float(excitation))
    return excitation.clone()  # an OpenSim Function: the controller adopts a copy


def _value_at(osim, excitation, t):
    if isinstance(excitation, Excitation):
        return float(excitation(t))
    if isinstance(excitation, (int, float)):
        return float(excitation)
    return excitation.calcValue(osim.Vector(1, t))


def _names(set_):
    return [set_.get(i).getName() for i in range(set_.getSize())]


def simulate(model_path, excitations, t_end=1.0, accuracy=1e-8, report_step=1e-3, initial=None,
             locked=()):
    """OpenSim 4.6's forward dynamics of ``model_path`` under ``excitations`` for ``t_end`` s.

    ``excitations``: {muscle: Excitation, OpenSim Function (copied) or number (constant)}, one per
    muscle of the model. ``initial``: start values in the plant FMU's names, ``q0_<c>``,
    ``qd0_<c>`` (coordinate value and speed, default the model's defaults) and ``a0_<m>``
    (activation, default u_m(0)). ``locked``: coordinates to lock at their initial value (the
    model's own locked coordinates stay locked); locked coordinates have no q or qd output.

    Set-up (../shared/NOTES.md): a PrescribedController with prescribeControlForActuator per
    muscle, initSystem, coordinate values and speeds, locks, ``setActivation(state, a0)``,
    ``equilibrateMuscles(state)``, a Manager with setIntegratorAccuracy(accuracy) (its default
    RungeKuttaMerson integrator), one ``integrate(t_end)``; the outputs come from a TableReporter
    at t_k = k report_step (the module's docstring says how they are sampled).

    Returns a dict: ``time``; ``q_<c>`` (rad or m), ``qd_<c>`` for the unlocked coordinates;
    ``a_<m>``, ``f_<m>`` (tendon force, N), ``l_m_<m>`` (fibre length, m) per muscle (numpy
    arrays); ``initial``: the state it started from after equilibrateMuscles, {q0_<c>, qd0_<c>,
    a0_<m>, l_m0_<m>, f0_<m>}; ``start_values``: the plant's parameters among them (q0_ and qd0_
    of the unlocked coordinates, a0_); ``coordinates``, ``muscles``, ``locked`` (names);
    ``wall_seconds`` (Manager.integrate alone; ``cpu_seconds`` its process CPU time) and
    ``total_seconds`` (load to tables);
    ``accuracy``, ``report_step``."""
    if report_step is None or report_step <= 0:
        raise ValueError("report_step is a positive step in s")
    return _run(model_path, excitations, t_end, accuracy, report_step, initial, locked)


def _run(model_path, excitations, t_end, accuracy, report_step, initial, locked):
    """simulate's work; with report_step None, no reporter and the Manager's default states
    storage (one row per internal step), for the bare integration's time and step count."""
    osim = _opensim()
    initial = dict(initial or {})
    started = time.perf_counter()
    with _quiet(osim):
        model = osim.Model(str(model_path))
        muscles = _names(model.getMuscles())
        missing = [m for m in muscles if m not in excitations]
        if missing:
            raise KeyError(f"no excitation for {', '.join(missing)}")
        controller = osim.PrescribedController()
        controller.setName("forward_reference_controller")
        for m in muscles:
            controller.addActuator(model.getMuscles().get(m))
            controller.prescribeControlForActuator(m, _function_for(osim, excitations[m]))
        model.addController(controller)

        # Start values, locks and the reporter's columns go in before initSystem, as the
        # coordinates' defaults (a locked coordinate refuses setValue afterwards).
        coordinate_set = model.getCoordinateSet()
        coordinates = _names(coordinate_set)
        unknown = [c for c in list(locked) + [k.split("_", 1)[1] for k in initial
                                              if k.startswith(("q0_", "qd0_"))]
                   if c not in coordinates]
        if unknown:
            raise KeyError(f"no coordinate {', '.join(unknown)} in {model_path}")
        unknown = [k for k in initial if not k.startswith(("q0_", "qd0_"))
                   and not (k.startswith("a0_") and k[3:] in muscles)]
        if unknown:
            raise KeyError(f"initial values {', '.join(unknown)} name no coordinate or muscle "
                           f"of {model_path} (q0_<c>, qd0_<c>, a0_<m>)")
        for c in coordinates:
            coordinate = coordinate_set.get(c)
            if f"q0_{c}" in initial:
                coordinate.setDefaultValue(float(initial[f"q0_{c}"]))
            if f"qd0_{c}" in initial:
                coordinate.setDefaultSpeedValue(float(initial[f"qd0_{c}"]))
            if c in locked:
                coordinate.setDefaultLocked(True)
        free = [c for c in coordinates if not coordinate_set.get(c).getDefaultLocked()]

        labels = []
        if report_step is not None:
            reporter = osim.TableReporter()
            reporter.setName("forward_reference_reporter")
            reporter.set_report_time_interval(report_step)
            for c in free:
                reporter.addToReport(coordinate_set.get(c).getOutput("value"), f"q_{c}")
                reporter.addToReport(coordinate_set.get(c).getOutput("speed"), f"qd_{c}")
                labels += [f"q_{c}", f"qd_{c}"]
            for m in muscles:
                muscle = model.getMuscles().get(m)
                for output, prefix in (("activation", "a_"), ("tendon_force", "f_"),
                                       ("fiber_length", "l_m_")):
                    reporter.addToReport(muscle.getOutput(output), prefix + m)
                    labels.append(prefix + m)
            model.addComponent(reporter)

        state = model.initSystem()
        for m in muscles:
            a0 = initial.get(f"a0_{m}", _value_at(osim, excitations[m], 0.0))
            model.getMuscles().get(m).setActivation(state, float(a0))
        model.equilibrateMuscles(state)
        model.realizeDynamics(state)

        start = {}
        for c in coordinates:
            start[f"q0_{c}"] = coordinate_set.get(c).getValue(state)
            start[f"qd0_{c}"] = coordinate_set.get(c).getSpeedValue(state)
        for m in muscles:
            muscle = model.getMuscles().get(m)
            start[f"a0_{m}"] = muscle.getActivation(state)
            start[f"l_m0_{m}"] = muscle.getFiberLength(state)
            start[f"f0_{m}"] = muscle.getTendonForce(state)

        manager = osim.Manager(model)
        bare = report_step is None
        manager.setWriteToStorage(bare)  # the default; off with the reporter, which has the rows
        manager.setPerformAnalyses(bare)
        manager.setIntegratorAccuracy(accuracy)
        manager.initialize(state)
        t0, c0 = time.perf_counter(), time.process_time()
        final = manager.integrate(t_end)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0

        if bare:
            out = {"steps": manager.getStatesTable().getNumRows() - 1,
                   "final": {f"q_{c}": coordinate_set.get(c).getValue(final) for c in free}}
        else:
            table = reporter.getTable()
            out = {"time": np.array(table.getIndependentColumn())}
            for label in labels:
                out[label] = table.getDependentColumn(label).to_numpy().copy()
    out["initial"] = start
    out["start_values"] = {k: v for k, v in start.items()
                           if k.startswith("a0_")
                           or (k.startswith(("q0_", "qd0_")) and k.split("_", 1)[1] in free)}
    out["coordinates"] = free
    out["muscles"] = muscles
    out["locked"] = [c for c in coordinates if c not in free]
    out["wall_seconds"] = wall
    out["cpu_seconds"] = cpu  # this process's CPU time in integrate: less hostage to other load
    out["total_seconds"] = time.perf_counter() - started
    out["accuracy"] = accuracy
    out["report_step"] = report_step
    return out


def single_muscle_model(path, kind, load_activation=0.3, travel=0.2):
    """Writes a one-muscle model to ``path`` (a .osim file) and returns the path.

    One Thelen2003Muscle ``muscle`` with arm26's BIClong parameters (THELEN_PROPERTIES copied from
    ../shared's arm26.osim when it is there, OpenSim's Thelen2003Muscle defaults with BIClong's
    F0 624.3 N, l_opt 0.1157 m, l_s 0.2723 m otherwise), straight from a ground point at the
    origin down to a ``block`` body (mass centre at its origin) on a CustomJoint ``slide`` whose
    one coordinate ``block_y`` (m, range +-travel) translates the block along the muscle's line
    (ground's y): the muscle-tendon length is ``l_s + l_opt - block_y``. Gravity is
    (0, -9.80665, 0), pulling the block away from the origin, against the muscle.

    kind "isotonic": the block is free; its mass is chosen so that at block_y = 0 the muscle at
    activation ``load_activation`` (in fibre-tendon equilibrium, at rest) holds its weight, so
    under a u(t) about ``load_activation`` the muscle shortens and lengthens against a constant
    load. kind "isometric": the same model with ``block_y`` locked (default_locked) at 0."""
    if kind not in ("isometric", "isotonic"):
        raise ValueError(f"kind is 'isometric' or 'isotonic', not {kind!r}")
    osim = _opensim()
    path = pathlib.Path(path)
    gravity = 9.80665
    with _quiet(osim):
        model = _single_muscle(osim, kind, 1.0, travel)
        # The mass that the muscle holds at block_y = 0 with a = load_activation.
        state = model.initSystem()
        muscle = model.getMuscles().get("muscle")
        muscle.setActivation(state, load_activation)
        model.equilibrateMuscles(state)
        model.realizeDynamics(state)
        mass = muscle.getTendonForce(state) / gravity
        model = _single_muscle(osim, kind, mass, travel)
        model.finalizeConnections()
        path.parent.mkdir(parents=True, exist_ok=True)
        model.printToXML(str(path))
    return path


def _single_muscle(osim, kind, mass, travel):
    model = osim.Model()
    model.setName(f"single_muscle_{kind}")
    model.setGravity(osim.Vec3(0, -9.80665, 0))
    reference = None
    if ARM26.exists():
        arm26 = osim.Model(str(ARM26))  # kept alive while its muscle is read
        reference = osim.Thelen2003Muscle.safeDownCast(arm26.getMuscles().get("BIClong"))
    f0, l_opt, l_s = 624.3, 0.1157, 0.2723
    if reference is not None:
        f0 = reference.get_max_isometric_force()
        l_opt = reference.get_optimal_fiber_length()
        l_s = reference.get_tendon_slack_length()
    block = osim.Body("block", mass, osim.Vec3(0), osim.Inertia(0.01, 0.01, 0.01))
    model.addBody(block)
    # set_function copies (setFunction would adopt a function Python still owns).
    transform = osim.SpatialTransform()
    for index in (0, 1, 2, 3, 5):
        transform.updTransformAxis(index).set_function(osim.Constant(0.0))
    axis = transform.updTransformAxis(4)  # translation2, along ground's y
    axis.setCoordinateNames(osim.ArrayStr("block_y", 1))
    axis.setAxis(osim.Vec3(0, 1, 0))
    axis.set_function(osim.LinearFunction(1.0, 0.0))
    joint = osim.CustomJoint("slide", model.getGround(), osim.Vec3(0, -(l_s + l_opt), 0),
                             osim.Vec3(0), block, osim.Vec3(0), osim.Vec3(0), transform)
    model.addJoint(joint)
    model.finalizeFromProperties()  # the CustomJoint makes its coordinate from the transform
    coordinate = model.updCoordinateSet().get("block_y")
    coordinate.setRangeMin(-travel)
    coordinate.setRangeMax(travel)
    coordinate.setDefaultValue(0.0)
    coordinate.setDefaultLocked(kind == "isometric")
    muscle = osim.Thelen2003Muscle("muscle", f0, l_opt, l_s, 0.0)
    if reference is not None:
        for name in THELEN_PROPERTIES:
            getattr(muscle, f"set_{name}")(getattr(reference, f"get_{name}")())
    muscle.addNewPathPoint("origin", model.getGround(), osim.Vec3(0))
    muscle.addNewPathPoint("insertion", block, osim.Vec3(0))
    model.addForce(muscle)
    return model


def timing(model_path, excitations, accuracy=1e-5, tight=TIGHT_ACCURACY, reference=None,
           t_end=1.0, repeats=1):
    """OpenSim's wall time for ``t_end`` s at ``accuracy`` and its coordinate error against a run
    at ``tight`` (or ``reference``, a ``simulate`` result with the same report times).

    Two timings of Manager.integrate: ``wall_seconds``, as ``simulate`` runs it (with the 1 ms
    TableReporter: 1001 interpolated states realized to Report stage), and ``bare_wall_seconds``,
    as OpenSim is ordinarily run (no reporter, the Manager's default states storage), with its
    number of internal ``steps``. Each the least of ``repeats`` runs. Both integrate the same
    steps (a reporter does not change them: the final states agree to the last bit).

    Returns {accuracy, wall_seconds, cpu_seconds, bare_wall_seconds, bare_cpu_seconds, steps,
    total_seconds, tight_accuracy, tight_wall_seconds, max_error (the largest |q - q_tight| over
    the unlocked coordinates and report times, rad or m), error {coordinate: that maximum}}."""
    if reference is None:
        reference = simulate(model_path, excitations, t_end=t_end, accuracy=tight)
    repeats = max(1, repeats)
    runs = [simulate(model_path, excitations, t_end=t_end, accuracy=accuracy)
            for _ in range(repeats)]
    run = min(runs, key=lambda r: r["wall_seconds"])
    bare = min((_run(model_path, excitations, t_end, accuracy, None, None, ())
                for _ in range(repeats)), key=lambda r: r["wall_seconds"])
    if not np.array_equal(run["time"], reference["time"]):
        raise ValueError("the reference has other report times")
    error = {c: float(np.max(np.abs(run[f"q_{c}"] - reference[f"q_{c}"])))
             for c in run["coordinates"]}
    return {
        "accuracy": accuracy,
        "wall_seconds": run["wall_seconds"],
        "cpu_seconds": run["cpu_seconds"],
        "bare_wall_seconds": bare["wall_seconds"],
        "bare_cpu_seconds": bare["cpu_seconds"],
        "steps": bare["steps"],
        "total_seconds": run["total_seconds"],
        "tight_accuracy": reference["accuracy"],
        "tight_wall_seconds": reference["wall_seconds"],
        "max_error": max(error.values()) if error else 0.0,
        "error": error,
    }


if __name__ == "__main__":
    excitations = excitation_functions(ARM26_SMOOTH)
    for name, u in excitations.items():
        print(f"u_{name}(t) = {u.formula}")
    for accuracy in (1e-5, 1e-8):
        result = timing(ARM26, excitations, accuracy=accuracy)
        print(f"arm26 1 s at {accuracy:g}: {result['wall_seconds']:.3f} s (CPU "
              f"{result['cpu_seconds']:.3f} s) with the 1 ms reporter, "
              f"{result['bare_wall_seconds']:.3f} s (CPU {result['bare_cpu_seconds']:.3f} s) bare "
              f"({result['steps']} steps); max angle "
              f"error {result['max_error']:.3g} rad against {result['tight_accuracy']:g} "
              f"({result['tight_wall_seconds']:.3f} s)")
