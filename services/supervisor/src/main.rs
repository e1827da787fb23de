//! `henre-supervisor`: the hydraulic supervisor process (Fig. 4.30 per cylinder, flow limiter,
//! electronic load sensing with the MWMF, relief-valve map) over iceoryx2.
//!
//! Clocked by the sensor frame of tick k (lockstep trigger; in real time it wakes on the period
//! boundary and spins briefly for it), with the planner's cylinder command of the same tick.
//! A cylinder command older than `[supervisor] command_stale_cycles` (default 3) is not used
//! (neutral output, `Syncing`: the planner is gone).
//! The valve command carries `origin_ns` = the sensor frame's stamp (chain latency).
//! The `[supervisor]` section of the deployment file is the library's `SupervisorConfig`;
//! the machine comes from `[deployment].machine` (default: the embedded JD 47).

use henre_machine::Machine;
use henre_runtime::{Runtime, config_error, usage_error};
use henre_shared_types::{CylinderCommand, SensorFrame, ServiceId, ServiceState, ValveCommand, topic};
use henre_supervisor::{Supervisor, SupervisorConfig};

fn main() -> std::process::ExitCode {
    // a configuration error exits 78 (EX_CONFIG): the launcher and systemd do not restart it
    henre_runtime::exit_status(run())
}

fn run() -> anyhow::Result<()> {
    let rt = Runtime::start(ServiceId::Supervisor)?;
    if let Some(a) = rt.args.first() {
        return Err(usage_error(format!("henre-supervisor: unknown option {a:?} (it takes none)")).into());
    }
    let cfg: SupervisorConfig = rt.file.section_as(ServiceId::Supervisor)?;
    cfg.validate().map_err(|e| rt.file.section_error(ServiceId::Supervisor, e))?;
    let machine =
        Machine::from_file_or_jd47(rt.file.machine_path().as_deref()).map_err(|e| config_error("machine file", e))?;
    let mut sup = Supervisor::new(&cfg, &machine).map_err(|e| config_error("[supervisor] with the machine file", e))?;
    let ls = rt.is_lockstep();
    let ipc = &rt.ipc;
    let mut sensors = ipc.input::<SensorFrame>(topic::SENSOR_FRAME, 0)?.awaited().trigger_if(ls);
    let mut command = ipc.input::<CylinderCommand>(topic::CYLINDER_COMMAND, 0)?.awaited();
    let mut out = ipc.output::<ValveCommand>(topic::VALVE_COMMAND, ServiceId::Supervisor)?;
    let stale_ticks = u64::from(cfg.command_stale_cycles);
    let mut cycle = rt.cycle()?;
    cycle.set_state(ServiceState::Syncing);
    rt.ready();
    while let Some(tick) = cycle.next(&mut [&mut sensors, &mut command])? {
        let s = sensors.get(&tick);
        let c = command.get(&tick).filter(|c| tick.k.saturating_sub(c.header.tick) <= stale_ticks);
        let (mut v, origin, state) = match (s, c) {
            (Some(s), Some(c)) => {
                let before = sup.faults();
                let v = sup.step(s, c);
                let after = sup.faults();
                // A rejected input this cycle means a neutral output: report Holding.
                let rejected =
                    after.sensor + after.command + after.numeric > before.sensor + before.command + before.numeric;
                (v, s.header.stamp_ns, if rejected { ServiceState::Holding } else { ServiceState::Healthy })
            }
            (Some(s), None) => (sup.neutral_command(), s.header.stamp_ns, ServiceState::Syncing),
            _ => (sup.neutral_command(), 0, ServiceState::Syncing),
        };
        out.publish(&mut v, &tick, origin)?;
        let f = sup.faults();
        cycle.set_input_faults(f.sensor + f.command + f.numeric);
        cycle.set_state(state);
    }
    Ok(())
}
