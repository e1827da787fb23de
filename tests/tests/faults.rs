//! Fault tests with real processes: valve-io, the watchdog, the test plant (the real plant host
//! and enable relay with a simple model) and the producer helper standing in for the
//! supervisor, all supervised by the bench launcher.
//!
//! Reaction times are asserted in cycles of the reacting process (valve-io counts its cycles, the
//! watchdog its ticks, the plant relay its cycles), so the assertions hold on a loaded machine;
//! the measured times are printed as `REACTION …` lines (`cargo test -p henre-system-tests --
//! --nocapture`).

use std::time::Duration;

use henre_shared_types::{ServiceId, ServiceState};
use henre_system_tests::{
    HEARTBEAT_DEADLINE_MS, Harness, Log, SAFETY_STALE_CYCLES, SETTLE_MS, STALE_CYCLES, Spec, inputs_neutral, report,
};

const MOTION_TIMEOUT: Duration = Duration::from_secs(15);

/// The first verdict with tick > `after_tick + deadline` must be a hold: the watchdog reacted in
/// the first tick past the deadline. Returns that verdict's tick.
fn assert_hold_after(log: &Log, last_beat_tick: u64, what: &str) -> u64 {
    let deadline = HEARTBEAT_DEADLINE_MS; // ticks at 1 kHz
    let first = log
        .safety
        .iter()
        .find(|r| r.s.header.tick > last_beat_tick + deadline)
        .unwrap_or_else(|| panic!("{what}: no verdict after the deadline"));
    assert_eq!(first.s.hold, 1, "{what}: first verdict past the deadline (tick {}) is not a hold", first.s.header.tick);
    assert_eq!(first.s.enable_line, 0);
    first.s.header.tick
}

/// Every plant frame from `tick` on (until the next release) has the relay open.
fn assert_relay_open_from(log: &Log, tick: u64, what: &str) -> usize {
    let release =
        log.safety.iter().find(|r| r.s.header.tick > tick && r.s.hold == 0).map_or(u64::MAX, |r| r.s.header.tick);
    let frames: Vec<_> = log.plant.iter().filter(|r| r.s.header.tick >= tick && r.s.header.tick < release).collect();
    assert!(!frames.is_empty(), "{what}: no plant frames after tick {tick}");
    for f in &frames {
        assert_eq!(
            f.s.enable_line, 0,
            "{what}: relay closed at plant tick {} (open expected from {tick})",
            f.s.header.tick
        );
    }
    frames.len()
}

/// Ticks from `tick` until the plant's boom spool is within 0.1 mm of neutral.
fn spool_neutral_after(log: &Log, tick: u64) -> Option<u64> {
    log.plant
        .iter()
        .find(|r| r.s.header.tick >= tick && r.s.spool_position_m[1].abs() < 0.1e-3)
        .map(|r| r.s.header.tick - tick)
}

fn last_beat(log: &Log, s: ServiceId, pid: u32) -> u64 {
    log.heartbeats
        .iter()
        .filter(|r| r.s.header.source == s as u32 && r.s.pid == pid)
        .map(|r| r.s.header.tick)
        .max()
        .unwrap_or_else(|| panic!("no heartbeat of {} pid {pid}", s.name()))
}

