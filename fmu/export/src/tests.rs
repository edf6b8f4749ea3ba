//! Unit tests of the export layer on a small model with every variable type.

use crate::description::{documentation_of, guid, model_description_of};
use crate::export;
use crate::export::guid_check;
use crate::ffi::*;
use crate::instance::{Instance, Phase};
use crate::*;

/// x' = -k x + u, stepped exactly; `panic_at` makes doStep panic, `fail_at` discard.
struct Decay {
    u: Real,
    k: Real,
    x: Real,
    steps: Integer,
    enabled: Boolean,
    _label: Str,
    panic_at: Real,
}

impl Model for Decay {
    type Snapshot = u64;
    fn info() -> ModelInfo {
        test_info("Decay", "test model", "x' = -k x + u")
    }
    fn declare(d: &mut Declaration) -> Self {
        Decay {
            u: d.real("u", "input")
                .input()
                .unit("1/s")
                .start(0.0)
                .range(-10.0, 10.0)
                .into(),
            k: d.real("k", "rate")
                .tunable()
                .unit("1/s")
                .start(1.0)
                .min(0.0)
                .into(),
            x: d.real("x", "state").output().unit("1").into(),
            steps: d.integer("steps", "steps taken").output().into(),
            enabled: d
                .boolean("enabled", "whether x moves")
                .parameter()
                .start(true)
                .into(),
            _label: d
                .string("label", "a label")
                .parameter()
                .start("decay")
                .into(),
            panic_at: d
                .real("panic_at", "time of a panic")
                .parameter()
                .start(1e9)
                .into(),
        }
    }
    fn initialize(&mut self, v: &mut Values, _: &Context) -> Result<(), ModelError> {
        v[self.x] = 1.0;
        v[self.steps] = 0;
        Ok(())
    }
    fn do_step(&mut self, v: &mut Values, t: f64, h: f64, _: &Context) -> Result<(), ModelError> {
        if t >= v[self.panic_at] {
            panic!("deliberate panic at t = {t}");
        }
        if v[self.k] > 100.0 {
            return Err(ModelError::Discard("k too stiff".into()));
        }
        if v[self.enabled] {
            let (k, u) = (v[self.k], v[self.u]);
            let inf = if k > 0.0 { u / k } else { 0.0 };
            v[self.x] = inf + (v[self.x] - inf) * (-k * h).exp();
        }
        v[self.steps] += 1;
        Ok(())
    }
    fn snapshot(&self) -> u64 {
        7
    }
    fn restore(&mut self, _: &Values, s: &u64) -> Result<(), ModelError> {
        assert_eq!(*s, 7);
        Ok(())
    }
}

/// The info of a test model, with a default experiment of 1 s in steps of 0.1 s.
fn test_info(
    id: &'static str,
    description: &'static str,
    documentation: &'static str,
) -> ModelInfo {
    ModelInfo {
        model_identifier: id.into(),
        description: description.into(),
        documentation: documentation.into(),
        default_experiment: DefaultExperiment {
            start_time: 0.0,
            stop_time: 1.0,
            step_size: 0.1,
            tolerance: None,
        },
    }
}

fn declaration_of<M: Model>() -> Declaration {
    let mut d = Declaration::new();
    let _ = M::declare(&mut d);
    d
}

fn declaration() -> Declaration {
    declaration_of::<Decay>()
}

fn instance_of<M: Model>() -> Instance<M> {
    let g = guid(&M::info(), &declaration_of::<M>()).unwrap();
    Instance::new("t", None, guid_check(&g)).unwrap()
}

fn instance() -> Instance<Decay> {
    instance_of()
}

/// An instance of `M` past initialization, stepping up to `stop` s.
fn initialized_of<M: Model>(stop: f64) -> Instance<M> {
    let mut i = instance_of::<M>();
    i.setup_experiment(None, 0.0, Some(stop)).unwrap();
    i.enter_initialization_mode().unwrap();
    i.exit_initialization_mode().unwrap();
    i
}

fn initialized() -> Instance<Decay> {
    initialized_of(10.0)
}

