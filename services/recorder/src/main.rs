//! `henre-recorder`: records every topic of the deployment at full rate to MCAP.
//!
//! `henre-recorder --deployment FILE (--out FILE.mcap | --out-dir DIR)`. Stop it with SIGTERM/SIGINT (the launcher
//! stops it after every other process, so it sees the last samples); the file is finished with
//! its summary then. In lockstep it is clocked by the plant's sensor frame and its heartbeat
//! paces the plant (`lockstep_recorder_window`).

use std::path::PathBuf;

use anyhow::Context;
use henre_recorder::{Recorder, RecorderConfig};
use henre_runlog::mcap::{LogWriter, Recorded};
use henre_runtime::{Runtime, Tap, usage_error};
use henre_shared_types::{
    CylinderCommand, HapticCommand, HapticFeedback, Heartbeat, PlantInputs, PlantTruth, SafetyState, SensorFrame,
    ServiceId, ServiceState, ValveCommand, topic,
};
use henre_valve_io::plant_host::SimPlantSection;
use henre_watchdog::WatchdogConfig;

/// Tap buffer: in lockstep the plant runs at most `lockstep_recorder_window` (≤ 64) ticks ahead.
const TAP: usize = 512;

struct Taps {
    inputs: Tap<PlantInputs>,
    haptic: Tap<HapticCommand>,
    feedback: Tap<HapticFeedback>,
    cylinder: Tap<CylinderCommand>,
    valve: Tap<ValveCommand>,
    sensors: Tap<SensorFrame>,
    heartbeat: Tap<Heartbeat>,
    safety: Tap<SafetyState>,
    plant: Tap<SensorFrame>,
    truth: Tap<PlantTruth>,
}

impl Taps {
    /// Drain `PLANT_INPUTS` first (it bounds what is complete), then every other topic.
    fn drain<W: std::io::Write + std::io::Seek>(&mut self, rec: &mut Recorder<W>) -> anyhow::Result<usize> {
        let mut n = self.inputs.drain(|s| rec.offer(Recorded::PlantInputs(*s)))?;
        n += self.haptic.drain(|s| rec.offer(Recorded::HapticCommand(*s)))?;
        n += self.feedback.drain(|s| rec.offer(Recorded::HapticFeedback(*s)))?;
        n += self.cylinder.drain(|s| rec.offer(Recorded::CylinderCommand(*s)))?;
        n += self.valve.drain(|s| rec.offer(Recorded::ValveCommand(*s)))?;
        n += self.sensors.drain(|s| rec.offer(Recorded::SensorFrame(*s)))?;
        n += self.heartbeat.drain(|s| rec.offer(Recorded::Heartbeat(*s)))?;
        n += self.safety.drain(|s| rec.offer(Recorded::SafetyState(*s)))?;
        n += self.plant.drain(|s| rec.offer(Recorded::PlantSensors(*s)))?;
        n += self.truth.drain(|s| rec.offer(Recorded::PlantTruth(*s)))?;
        Ok(n)
    }
}

fn main() -> std::process::ExitCode {
    // a configuration error exits 78 (EX_CONFIG): the launcher and systemd do not restart it
    henre_runtime::exit_status(run())
}

fn run() -> anyhow::Result<()> {
    let rt = Runtime::start(ServiceId::Recorder)?;
    let mut out: Option<PathBuf> = None;
    let mut it = rt.args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--out" => {
                out = Some(PathBuf::from(it.next().ok_or_else(|| usage_error("henre-recorder: --out needs a file"))?))
            }
            "--out-dir" => {
                // one file per start, so a restarted recorder never overwrites a recording
                let dir =
                    PathBuf::from(it.next().ok_or_else(|| usage_error("henre-recorder: --out-dir needs a directory"))?);
                let secs =
                    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
                out = Some(dir.join(format!("henre-{secs}-{}.mcap", std::process::id())));
            }
            other => {
                return Err(usage_error(format!(
                    "henre-recorder: unknown option {other:?} (known: --out FILE.mcap, --out-dir DIR)"
                ))
                .into());
            }
        }
    }
    let out = out.ok_or_else(|| usage_error("henre-recorder: pass --out FILE.mcap or --out-dir DIR"))?;
    let cfg: RecorderConfig = rt.section()?;
    let ls = rt.is_lockstep();
    let wd: WatchdogConfig = rt.file.section(ServiceId::Watchdog)?;
    let plant: SimPlantSection = rt.file.section(ServiceId::SimPlant)?;
    let sources = wd.required_mask(&rt.file) | ServiceId::Watchdog.bit() | ServiceId::SimPlant.bit();
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let writer = LogWriter::create(&out, cfg.compression()?)?;
    let mut rec = Recorder::new(writer, ls, rt.file.period_ns(), sources, plant.ticks, cfg.reorder_ms);
    let ipc = &rt.ipc;
    let mut taps = Taps {
        inputs: ipc.tap(topic::PLANT_INPUTS, TAP)?,
        haptic: ipc.tap(topic::HAPTIC_COMMAND, TAP)?,
        feedback: ipc.tap(topic::HAPTIC_FEEDBACK, TAP)?,
        cylinder: ipc.tap(topic::CYLINDER_COMMAND, TAP)?,
        valve: ipc.tap(topic::VALVE_COMMAND, TAP)?,
        sensors: ipc.tap(topic::SENSOR_FRAME, TAP)?,
        heartbeat: ipc.tap(topic::HEARTBEAT, TAP)?,
        safety: ipc.tap(topic::SAFETY_STATE, TAP)?,
        plant: ipc.tap(topic::PLANT_SENSORS, TAP)?,
        truth: ipc.tap(topic::PLANT_TRUTH, TAP)?,
    };
    let mut clock = ipc.input::<SensorFrame>(topic::PLANT_SENSORS, 0)?.trigger_if(ls);
    let mut cycle = rt.cycle()?;
    rt.ready();
    tracing::info!(out = %out.display(), lockstep = ls, "recording");
    while cycle.next(&mut [&mut clock])?.is_some() {
        taps.drain(&mut rec)?;
        rec.flush()?;
        cycle.set_state(ServiceState::Healthy);
    }
    taps.drain(&mut rec)?;
    let dropped = rec.dropped();
    let (_, n) = rec.finish()?;
    tracing::info!(out = %out.display(), messages = n, dropped_after_last_tick = dropped, "recording finished");
    Ok(())
}
