//! `henre bench pipeline`: the latency of the 1 kHz chain — from valve-io publishing the
//! sensor frame of a tick to valve-io holding the valve command computed from it, through the
//! planner and the supervisor processes — while the plant runs, with two baselines measured in
//! the same run:
//!
//! - **iceoryx2 hop**: one publisher thread and one subscriber thread on this machine, woken
//!   the way the services are: the publisher sleeps to the 1 ms boundary and publishes (the
//!   output notifies the topic's event service), the subscriber blocks on its listener until the
//!   sample is there — the cost of one shared-memory hop including the wake-up. The former
//!   variant (the subscriber sleeps to the boundary and spins with `sched_yield`) is measured
//!   too (`iceoryx2_hop_spin`), for comparison with the figures before the event-driven waits.
//! - **UDP chain**: the same three hops (valve-io → planner → supervisor → valve-io) over UDP
//!   loopback, each stage a thread in a blocking `recv` (the thesis's transport), 232-byte
//!   datagrams like the sample sizes.
//!
//! The pipeline runs real processes under the launcher: the watchdog, the plant (hifi, starting
//! with the wrist at the dig path's start), valve-io (which records the latency histogram), the
//! supervisor, the planner (the real `Planner`: constrained IK in the loop) and the haptic
//! process playing the scripted dig cycle over and over, so the arm moves during the whole
//! measurement. `PipelineOptions::planner_stage = PassThrough` replaces the planner by its
//! documented pass-through stage (`henre-planner --stage pass-through`, holds the measured
//! pose; no haptic process) to isolate the IPC cost. Missed cycles are the deadline misses the
//! chain's processes report in their heartbeats during the measurement.
//!
//! `PipelineOptions::priority` > 0 runs every service of the run and the baseline threads with
//! `SCHED_FIFO` at that priority (as the cab's systemd units do; needs CAP_SYS_NICE), 0 leaves
//! the deployment's scheduling (the bench deployment: normal scheduling). The load average of the
//! machine at the start and the end of the run is part of the report (other work on the machine
//! is the main source of the tail).

use std::net::UdpSocket;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use henre_runtime::clock::{apply_scheduling, monotonic_ns, set_min_timer_slack, sleep_until_ns};
use henre_runtime::stats::Histogram;
use henre_runtime::toml::Value;
use henre_runtime::{ClockMode, Ipc, ScopedPrefix, StopFlag};
use henre_shared_types::{SensorFrame, ServiceId, topic};

use crate::system::{RunOptions, System, bench_deployment};
use crate::{Backoff, LaunchError, ProcState};

/// The plant executable.
pub const DEFAULT_PLANT_EXE: &str = "henre-sim-plant";

const PERIOD_NS: u64 = 1_000_000;

/// Options of the pipeline benchmark.
#[derive(Clone, Debug)]
pub struct PipelineOptions {
    /// Measured time of the pipeline (s); ≥ 60 for 60 000 cycles.
    pub seconds: f64,
    /// Measured time of each baseline (s).
    pub baseline_seconds: f64,
    /// Plant executable (name or path).
    pub plant_exe: String,
    pub fidelity: String,
    pub run_dir: PathBuf,
    pub planner_stage: PlannerStage,
    /// SCHED_FIFO priority of the services and the baseline threads (1–99); 0: as deployed.
    pub priority: u32,
}

/// What runs as the planner hop.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlannerStage {
    /// The real planner, fed by the haptic process's scripted dig cycle.
    Planner,
    /// `henre-planner --stage pass-through` (no haptic process).
    PassThrough,
}

/// Where the dig path starts (the Elbow's start, wrist `[θ, r, z, φ]`): the plant starts there.
pub const DIG_START_WRIST_POSE: [f64; 4] = [0.0, 2.10, 0.60, 1.2];

impl Default for PipelineOptions {
    fn default() -> Self {
        Self {
            seconds: 65.0,
            baseline_seconds: 10.0,
            plant_exe: DEFAULT_PLANT_EXE.into(),
            fidelity: "hifi".into(),
            run_dir: PathBuf::from("out/bench-pipeline"),
            planner_stage: PlannerStage::Planner,
            priority: 0,
        }
    }
}