#[test]
fn model_description_is_well_formed_xml_with_units_and_structure() {
    let xml = model_description_of(&Decay::info(), &declaration()).unwrap();
    let mut reader = quick_xml::Reader::from_str(&xml);
    let mut elements = 0;
    loop {
        match reader.read_event().unwrap() {
            quick_xml::events::Event::Eof => break,
            quick_xml::events::Event::Start(_) | quick_xml::events::Event::Empty(_) => {
                elements += 1
            }
            _ => {}
        }
    }
    assert!(elements > 20);
    assert!(xml.contains("<Unit name=\"1/s\">\n      <BaseUnit s=\"-1\"/>"));
    assert!(xml.contains("<Unknown index=\"3\" dependencies=\"\"/>"));
    assert!(xml.contains("canSerializeFMUstate=\"true\""));
    assert!(xml.contains("<Boolean start=\"true\"/>"));
    let html = documentation_of(&Decay::info(), &declaration());
    assert!(html.contains("<code>panic_at</code>") && html.contains("1/s"));
}

#[test]
fn guid_changes_with_the_variables() {
    let info = Decay::info();
    let a = guid(&info, &declaration()).unwrap();
    let mut d = declaration();
    d.variables[1].start = Some(variable::StartValue::Real(2.0));
    assert_ne!(a, guid(&info, &d).unwrap());
    assert_eq!(a, guid(&info, &declaration()).unwrap());
}

#[test]
fn invalid_declarations_are_reported_by_name() {
    let mut d = declaration();
    d.variables[0].start = None;
    let e = model_description_of(&Decay::info(), &d).unwrap_err();
    assert!(e.contains("'u' needs a start value"), "{e}");
    let mut d = declaration();
    d.variables[2].start = Some(variable::StartValue::Real(0.0));
    assert!(model_description_of(&Decay::info(), &d)
        .unwrap_err()
        .contains("'x' is calculated"));
    let mut d = declaration();
    d.variables[0].on_demand = true;
    assert!(model_description_of(&Decay::info(), &d)
        .unwrap_err()
        .contains("'u' is computed on demand but is not an output"));
}

#[test]
fn wrong_guid_is_refused() {
    let e = Instance::<Decay>::new("t", None, guid_check("{x}"))
        .err()
        .unwrap();
    assert!(e.message.contains("GUID '{x}' does not match"));
}

#[test]
fn state_machine_refuses_out_of_sequence_calls() {
    let mut i = instance();
    assert!(i
        .do_step(0.0, 0.1)
        .unwrap_err()
        .message
        .contains("not allowed in phase Instantiated"));
    assert!(i.get_real(&[2], &mut [0.0]).is_err());
    assert!(i.exit_initialization_mode().is_err());
    let mut i = initialized();
    assert!(i.setup_experiment(None, 0.0, None).is_err());
    assert!(i.enter_initialization_mode().is_err());
    i.do_step(0.0, 0.1).unwrap();
    assert!(i
        .do_step(0.0, 0.1)
        .unwrap_err()
        .message
        .contains("is not the FMU's time 0.1"));
    assert!(i.do_step(0.1, 0.0).is_err());
    assert!(i
        .do_step(0.1, 20.0)
        .unwrap_err()
        .message
        .contains("past the stopTime"));
    i.terminate().unwrap();
    assert!(i.do_step(0.1, 0.1).is_err());
    assert!(i.terminate().is_err());
    let mut out = [0.0];
    i.get_real(&[2], &mut out).unwrap();
    assert!(out[0] < 1.0);
}

#[test]
fn sets_are_checked_before_anything_is_written() {
    let mut i = initialized();
    let e = i.set_real(&[0, 0], &[1.0, f64::NAN]).unwrap_err();
    assert!(e.message.contains("'u' = NaN is not a finite number"));
    assert_eq!(i.values().reals[0], 0.0);
    assert!(i
        .set_real(&[0], &[11.0])
        .unwrap_err()
        .message
        .contains("outside its range [-10, 10]"));
    assert!(i
        .set_real(&[99], &[1.0])
        .unwrap_err()
        .message
        .contains("unknown value reference 99"));
    assert!(i
        .set_real(&[3], &[1.0])
        .unwrap_err()
        .message
        .contains("of type Integer, not Real"));
    assert!(i
        .set_real(&[2], &[1.0])
        .unwrap_err()
        .message
        .contains("'x' (a real continuous output) cannot be set"));
    assert!(i
        .set_boolean(&[4], &[0])
        .unwrap_err()
        .message
        .contains("'enabled' (a boolean fixed parameter)"));
    // Tunable parameters and inputs may change between steps.
    i.set_real(&[0, 1], &[2.0, 0.5]).unwrap();
    i.do_step(0.0, 0.1).unwrap();
    let mut steps = [0];
    i.get_integer(&[3], &mut steps).unwrap();
    assert_eq!(steps[0], 1);
}

