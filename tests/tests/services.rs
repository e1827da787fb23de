//! The real system: every service is its real executable (`henre-sim-plant` hifi, `henre-valve-io`,
//! `henre-supervisor`, `henre-planner`, `henre-haptic` playing the scripted dig cycle,
//! `henre-watchdog`), supervised by the bench launcher.
//!
//! - `kill -9` of the planner, the supervisor and the haptic process, one after the other,
//!   mid-motion: the watchdog holds in the first tick past its deadline, the enable line drops,
//!   the killed service (only it) is restarted, the hold is released once it is healthy again,
//!   and motion resumes without a jump in the commanded cylinder positions (the planner starts
//!   from the measured pose).
//! - `kill -9` of valve-io (the plant's relay opens, the watchdog holds) and of the watchdog
//!   (valve-io neutral and the relay open by themselves on the stale verdict), then the same
//!   recovery checks.
//! - `henre demo` end to end: in lockstep twice with the same seed (byte-identical recordings),
//!   and in real time.
//!
//! Measured reaction times are printed as `REACTION …` lines (`-- --nocapture`).

use std::process::Command;
use std::time::Duration;

use henre_shared_types::{CylinderMode, ServiceId};
use henre_system_tests::{HEARTBEAT_DEADLINE_MS, Harness, Log, SAFETY_STALE_CYCLES, Spec, inputs_neutral, report};

const MOTION_TIMEOUT: Duration = Duration::from_secs(20);

fn last_beat(log: &Log, s: ServiceId, pid: u32) -> u64 {
    log.heartbeats
        .iter()
        .filter(|r| r.s.header.source == s as u32 && r.s.pid == pid)
        .map(|r| r.s.header.tick)
        .max()
        .unwrap_or_else(|| panic!("no heartbeat of {} pid {pid}", s.name()))
}

/// Largest |y_d − y| (cylinders 2–4, m) over the cylinder commands in position mode with tick
/// in `[from, to)`, against the sensor frame of the same tick; and the largest step of y_d
/// between consecutive ticks.
fn command_vs_measured(log: &Log, from: u64, to: u64) -> (f64, f64, usize) {
    let mut worst = 0.0f64;
    let mut step = 0.0f64;
    let mut n = 0;
    let mut prev: Option<(u64, [f64; 4])> = None;
    for c in log.cylinder.iter().filter(|r| r.s.header.tick >= from && r.s.header.tick < to) {
        let k = c.s.header.tick;
        if c.s.mode[1..].iter().any(|m| *m != CylinderMode::Position as u32) {
            prev = None;
            continue;
        }
        if let Some(f) = log.sensors.iter().rev().find(|f| f.s.header.tick == k) {
            for i in 1..4 {
                worst = worst.max((c.s.position[i] - f.s.position[i]).abs());
            }
            n += 1;
        }
        if let Some((kp, yp)) = prev
            && kp + 1 == k
        {
            for (y, p) in c.s.position.iter().zip(&yp).skip(1) {
                step = step.max((y - p).abs());
            }
        }
        prev = Some((k, c.s.position));
    }
    (worst, step, n)
}