#[test]
fn kill_9_of_the_command_producer_goes_neutral_drops_enable_and_restarts_only_it() -> anyhow::Result<()> {
    let mut h = Harness::start("kill_producer", Spec::fault_bench())?;
    h.wait_for_motion(MOTION_TIMEOUT)?;
    let others = [ServiceId::Watchdog, ServiceId::SimPlant, ServiceId::ValveIo].map(|s| (s, h.pid(s)));
    let pid = h.signal(ServiceId::Supervisor, libc::SIGKILL)?;
    h.run_for(Duration::from_millis(300))?;
    let log = &h.probe.log;
    // the producer's last command (the restarted one starts at seq 1 again, later)
    let last_cmd = log
        .valve
        .iter()
        .take_while(|r| r.s.header.seq != 1 || r.s.header.tick < log.valve[0].s.header.tick + 10)
        .last()
        .map(|r| r.s);
    let last_cmd = last_cmd.expect("commands before the kill");
    let after: Vec<_> = log.inputs.iter().filter(|r| r.s.header.tick > last_cmd.header.tick).collect();
    let n = after.iter().position(|r| inputs_neutral(&r.s)).expect("valve-io went neutral") as u32 + 1;
    assert!(n <= STALE_CYCLES + 1, "valve-io needed {n} cycles to go neutral (stale_cycles {STALE_CYCLES})");
    let neutral_tick = after[n as usize - 1].s.header.tick;
    report(
        "kill -9 producer",
        "valve-io neutral after last command",
        format!("{n} valve-io cycles, {} ms", neutral_tick - last_cmd.header.tick),
    );
    let hb = last_beat(log, ServiceId::Supervisor, pid);
    let hold = assert_hold_after(log, hb, "kill producer");
    report("kill -9 producer", "watchdog hold after last heartbeat", format!("{} ms", hold - hb));
    let frames = assert_relay_open_from(log, hold + 2, "kill producer");
    assert!(frames > 0);
    let t = spool_neutral_after(log, neutral_tick).expect("boom spool back at neutral");
    report("kill -9 producer", "plant boom spool < 0.1 mm after neutral command", format!("{t} ms"));
    // the launcher restarts the producer only; the hold is released after the settle time
    let released = h.wait_until(Duration::from_secs(5), |l| {
        l.safety.iter().rev().take(1).any(|r| r.s.hold == 0 && r.s.header.tick > hold)
    })?;
    assert!(released, "not released after the restart:\n{}{}", h.system.status(), h.logs());
    assert_eq!(h.restarts(ServiceId::Supervisor), 1);
    assert_ne!(h.pid(ServiceId::Supervisor), Some(pid));
    for (s, p) in others {
        assert_eq!(h.pid(s), p, "{} was restarted", s.name());
        assert_eq!(h.restarts(s), 0);
    }
    let motion = h.wait_until(Duration::from_secs(2), |l| l.inputs.last().is_some_and(|p| !inputs_neutral(&p.s)))?;
    assert!(motion, "motion did not resume");
    let s = h.probe.log.last_safety().copied().expect("verdicts");
    assert!(s.hold_events >= 1, "the kill counted as a hold event");
    Ok(())
}

#[test]
fn kill_9_of_valve_io_springs_the_plant_spools_to_neutral_through_the_enable_line() -> anyhow::Result<()> {
    let mut h = Harness::start("kill_vio", Spec::fault_bench())?;
    h.wait_for_motion(MOTION_TIMEOUT)?;
    // pick a moment with the boom spool well away from neutral so the spring-back is visible
    h.wait_until(Duration::from_secs(3), |l| l.plant.last().is_some_and(|p| p.s.spool_position_m[1].abs() > 2e-3))?;
    let pid = h.signal(ServiceId::ValveIo, libc::SIGKILL)?;
    h.run_for(Duration::from_millis(300))?;
    let log = &h.probe.log;
    let hb = last_beat(log, ServiceId::ValveIo, pid);
    let last_input = log.inputs.iter().rfind(|r| r.s.header.tick <= hb + 1).expect("inputs before the kill").s;
    assert_eq!(last_input.enable, 1, "valve-io had the relay closed");
    let hold = assert_hold_after(log, hb, "kill valve-io");
    report("kill -9 valve-io", "watchdog hold after last heartbeat", format!("{} ms", hold - hb));
    // between the kill and the hold the plant holds the last inputs (like a DAC): only the relay
    // brings the spools back
    assert_relay_open_from(log, hold + 2, "kill valve-io");
    let t = spool_neutral_after(log, hold).expect("spools sprang back");
    report("kill -9 valve-io", "plant boom spool < 0.1 mm after the hold", format!("{t} ms"));
    assert!(t <= 100, "spring-back took {t} ms");
    let relay_open_tick =
        log.plant.iter().find(|r| r.s.header.tick > hb && r.s.enable_line == 0).expect("relay opened").s.header.tick;
    report("kill -9 valve-io", "relay open after valve-io's last heartbeat", format!("{} ms", relay_open_tick - hb));
    let back = h.wait_until(Duration::from_secs(5), |l| {
        l.safety.last().is_some_and(|r| r.s.hold == 0 && r.s.header.tick > hold)
    })?;
    assert!(back, "not released after valve-io restarted:\n{}", h.logs());
    assert_eq!(h.restarts(ServiceId::ValveIo), 1);
    for s in [ServiceId::Watchdog, ServiceId::SimPlant, ServiceId::Supervisor] {
        assert_eq!(h.restarts(s), 0, "{} restarted", s.name());
    }
    Ok(())
}