#[test]
fn strings_and_booleans_round_trip() {
    let mut i = instance();
    i.set_string(&[5], &[c"renamed"]).unwrap();
    i.set_boolean(&[4], &[fmi2False]).unwrap();
    i.setup_experiment(None, 0.0, None).unwrap();
    i.enter_initialization_mode().unwrap();
    let mut p = [std::ptr::null()];
    i.get_string(&[5], &mut p).unwrap();
    assert_eq!(unsafe { std::ffi::CStr::from_ptr(p[0]) }, c"renamed");
    let mut b = [1];
    i.get_boolean(&[4], &mut b).unwrap();
    assert_eq!(b[0], fmi2False);
}

#[test]
fn discarded_step_enters_step_failed() {
    let mut i = initialized();
    i.set_real(&[1], &[1000.0]).unwrap();
    let e = i.do_step(0.0, 0.1).unwrap_err();
    assert_eq!(e.status, crate::instance::Status::Discard);
    assert_eq!(i.phase(), Phase::StepFailed);
    assert_eq!(i.last_successful_time().unwrap(), 0.0);
    i.terminate().unwrap();
}

#[test]
fn saved_and_serialized_states_restore_exactly_and_reject_garbage() {
    let mut i = initialized();
    i.set_real(&[0], &[3.0]).unwrap();
    i.do_step(0.0, 0.1).unwrap();
    let s = i.get_state(std::ptr::null_mut()).unwrap();
    let bytes = i.serialize_state(s).unwrap();
    i.do_step(0.1, 0.1).unwrap();
    let after = i.values().clone();
    i.set_state(s).unwrap();
    assert_eq!(i.time(), 0.1);
    i.do_step(0.1, 0.1).unwrap();
    assert_eq!(i.values(), &after);

    let mut j = instance();
    let restored = j.deserialize_state(&bytes, std::ptr::null_mut()).unwrap();
    j.set_state(restored).unwrap();
    j.do_step(0.1, 0.1).unwrap();
    assert_eq!(j.values(), &after);
    assert!(j
        .set_state(s)
        .unwrap_err()
        .message
        .contains("not an FMU state of this instance"));

    for n in [0, 10, bytes.len() - 1] {
        assert!(j
            .deserialize_state(&bytes[..n], std::ptr::null_mut())
            .is_err());
    }
    for k in 0..bytes.len() {
        let mut bad = bytes.clone();
        bad[k] ^= 0x01;
        assert!(
            j.deserialize_state(&bad, std::ptr::null_mut()).is_err(),
            "byte {k}"
        );
    }
    i.free_state(s).unwrap();
    assert!(i.free_state(s).is_err());
    j.free_state(restored).unwrap();
}

#[test]
fn reset_restores_start_values() {
    let mut i = initialized();
    i.set_real(&[0], &[3.0]).unwrap();
    i.do_step(0.0, 0.1).unwrap();
    i.reset().unwrap();
    assert_eq!(i.phase(), Phase::Instantiated);
    assert_eq!(i.values(), &declaration().start_values());
}