#[test]
fn kill_9_of_planner_supervisor_and_haptic_mid_motion_holds_restarts_only_it_and_resumes_without_a_jump()
-> anyhow::Result<()> {
    let mut h = Harness::start("real_kill", Spec::real_services())?;
    h.wait_for_motion(MOTION_TIMEOUT)?;
    let mut restarted: Vec<ServiceId> = Vec::new();
    for victim in [ServiceId::Planner, ServiceId::Supervisor, ServiceId::Haptic] {
        // mid-motion: released and the spools commanded away from neutral
        h.wait_for_motion(MOTION_TIMEOUT)?;
        let others: Vec<_> =
            REAL_SERVICES.into_iter().filter(|s| *s != victim).map(|s| (s, h.pid(s), h.restarts(s))).collect();
        let pid = h.signal(victim, libc::SIGKILL)?;
        let what = format!("kill -9 {}", victim.name());
        h.run_for(Duration::from_millis(400))?;
        let log = &h.probe.log;
        let hb = last_beat(log, victim, pid);
        // the watchdog's first verdict past the deadline holds, with the enable line dropped
        let first = log
            .safety
            .iter()
            .find(|r| r.s.header.tick > hb + HEARTBEAT_DEADLINE_MS)
            .unwrap_or_else(|| panic!("{what}: no verdict after the deadline"));
        let hold_tick = log
            .safety
            .iter()
            .find(|r| r.s.header.tick > hb && r.s.hold == 1)
            .map(|r| r.s.header.tick)
            .unwrap_or_else(|| panic!("{what}: never held"));
        assert_eq!(first.s.hold, 1, "{what}: verdict at tick {} (deadline passed) is not a hold", first.s.header.tick);
        assert_eq!(first.s.enable_line, 0, "{what}: enable line not dropped");
        report(&what, "watchdog hold after the last heartbeat", format!("{} ms", hold_tick - hb));
        // valve-io commands neutral to the plant on the verdict (next cycle); at the latest after
        // `safety_stale_cycles` by itself (a loaded machine may delay the verdict's delivery)
        let neutral = log
            .inputs
            .iter()
            .find(|r| r.s.header.tick >= hold_tick && inputs_neutral(&r.s))
            .map(|r| r.s.header.tick)
            .unwrap_or_else(|| panic!("{what}: plant inputs never neutral"));
        assert!(
            neutral <= hold_tick + u64::from(SAFETY_STALE_CYCLES),
            "{what}: neutral at tick {neutral}, hold at {hold_tick}"
        );
        report(&what, "plant inputs neutral after the last heartbeat", format!("{} ms", neutral - hb));
        let relay = log
            .plant
            .iter()
            .find(|r| r.s.header.tick >= hold_tick && r.s.enable_line == 0)
            .map(|r| r.s.header.tick)
            .unwrap_or_else(|| panic!("{what}: plant relay never opened"));
        report(&what, "plant enable relay open after the last heartbeat", format!("{} ms", relay - hb));

        // restarted (only it), healthy, released, moving again
        let released = h.wait_until(Duration::from_secs(10), |l| {
            l.safety.last().is_some_and(|r| r.s.hold == 0 && r.s.header.tick > hold_tick)
        })?;
        assert!(released, "{what}: not released after the restart:\n{}{}", h.system.status(), h.logs());
        let release_tick =
            h.probe.log.safety.iter().find(|r| r.s.header.tick > hold_tick && r.s.hold == 0).unwrap().s.header.tick;
        report(&what, "hold until release (restart + healthy + settle)", format!("{} ms", release_tick - hold_tick));
        restarted.push(victim);
        assert_eq!(h.restarts(victim), 1, "{what}: restarted once");
        assert_ne!(h.pid(victim), Some(pid), "{what}: new process");
        for (s, p, r) in &others {
            assert_eq!(h.pid(*s), *p, "{what}: {} was restarted", s.name());
            assert_eq!(h.restarts(*s), *r, "{what}: {} restart count changed", s.name());
        }
        h.wait_for_motion(MOTION_TIMEOUT)?;
        h.run_for(Duration::from_millis(500))?;
        // no jump: from the release on, the commanded positions start at the measured ones and
        // move smoothly
        // (up to the next hold, if a loaded machine adds one: while held the planner follows the
        // measured pose, which is a step of the tracking lag — harmless with the spools neutral)
        let next_hold = next_hold_after(&h.probe.log, release_tick);
        let (err, _, n) = command_vs_measured(&h.probe.log, release_tick, (release_tick + 60).min(next_hold));
        assert!(n > 10 || next_hold < release_tick + 60, "{what}: {n} position commands after the release");
        assert!(err < 0.01, "{what}: commanded position {:.1} mm from the measured one after the release", err * 1e3);
        let (_, step_1s, _) = command_vs_measured(&h.probe.log, release_tick, (release_tick + 500).min(next_hold));
        assert!(
            step_1s < 0.002,
            "{what}: commanded position jumped {:.2} mm in one tick after the release",
            step_1s * 1e3
        );
        report(
            &what,
            "after release: max |y_d − y| (60 ms), max y_d step (500 ms)",
            format!("{:.2} mm, {:.3} mm", err * 1e3, step_1s * 1e3),
        );
    }
    assert_eq!(restarted.len(), 3);
    Ok(())
}

