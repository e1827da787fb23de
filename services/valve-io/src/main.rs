//! `henre-valve-io`: the actuator process.
//!
//! Each cycle: read the backend's sensors and publish them as the [`SensorFrame`] of this tick
//! (the origin of the chain latency), wait (bounded) for the supervisor's [`ValveCommand`] of the
//! tick, decide with [`ValveIo`] (neutral on stale/invalid input, a safety hold or a stale
//! verdict) and write the result to the backend.
//!
//! Options: `--latency-out FILE` writes the histogram of SensorFrame→ValveCommand latencies of
//! every cycle whose valve command (computed from the frame published that cycle) arrived (real
//! time), and `FILE.late` the number of cycles whose command did not arrive within the wait, at
//! exit, for `henre bench pipeline`; `--latency-skip-ms N`
//! leaves the first N ms out of it (start-up).

use anyhow::Context;
use henre_runtime::stats::Histogram;
use henre_runtime::{Awaitable, Runtime, usage_error};
use henre_shared_types::{SafetyState, ServiceId, ValveCommand, topic};
use henre_valve_io::{Neutral, ValveIo, ValveIoConfig, open_backend};

fn main() -> std::process::ExitCode {
    // a configuration error exits 78 (EX_CONFIG): the launcher and systemd do not restart it
    henre_runtime::exit_status_with(run(), |e| {
        matches!(
            e.downcast_ref::<henre_valve_io::BackendError>(),
            Some(henre_valve_io::BackendError::Unavailable { .. })
        )
    })
}

fn run() -> anyhow::Result<()> {
    let rt = Runtime::start(ServiceId::ValveIo)?;
    let mut latency_out = None;
    let mut skip_ms = 0u64;
    let mut it = rt.args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--latency-out" => {
                latency_out =
                    Some(it.next().ok_or_else(|| usage_error("henre-valve-io: --latency-out needs a file"))?.clone())
            }
            "--latency-skip-ms" => {
                let v = it.next().ok_or_else(|| usage_error("henre-valve-io: --latency-skip-ms needs a number"))?;
                skip_ms = v.parse().map_err(|e| usage_error(format!("henre-valve-io: --latency-skip-ms {v:?}: {e}")))?
            }
            other => {
                return Err(usage_error(format!(
                    "henre-valve-io: unknown option {other:?} (known: --latency-out FILE, --latency-skip-ms N)"
                ))
                .into());
            }
        }
    }
    let record_from_ns = henre_runtime::clock::monotonic_ns() + skip_ms * 1_000_000;
    let cfg: ValveIoConfig = rt.section()?;
    let ls = rt.is_lockstep();
    let mut backend = open_backend(&cfg, &rt.ipc, ls)?;
    let mut vio = ValveIo::new(&cfg);
    let ipc = &rt.ipc;
    let mut command = ipc.input::<ValveCommand>(topic::VALVE_COMMAND, 0)?.awaited();
    let mut safety = ipc.input::<SafetyState>(topic::SAFETY_STATE, 1)?.awaited_if(ls);
    let mut sensors_out = ipc.output(topic::SENSOR_FRAME, ServiceId::ValveIo)?;
    let rejected = rt.telemetry.counter("rejected_samples");
    let neutral_cycles = rt.telemetry.counter("neutral_cycles");
    let mut latency = Histogram::new();
    let mut neutral_n = 0u64;
    let mut late_cycles = 0u64;
    let wait_ns = u64::from(cfg.command_wait_us) * 1000;
    let mut no_clock = NoClock;
    tracing::info!(backend = backend.name(), ?cfg, "valve-io");

    let mut cycle = rt.cycle()?;
    rt.ready();
    loop {
        let tick = {
            let clock: &mut dyn Awaitable = match backend.clock() {
                Some(c) => c,
                None => &mut no_clock,
            };
            match cycle.next(&mut [clock])? {
                Some(t) => t,
                None => break,
            }
        };
        let frame = backend.read(&tick)?;
        let mut origin_ns = 0;
        if let Some(mut f) = vio.sensors(frame) {
            let plant_stamp = f.header.stamp_ns;
            sensors_out.publish(&mut f, &tick, plant_stamp)?;
            origin_ns = f.header.stamp_ns;
        }
        cycle.await_inputs(&tick, &mut [&mut command, &mut safety], wait_ns)?;
        command.for_each_new(&tick, |c| vio.offer(c));
        let cmd = command.get(&tick);
        let out = vio.step(safety.get(&tick));
        backend.write(&tick, &out)?;
        // chain latency: the valve command computed from the frame published this cycle arrived
        // (whether or not a hold makes the output neutral); a frame whose command did not arrive
        // within the wait is a late cycle
        if !tick.lockstep && origin_ns != 0 && origin_ns >= record_from_ns {
            match cmd {
                Some(c) if c.header.origin_ns == origin_ns => {
                    latency.record(henre_runtime::clock::monotonic_ns().saturating_sub(c.header.origin_ns))
                }
                _ => late_cycles += 1,
            }
        }
        if out.neutral != Neutral::No {
            neutral_n += 1;
        }
        let faults = vio.rejections().total();
        cycle.set_input_faults(faults);
        rejected.set(faults);
        neutral_cycles.set(neutral_n);
        cycle.set_state(vio.state());
    }
    let r = vio.rejections();
    tracing::info!(rejections = ?r, publisher_restarts = vio.publisher_restarts(), stale_events = vio.stale_events(), neutral_cycles = neutral_n, "valve-io stopped");
    if let Some(path) = latency_out {
        std::fs::write(&path, latency.to_text()).with_context(|| format!("writing {path}"))?;
        let late = format!("{path}.late");
        std::fs::write(&late, format!("{late_cycles}\n")).with_context(|| format!("writing {late}"))?;
    }
    Ok(())
}

/// The clock of a backend without one (hardware: real time only): never waits.
struct NoClock;

impl Awaitable for NoClock {
    fn poll(&mut self) -> Result<(), henre_runtime::IpcError> {
        Ok(())
    }
    fn satisfied(&self, _k: u64) -> bool {
        true
    }
    fn trigger_after(&self, _after: u64) -> Option<u64> {
        None
    }
    fn is_trigger(&self) -> bool {
        false
    }
    fn topic(&self) -> &'static str {
        "none"
    }
}
