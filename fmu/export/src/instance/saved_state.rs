//! Saved FMU states: what fmi2GetFMUstate keeps (a per-instance set of live pointers, so that
//! foreign pointers are refused) and fmi2SerializeFMUstate writes (magic, format version, GUID
//! hash, length, bincode payload, checksum).
use super::{CallResult, Failure, Instance, Phase};
use crate::ffi::*;
use crate::model::Model;
use crate::variable::{Values, VarType};
use serde::{Deserialize, Serialize};

/// What fmi2GetFMUstate saves and fmi2SerializeFMUstate writes.
#[derive(Clone, Serialize, Deserialize)]
pub struct SavedState<S> {
    phase: Phase,
    time: f64,
    initialized: bool,
    start_time: f64,
    stop_time: Option<f64>,
    tolerance: Option<f64>,
    values: Values,
    /// Outputs still to follow inputs set before the save, and on-demand outputs still to be
    /// computed: the restored instance computes them when read, from the restored model.
    dirty: bool,
    on_demand_stale: bool,
    model: S,
}

const STATE_MAGIC: &[u8; 8] = b"MSKFMUST";
/// Raised whenever a model's snapshot layout changes (3: ElbowPlant's learned first step;
/// 4: where ArmPlant's Jacobian posture part was taken; 5: ArmPlant's carried start).
const STATE_FORMAT_VERSION: u32 = 5;
const STATE_HEADER_LEN: usize = 8 + 4 + 8 + 8;

fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        hash ^= u64::from(*b);
        hash = hash.wrapping_mul(0x0000_0100_0000_01b3);
    }
    hash
}

impl<M: Model> Instance<M> {
    fn save(&self) -> SavedState<M::Snapshot> {
        SavedState {
            phase: self.phase,
            time: self.time,
            initialized: self.initialized,
            start_time: self.context.start_time,
            stop_time: self.context.stop_time,
            tolerance: self.context.tolerance,
            values: self.values.clone(),
            dirty: self.dirty,
            on_demand_stale: self.on_demand_stale,
            model: self.model.snapshot(),
        }
    }

    /// fmi2GetFMUstate: a new state, or `existing` overwritten when it is one of ours.
    pub fn get_state(&mut self, existing: fmi2FMUstate) -> CallResult<fmi2FMUstate> {
        const F: &str = "fmi2GetFMUstate";
        self.expect_phase(
            F,
            &[
                Phase::Instantiated,
                Phase::InitializationMode,
                Phase::StepComplete,
                Phase::StepFailed,
                Phase::Terminated,
            ],
        )?;
        let saved = self.save();
        if existing.is_null() {
            let ptr = Box::into_raw(Box::new(saved));
            self.live_states.insert(ptr as usize);
            return Ok(ptr.cast());
        }
        let slot = self.own_state(F, existing)?;
        *slot = saved;
        Ok(existing)
    }

    fn own_state(
        &mut self,
        function: &str,
        state: fmi2FMUstate,
    ) -> CallResult<&mut SavedState<M::Snapshot>> {
        if state.is_null() || !self.live_states.contains(&(state as usize)) {
            return Err(Failure::error(format!(
                "{function}: {state:p} is not an FMU state of this instance (made by its fmi2GetFMUstate or fmi2DeSerializeFMUstate and not yet freed)"
            )));
        }
        // SAFETY: the address is one we made with Box::into_raw and have not freed.
        Ok(unsafe { &mut *state.cast::<SavedState<M::Snapshot>>() })
    }

    fn restore(&mut self, saved: &SavedState<M::Snapshot>) -> CallResult {
        self.phase = saved.phase;
        self.time = saved.time;
        self.initialized = saved.initialized;
        self.context.start_time = saved.start_time;
        self.context.stop_time = saved.stop_time;
        self.context.tolerance = saved.tolerance;
        self.values.clone_from(&saved.values);
        self.dirty = saved.dirty;
        self.on_demand_stale = saved.on_demand_stale;
        if !saved.initialized {
            // Saved before fmi2ExitInitializationMode: the model is built from these values
            // when the instance next initializes, which may refuse a combination of them; the
            // restore must not (each value was accepted when the state was saved).
            return Ok(());
        }
        self.model.restore(&self.values, &saved.model).map_err(|e| {
            Failure::error(format!(
                "fmi2SetFMUstate: the model cannot restore the state: {e}"
            ))
        })
    }

    pub fn set_state(&mut self, state: fmi2FMUstate) -> CallResult {
        let saved = self.own_state("fmi2SetFMUstate", state)?.clone();
        self.restore(&saved)
    }