#[test]
fn panics_are_caught_at_the_boundary_and_enter_the_error_phase() {
    let g = std::ffi::CString::new(guid(&Decay::info(), &declaration()).unwrap()).unwrap();
    unsafe {
        let c = export::instantiate::<Decay>(
            c"p".as_ptr(),
            fmi2CoSimulation,
            g.as_ptr(),
            std::ptr::null(),
            std::ptr::null(),
            0,
            0,
        );
        assert!(!c.is_null());
        assert_eq!(
            export::set_real::<Decay>(c, [6].as_ptr(), 1, [0.0].as_ptr()),
            fmi2OK
        );
        assert_eq!(
            export::setup_experiment::<Decay>(c, 0, 0.0, 0.0, 0, 0.0),
            fmi2OK
        );
        assert_eq!(export::enter_initialization_mode::<Decay>(c), fmi2OK);
        assert_eq!(export::exit_initialization_mode::<Decay>(c), fmi2OK);
        assert_eq!(export::do_step::<Decay>(c, 0.0, 0.1, 0), fmi2Error);
        // The error phase allows reads but not steps.
        let mut x = 0.0;
        assert_eq!(
            export::get_real::<Decay>(c, [2].as_ptr(), 1, &mut x),
            fmi2OK
        );
        assert_eq!(x, 1.0);
        assert_eq!(export::do_step::<Decay>(c, 0.0, 0.1, 0), fmi2Error);
        assert_eq!(
            export::get_real::<Decay>(c, std::ptr::null(), 1, &mut x),
            fmi2Error
        );
        assert_eq!(export::reset::<Decay>(c), fmi2OK);
        export::free_instance::<Decay>(c);
        assert_eq!(
            export::do_step::<Decay>(std::ptr::null_mut(), 0.0, 0.1, 0),
            fmi2Error
        );
    }
}

/// The message with which `i` refuses the serialized state `bytes` forged by writing `value` at
/// `offset` and recomputing the trailing FNV-1a checksum (so that only the value check can
/// catch it).
fn refusal_of_forged<M: Model>(
    i: &mut Instance<M>,
    mut bytes: Vec<u8>,
    offset: usize,
    value: &[u8],
) -> String {
    bytes[offset..offset + value.len()].copy_from_slice(value);
    let body = bytes.len() - 8;
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    for b in &bytes[..body] {
        hash ^= u64::from(*b);
        hash = hash.wrapping_mul(0x0000_0100_0000_01b3);
    }
    bytes[body..].copy_from_slice(&hash.to_le_bytes());
    i.deserialize_state(&bytes, std::ptr::null_mut())
        .unwrap_err()
        .message
}

#[test]
fn a_forged_state_with_a_valid_checksum_but_a_nan_value_is_refused() {
    let mut i = initialized();
    i.do_step(0.0, 0.1).unwrap();
    let s = i.get_state(std::ptr::null_mut()).unwrap();
    let bytes = i.serialize_state(s).unwrap();
    // Header (28 bytes), phase (4), time (8), initialized (1), start time (8), stop time
    // Some(10) (9), tolerance None (1), length of the reals (8): then the first real, 'u'.
    let first_real = 28 + 4 + 8 + 1 + 8 + 9 + 1 + 8;
    assert_eq!(
        f64::from_le_bytes(bytes[first_real..first_real + 8].try_into().unwrap()),
        0.0
    );
    let e = refusal_of_forged(&mut i, bytes, first_real, &f64::NAN.to_le_bytes());
    assert!(
        e.contains("'u' = NaN is not a finite value in its range"),
        "{e}"
    );
    i.free_state(s).unwrap();
}

/// x' = u (exact Euler on a constant input); `twice` = 2x is computed on demand and counts its
/// evaluations; `sum` = x + u feeds the input through.
struct Lazy {
    u: Real,
    x: Real,
    twice: Real,
    sum: Real,
    evaluations: Integer,
    state: f64,
    count: i32,
}