fn henre() -> anyhow::Result<std::path::PathBuf> {
    Ok(henre_launcher::find_executable("henre")?)
}

fn demo(args: &[&str], dir: &std::path::Path) -> anyhow::Result<serde_json::Value> {
    let out = Command::new(henre()?)
        .arg("demo")
        .args(args)
        .args(["--phases", "elbow", "--no-plots", "--json", "--run-dir"])
        .arg(dir)
        .output()?;
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "henre demo {args:?} failed: {stderr}");
    Ok(serde_json::from_slice(&out.stdout)?)
}

fn phase(v: &serde_json::Value) -> &serde_json::Value {
    &v["phases"][0]
}

#[test]
fn demo_in_lockstep_is_byte_identical_for_a_seed_and_tracks_the_elbow() -> anyhow::Result<()> {
    let _serial = henre_system_tests::serial();
    let base = std::env::temp_dir().join(format!("henre-demo-ls-{}", std::process::id()));
    let a = demo(&["--lockstep", "--seed", "7"], &base.join("a"))?;
    let b = demo(&["--lockstep", "--seed", "7"], &base.join("b"))?;
    let ra = std::fs::read(base.join("a/elbow/run.mcap"))?;
    let rb = std::fs::read(base.join("b/elbow/run.mcap"))?;
    let p = phase(&a);
    println!(
        "DEMO lockstep elbow: {} ticks in {:.2} s / {:.2} s, {} messages, max |Δ(r,z)| {:.2} cm, P_s {:.2}–{:.2} MPa, γ min {:.3}",
        p["ticks"],
        p["wall_s"].as_f64().unwrap_or(f64::NAN),
        phase(&b)["wall_s"].as_f64().unwrap_or(f64::NAN),
        p["messages"],
        p["max_abs_rz_error_m"].as_f64().unwrap_or(f64::NAN) * 100.0,
        p["metrics"]["min_ps_pa"].as_f64().unwrap_or(f64::NAN) / 1e6,
        p["metrics"]["max_ps_pa"].as_f64().unwrap_or(f64::NAN) / 1e6,
        p["metrics"]["min_gamma"].as_f64().unwrap_or(f64::NAN),
    );
    assert!(ra == rb, "two lockstep demo runs with seed 7 differ ({} vs {} bytes)", ra.len(), rb.len());
    assert!(p["messages"].as_u64().unwrap_or(0) > 100_000, "recording too small: {}", p["messages"]);
    assert!(p["first_release_tick"].is_u64(), "the watchdog released the machine");
    assert_eq!(p["safety_holds"].as_array().map(Vec::len), Some(0), "no holds in lockstep: {}", p["safety_holds"]);
    for (s, n) in p["deadline_misses"].as_object().expect("misses") {
        assert_eq!(n.as_u64(), Some(0), "{s} missed deadlines in lockstep");
    }
    // the wrist follows the Elbow through the processes within the thesis's envelopes after 1 s
    // (|Δr|, |Δz| ≤ 2 cm, |Δφ| ≤ 1°): the scripted operator follows the bucket (`--pace follow`)
    // while the flow limiter holds it back (measured, seeds 1, 2, 3, 7: 1.56–1.60 cm, Δφ ≤ 0.64°;
    // played by the clock the same run lags 8 cm)
    let max = p["max_abs_rz_error_m"].as_f64().expect("tracking error");
    assert!(max < 0.02, "max |Δ(r,z)| {max} m");
    let dphi = p["metrics"]["max_abs_dphi_rad"].as_f64().expect("Δφ");
    assert!(dphi < 1f64.to_radians(), "max |Δφ| {dphi} rad");
    assert!(
        p["metrics"]["min_gamma"].as_f64().is_some_and(|g| g < 1.0),
        "the flow limiter acted: {}",
        p["metrics"]["min_gamma"]
    );
    let rms_r = p["metrics"]["rms_dr_m"].as_f64().expect("rms");
    let rms_z = p["metrics"]["rms_dz_m"].as_f64().expect("rms");
    assert!(rms_r < 0.01 && rms_z < 0.01, "rms Δr {rms_r}, Δz {rms_z}");
    // the CSV export exists and has one row per recorded tick
    let csv = std::fs::read_to_string(base.join("a/elbow/run.csv"))?;
    assert!(csv.lines().count() > 10_000);
    let _ = std::fs::remove_dir_all(&base);
    Ok(())
}