#[test]
fn watchdog_killed_makes_valve_io_and_the_relay_fail_safe() -> anyhow::Result<()> {
    let mut h = Harness::start("kill_wd", Spec::fault_bench())?;
    h.wait_for_motion(MOTION_TIMEOUT)?;
    h.signal(ServiceId::Watchdog, libc::SIGKILL)?;
    h.run_for(Duration::from_millis(60))?;
    let log = &h.probe.log;
    let last = log.safety.iter().rfind(|r| r.s.hold == 0).expect("verdicts before the kill").s.header.tick;
    // valve-io: the verdict is stale after SAFETY_STALE_CYCLES of its cycles → neutral, enable 0
    let after: Vec<_> = log.inputs.iter().filter(|r| r.s.header.tick > last).collect();
    let n =
        after.iter().position(|r| inputs_neutral(&r.s) && r.s.enable == 0).expect("valve-io went neutral") as u32 + 1;
    assert!(n <= SAFETY_STALE_CYCLES + 1, "valve-io took {n} cycles");
    for r in &after[n as usize - 1..] {
        assert!(
            inputs_neutral(&r.s) && r.s.enable == 0,
            "valve-io moved again at tick {} without a verdict",
            r.s.header.tick
        );
    }
    report(
        "watchdog killed",
        "valve-io neutral + enable off after last verdict",
        format!("{n} valve-io cycles, {} ms", after[n as usize - 1].s.header.tick - last),
    );
    let frames: Vec<_> = log.plant.iter().filter(|r| r.s.header.tick > last).collect();
    let m = frames.iter().position(|r| r.s.enable_line == 0).expect("relay opened") as u32 + 1;
    assert!(m <= SAFETY_STALE_CYCLES + 1, "relay took {m} plant cycles");
    report(
        "watchdog killed",
        "plant relay open after last verdict",
        format!("{m} plant cycles, {} ms", frames[m as usize - 1].s.header.tick - last),
    );
    // the launcher restarts the watchdog, which starts in the startup hold and releases after
    // every required service is healthy for the settle time
    let back = h.wait_until(Duration::from_secs(5), |l| {
        l.safety.last().is_some_and(|r| r.s.hold == 0 && r.s.header.tick > last + 100)
    })?;
    assert!(back, "no release after the watchdog restart:\n{}", h.logs());
    assert_eq!(h.restarts(ServiceId::Watchdog), 1);
    Ok(())
}

