//! `henre-planner`: the coordinated-motion planner process over iceoryx2.
//!
//! Each cycle: the measured [`SensorFrame`] of tick k (the lockstep clock; in real time the
//! planner wakes on the period boundary and spins briefly for it) and the operator's newest
//! [`HapticCommand`] (tick k in lockstep, where the haptic process is clocked by the same sensor
//! frame) go through [`henre_planner::Planner::step`]; the [`CylinderCommand`] goes to the
//! supervisor and the [`HapticFeedback`] (virtual coupling, Eq. 7.2) back to the haptic process.
//! Both carry `origin_ns` = the sensor frame's stamp (chain latency).
//!
//! Bumpless start: a (re)started planner has no synchronisation; the library's sync stage starts
//! the commanded pose at the *measured* pose and walks it to the handle at ≤ `sync_speed`, so a
//! restart never jumps the commanded position. The heartbeat says `Syncing` until a valid sensor
//! frame and a fresh haptic command have been processed without a fault, then `Healthy` (the
//! watchdog releases its hold only then); a rejected input makes it `Holding`.
//!
//! While the watchdog holds the machine (its verdict of the previous tick), the planner forgets
//! its synchronisation every cycle, so the commanded pose stays at the measured one: when the
//! hold is released (after another service restarted) motion resumes from where the machine
//! stands, catching up with the handle at ≤ `sync_speed` — no jump.
//!
//! Without a haptic command (none yet, or older than [`COMMAND_STALE_TICKS`] ticks: the haptic
//! process is gone) the planner publishes `CylinderMode::Hold` at the measured positions (spools
//! neutral in the supervisor) and forgets its synchronisation, so the next command starts
//! again from the measured pose.
//!
//! The `[planner]` section of the deployment file is the library's `PlannerConfig`; the
//! machine comes from `[deployment].machine` (default: the embedded JD 47).
//!
//! `--stage pass-through` runs a documented stand-in used to measure the IPC cost of the planner
//! hop without its algorithm (`henre bench pipeline --planner pass-through`): every cycle it
//! publishes a cylinder command that holds the measured pose (`CylinderMode::Position`,
//! y_d = the sensor frame's positions, v_d = 0).

use henre_machine::Machine;
use henre_planner::{Planner, PlannerConfig};
use henre_runtime::{Runtime, config_error, usage_error};
use henre_shared_types::{
    CylinderCommand, CylinderMode, HapticCommand, HapticFeedback, SafetyState, SensorFrame, ServiceId, ServiceState,
    sensor_bits, topic,
};

/// A haptic command older than this many ticks is treated as absent (the haptic process died).
pub const COMMAND_STALE_TICKS: u64 = 20;

/// A watchdog verdict older than this many ticks counts as a hold (the watchdog is gone; valve-io
/// and the enable relay are neutral by themselves then).
pub const VERDICT_STALE_TICKS: u64 = 5;

#[derive(Clone, Copy, PartialEq, Eq)]
enum Stage {
    Planner,
    PassThrough,
}

fn hold_at(s: &SensorFrame) -> CylinderCommand {
    CylinderCommand {
        position: s.position,
        velocity: [0.0; 4],
        mode: [CylinderMode::Hold as u32; 4],
        ..CylinderCommand::default()
    }
}

fn main() -> std::process::ExitCode {
    // a configuration error exits 78 (EX_CONFIG): the launcher and systemd do not restart it
    henre_runtime::exit_status(run())
}

