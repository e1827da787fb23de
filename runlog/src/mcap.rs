//! MCAP recording of the IPC topics (DESIGN §6): writing, with schemas, and reading back.
//!
//! **Encoding.** Every message is a JSON object (`message_encoding = "json"`) described by a JSON
//! Schema (`schema encoding = "jsonschema"`) named after the sample type (`henre.SensorFrame`).
//! This is the encoding Foxglove and the `mcap` CLI understand without plugins, every field keeps
//! its name and unit suffix, and it needs no code generation. Numbers are written in Rust's
//! shortest round-trip form, so reading back gives the same `f64` bits; a non-finite value (a
//! channel a machine does not measure) is written as `null` and read back as NaN. Field names
//! and nesting mirror the `#[repr(C)]` structs of `henre-shared-types`, with the header as a
//! nested `header` object. One channel per topic of `topic::ALL`, the topic name as channel
//! topic.
//!
//! **Times.** `log_time` = `publish_time` = the sample header's `stamp_ns`: the deployment
//! clock (simulated time in lockstep, `CLOCK_MONOTONIC` in real time), so a lockstep recording
//! is a function of the seed only. `sequence` is the header's `seq` (low 32 bits).
//!
//! **Heartbeat.** The publisher's process id is not recorded (it is a property of the process,
//! not of the run, and would make two identical runs differ).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::{Seek, Write};
use std::path::Path;

use henre_shared_types as st;
use serde_json::{Value, json};
use st::{SampleHeader, topic};