impl Model for Lazy {
    type Snapshot = f64;
    fn info() -> ModelInfo {
        test_info(
            "Lazy",
            "test model with on-demand and feedthrough outputs",
            "x' = u, twice = 2 x, sum = x + u",
        )
    }
    fn declare(d: &mut Declaration) -> Self {
        let u: Real = d.real("u", "input").input().start(0.0).into();
        Lazy {
            u,
            x: d.real("x", "state").output().into(),
            twice: d.real("twice", "2 x").output().on_demand().into(),
            sum: d
                .real("sum", "x + u")
                .output()
                .feedthrough(&[u.id()])
                .into(),
            evaluations: d
                .integer("evaluations", "on-demand evaluations")
                .output()
                .into(),
            state: 1.0,
            count: 0,
        }
    }
    fn initialize(&mut self, v: &mut Values, _: &Context) -> Result<(), ModelError> {
        self.state = 1.0;
        v[self.x] = self.state;
        v[self.sum] = self.state + v[self.u];
        v[self.twice] = 2.0 * self.state;
        Ok(())
    }
    fn do_step(&mut self, v: &mut Values, _: f64, h: f64, _: &Context) -> Result<(), ModelError> {
        self.state += h * v[self.u];
        v[self.x] = self.state;
        v[self.sum] = self.state + v[self.u];
        Ok(())
    }
    fn update_outputs(&mut self, v: &mut Values) -> Result<(), ModelError> {
        v[self.sum] = self.state + v[self.u];
        Ok(())
    }
    fn compute_on_demand(&mut self, v: &mut Values) -> Result<(), ModelError> {
        self.count += 1;
        v[self.twice] = 2.0 * self.state;
        v[self.evaluations] = self.count;
        Ok(())
    }
    fn snapshot(&self) -> f64 {
        self.state
    }
    fn restore(&mut self, _: &Values, s: &f64) -> Result<(), ModelError> {
        self.state = *s;
        Ok(())
    }
}

fn lazy() -> Instance<Lazy> {
    initialized_of(100.0)
}

fn read(i: &mut Instance<Lazy>, name: &str) -> f64 {
    let vr = match name {
        "u" => 0,
        "x" => 1,
        "twice" => 2,
        "sum" => 3,
        _ => unreachable!(),
    };
    let mut out = [0.0];
    i.get_real(&[vr], &mut out).unwrap();
    out[0]
}

fn evaluations(i: &mut Instance<Lazy>) -> i32 {
    let mut out = [0];
    i.get_integer(&[4], &mut out).unwrap();
    out[0]
}

#[test]
fn on_demand_outputs_are_computed_once_when_read_and_never_when_not() {
    let mut i = lazy();
    i.set_real(&[0], &[1.0]).unwrap();
    for k in 0..3 {
        i.do_step(k as f64, 1.0).unwrap();
        assert_eq!(read(&mut i, "x"), 2.0 + k as f64); // reading x computes nothing
    }
    assert_eq!(evaluations(&mut i), 0);
    assert_eq!(read(&mut i, "twice"), 8.0);
    assert_eq!(read(&mut i, "twice"), 8.0);
    assert_eq!(evaluations(&mut i), 1);
    // Saved before it is read, the output is computed after the restore, from the saved state.
    i.do_step(3.0, 1.0).unwrap(); // x = 5
    let saved = i.get_state(std::ptr::null_mut()).unwrap();
    let bytes = i.serialize_state(saved).unwrap();
    i.do_step(4.0, 1.0).unwrap(); // x = 6
    assert_eq!(read(&mut i, "twice"), 12.0);
    i.set_state(saved).unwrap();
    assert_eq!(read(&mut i, "twice"), 10.0);
    let mut other = lazy();
    let restored = other
        .deserialize_state(&bytes, std::ptr::null_mut())
        .unwrap();
    other.set_state(restored).unwrap();
    assert_eq!(read(&mut other, "twice"), 10.0);
    i.free_state(saved).unwrap();
}

#[test]
fn a_state_saved_between_a_set_and_a_get_restores_outputs_that_follow_its_inputs() {
    let mut i = lazy();
    i.do_step(0.0, 1.0).unwrap(); // u = 0: x = 1, sum = 1
    i.set_real(&[0], &[3.0]).unwrap(); // sum follows: 4
    let saved = i.get_state(std::ptr::null_mut()).unwrap();
    assert_eq!(read(&mut i, "sum"), 4.0);
    i.set_real(&[0], &[5.0]).unwrap();
    assert_eq!(read(&mut i, "sum"), 6.0);
    i.set_state(saved).unwrap();
    assert_eq!(read(&mut i, "sum"), 4.0);
    i.free_state(saved).unwrap();
}

/// A model with exclusive bounds: `l` > 0, `c` < 0, `a` in [0, π).
struct Bounded {
    _l: Real,
    _c: Real,
    _a: Real,
}

