//! `henre-watchdog`: the safety service process. Watches every required service's heartbeat and
//! primary output, publishes the [`SafetyState`] verdict every cycle (1 kHz) and runs iceoryx2
//! dead-node cleanup on a side thread.
//!
//! Lockstep: clocked by the sensor frame of tick k; reads the heartbeats and outputs of tick k−1
//! (awaited), so the verdict is deterministic.

use std::time::Duration;

use anyhow::Context;
use henre_runtime::Runtime;
use henre_shared_types::{
    CylinderCommand, HapticCommand, Heartbeat, SafetyState, SensorFrame, ServiceId, ServiceState, ValveCommand, topic,
};
use henre_watchdog::{WATCHABLE, Watchdog, WatchdogConfig};

fn main() -> std::process::ExitCode {
    // a configuration error exits 78 (EX_CONFIG): the launcher and systemd do not restart it
    henre_runtime::exit_status(run())
}

fn run() -> anyhow::Result<()> {
    let rt = Runtime::start(ServiceId::Watchdog)?;
    let cfg: WatchdogConfig = rt.section()?;
    let required = cfg.required_mask(&rt.file);
    let ls = rt.is_lockstep();
    let params = cfg.params(rt.file.deployment.rate_hz, required);
    let mut wd = Watchdog::new(params);
    let needs = |s: ServiceId| ls && required & s.bit() != 0;

    let ipc = &rt.ipc;
    let mut sensors = ipc.input::<SensorFrame>(topic::SENSOR_FRAME, 0)?.trigger_if(ls);
    let mut heartbeats = ipc.multi_input::<Heartbeat>(topic::HEARTBEAT, 1, 256)?;
    if ls {
        heartbeats.set_awaited(required);
    }
    let mut haptic = ipc.input::<HapticCommand>(topic::HAPTIC_COMMAND, 1)?.awaited_if(needs(ServiceId::Haptic));
    let mut cylinder = ipc.input::<CylinderCommand>(topic::CYLINDER_COMMAND, 1)?.awaited_if(needs(ServiceId::Planner));
    let mut valve = ipc.input::<ValveCommand>(topic::VALVE_COMMAND, 1)?.awaited_if(needs(ServiceId::Supervisor));
    let mut plant = ipc.input::<SensorFrame>(topic::PLANT_SENSORS, 0)?.awaited_if(needs(ServiceId::SimPlant));
    let mut out = ipc.output::<SafetyState>(topic::SAFETY_STATE, ServiceId::Watchdog)?;

    let _cleanup = rt
        .spawn_dead_node_cleanup(Duration::from_millis(u64::from(cfg.cleanup_period_ms)))
        .context("starting the dead-node cleanup thread")?;
    let hold_events = rt.telemetry.counter("hold_events");
    let invalid_heartbeats = rt.telemetry.counter("invalid_heartbeats");
    let watched: Vec<&str> = WATCHABLE.iter().filter(|s| required & s.bit() != 0).map(|s| s.name()).collect();
    tracing::info!(?watched, ?params, "watching");

    let mut cycle = rt.cycle()?;
    rt.ready();
    while let Some(tick) =
        cycle.next(&mut [&mut sensors, &mut heartbeats, &mut haptic, &mut cylinder, &mut valve, &mut plant])?
    {
        for s in WATCHABLE {
            if let Some(h) = heartbeats.get(s, &tick) {
                wd.observe_heartbeat(h);
            }
        }
        if let Some(s) = haptic.get(&tick) {
            wd.observe_output(ServiceId::Haptic, &s.header);
        }
        if let Some(s) = cylinder.get(&tick) {
            wd.observe_output(ServiceId::Planner, &s.header);
        }
        if let Some(s) = valve.get(&tick) {
            wd.observe_output(ServiceId::Supervisor, &s.header);
        }
        if let Some(s) = sensors.get(&tick) {
            wd.observe_output(ServiceId::ValveIo, &s.header);
        }
        if let Some(s) = plant.get(&tick) {
            wd.observe_output(ServiceId::SimPlant, &s.header);
        }
        let mut verdict = wd.step(tick.k);
        out.publish(&mut verdict, &tick, 0)?;
        hold_events.set(wd.hold_events());
        invalid_heartbeats.set(wd.invalid_heartbeats());
        cycle.set_state(ServiceState::Healthy);
    }
    tracing::info!(hold_events = wd.hold_events(), "watchdog stopped");
    Ok(())
}