#[test]
fn sigstop_of_the_producer_holds_and_sigcont_recovers_without_a_restart() -> anyhow::Result<()> {
    let mut h = Harness::start("sigstop", Spec::fault_bench())?;
    h.wait_for_motion(MOTION_TIMEOUT)?;
    let pid = h.signal(ServiceId::Supervisor, libc::SIGSTOP)?;
    h.run_for(Duration::from_millis(300))?;
    let hb = last_beat(&h.probe.log, ServiceId::Supervisor, pid);
    let hold = assert_hold_after(&h.probe.log, hb, "SIGSTOP");
    report("SIGSTOP producer", "watchdog hold after last heartbeat", format!("{} ms", hold - hb));
    assert_relay_open_from(&h.probe.log, hold + 2, "SIGSTOP");
    h.signal(ServiceId::Supervisor, libc::SIGCONT)?;
    let cont = h.probe.log.safety.last().map_or(0, |r| r.s.header.tick);
    let back = h.wait_until(Duration::from_secs(3), |l| {
        l.safety.last().is_some_and(|r| r.s.hold == 0 && r.s.header.tick > cont)
    })?;
    assert!(back, "no recovery after SIGCONT:\n{}", h.logs());
    let release =
        h.probe.log.safety.iter().find(|r| r.s.header.tick > cont && r.s.hold == 0).expect("release").s.header.tick;
    report("SIGCONT producer", "release after SIGCONT", format!("{} ms (settle {SETTLE_MS} ms)", release - cont));
    assert!(release - cont >= SETTLE_MS, "released before the settle time");
    let motion = h.wait_until(Duration::from_secs(2), |l| l.inputs.last().is_some_and(|p| !inputs_neutral(&p.s)))?;
    assert!(motion, "motion did not resume");
    assert_eq!(h.restarts(ServiceId::Supervisor), 0);
    assert_eq!(h.pid(ServiceId::Supervisor), Some(pid));
    let misses = h.probe.log.last_heartbeat(ServiceId::Supervisor).map_or(0, |b| b.deadline_misses);
    assert!(misses >= 250, "the stopped time is counted as deadline misses ({misses})");
    Ok(())
}

#[test]
fn corrupted_commands_go_neutral_and_are_counted_and_logged() -> anyhow::Result<()> {
    let mut spec = Spec::fault_bench();
    spec.extra_args.push((ServiceId::Supervisor, vec!["--corrupt-at-ms".into(), "2000".into()]));
    let mut h = Harness::start("corrupt", spec)?;
    h.wait_for_motion(MOTION_TIMEOUT)?;
    let counted = h.wait_until(Duration::from_secs(6), |l| {
        l.last_heartbeat(ServiceId::ValveIo).is_some_and(|b| b.input_faults >= 4)
    })?;
    assert!(counted, "valve-io did not count 4 rejected samples:\n{}", h.logs());
    h.run_for(Duration::from_millis(1500))?;
    let log = &h.probe.log;
    let total = log.last_heartbeat(ServiceId::ValveIo).map_or(0, |b| b.input_faults);
    assert!(total >= 4, "valve-io counted {total} rejections");
    // the corrupt commands as the probe saw them
    let bad: Vec<u64> = log
        .valve
        .windows(2)
        .filter(|w| {
            let c = &w[1].s;
            c.validate().is_err() || c.header.seq > w[0].s.header.seq + 1
        })
        .map(|w| w[1].s.header.tick)
        .collect();
    assert_eq!(bad.len(), 4, "corrupt commands seen: {bad:?}");
    for t in &bad {
        let neutral = log
            .inputs
            .iter()
            .filter(|r| r.s.header.tick == *t || r.s.header.tick == t + 1)
            .any(|r| inputs_neutral(&r.s));
        assert!(neutral, "no neutral output for the corrupt command of tick {t}");
    }
    let moved_after = log.inputs.iter().any(|r| r.s.header.tick > bad[3] + 1 && !inputs_neutral(&r.s));
    assert!(moved_after, "valid commands after the corrupt ones move again");
    let n_bad = bad.len();
    // rate-limited log line from valve-io's monitor thread (off the cycle), and the counts by
    // kind in its exit line: each corrupt sample once; more gaps only if valve-io itself lost
    // samples (descheduled longer than its input buffer on a loaded machine: deadline misses)
    h.system.stop(Duration::from_secs(1));
    let vlog = h.log_of(ServiceId::ValveIo);
    assert!(vlog.contains("rejected_samples"), "valve-io did not log the rejections:\n{vlog}");
    let exit_line = vlog.lines().find(|l| l.contains("rejections=")).unwrap_or_else(|| panic!("no exit line:\n{vlog}"));
    let count = |field: &str| -> u64 {
        let at = exit_line.find(&format!("{field}: ")).unwrap_or_else(|| panic!("{field} missing in {exit_line}"));
        let rest = &exit_line[at + field.len() + 2..];
        rest.split(|c: char| !c.is_ascii_digit()).next().and_then(|n| n.parse().ok()).unwrap_or(u64::MAX)
    };
    assert_eq!((count("schema"), count("not_finite"), count("out_of_range")), (1, 1, 1), "{exit_line}");
    let gaps = count("sequence_gap");
    assert!(gaps >= 1, "the sequence gap was not detected");
    if gaps > 1 || total > 4 {
        let misses = vlog
            .lines()
            .rev()
            .find_map(|l| l.split("deadline_misses=").nth(1))
            .and_then(|t| t.split(|c: char| !c.is_ascii_digit()).next()?.parse::<u64>().ok())
            .unwrap_or(0);
        assert!(misses > 0, "{gaps} gaps without valve-io missing a deadline");
        report("corrupt commands", "extra gaps from valve-io's own lost samples under load", format!("{}", gaps - 1));
    }
    report("corrupt commands", "neutral outputs", format!("{n_bad} of 4 corrupt samples (gap, NaN, range, schema)"));
    Ok(())
}

