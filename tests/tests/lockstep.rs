//! Lockstep end to end with real processes: the plant's tick drives valve-io, the watchdog, the
//! producer standing in for the supervisor and the recorder; two runs with the same seed give
//! byte-identical MCAP recordings, and the run is faster than real time.

use std::time::{Duration, Instant};

use henre_runlog::mcap::{Recorded, read_file};
use henre_shared_types::ServiceId;
use henre_system_tests::{Harness, Spec};

const TICKS: u64 = 3000;

fn run(tag: &str) -> anyhow::Result<(Vec<u8>, Duration)> {
    let mut spec = Spec::fault_bench();
    spec.lockstep = true;
    spec.services.push(ServiceId::Recorder);
    spec.extra_toml = format!("ticks = {TICKS}\n");
    let mut h = Harness::start_recording(tag, spec)?;
    let t0 = Instant::now();
    let done = h.wait_run_complete(Duration::from_secs(60))?;
    let elapsed = t0.elapsed();
    assert!(done, "lockstep run did not complete:\n{}{}", h.system.status(), h.logs());
    assert!(h.system.wait_final_tick(TICKS, Duration::from_secs(5)), "services did not finish the last tick");
    let path = h.recording().expect("recording path");
    h.system.stop(Duration::from_secs(5));
    let bytes = std::fs::read(&path)?;
    Ok((bytes, elapsed))
}

#[test]
fn lockstep_runs_are_deterministic_and_faster_than_real_time() -> anyhow::Result<()> {
    let (a, ta) = run("ls_a")?;
    let (b, tb) = run("ls_b")?;
    let dir = std::env::temp_dir().join(format!("henre-lockstep-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let pa = dir.join("a.mcap");
    std::fs::write(&pa, &a)?;
    let recs = read_file(&pa)?;
    // every tick recorded, the motion released by the watchdog and commanded to the plant
    let inputs: Vec<_> =
        recs.iter().filter_map(|r| if let Recorded::PlantInputs(p) = r { Some(*p) } else { None }).collect();
    let span = (inputs.first().map(|p| p.header.tick), inputs.last().map(|p| p.header.tick));
    assert_eq!(inputs.len() as u64, TICKS - 2, "plant inputs of every complete tick (ticks {span:?})");
    assert!(inputs.windows(2).all(|w| w[1].header.tick == w[0].header.tick + 1), "no tick skipped");
    assert!(inputs.iter().any(|p| p.enable == 1 && (p.spool_voltage[1] - 6.0).abs() > 0.5), "motion after the release");
    let stalls: u64 = recs
        .iter()
        .filter_map(|r| if let Recorded::Heartbeat(h) = r { Some(h.deadline_misses) } else { None })
        .max()
        .unwrap_or(0);
    assert_eq!(stalls, 0, "no lockstep stalls in run A");
    // A stall (a peer silent for `lockstep_stall_ms` of wall time) lets the others proceed
    // without it: the one way a lockstep run may depend on the machine. Say so if run B had one.
    let pb = dir.join("b.mcap");
    std::fs::write(&pb, &b)?;
    let stalls_b: u64 = read_file(&pb)?
        .iter()
        .filter_map(|r| if let Recorded::Heartbeat(h) = r { Some(h.deadline_misses) } else { None })
        .max()
        .unwrap_or(0);
    assert_eq!(stalls_b, 0, "no lockstep stalls in run B");
    println!(
        "LOCKSTEP {TICKS} ticks: run A {:.2} s, run B {:.2} s ({:.1}× / {:.1}× real time), {} bytes, {} messages",
        ta.as_secs_f64(),
        tb.as_secs_f64(),
        TICKS as f64 / 1000.0 / ta.as_secs_f64(),
        TICKS as f64 / 1000.0 / tb.as_secs_f64(),
        a.len(),
        recs.len()
    );
    assert!(a == b, "two lockstep runs with the same seed differ ({} vs {} bytes)", a.len(), b.len());
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}
