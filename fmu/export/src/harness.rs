//! A model driven through the layer in-process, by variable name: the same checks, state
//! machine, on-demand and feedthrough outputs and saved states as an importer meets, without a
//! shared library, a release build or Python. For a model crate's `cargo test`.
use crate::description;
use crate::export::guid_check;
use crate::instance::{CallResult, Failure, Instance};
use crate::model::Model;
use std::path::Path;

pub struct Harness<M: Model> {
    instance: Instance<M>,
}

impl<M: Model> Harness<M> {
    /// An instance of the model as its default resources configure it.
    pub fn new() -> CallResult<Self> {
        Self::configured(None)
    }

    /// An instance configured by the files of `resources`.
    pub fn configured(resources: Option<&Path>) -> CallResult<Self> {
        let (info, declaration, _) = M::configure(resources).map_err(Failure::error)?;
        let guid = description::guid(&info, &declaration).map_err(Failure::error)?;
        let instance = Instance::new(
            "harness",
            resources.map(Path::to_path_buf),
            guid_check(&guid),
        )?;
        Ok(Harness { instance })
    }

    fn reference(&self, name: &str) -> CallResult<u32> {
        match self.instance.declaration().by_name(name) {
            Some(v) => Ok(v.value_reference),
            None => Err(Failure::error(format!("no variable '{name}'"))),
        }
    }

    /// fmi2SetReal of one variable by name.
    pub fn set(&mut self, name: &str, value: f64) -> CallResult {
        let vr = self.reference(name)?;
        self.instance.set_real(&[vr], &[value])
    }

    /// fmi2GetReal of one variable by name.
    pub fn get(&mut self, name: &str) -> CallResult<f64> {
        let vr = self.reference(name)?;
        let mut out = [0.0];
        self.instance.get_real(&[vr], &mut out)?;
        Ok(out[0])
    }

    /// Setup (start time, no stop time), initialization mode and its exit.
    pub fn initialize(&mut self, start_time: f64) -> CallResult {
        self.instance.setup_experiment(None, start_time, None)?;
        self.instance.enter_initialization_mode()?;
        self.instance.exit_initialization_mode()
    }

    /// fmi2DoStep from the instance's time.
    pub fn step(&mut self, h: f64) -> CallResult {
        let t = self.instance.time();
        self.instance.do_step(t, h)
    }

    /// The instance, for calls the harness does not wrap (states, strings, integers).
    pub fn instance(&mut self) -> &mut Instance<M> {
        &mut self.instance
    }
}