/// The heartbeat ticks of `s`, in arrival order.
fn beats_of(log: &Log, s: ServiceId) -> Vec<u64> {
    log.heartbeats.iter().filter(|r| r.s.header.source == s as u32).map(|r| r.s.header.tick).collect()
}

#[test]
fn a_stalling_producer_is_held_then_released_and_a_hung_one_stays_held() -> anyhow::Result<()> {
    let mut spec = Spec::fault_bench();
    let stall = ["--stall-after-ms", "1500", "--stall-ms", "40"].map(String::from).to_vec();
    spec.extra_args.push((ServiceId::Supervisor, stall));
    let mut h = Harness::start("stall", spec)?;
    h.wait_for_motion(MOTION_TIMEOUT)?;
    // The producer's own stall: a gap in its heartbeats while valve-io kept running (a pause of
    // the whole machine on a loaded CI box is not the producer's stall).
    let stall_window = |l: &Log| -> Option<(u64, u64)> {
        let vio: Vec<u64> = beats_of(l, ServiceId::ValveIo);
        beats_of(l, ServiceId::Supervisor)
            .windows(2)
            .find(|w| w[1] >= w[0] + 35 && vio.iter().filter(|t| **t > w[0] && **t < w[1]).count() >= 20)
            .map(|w| (w[0], w[1]))
    };
    let stalled = h.wait_until(Duration::from_secs(5), |l| stall_window(l).is_some())?;
    if !stalled {
        let l = &h.probe.log;
        let sup = beats_of(l, ServiceId::Supervisor);
        let widest = sup.windows(2).max_by_key(|w| w[1].saturating_sub(w[0])).map(|w| (w[0], w[1]));
        let vio_in = widest.map(|(a, b)| beats_of(l, ServiceId::ValveIo).iter().filter(|t| **t > a && **t < b).count());
        let around: Vec<(u64, u64)> = widest.map_or(vec![], |(a, b)| {
            l.heartbeats
                .iter()
                .filter(|r| {
                    r.s.header.source == ServiceId::ValveIo as u32 && r.s.header.tick + 5 > a && r.s.header.tick < b + 5
                })
                .map(|r| (r.s.header.tick, r.at_ns / 1000))
                .collect()
        });
        panic!(
            "the producer did not stall: widest gap of its heartbeat ticks {widest:?}, valve-io beats inside {vio_in:?}, {} producer beats; valve-io (tick, rx µs) around: {around:?}",
            sup.len()
        );
    }
    h.run_for(Duration::from_millis(400))?;
    let (from, to) = stall_window(&h.probe.log).expect("stall");
    let log = &h.probe.log;
    let hold = log.safety.iter().find(|r| {
        r.s.header.tick > from
            && r.s.header.tick <= to + 2
            && r.s.hold == 1
            && r.s.late_services & ServiceId::Supervisor.bit() != 0
    });
    let hold = hold.unwrap_or_else(|| {
        let around: Vec<(i64, u32, u32)> = log
            .safety
            .iter()
            .filter(|r| r.s.header.tick + 5 >= from && r.s.header.tick <= to + 20)
            .map(|r| (r.s.header.tick as i64 - from as i64, r.s.hold, r.s.late_services))
            .collect();
        panic!(
            "no hold naming the producer during its {} ms stall; verdicts (tick-from, hold, late): {around:?}",
            to - from
        )
    });
    report("40 ms stall", "watchdog hold after last heartbeat", format!("{} ms", hold.s.header.tick - from));
    let released = log.safety.iter().any(|r| r.s.header.tick > to && r.s.hold == 0);
    assert!(released, "no release after the stall:\n{}", h.logs());
    let misses = log.last_heartbeat(ServiceId::Supervisor).map_or(0, |b| b.deadline_misses);
    assert!(misses >= 35, "stall counted as deadline misses ({misses})");
    drop(h);

    let mut spec = Spec::fault_bench();
    spec.extra_args.push((ServiceId::Supervisor, vec!["--hang-after-ms".into(), "1500".into()]));
    let mut h = Harness::start("hang", spec)?;
    h.wait_for_motion(MOTION_TIMEOUT)?;
    // hung: no producer heartbeat for 100 ms of valve-io's ticks
    let hung = h.wait_until(Duration::from_secs(5), |l| {
        let last = beats_of(l, ServiceId::Supervisor).last().copied().unwrap_or(0);
        beats_of(l, ServiceId::ValveIo).last().is_some_and(|t| *t > last + 100)
    })?;
    assert!(hung, "the producer did not hang");
    h.run_for(Duration::from_millis(300))?;
    let last = *beats_of(&h.probe.log, ServiceId::Supervisor).last().expect("beats");
    let late: Vec<_> =
        h.probe.log.safety.iter().filter(|r| r.s.header.tick > last + 2 * HEARTBEAT_DEADLINE_MS).collect();
    assert!(!late.is_empty());
    for r in &late {
        assert_eq!(r.s.hold, 1, "released at tick {} while the producer hangs", r.s.header.tick);
        assert_ne!(r.s.late_services & ServiceId::Supervisor.bit(), 0, "the producer is named late");
    }
    assert_eq!(
        h.restarts(ServiceId::Supervisor),
        0,
        "a hung process is alive: the launcher does not restart it (systemd's WatchdogSec would)"
    );
    let inputs: Vec<_> = h.probe.log.inputs.iter().filter(|r| r.s.header.tick > last + 10).collect();
    assert!(
        !inputs.is_empty() && inputs.iter().all(|r| inputs_neutral(&r.s)),
        "valve-io not neutral while the producer hangs"
    );
    Ok(())
}

#[test]
fn launcher_escalates_to_sigkill_for_a_service_ignoring_sigterm() -> anyhow::Result<()> {
    let mut spec = Spec::fault_bench();
    spec.extra_args.push((ServiceId::Supervisor, vec!["--ignore-sigterm".into()]));
    let mut h = Harness::start("sigterm", spec)?;
    h.wait_for_motion(MOTION_TIMEOUT)?;
    let out = h.system.stop(Duration::from_millis(300));
    let sup = out.iter().find(|(n, _)| n == "supervisor").expect("supervisor stopped");
    assert!(sup.1.contains("SIGKILL"), "{out:?}");
    for (n, st) in &out {
        if n != "supervisor" {
            assert_eq!(st, "exit 0", "{n} did not stop cleanly on SIGTERM");
        }
    }
    let _ = ServiceState::Healthy;
    Ok(())
}