/// MCAP read/write errors.
#[derive(Debug, thiserror::Error)]
pub enum McapLogError {
    #[error("mcap: {0}")]
    Mcap(#[from] mcap::McapError),
    #[error("{path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("message {index} on `{topic}`: {message}")]
    Decode { topic: String, index: usize, message: String },
    #[error("unknown topic index {0}")]
    UnknownTopic(usize),
}

/// A field of a recorded sample: JSON text out, JSON value in, JSON Schema.
pub trait JsonField: Sized {
    fn write_json(&self, out: &mut String);
    fn read_json(v: &Value) -> Option<Self>;
    fn schema() -> Value;
}

impl JsonField for f64 {
    fn write_json(&self, out: &mut String) {
        if self.is_finite() {
            let _ = write!(out, "{self:?}");
        } else {
            out.push_str("null");
        }
    }
    fn read_json(v: &Value) -> Option<Self> {
        match v {
            Value::Null => Some(f64::NAN),
            v => v.as_f64(),
        }
    }
    fn schema() -> Value {
        json!({ "type": ["number", "null"] })
    }
}

impl JsonField for u32 {
    fn write_json(&self, out: &mut String) {
        let _ = write!(out, "{self}");
    }
    fn read_json(v: &Value) -> Option<Self> {
        v.as_u64().and_then(|x| u32::try_from(x).ok())
    }
    fn schema() -> Value {
        json!({ "type": "integer", "minimum": 0 })
    }
}

impl JsonField for u64 {
    fn write_json(&self, out: &mut String) {
        let _ = write!(out, "{self}");
    }
    fn read_json(v: &Value) -> Option<Self> {
        v.as_u64()
    }
    fn schema() -> Value {
        json!({ "type": "integer", "minimum": 0 })
    }
}

impl<T: JsonField + Copy + Default, const N: usize> JsonField for [T; N] {
    fn write_json(&self, out: &mut String) {
        out.push('[');
        for (i, x) in self.iter().enumerate() {
            if i > 0 {
                out.push(',');
            }
            x.write_json(out);
        }
        out.push(']');
    }
    fn read_json(v: &Value) -> Option<Self> {
        let a = v.as_array()?;
        if a.len() != N {
            return None;
        }
        let mut r = [T::default(); N];
        for (x, v) in r.iter_mut().zip(a) {
            *x = T::read_json(v)?;
        }
        Some(r)
    }
    fn schema() -> Value {
        json!({ "type": "array", "items": T::schema(), "minItems": N, "maxItems": N })
    }
}

macro_rules! json_object {
    ($t:ty, $name:literal { $($f:ident),* $(,)? } skip { $($skip:ident),* }) => {
        impl JsonField for $t {
            fn write_json(&self, out: &mut String) {
                out.push('{');
                let mut _first = true;
                $(
                    if !_first { out.push(','); }
                    _first = false;
                    out.push_str(concat!("\"", stringify!($f), "\":"));
                    self.$f.write_json(out);
                )*
                out.push('}');
            }
            fn read_json(v: &Value) -> Option<Self> {
                let o = v.as_object()?;
                #[allow(clippy::needless_update)]
                Some(Self { $($f: JsonField::read_json(o.get(stringify!($f))?)?,)* $($skip: Default::default(),)* ..Default::default() })
            }
            fn schema() -> Value {
                let mut props = serde_json::Map::new();
                $( props.insert(stringify!($f).to_string(), field_schema(|s: &$t| &s.$f)); )*
                json!({ "title": $name, "type": "object", "properties": props, "required": [$(stringify!($f)),*] })
            }
        }
    };
}

/// The schema of a field, its type named by an accessor (used by the macro above).
fn field_schema<S, F: JsonField>(_field: impl Fn(&S) -> &F) -> Value {
    F::schema()
}

json_object!(SampleHeader, "henre.SampleHeader" { schema_version, source, seq, tick, stamp_ns, origin_ns } skip {});
json_object!(st::HapticCommand, "henre.HapticCommand" { header, task_position, task_velocity, device_pose, mode, controller, flags } skip {});
json_object!(st::HapticFeedback, "henre.HapticFeedback" {
    header, coupling_force, bucket_pose, bucket_force, feedforward_force, beta, active_constraints, flags
} skip {});
json_object!(st::CylinderCommand, "henre.CylinderCommand" { header, position, velocity, mode } skip {});
json_object!(st::ValveCommand, "henre.ValveCommand" {
    header, spool_voltage, relief_voltage, gamma, p_sd_raw_pa, p_sd_mwmf_pa, flow_command_m3s, v_dc_star
} skip {});
json_object!(st::SensorFrame, "henre.SensorFrame" {
    header, position, cap_pressure_pa, rod_pressure_pa, spool_position_m, supply_pressure_pa,
    load_sense_pressure_pa, pump_flow_m3s, oil_temperature_c, load_cell_n, valid, enable_line
} skip {});
json_object!(st::Heartbeat, "henre.Heartbeat" { header, state, cycles, deadline_misses, input_faults } skip { pid });
json_object!(st::SafetyState, "henre.SafetyState" { header, hold, enable_line, reason, late_services, hold_events } skip {});
json_object!(st::PlantInputs, "henre.PlantInputs" { header, spool_voltage, relief_voltage, pump_speed, enable } skip {});
json_object!(st::PlantTruth, "henre.PlantTruth" {
    header, joint_position, joint_velocity, bucket_force, object_force_n, bucket_volume_m3,
    removed_volume_m3, pile_volume_m3, soil_contact, object_contact, valves_powered, ground_known,
    ground_z_under_tip_m
} skip {});

/// One recorded sample, typed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Recorded {
    HapticCommand(st::HapticCommand),
    HapticFeedback(st::HapticFeedback),
    CylinderCommand(st::CylinderCommand),
    ValveCommand(st::ValveCommand),
    SensorFrame(st::SensorFrame),
    Heartbeat(st::Heartbeat),
    SafetyState(st::SafetyState),
    PlantInputs(st::PlantInputs),
    PlantSensors(st::SensorFrame),
    PlantTruth(st::PlantTruth),
}

impl Recorded {
    /// The header of the sample.
    pub fn header(&self) -> &SampleHeader {
        match self {
            Recorded::HapticCommand(s) => &s.header,
            Recorded::HapticFeedback(s) => &s.header,
            Recorded::CylinderCommand(s) => &s.header,
            Recorded::ValveCommand(s) => &s.header,
            Recorded::SensorFrame(s) | Recorded::PlantSensors(s) => &s.header,
            Recorded::Heartbeat(s) => &s.header,
            Recorded::SafetyState(s) => &s.header,
            Recorded::PlantInputs(s) => &s.header,
            Recorded::PlantTruth(s) => &s.header,
        }
    }