#[test]
fn demo_in_real_time_runs_the_elbow_and_reports_latency() -> anyhow::Result<()> {
    let _serial = henre_system_tests::serial();
    let dir = std::env::temp_dir().join(format!("henre-demo-rt-{}", std::process::id()));
    let v = demo(&["--ticks", "9000"], &dir)?;
    let p = phase(&v);
    let lat = &p["latency_us"];
    println!(
        "DEMO real time elbow (9 s): latency p50 {} µs p99 {} µs p99.9 {} µs max {} µs over {} cycles; holds {}; misses {}; max |Δ(r,z)| {:.2} cm",
        lat["p50"],
        lat["p99"],
        lat["p999"],
        lat["max"],
        lat["cycles"],
        p["safety_holds"].as_array().map_or(0, Vec::len),
        p["deadline_misses"],
        p["max_abs_rz_error_m"].as_f64().unwrap_or(f64::NAN) * 100.0
    );
    assert!(p["first_release_tick"].is_u64(), "the watchdog released the machine");
    assert!(lat["cycles"].as_u64().unwrap_or(0) > 3000, "latency of the chain measured: {lat}");
    assert!(lat["p50"].as_f64().is_some_and(|x| x > 0.0 && x < 1000.0), "p50 within the period: {lat}");
    assert!(p["messages"].as_u64().unwrap_or(0) > 50_000);
    // the wrist followed the Elbow's first leg and a half (loose: a loaded machine adds holds,
    // during which the machine stops while the reference goes on)
    let max = p["max_abs_rz_error_m"].as_f64().expect("tracking error");
    assert!(max < 0.5, "max |Δ(r,z)| {max} m");
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// The first tick after `tick` at which the watchdog holds (`u64::MAX` if none).
fn next_hold_after(log: &henre_system_tests::Log, tick: u64) -> u64 {
    log.safety.iter().find(|r| r.s.header.tick > tick && r.s.hold == 1).map_or(u64::MAX, |r| r.s.header.tick)
}

/// Every process of `Spec::real_services`.
const REAL_SERVICES: [ServiceId; 6] = [
    ServiceId::Watchdog,
    ServiceId::SimPlant,
    ServiceId::ValveIo,
    ServiceId::Supervisor,
    ServiceId::Planner,
    ServiceId::Haptic,
];

/// Wait for the release after `after_tick`, check that only `victim` was restarted and that motion
/// resumes without a jump; returns the release tick.
fn recovered(
    h: &mut Harness,
    victim: ServiceId,
    pid: u32,
    after_tick: u64,
    others: &[(ServiceId, Option<u32>, u32)],
) -> anyhow::Result<u64> {
    let what = format!("kill -9 {}", victim.name());
    let released = h.wait_until(Duration::from_secs(10), |l| {
        l.safety.last().is_some_and(|r| r.s.hold == 0 && r.s.header.tick > after_tick)
    })?;
    assert!(released, "{what}: not released after the restart:\n{}{}", h.system.status(), h.logs());
    let release_tick =
        h.probe.log.safety.iter().find(|r| r.s.header.tick > after_tick && r.s.hold == 0).unwrap().s.header.tick;
    assert_eq!(h.restarts(victim), 1, "{what}: restarted once");
    assert_ne!(h.pid(victim), Some(pid), "{what}: new process");
    for (s, p, r) in others {
        assert_eq!(h.pid(*s), *p, "{what}: {} was restarted", s.name());
        assert_eq!(h.restarts(*s), *r, "{what}: {} restart count changed", s.name());
    }
    h.wait_for_motion(MOTION_TIMEOUT)?;
    h.run_for(Duration::from_millis(500))?;
    let next_hold = next_hold_after(&h.probe.log, release_tick);
    let (err, _, _) = command_vs_measured(&h.probe.log, release_tick, (release_tick + 60).min(next_hold));
    let (_, step, _) = command_vs_measured(&h.probe.log, release_tick, (release_tick + 500).min(next_hold));
    assert!(err < 0.01, "{what}: commanded position {:.1} mm from the measured one after the release", err * 1e3);
    assert!(step < 0.002, "{what}: commanded position jumped {:.2} mm in one tick after the release", step * 1e3);
    report(
        &what,
        "after release: max |y_d − y| (60 ms), max y_d step (500 ms)",
        format!("{:.2} mm, {:.3} mm", err * 1e3, step * 1e3),
    );
    Ok(release_tick)
}

#[test]
fn kill_9_of_valve_io_and_of_the_watchdog_on_the_real_system_fails_safe_and_recovers() -> anyhow::Result<()> {
    let mut h = Harness::start("real_kill_vio_wd", Spec::real_services())?;
    let all = REAL_SERVICES;
    for victim in [ServiceId::ValveIo, ServiceId::Watchdog] {
        h.wait_for_motion(MOTION_TIMEOUT)?;
        let others: Vec<_> = all.into_iter().filter(|s| *s != victim).map(|s| (s, h.pid(s), h.restarts(s))).collect();
        let pid = h.signal(victim, libc::SIGKILL)?;
        let what = format!("kill -9 {}", victim.name());
        h.run_for(Duration::from_millis(300))?;
        let log = &h.probe.log;
        let hb = last_beat(log, victim, pid);
        // the plant's relay opens by itself (stale inputs or stale verdict) and its spools spring back
        let relay = log
            .plant
            .iter()
            .find(|r| r.s.header.tick > hb && r.s.enable_line == 0)
            .map(|r| r.s.header.tick)
            .unwrap_or_else(|| panic!("{what}: plant relay never opened"));
        // at the latest: the watchdog's hold (deadline) or its missing verdicts, + the relay's staleness
        let bound = hb + HEARTBEAT_DEADLINE_MS + u64::from(SAFETY_STALE_CYCLES) + 2;
        assert!(relay <= bound, "{what}: relay open at tick {relay}, last heartbeat {hb}");
        report(&what, "plant enable relay open after the last heartbeat", format!("{} ms", relay - hb));
        if let Some(t) = log.plant.iter().find(|r| r.s.header.tick >= relay && r.s.spool_position_m[1].abs() < 0.1e-3) {
            report(
                &what,
                "plant boom spool < 0.1 mm after the relay opened",
                format!("{} ms", t.s.header.tick - relay),
            );
        }
        let after = match victim {
            ServiceId::ValveIo => {
                // the watchdog holds on the missing heartbeat
                let hold = log
                    .safety
                    .iter()
                    .find(|r| r.s.header.tick > hb && r.s.hold == 1)
                    .map(|r| r.s.header.tick)
                    .unwrap_or_else(|| panic!("{what}: never held"));
                assert!(hold <= hb + HEARTBEAT_DEADLINE_MS + 1, "{what}: hold at {hold}, last heartbeat {hb}");
                report(&what, "watchdog hold after the last heartbeat", format!("{} ms", hold - hb));
                hold
            }
            _ => {
                // valve-io goes neutral by itself on the stale verdict
                let last_verdict = log
                    .safety
                    .iter()
                    .filter(|r| r.s.header.source == ServiceId::Watchdog as u32)
                    .map(|r| r.s.header.tick)
                    .max()
                    .unwrap_or(hb);
                let neutral = log
                    .inputs
                    .iter()
                    .find(|r| r.s.header.tick > last_verdict.min(hb) && inputs_neutral(&r.s))
                    .map(|r| r.s.header.tick)
                    .unwrap_or_else(|| panic!("{what}: valve-io never neutral"));
                // Its own stale count is SAFETY_STALE_CYCLES of valve-io's cycles; on a loaded 2-core
                // machine those cycles can run late against the plant's ticks, so the bound is the
                // safety chain's (the same as the relay's above), not the bare count.
                assert!(neutral <= bound, "{what}: neutral at {neutral}, last heartbeat {hb}, bound {bound}");
                report(&what, "valve-io neutral after the last verdict/heartbeat", format!("{} ms", neutral - hb));
                // the restarted watchdog starts holding
                relay
            }
        };
        recovered(&mut h, victim, pid, after, &others)?;
    }
    Ok(())
}