impl Model for Bounded {
    type Snapshot = ();
    fn info() -> ModelInfo {
        test_info("Bounded", "exclusive bounds", "none")
    }
    fn declare(d: &mut Declaration) -> Self {
        Bounded {
            _l: d
                .real("l", "a length")
                .input()
                .unit("m")
                .positive()
                .start(1.0)
                .into(),
            _c: d
                .real("c", "a curvature")
                .input()
                .negative()
                .start(-1.0)
                .into(),
            _a: d
                .real("a", "an angle")
                .input()
                .unit("rad")
                .min(0.0)
                .below(std::f64::consts::PI)
                .start(0.5)
                .into(),
        }
    }
    fn initialize(&mut self, _: &mut Values, _: &Context) -> Result<(), ModelError> {
        Ok(())
    }
    fn do_step(&mut self, _: &mut Values, _: f64, _: f64, _: &Context) -> Result<(), ModelError> {
        Ok(())
    }
    fn snapshot(&self) {}
    fn restore(&mut self, _: &Values, _: &()) -> Result<(), ModelError> {
        Ok(())
    }
}

#[test]
fn exclusive_bounds_refuse_the_bound_itself_and_name_the_variable() {
    let mut i = initialized_of::<Bounded>(1.0);
    // l > 0: 0 and negatives refused, the tiniest positive length accepted.
    for bad in [0.0, -0.002] {
        let e = i.set_real(&[0], &[bad]).unwrap_err();
        assert!(
            e.message
                .contains(&format!("'l' = {bad} is outside its range (0, inf)")),
            "{}",
            e.message
        );
    }
    let mut i = initialized_of::<Bounded>(1.0);
    i.set_real(&[0], &[1e-300]).unwrap();
    // c < 0.
    let e = i.set_real(&[1], &[0.0]).unwrap_err();
    assert!(
        e.message.contains("'c' = 0 is outside its range (-inf, 0)"),
        "{}",
        e.message
    );
    i.set_real(&[1], &[-1e-300]).unwrap();
    // a < π: π refused, the double below it accepted.
    let mut i = initialized_of::<Bounded>(1.0);
    let e = i.set_real(&[2], &[std::f64::consts::PI]).unwrap_err();
    assert!(e.message.contains("'a' = 3.14"), "{}", e.message);
    i = initialized_of::<Bounded>(1.0);
    i.set_real(&[2], &[std::f64::consts::PI.next_down()])
        .unwrap();
    // The description carries the bounds exactly.
    let xml = model_description_of(&Bounded::info(), &declaration_of::<Bounded>()).unwrap();
    assert!(
        xml.contains(&format!("min=\"{:?}\"", f64::MIN_POSITIVE)),
        "{xml}"
    );
    assert!(xml.contains(&format!("max=\"{:?}\"", std::f64::consts::PI.next_down())));
}

/// y = gain · 1e300 in each step (an infinity for |gain| > 1.8e8); a negative gain is refused
/// at initialization and by restore; `segments` an Integer parameter in 1..8, as
/// ReferenceSignal's. What `make fuzz` (tests/fuzz/fmi2_fuzz.c) found in the FMUs.
struct Blowup {
    gain: Real,
    y: Real,
    _segments: Integer,
}

impl Model for Blowup {
    type Snapshot = ();
    fn info() -> ModelInfo {
        test_info("Blowup", "test model", "y = 1e300 gain")
    }
    fn declare(d: &mut Declaration) -> Self {
        Blowup {
            gain: d.real("gain", "gain").input().unit("1").start(0.0).into(),
            y: d.real("y", "output").output().unit("1").into(),
            _segments: d
                .integer("segments", "segments used")
                .parameter()
                .range(1.0, 8.0)
                .start(3)
                .into(),
        }
    }
    fn initialize(&mut self, v: &mut Values, _: &Context) -> Result<(), ModelError> {
        self.restore(v, &())?;
        v[self.y] = 0.0;
        Ok(())
    }
    fn do_step(&mut self, v: &mut Values, _: f64, _: f64, _: &Context) -> Result<(), ModelError> {
        v[self.y] = v[self.gain] * 1e300;
        Ok(())
    }
    fn snapshot(&self) {}
    fn restore(&mut self, v: &Values, _: &()) -> Result<(), ModelError> {
        if v[self.gain] < 0.0 {
            return Err(ModelError::Error("a negative gain".into()));
        }
        Ok(())
    }
}