    /// Index of its topic in `topic::ALL`.
    pub fn topic_index(&self) -> usize {
        match self {
            Recorded::HapticCommand(_) => 0,
            Recorded::HapticFeedback(_) => 1,
            Recorded::CylinderCommand(_) => 2,
            Recorded::ValveCommand(_) => 3,
            Recorded::SensorFrame(_) => 4,
            Recorded::Heartbeat(_) => 5,
            Recorded::SafetyState(_) => 6,
            Recorded::PlantInputs(_) => 7,
            Recorded::PlantSensors(_) => 8,
            Recorded::PlantTruth(_) => 9,
        }
    }

    /// JSON text of the sample (the message data).
    pub fn to_json(&self, out: &mut String) {
        match self {
            Recorded::HapticCommand(s) => s.write_json(out),
            Recorded::HapticFeedback(s) => s.write_json(out),
            Recorded::CylinderCommand(s) => s.write_json(out),
            Recorded::ValveCommand(s) => s.write_json(out),
            Recorded::SensorFrame(s) | Recorded::PlantSensors(s) => s.write_json(out),
            Recorded::Heartbeat(s) => s.write_json(out),
            Recorded::SafetyState(s) => s.write_json(out),
            Recorded::PlantInputs(s) => s.write_json(out),
            Recorded::PlantTruth(s) => s.write_json(out),
        }
    }

    /// Decode the message data of topic `index`.
    pub fn from_json(index: usize, v: &Value) -> Option<Self> {
        Some(match index {
            0 => Recorded::HapticCommand(JsonField::read_json(v)?),
            1 => Recorded::HapticFeedback(JsonField::read_json(v)?),
            2 => Recorded::CylinderCommand(JsonField::read_json(v)?),
            3 => Recorded::ValveCommand(JsonField::read_json(v)?),
            4 => Recorded::SensorFrame(JsonField::read_json(v)?),
            5 => Recorded::Heartbeat(JsonField::read_json(v)?),
            6 => Recorded::SafetyState(JsonField::read_json(v)?),
            7 => Recorded::PlantInputs(JsonField::read_json(v)?),
            8 => Recorded::PlantSensors(JsonField::read_json(v)?),
            9 => Recorded::PlantTruth(JsonField::read_json(v)?),
            _ => return None,
        })
    }
}

/// The JSON Schema of topic `index` of `topic::ALL`.
pub fn schema_of(index: usize) -> Option<Value> {
    Some(match index {
        0 => st::HapticCommand::schema(),
        1 => st::HapticFeedback::schema(),
        2 => st::CylinderCommand::schema(),
        3 => st::ValveCommand::schema(),
        4 | 8 => st::SensorFrame::schema(),
        5 => st::Heartbeat::schema(),
        6 => st::SafetyState::schema(),
        7 => st::PlantInputs::schema(),
        9 => st::PlantTruth::schema(),
        _ => return None,
    })
}

/// Chunk compression of a recording.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Compression {
    None,
    Zstd,
    Lz4,
}

/// Writes a recording: one schema and one channel per topic, messages in the order given.
pub struct LogWriter<W: Write + Seek> {
    w: mcap::Writer<W>,
    channels: [u16; 10],
    buf: String,
    messages: u64,
}

impl LogWriter<std::io::BufWriter<std::fs::File>> {
    /// Create `path` (truncating).
    pub fn create(path: &Path, compression: Compression) -> Result<Self, McapLogError> {
        let f = std::fs::File::create(path)
            .map_err(|source| McapLogError::Io { path: path.display().to_string(), source })?;
        Self::new(std::io::BufWriter::new(f), compression)
    }
}

impl<W: Write + Seek> LogWriter<W> {
    pub fn new(w: W, compression: Compression) -> Result<Self, McapLogError> {
        let c = match compression {
            Compression::None => None,
            Compression::Zstd => Some(mcap::Compression::Zstd),
            Compression::Lz4 => Some(mcap::Compression::Lz4),
        };
        let mut w = mcap::WriteOptions::new().compression(c).profile("").library("henre-runlog").create(w)?;
        let mut channels = [0u16; 10];
        let mut schema_ids: BTreeMap<&str, u16> = BTreeMap::new();
        for (i, (name, ty)) in topic::ALL.iter().enumerate() {
            let sid = match schema_ids.get(ty) {
                Some(id) => *id,
                None => {
                    let schema = schema_of(i).ok_or(McapLogError::UnknownTopic(i))?;
                    let data = serde_json::to_vec(&schema).map_err(|e| McapLogError::Decode {
                        topic: name.to_string(),
                        index: 0,
                        message: e.to_string(),
                    })?;
                    let id = w.add_schema(&format!("henre.{ty}"), "jsonschema", &data)?;
                    schema_ids.insert(ty, id);
                    id
                }
            };
            channels[i] = w.add_channel(sid, name, "json", &BTreeMap::new())?;
        }
        Ok(Self { w, channels, buf: String::with_capacity(2048), messages: 0 })
    }