/// The services of a pipeline run that get `PipelineOptions::priority`.
const PRIORITY_SERVICES: [ServiceId; 6] =
    [ServiceId::Watchdog, ServiceId::SimPlant, ServiceId::ValveIo, ServiceId::Supervisor, ServiceId::Planner, ServiceId::Haptic];

/// `/proc/loadavg`: the 1, 5 and 15 minute load averages (zeros if unreadable).
pub fn load_average() -> [f64; 3] {
    let text = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    let mut it = text.split_whitespace().map(|v| v.parse::<f64>().unwrap_or(0.0));
    [it.next().unwrap_or(0.0), it.next().unwrap_or(0.0), it.next().unwrap_or(0.0)]
}

/// Apply the benchmark's priority to the calling (baseline) thread.
fn baseline_priority(priority: u32) -> Result<(), LaunchError> {
    apply_scheduling(priority, None).map_err(|e| LaunchError::Io(std::io::Error::other(e.to_string())))
}

/// Percentiles of one histogram (µs).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Percentiles {
    pub p50_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub max_us: f64,
    pub mean_us: f64,
    pub count: u64,
}

impl Percentiles {
    pub fn of(h: &Histogram) -> Self {
        let us = |ns: u64| ns as f64 / 1000.0;
        Self {
            p50_us: us(h.quantile_ns(0.5)),
            p99_us: us(h.quantile_ns(0.99)),
            p999_us: us(h.quantile_ns(0.999)),
            max_us: us(h.max_ns()),
            mean_us: h.mean_ns() / 1000.0,
            count: h.count(),
        }
    }
}

/// Result of [`run_pipeline`].
#[derive(Clone, Debug, Default)]
pub struct PipelineReport {
    pub pipeline: Percentiles,
    /// Cycles whose valve command did not reach valve-io within its wait (not in `pipeline`).
    pub late_cycles: u64,
    pub missed_cycles: u64,
    /// Deadline misses per chain process during the measurement.
    pub missed_by_service: Vec<(String, u64)>,
    pub iceoryx2_hop: Percentiles,
    /// The hop with the former wait (sleep to the boundary, spin with `sched_yield`).
    pub iceoryx2_hop_spin: Percentiles,
    pub udp_chain: Percentiles,
    pub seconds: f64,
    pub plant: String,
    pub planner_stage: String,
    /// SCHED_FIFO priority used (0: normal scheduling).
    pub priority: u32,
    /// Load average (1, 5, 15 min) before the baselines and after the pipeline.
    pub load_average_start: [f64; 3],
    pub load_average_end: [f64; 3],
}

/// How the subscriber of [`iceoryx2_hop`] waits.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HopWait {
    /// Block on the topic's event listener (the services' wait).
    Events,
    /// Sleep to the boundary, then poll with `sched_yield` (the services' former wait).
    Spin,
}