#[test]
fn a_state_saved_before_initialization_restores_although_the_model_would_refuse_its_values() {
    let mut i = instance_of::<Blowup>();
    i.set_real(&[0], &[-1.0]).unwrap();
    let s = i.get_state(std::ptr::null_mut()).unwrap();
    i.set_real(&[0], &[0.0]).unwrap();
    i.setup_experiment(None, 0.0, None).unwrap();
    i.enter_initialization_mode().unwrap();
    i.exit_initialization_mode().unwrap();
    i.do_step(0.0, 0.1).unwrap();
    // Each value was accepted when the state was saved: restoring it is no time to refuse.
    i.set_state(s).unwrap();
    assert_eq!(i.phase(), Phase::Instantiated);
    i.enter_initialization_mode().unwrap();
    let e = i.exit_initialization_mode().unwrap_err();
    assert!(e.message.contains("a negative gain"), "{}", e.message);
    i.free_state(s).unwrap();
}

#[test]
fn a_step_that_computes_an_infinity_fails_by_name_and_saved_states_stay_restorable() {
    let mut i = initialized_of::<Blowup>(10.0);
    let s = i.get_state(std::ptr::null_mut()).unwrap();
    let bytes = i.serialize_state(s).unwrap();
    i.set_real(&[0], &[1e10]).unwrap();
    let e = i.do_step(0.0, 0.1).unwrap_err();
    assert_eq!(e.status, crate::instance::Status::Error);
    assert!(
        e.message.contains("the model computed 'y' = inf"),
        "{}",
        e.message
    );
    assert_eq!(i.time(), 0.0);
    // Every state the instance saved before deserializes (the states hold finite values only).
    i.enter_error_phase();
    let restored = i.deserialize_state(&bytes, std::ptr::null_mut()).unwrap();
    i.set_state(restored).unwrap();
    assert_eq!(i.phase(), Phase::StepComplete);
    i.free_state(s).unwrap();
    i.free_state(restored).unwrap();
}

#[test]
fn a_step_whose_end_is_not_a_finite_time_is_refused() {
    let mut i = instance();
    i.setup_experiment(None, 1e308, None).unwrap();
    i.enter_initialization_mode().unwrap();
    i.exit_initialization_mode().unwrap();
    let e = i.do_step(1e308, 1e308).unwrap_err();
    assert!(e.message.contains("not a finite time"), "{}", e.message);
    assert_eq!(i.time(), 1e308);
}

#[test]
fn a_huge_step_does_not_widen_the_check_of_the_communication_point() {
    let mut i = instance();
    i.setup_experiment(None, 0.0, None).unwrap();
    i.enter_initialization_mode().unwrap();
    i.exit_initialization_mode().unwrap();
    let e = i.do_step(1e290, 1e300).unwrap_err();
    assert!(
        e.message.contains("is not the FMU's time 0"),
        "{}",
        e.message
    );
    // Round-off of t_k = t_0 + k h is still accepted.
    i.do_step(0.0, 0.1).unwrap();
    i.do_step(0.1 + 1e-12, 0.1).unwrap();
}

#[test]
fn a_forged_state_with_an_integer_outside_its_range_is_refused() {
    let mut i = initialized_of::<Blowup>(10.0);
    let s = i.get_state(std::ptr::null_mut()).unwrap();
    let bytes = i.serialize_state(s).unwrap();
    // Header (28), phase (4), time (8), initialized (1), start time (8), stop time Some(10)
    // (9), tolerance None (1), the reals (length 8, 'gain' and 'y' 16), the integers' length
    // (8): then 'segments'.
    let first_integer = 28 + 4 + 8 + 1 + 8 + 9 + 1 + 8 + 16 + 8;
    assert_eq!(
        i32::from_le_bytes(bytes[first_integer..first_integer + 4].try_into().unwrap()),
        3
    );
    let e = refusal_of_forged(&mut i, bytes, first_integer, &67i32.to_le_bytes());
    assert!(
        e.contains("'segments' = 67 is not a finite value in its range"),
        "{e}"
    );
    i.free_state(s).unwrap();
}
