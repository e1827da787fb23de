//! `henre-test-producer`: stands in for the supervisor (a valve-command producer) and misbehaves
//! on request. It publishes a valve command every cycle — the boom spool following
//! 6 V + 2 V·sin(2π·0.5 Hz·t), everything else neutral — computed from the sensor frame of the
//! tick, with the supervisor's heartbeat.
//!
//! Options (times from the first cycle):
//! - `--crash-after-ms N`: abort (SIGABRT, a crash) after N ms.
//! - `--hang-after-ms N`: stop publishing anything (outputs and heartbeats), stay alive.
//! - `--stall-after-ms N --stall-ms M`: one step blocks for M ms (a blocking call inside the
//!   cycle), then go on. (It sleeps rather than spins: a 40 ms busy loop on a loaded 2-core
//!   machine starves the other processes under normal scheduling, which would test the kernel.)
//! - `--corrupt-at-ms N`: from N ms on, send one corrupt command per cycle, in this order:
//!   a sequence gap (5 sequence numbers skipped, in an otherwise valid stream), a NaN spool
//!   voltage, a spool voltage out of range, a wrong schema version; then valid commands again.
//! - `--ignore-sigterm`: ignore SIGTERM (the launcher must escalate to SIGKILL).

use anyhow::{Context, bail};
use henre_runtime::Runtime;
use henre_shared_types::{SensorFrame, ServiceId, ServiceState, ValveCommand, topic};

#[derive(Default)]
struct Opts {
    crash_after_ms: Option<u64>,
    hang_after_ms: Option<u64>,
    stall_after_ms: Option<u64>,
    stall_ms: u64,
    corrupt_at_ms: Option<u64>,
    ignore_sigterm: bool,
}

fn parse(args: &[String]) -> anyhow::Result<Opts> {
    let mut o = Opts::default();
    let mut it = args.iter();
    let num = |v: Option<&String>, name: &str| -> anyhow::Result<u64> {
        v.with_context(|| format!("{name} needs a value"))?.parse().with_context(|| format!("{name}: not a number"))
    };
    while let Some(a) = it.next() {
        match a.as_str() {
            "--crash-after-ms" => o.crash_after_ms = Some(num(it.next(), a)?),
            "--hang-after-ms" => o.hang_after_ms = Some(num(it.next(), a)?),
            "--stall-after-ms" => o.stall_after_ms = Some(num(it.next(), a)?),
            "--stall-ms" => o.stall_ms = num(it.next(), a)?,
            "--corrupt-at-ms" => o.corrupt_at_ms = Some(num(it.next(), a)?),
            "--ignore-sigterm" => o.ignore_sigterm = true,
            other => bail!("henre-test-producer: unknown option {other:?}"),
        }
    }
    Ok(o)
}

fn main() -> anyhow::Result<()> {
    let rt = Runtime::start(ServiceId::Supervisor)?;
    let o = parse(&rt.args)?;
    if o.ignore_sigterm {
        // SAFETY: replacing the SIGTERM disposition with SIG_IGN; no handler code runs.
        unsafe {
            libc::signal(libc::SIGTERM, libc::SIG_IGN);
        }
    }
    let ls = rt.is_lockstep();
    let mut sensors = rt.ipc.input::<SensorFrame>(topic::SENSOR_FRAME, 0)?.awaited().trigger_if(ls);
    let mut out = rt.ipc.output::<ValveCommand>(topic::VALVE_COMMAND, ServiceId::Supervisor)?;
    let mut cycle = rt.cycle()?;
    rt.ready();
    let mut first: Option<u64> = None;
    let mut corrupt_sent = 0u32;
    let mut stalled = false;
    while let Some(tick) = cycle.next(&mut [&mut sensors])? {
        let t0 = *first.get_or_insert(tick.k);
        let ms = (tick.k - t0) * tick.period_ns / 1_000_000;
        if o.crash_after_ms.is_some_and(|n| ms >= n) {
            std::process::abort();
        }
        if o.hang_after_ms.is_some_and(|n| ms >= n) {
            while !rt.stop.is_set() {
                std::thread::sleep(std::time::Duration::from_millis(10));
            }
            return Ok(());
        }
        if !stalled && o.stall_after_ms.is_some_and(|n| ms >= n) {
            stalled = true;
            std::thread::sleep(std::time::Duration::from_millis(o.stall_ms));
        }
        let Some(s) = sensors.get(&tick) else {
            cycle.set_state(ServiceState::Syncing);
            continue;
        };
        let origin = s.header.stamp_ns;
        let t = tick.k as f64 * tick.period_ns as f64 * 1e-9;
        let mut c = ValveCommand::neutral(ServiceId::Supervisor);
        c.spool_voltage[1] = 6.0 + 2.0 * (2.0 * std::f64::consts::PI * 0.5 * t).sin();
        c.relief_voltage = 8.0;
        c.gamma = 1.0;
        if o.corrupt_at_ms.is_some_and(|n| ms >= n) && corrupt_sent < 4 {
            match corrupt_sent {
                0 => {
                    for _ in 0..5 {
                        out.stamp(&mut c, &tick, origin);
                    }
                }
                1 => c.spool_voltage[2] = f64::NAN,
                2 => c.spool_voltage[0] = 11.0,
                _ => {}
            }
            out.stamp(&mut c, &tick, origin);
            if corrupt_sent == 3 {
                c.header.schema_version = 99;
            }
            out.send_raw(&c)?;
            corrupt_sent += 1;
        } else {
            out.publish(&mut c, &tick, origin)?;
        }
        cycle.set_state(ServiceState::Healthy);
    }
    Ok(())
}