fn run() -> anyhow::Result<()> {
    let rt = Runtime::start(ServiceId::Planner)?;
    let mut stage = Stage::Planner;
    let mut it = rt.args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--stage" => {
                stage = match it.next().map(String::as_str) {
                    Some("planner") => Stage::Planner,
                    Some("pass-through") => Stage::PassThrough,
                    other => {
                        return Err(usage_error(format!(
                            "henre-planner: --stage {other:?}: expected \"planner\" or \"pass-through\""
                        ))
                        .into());
                    }
                }
            }
            other => {
                return Err(usage_error(format!(
                    "henre-planner: unknown option {other:?} (known: --stage planner|pass-through)"
                ))
                .into());
            }
        }
    }
    let cfg: PlannerConfig = rt.file.section_as(ServiceId::Planner)?;
    cfg.validate().map_err(|e| rt.file.section_error(ServiceId::Planner, e))?;
    let machine =
        Machine::from_file_or_jd47(rt.file.machine_path().as_deref()).map_err(|e| config_error("machine file", e))?;
    let mut planner = Planner::new(&cfg, &machine).map_err(|e| config_error("[planner] with the machine file", e))?;
    let ls = rt.is_lockstep();
    let ipc = &rt.ipc;
    let mut sensors = ipc.input::<SensorFrame>(topic::SENSOR_FRAME, 0)?.awaited().trigger_if(ls);
    // lockstep: the haptic command of tick k (the haptic process is clocked by the same frame);
    // real time: the newest one, not waited for
    let mut haptic = ipc.input::<HapticCommand>(topic::HAPTIC_COMMAND, 0)?.awaited_if(ls);
    // the watchdog's verdict of the previous tick (awaited in lockstep: deterministic)
    let mut safety = ipc.input::<SafetyState>(topic::SAFETY_STATE, 1)?.awaited_if(ls);
    let mut out = ipc.output::<CylinderCommand>(topic::CYLINDER_COMMAND, ServiceId::Planner)?;
    let mut fb_out = ipc.output::<HapticFeedback>(topic::HAPTIC_FEEDBACK, ServiceId::Planner)?;
    let missing_command = rt.telemetry.counter("missing_command_cycles");
    let mut missing = 0u64;
    let mut cycle = rt.cycle()?;
    cycle.set_state(ServiceState::Syncing);
    rt.ready();
    if stage == Stage::PassThrough {
        tracing::warn!("planner running as the pass-through benchmark stage (holds the measured pose)");
    }
    while let Some(tick) = cycle.next(&mut [&mut sensors, &mut haptic, &mut safety])? {
        let Some(s) = sensors.get(&tick).copied() else {
            // no sensor frame (real time: none yet): nothing to plan from, the supervisor holds
            cycle.set_state(ServiceState::Syncing);
            continue;
        };
        let origin = s.header.stamp_ns;
        if stage == Stage::PassThrough {
            let mut c = if s.valid & sensor_bits::POSITION != 0 {
                CylinderCommand { mode: [CylinderMode::Position as u32; 4], ..hold_at(&s) }
            } else {
                hold_at(&s)
            };
            out.publish(&mut c, &tick, origin)?;
            cycle.set_state(ServiceState::Healthy);
            continue;
        }
        let fresh = haptic.get(&tick).copied().filter(|h| tick.k.saturating_sub(h.header.tick) <= COMMAND_STALE_TICKS);
        // held (or no verdict yet): re-synchronise from the measured pose every cycle
        if safety.get(&tick).is_none_or(|v| v.hold != 0 || tick.k.saturating_sub(v.header.tick) > VERDICT_STALE_TICKS) {
            planner.reset();
        }
        match fresh {
            Some(h) => {
                let before = planner.faults().total();
                let (mut c, mut fb) = planner.step(&s, &h);
                let rejected = planner.faults().total() > before;
                out.publish(&mut c, &tick, origin)?;
                fb_out.publish(&mut fb, &tick, origin)?;
                cycle.set_state(if rejected { ServiceState::Holding } else { ServiceState::Healthy });
            }
            None => {
                missing += 1;
                missing_command.set(missing);
                planner.reset();
                let mut c = hold_at(&s);
                out.publish(&mut c, &tick, origin)?;
                cycle.set_state(ServiceState::Syncing);
            }
        }
        let f = planner.faults();
        cycle.set_input_faults(f.total());
    }
    let f = planner.faults();
    tracing::info!(sensor = f.sensor, command = f.command, kinematics = f.kinematics, missing, "planner stopped");
    Ok(())
}