    /// Write one sample on its topic; log time = its header's `stamp_ns`.
    pub fn write(&mut self, s: &Recorded) -> Result<(), McapLogError> {
        self.buf.clear();
        s.to_json(&mut self.buf);
        let h = s.header();
        let header = mcap::records::MessageHeader {
            channel_id: self.channels[s.topic_index()],
            sequence: h.seq as u32,
            log_time: h.stamp_ns,
            publish_time: h.stamp_ns,
        };
        self.w.write_to_known_channel(&header, self.buf.as_bytes())?;
        self.messages += 1;
        Ok(())
    }

    pub fn messages(&self) -> u64 {
        self.messages
    }

    /// Write the summary and flush.
    pub fn finish(mut self) -> Result<W, McapLogError> {
        self.w.finish()?;
        Ok(self.w.into_inner())
    }
}

/// Read every message of a recording (any topic of `topic::ALL`; others are skipped) in file
/// order.
pub fn read_bytes(bytes: &[u8]) -> Result<Vec<Recorded>, McapLogError> {
    let mut out = Vec::new();
    for (i, m) in mcap::MessageStream::new(bytes)?.enumerate() {
        let m = m?;
        let Some(idx) = topic::ALL.iter().position(|(t, _)| *t == m.channel.topic) else { continue };
        let v: Value = serde_json::from_slice(&m.data).map_err(|e| McapLogError::Decode {
            topic: m.channel.topic.clone(),
            index: i,
            message: e.to_string(),
        })?;
        let r = Recorded::from_json(idx, &v).ok_or_else(|| McapLogError::Decode {
            topic: m.channel.topic.clone(),
            index: i,
            message: "fields do not match the schema".into(),
        })?;
        out.push(r);
    }
    Ok(out)
}

/// Read a recording file.
pub fn read_file(path: &Path) -> Result<Vec<Recorded>, McapLogError> {
    let bytes = std::fs::read(path).map_err(|source| McapLogError::Io { path: path.display().to_string(), source })?;
    read_bytes(&bytes)
}

/// What [`export_csv`] wrote.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ExportSummary {
    /// Rows written (ticks with a sensor frame).
    pub rows: u64,
    pub first_tick: u64,
    pub last_tick: u64,
    /// Ticks between the first and last row without a sensor frame (skipped).
    pub missing_ticks: u64,
}