/// One raw iceoryx2 hop at 1 kHz between two threads, for `seconds`, the threads at SCHED_FIFO
/// `priority` (0: normal scheduling).
pub fn iceoryx2_hop(seconds: f64, wait: HopWait, priority: u32) -> Result<Histogram, LaunchError> {
    let prefix = ScopedPrefix::new("bench_hop");
    let p = prefix.as_str().to_string();
    let cycles = (seconds * 1000.0) as u64;
    let ready = Arc::new(AtomicBool::new(false));
    let r2 = ready.clone();
    let p2 = p.clone();
    let sub = std::thread::spawn(move || -> Result<Histogram, IpcErrorText> {
        set_min_timer_slack();
        apply_scheduling(priority, None).map_err(text)?;
        let ipc = Ipc::new(&p2, "hop-sub", None).map_err(text)?;
        let mut input = ipc.input::<SensorFrame>(topic::SENSOR_FRAME, 0).map_err(text)?;
        if wait == HopWait::Events {
            input = input.awaited();
        }
        r2.store(true, Ordering::SeqCst);
        let mut h = Histogram::new();
        let mut seen = 0u64;
        let start = monotonic_ns() / PERIOD_NS + 20;
        for k in start..start + cycles + 10 {
            if wait == HopWait::Spin {
                sleep_until_ns(k * PERIOD_NS);
            }
            let deadline = k * PERIOD_NS + 500_000;
            loop {
                input.poll().map_err(text)?;
                if let Some(s) = input.newest()
                    && s.header.seq != seen
                {
                    seen = s.header.seq;
                    h.record(monotonic_ns().saturating_sub(s.header.stamp_ns));
                    break;
                }
                let now = monotonic_ns();
                if now > deadline {
                    break;
                }
                match wait {
                    HopWait::Events => {
                        henre_runtime::Awaitable::wait_event(&mut input, deadline - now).map_err(text)?;
                    }
                    HopWait::Spin => std::thread::yield_now(),
                }
            }
            if h.count() >= cycles {
                break;
            }
        }
        Ok(h)
    });
    // the publisher in its own thread too, so the main thread's scheduling (inherited by the
    // service processes it starts later) is never changed
    let publisher = std::thread::spawn(move || -> Result<(), IpcErrorText> {
        set_min_timer_slack();
        apply_scheduling(priority, None).map_err(text)?;
        let ipc = Ipc::new(&p, "hop-pub", None).map_err(text)?;
        let mut out = ipc.output::<SensorFrame>(topic::SENSOR_FRAME, ServiceId::ValveIo).map_err(text)?;
        let t0 = Instant::now();
        while !ready.load(Ordering::SeqCst) {
            if t0.elapsed() > Duration::from_secs(10) {
                return Err(IpcErrorText("hop subscriber did not start".into()));
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        let start = monotonic_ns() / PERIOD_NS + 20;
        for k in start..start + cycles + 10 {
            sleep_until_ns(k * PERIOD_NS);
            let mut f = SensorFrame::default();
            out.publish(&mut f, &henre_runtime::Tick::realtime(k, PERIOD_NS, monotonic_ns()), 0).map_err(text)?;
        }
        Ok(())
    });
    let published = publisher.join().map_err(|_| LaunchError::Io(std::io::Error::other("hop publisher panicked")))?;
    let h = sub.join().map_err(|_| LaunchError::Io(std::io::Error::other("hop subscriber panicked")))?;
    published.map_err(|e| LaunchError::Io(std::io::Error::other(e.0)))?;
    h.map_err(|e| LaunchError::Io(std::io::Error::other(e.0)))
}

struct IpcErrorText(String);
fn text(e: impl std::fmt::Display) -> IpcErrorText {
    IpcErrorText(e.to_string())
}

/// The three-hop chain over UDP loopback at 1 kHz, for `seconds`, the threads at SCHED_FIFO
/// `priority` (0: normal scheduling).
pub fn udp_chain(seconds: f64, priority: u32) -> Result<Histogram, LaunchError> {
    const SIZE: usize = 232;
    let cycles = (seconds * 1000.0) as u64;
    let bind = || UdpSocket::bind("127.0.0.1:0");
    let (src, s1, s2, sink) = (bind()?, bind()?, bind()?, bind()?);
    let (a1, a2, a3) = (s1.local_addr()?, s2.local_addr()?, sink.local_addr()?);
    for s in [&s1, &s2, &sink] {
        s.set_read_timeout(Some(Duration::from_millis(200)))?;
    }
    let stop = Arc::new(AtomicBool::new(false));
    let stage = |rx: UdpSocket, to: std::net::SocketAddr, stop: Arc<AtomicBool>| {
        std::thread::spawn(move || {
            let _ = apply_scheduling(priority, None);
            let mut buf = [0u8; SIZE];
            while !stop.load(Ordering::Relaxed) {
                if let Ok(n) = rx.recv(&mut buf) {
                    let _ = rx.send_to(&buf[..n], to);
                }
            }
        })
    };
    let t1 = stage(s1, a2, stop.clone());
    let t2 = stage(s2, a3, stop.clone());
    let stop3 = stop.clone();
    let t3 = std::thread::spawn(move || {
        let _ = apply_scheduling(priority, None);
        let mut h = Histogram::new();
        let mut buf = [0u8; SIZE];
        while !stop3.load(Ordering::Relaxed) && h.count() < cycles {
            if let Ok(n) = sink.recv(&mut buf)
                && n >= 8
            {
                let mut b = [0u8; 8];
                b.copy_from_slice(&buf[..8]);
                h.record(monotonic_ns().saturating_sub(u64::from_le_bytes(b)));
            }
        }
        h
    });
    let source = std::thread::spawn(move || -> std::io::Result<()> {
        set_min_timer_slack();
        let _ = apply_scheduling(priority, None);
        let start = monotonic_ns() / PERIOD_NS + 20;
        let mut buf = [0u8; SIZE];
        for k in start..start + cycles + 10 {
            sleep_until_ns(k * PERIOD_NS);
            buf[..8].copy_from_slice(&monotonic_ns().to_le_bytes());
            src.send_to(&buf, a1)?;
        }
        Ok(())
    });
    let sent = source.join().map_err(|_| LaunchError::Io(std::io::Error::other("udp source panicked")))?;
    std::thread::sleep(Duration::from_millis(50));
    stop.store(true, Ordering::Relaxed);
    let h = t3.join().map_err(|_| LaunchError::Io(std::io::Error::other("udp sink panicked")))?;
    let _ = t1.join();
    let _ = t2.join();
    sent?;
    Ok(h)
}

const CHAIN: [ServiceId; 4] = [ServiceId::SimPlant, ServiceId::ValveIo, ServiceId::Planner, ServiceId::Supervisor];

/// The full pipeline benchmark (baselines first, then the processes).
pub fn run_pipeline(opts: &PipelineOptions, stop: &StopFlag, mut progress: impl FnMut(&str)) -> Result<PipelineReport, LaunchError> {
    let load_average_start = load_average();
    let prio = opts.priority;
    if prio > 0 {
        // fail early and clearly if SCHED_FIFO is not permitted
        std::thread::spawn(move || baseline_priority(prio))
            .join()
            .map_err(|_| LaunchError::Io(std::io::Error::other("priority check panicked")))??;
    }
    progress(&format!("baseline: iceoryx2 hop (event-driven), {:.0} s", opts.baseline_seconds));
    let hop = iceoryx2_hop(opts.baseline_seconds, HopWait::Events, prio)?;
    progress(&format!("baseline: iceoryx2 hop (sleep + spin, the former wait), {:.0} s", opts.baseline_seconds));
    let hop_spin = iceoryx2_hop(opts.baseline_seconds, HopWait::Spin, prio)?;
    progress(&format!("baseline: UDP chain, {:.0} s", opts.baseline_seconds));
    let udp = udp_chain(opts.baseline_seconds, prio)?;

    let prefix = ScopedPrefix::new("bench_pipeline");
    let mut file = bench_deployment().map_err(|e| LaunchError::Io(std::io::Error::other(e.to_string())))?;
    file.deployment.prefix = prefix.as_str().to_string();
    file.deployment.clock = ClockMode::Realtime;
    let real = opts.planner_stage == PlannerStage::Planner;
    let mut services = vec!["watchdog", "sim-plant", "valve-io", "supervisor", "planner"];
    if real {
        services.push("haptic");
    }
    file.deployment.services = services.iter().map(|s| s.to_string()).collect();
    file.set_field(ServiceId::SimPlant, "fidelity", Value::String(opts.fidelity.clone()));
    file.set_field(
        ServiceId::SimPlant,
        "initial_wrist_pose",
        Value::Array(DIG_START_WRIST_POSE.iter().map(|x| Value::Float(*x)).collect()),
    );
    if prio > 0 {
        for s in PRIORITY_SERVICES {
            file.timing.entry(s.name().to_string()).or_default().priority = prio;
        }
    }
    file.set_field(
        ServiceId::Watchdog,
        "required",
        Value::Array(services[1..].iter().map(|s| Value::String(s.to_string())).collect()),
    );
    let latency_file = opts.run_dir.join("latency.txt");
    let _ = std::fs::remove_file(&latency_file);
    let plant = {
        let p = PathBuf::from(&opts.plant_exe);
        if p.components().count() > 1 { p } else { crate::find_executable(&opts.plant_exe)? }
    };
    let warmup_ms = 1500u64;
    let ropts = RunOptions {
        run_dir: opts.run_dir.clone(),
        record: None,
        extra_args: vec![
            (
                ServiceId::ValveIo,
                vec!["--latency-out".into(), latency_file.display().to_string(), "--latency-skip-ms".into(), warmup_ms.to_string()],
            ),
            if real {
                (ServiceId::Haptic, ["--device", "scripted", "--path", "dig", "--lead-in", "1", "--cycles", "1000"].map(String::from).to_vec())
            } else {
                (ServiceId::Planner, vec!["--stage".into(), "pass-through".into()])
            },
        ],
        programs: vec![(ServiceId::SimPlant, plant.clone())],
        log_to_files: true,
        backoff: Backoff::default(),
    };
    progress(&format!("pipeline: {:.0} s with the plant ({}), {}", opts.seconds, opts.fidelity, plant.display()));
    let (mut sys, _) = System::start(file, ropts)?;
    sys.supervise(stop, Some(Duration::from_millis(warmup_ms)), None, |_| {}, |_| {});
    let misses = |sys: &System| -> Vec<u64> {
        CHAIN.iter().map(|s| sys.board().and_then(|b| b.heartbeat(*s)).map_or(0, |h| h.deadline_misses)).collect()
    };
    let _ = sys.status();
    let before = misses(&sys);
    let t0 = Instant::now();
    sys.supervise(stop, Some(Duration::from_secs_f64(opts.seconds)), None, |_| {}, |_| {});
    let _ = sys.status();
    let after = misses(&sys);
    let measured = t0.elapsed().as_secs_f64();
    let crashed: Vec<String> = sys
        .launcher
        .states()
        .into_iter()
        .filter(|(_, st, restarts)| *restarts > 0 || !matches!(st, ProcState::Running { .. }))
        .map(|(n, st, r)| format!("{n}: {st:?}, {r} restarts"))
        .collect();
    sys.stop(Duration::from_secs(3));
    drop(sys);
    drop(prefix);
    if !crashed.is_empty() {
        return Err(LaunchError::Io(std::io::Error::other(format!(
            "the pipeline did not run cleanly ({}); logs in {}",
            crashed.join("; "),
            opts.run_dir.display()
        ))));
    }
    let text = std::fs::read_to_string(&latency_file)?;
    let h = Histogram::from_text(&text).ok_or_else(|| LaunchError::Io(std::io::Error::other("valve-io latency file is malformed")))?;
    let late_cycles = std::fs::read_to_string(format!("{}.late", latency_file.display()))
        .ok()
        .and_then(|t| t.trim().parse().ok())
        .unwrap_or(0);
    let missed_by_service: Vec<(String, u64)> =
        CHAIN.iter().zip(before.iter().zip(&after)).map(|(s, (b, a))| (s.name().to_string(), a.saturating_sub(*b))).collect();
    Ok(PipelineReport {
        pipeline: Percentiles::of(&h),
        late_cycles,
        missed_cycles: missed_by_service.iter().map(|(_, n)| n).sum(),
        missed_by_service,
        iceoryx2_hop: Percentiles::of(&hop),
        iceoryx2_hop_spin: Percentiles::of(&hop_spin),
        udp_chain: Percentiles::of(&udp),
        priority: prio,
        load_average_start,
        load_average_end: load_average(),
        seconds: measured,
        plant: format!("{} ({})", plant.display(), opts.fidelity),
        planner_stage: if real {
            "planner (henre-planner with the Planner library; henre-haptic playing the scripted dig cycle)".into()
        } else {
            "pass-through (henre-planner --stage pass-through: holds the measured pose, no haptic)".into()
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn baselines_measure_something_plausible() {
        for wait in [HopWait::Events, HopWait::Spin] {
            let hop = iceoryx2_hop(0.3, wait, 0).expect("hop");
            // ≈ 300 periods; on a loaded machine some periods miss their sample (the spin
            // variant gives up 500 µs after the boundary)
            assert!(hop.count() >= 150, "{wait:?}: {} samples", hop.count());
            let p = Percentiles::of(&hop);
            assert!(p.p50_us > 0.0 && p.p50_us < 1000.0, "{wait:?}: {p:?}");
        }
        let udp = udp_chain(0.3, 0).expect("udp");
        assert!(udp.count() >= 250);
        assert!(Percentiles::of(&udp).p50_us > 0.0);
    }
}