    pub fn free_state(&mut self, state: fmi2FMUstate) -> CallResult {
        if state.is_null() {
            return Ok(());
        }
        self.own_state("fmi2FreeFMUstate", state)?;
        self.live_states.remove(&(state as usize));
        // SAFETY: made by Box::into_raw in get_state or deserialize_state, removed from the set.
        drop(unsafe { Box::from_raw(state.cast::<SavedState<M::Snapshot>>()) });
        Ok(())
    }

    /// The bytes of fmi2SerializeFMUstate: magic, format version, GUID hash, payload length,
    /// payload (bincode) and an FNV-1a checksum over all that precedes it.
    pub fn serialize_state(&mut self, state: fmi2FMUstate) -> CallResult<Vec<u8>> {
        let guid_hash = fnv1a64(self.guid.as_bytes());
        let saved = self.own_state("fmi2SerializeFMUstate", state)?;
        let payload = bincode::serialize(saved)
            .map_err(|e| Failure::error(format!("fmi2SerializeFMUstate: {e}")))?;
        let mut bytes = Vec::with_capacity(STATE_HEADER_LEN + payload.len() + 8);
        bytes.extend_from_slice(STATE_MAGIC);
        bytes.extend_from_slice(&STATE_FORMAT_VERSION.to_le_bytes());
        bytes.extend_from_slice(&guid_hash.to_le_bytes());
        bytes.extend_from_slice(&(payload.len() as u64).to_le_bytes());
        bytes.extend_from_slice(&payload);
        let checksum = fnv1a64(&bytes);
        bytes.extend_from_slice(&checksum.to_le_bytes());
        Ok(bytes)
    }

    pub fn deserialize_state(
        &mut self,
        bytes: &[u8],
        existing: fmi2FMUstate,
    ) -> CallResult<fmi2FMUstate> {
        const F: &str = "fmi2DeSerializeFMUstate";
        let bad = |why: &str| {
            Failure::error(format!(
                "{F}: the {} bytes are not a state of this FMU: {why}",
                bytes.len()
            ))
        };
        if bytes.len() < STATE_HEADER_LEN + 8 {
            return Err(bad("too short for the header"));
        }
        if &bytes[..8] != STATE_MAGIC {
            return Err(bad("wrong magic number"));
        }
        let u32_at = |i: usize| u32::from_le_bytes(bytes[i..i + 4].try_into().unwrap_or_default());
        let u64_at = |i: usize| u64::from_le_bytes(bytes[i..i + 8].try_into().unwrap_or_default());
        if u32_at(8) != STATE_FORMAT_VERSION {
            return Err(bad("unknown format version"));
        }
        if u64_at(12) != fnv1a64(self.guid.as_bytes()) {
            return Err(bad("it was saved by another FMU (GUID differs)"));
        }
        let payload_len = u64_at(20);
        if payload_len != (bytes.len() - STATE_HEADER_LEN - 8) as u64 {
            return Err(bad("truncated or extended (length field does not match)"));
        }
        let body_end = bytes.len() - 8;
        if u64_at(body_end) != fnv1a64(&bytes[..body_end]) {
            return Err(bad("corrupted (checksum does not match)"));
        }
        use bincode::Options;
        let saved: SavedState<M::Snapshot> = bincode::options()
            .with_fixint_encoding()
            .with_limit(payload_len)
            .deserialize(&bytes[STATE_HEADER_LEN..body_end])
            .map_err(|e| bad(&format!("undecodable payload ({e})")))?;
        let expected = self.declaration.start_values();
        if saved.values.reals.len() != expected.reals.len()
            || saved.values.integers.len() != expected.integers.len()
            || saved.values.booleans.len() != expected.booleans.len()
            || saved.values.strings.len() != expected.strings.len()
        {
            return Err(bad("its variables do not match this FMU's"));
        }
        if !saved.time.is_finite() || !saved.start_time.is_finite() {
            return Err(bad("its time is not a finite number"));
        }
        for v in &self.declaration.variables {
            // Integers too: a model may index by one (ReferenceSignal's `segments`).
            let x = match v.var_type {
                VarType::Real => saved.values.reals[v.slot],
                VarType::Integer => f64::from(saved.values.integers[v.slot]),
                _ => continue,
            };
            let outside = v.min.is_some_and(|lo| x < lo) || v.max.is_some_and(|hi| x > hi);
            if !x.is_finite() || outside {
                return Err(bad(&format!(
                    "'{}' = {x} is not a finite value in its range",
                    v.name
                )));
            }
        }
        if existing.is_null() {
            let ptr = Box::into_raw(Box::new(saved));
            self.live_states.insert(ptr as usize);
            Ok(ptr.cast())
        } else {
            *self.own_state(F, existing)? = saved;
            Ok(existing)
        }
    }
}