/// Join a recording by tick into the documented CSV run log ([`crate::csv`]), the convention of
/// the batch runner: row k holds what the plant measured at tick k (the sensor frame valve-io
/// published, else the plant's own) and the truth of tick k, with the inputs the plant applied
/// to get there — valve-io's plant inputs of tick k − 1 — and the valve command, cylinder
/// reference and task reference (the operator's `task_position`) of tick k − 1. Fields of
/// topics absent from the recording take their column's documented default (NaN; neutral for
/// the spool voltages). `time_s` = (k − first tick) × `period_s`.
pub fn export_csv(recs: &[Recorded], out: &Path, period_s: f64) -> Result<ExportSummary, McapLogError> {
    use crate::csv::{CsvLogWriter, Group, LogRecord};
    #[derive(Default, Clone, Copy)]
    struct Tick {
        inputs: Option<st::PlantInputs>,
        sensors: Option<st::SensorFrame>,
        plant: Option<st::SensorFrame>,
        valve: Option<st::ValveCommand>,
        cylinder: Option<st::CylinderCommand>,
        haptic: Option<st::HapticCommand>,
        truth: Option<st::PlantTruth>,
    }
    let mut ticks: BTreeMap<u64, Tick> = BTreeMap::new();
    for r in recs {
        let t = ticks.entry(r.header().tick).or_default();
        match r {
            Recorded::PlantInputs(s) => t.inputs = Some(*s),
            Recorded::SensorFrame(s) => t.sensors = Some(*s),
            Recorded::PlantSensors(s) => t.plant = Some(*s),
            Recorded::ValveCommand(s) => t.valve = Some(*s),
            Recorded::CylinderCommand(s) => t.cylinder = Some(*s),
            Recorded::HapticCommand(s) => t.haptic = Some(*s),
            Recorded::PlantTruth(s) => t.truth = Some(*s),
            _ => {}
        }
    }
    let io = |e: crate::csv::RunLogError| McapLogError::Io {
        path: out.display().to_string(),
        source: std::io::Error::other(e.to_string()),
    };
    let mut w = CsvLogWriter::create(out, &[Group::Supervisor, Group::Reference, Group::TaskReference, Group::Truth])
        .map_err(io)?;
    let nan = LogRecord::nan();
    let mut summary = ExportSummary::default();
    let mut first = None;
    let mut prev_tick = None;
    for (&k, t) in &ticks {
        let Some(sensors) = t.sensors.or(t.plant) else { continue };
        let k0 = *first.get_or_insert(k);
        if let Some(p) = prev_tick {
            summary.missing_ticks += k - p - 1;
        }
        prev_tick = Some(k);
        let prev = k.checked_sub(1).and_then(|p| ticks.get(&p)).copied().unwrap_or_default();
        let record = LogRecord {
            time_s: (k - k0) as f64 * period_s,
            inputs: prev.inputs.unwrap_or(nan.inputs),
            sensors,
            valve: prev.valve.unwrap_or(nan.valve),
            reference: prev.cylinder.unwrap_or(nan.reference),
            task_reference: prev.haptic.map_or(nan.task_reference, |h| h.task_position),
            truth: t.truth.unwrap_or(nan.truth),
        };
        w.write(&record).map_err(io)?;
        summary.rows += 1;
        summary.first_tick = k0;
        summary.last_tick = k;
    }
    w.flush().map_err(io)?;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;
    use st::{ServiceId, sensor_bits};

    fn samples() -> Vec<Recorded> {
        let h = |s: ServiceId, seq: u64| SampleHeader {
            seq,
            tick: seq,
            stamp_ns: seq * 1_000_000,
            origin_ns: 7,
            ..SampleHeader::new(s)
        };
        let mut f =
            st::SensorFrame { header: h(ServiceId::ValveIo, 1), valid: sensor_bits::POSITION, ..Default::default() };
        f.position = [0.1, 1.234_567_890_123, -2.5e-9, 1e300];
        f.load_cell_n = [f64::NAN, f64::INFINITY, 3.0];
        let mut v = st::ValveCommand::neutral(ServiceId::Supervisor);
        v.header = h(ServiceId::Supervisor, 2);
        v.flow_command_m3s = [1e-4, -2e-5, 0.0, -0.0];
        let hb = st::Heartbeat {
            header: h(ServiceId::Planner, 3),
            state: 2,
            pid: 4242,
            cycles: 9,
            deadline_misses: 1,
            input_faults: 0,
        };
        let c = st::CylinderCommand {
            header: h(ServiceId::Planner, 4),
            position: [0.1, 0.2, 0.3, 0.4],
            velocity: [0.0; 4],
            mode: [1, 1, 2, 0],
        };
        vec![
            Recorded::SensorFrame(f),
            Recorded::ValveCommand(v),
            Recorded::Heartbeat(hb),
            Recorded::CylinderCommand(c),
            Recorded::PlantSensors(f),
        ]
    }

    fn write(recs: &[Recorded], c: Compression) -> Vec<u8> {
        let mut w = LogWriter::new(std::io::Cursor::new(Vec::new()), c).expect("writer");
        for r in recs {
            w.write(r).expect("write");
        }
        w.finish().expect("finish").into_inner()
    }

    #[test]
    fn round_trip_keeps_every_bit_and_maps_non_finite_to_nan() {
        let recs = samples();
        for c in [Compression::None, Compression::Zstd, Compression::Lz4] {
            let back = read_bytes(&write(&recs, c)).expect("reads back");
            assert_eq!(back.len(), recs.len());
            let (Recorded::SensorFrame(a), Recorded::SensorFrame(b)) = (&recs[0], &back[0]) else { panic!("order") };
            assert_eq!(a.position.map(f64::to_bits), b.position.map(f64::to_bits), "exact f64 round trip");
            assert!(b.load_cell_n[0].is_nan() && b.load_cell_n[1].is_nan() && b.load_cell_n[2] == 3.0);
            assert_eq!(a.header, b.header);
            assert_eq!(recs[1], back[1]);
            assert_eq!(recs[3], back[3]);
            let Recorded::Heartbeat(hb) = back[2] else { panic!("heartbeat") };
            assert_eq!((hb.pid, hb.cycles, hb.deadline_misses), (0, 9, 1), "pid is not recorded");
            assert!(matches!(back[4], Recorded::PlantSensors(_)));
        }
    }

    #[test]
    fn same_messages_give_the_same_bytes() {
        let recs = samples();
        assert_eq!(write(&recs, Compression::Zstd), write(&recs, Compression::Zstd));
    }

    #[test]
    fn schemas_and_channels_are_in_the_file() {
        let bytes = write(&samples(), Compression::Zstd);
        let summary = mcap::Summary::read(&bytes).expect("summary").expect("has a summary");
        let topics: Vec<String> = summary.channels.values().map(|c| c.topic.clone()).collect();
        assert_eq!(topics.len(), 10);
        for (t, _) in topic::ALL {
            assert!(topics.iter().any(|x| x == t), "{t}");
        }
        for c in summary.channels.values() {
            let s = c.schema.as_ref().expect("every channel has a schema");
            assert_eq!((s.encoding.as_str(), c.message_encoding.as_str()), ("jsonschema", "json"));
            let schema: Value = serde_json::from_slice(&s.data).expect("schema is JSON");
            assert_eq!(schema["type"], "object");
            assert!(schema["properties"]["header"]["properties"]["stamp_ns"].is_object());
        }
        // the message JSON is what the schema names
        let mut text = String::new();
        samples()[1].to_json(&mut text);
        let v: Value = serde_json::from_str(&text).expect("valid JSON");
        assert_eq!(v["spool_voltage"][0], 6.0);
        assert_eq!(v["header"]["seq"], 2);
    }

    #[test]
    fn export_joins_by_tick_with_the_applied_inputs_of_the_previous_tick() {
        let h = |s: ServiceId, tick: u64| SampleHeader {
            seq: tick,
            tick,
            stamp_ns: tick * 1_000_000,
            ..SampleHeader::new(s)
        };
        let mut recs = Vec::new();
        for k in 1..=5u64 {
            let mut f = st::SensorFrame {
                header: h(ServiceId::ValveIo, k),
                valid: sensor_bits::POSITION,
                ..Default::default()
            };
            f.position[1] = k as f64;
            recs.push(Recorded::SensorFrame(f));
            let mut p =
                st::PlantInputs { header: h(ServiceId::ValveIo, k), enable: 1, pump_speed: 1.0, ..Default::default() };
            p.spool_voltage = [6.0 + k as f64 * 0.1; 4];
            recs.push(Recorded::PlantInputs(p));
        }
        let dir = std::env::temp_dir().join(format!("henre-export-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let out = dir.join("log.csv");
        let s = export_csv(&recs, &out, 0.001).expect("export");
        assert_eq!((s.rows, s.first_tick, s.last_tick, s.missing_ticks), (5, 1, 5, 0));
        let log = crate::csv::read_log(&out).expect("the export reads back as a run log");
        assert_eq!(log.records.len(), 5);
        let r = &log.records[2];
        assert!((r.time_s - 0.002).abs() < 1e-12);
        assert_eq!(r.sensors.position[1], 3.0, "sensors of tick 3");
        assert!((r.inputs.spool_voltage[0] - 6.2).abs() < 1e-12, "inputs of tick 2 applied at tick 3");
        assert_eq!(
            log.records[0].inputs.spool_voltage[0], 6.0,
            "before the first tick: the documented default (neutral)"
        );
        assert!(log.records[0].valve.gamma.is_nan());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn garbage_is_an_error_not_a_panic() {
        assert!(read_bytes(b"not an mcap file").is_err());
        let mut bytes = write(&samples(), Compression::None);
        let n = bytes.len();
        bytes.truncate(n / 2);
        let _ = read_bytes(&bytes); // error or partial, never a panic
    }
}
