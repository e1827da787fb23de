//! System tests: start real service processes under the bench launcher, inject faults, and watch
//! the result on the IPC topics. The purpose-built misbehaving helpers are the `[[bin]]`s of this
//! crate (`henre-test-plant`, `henre-test-producer`).
//!
//! [`Harness`] owns everything a test starts: a unique iceoryx2 prefix ([`ScopedPrefix`], cleaned
//! up last), a run directory with the deployment and one log per process, the supervised
//! processes (killed on drop, also when the test fails) and a [`Probe`] that records the topics.
//! System tests run one at a time (a process-wide lock) so that their timing is not disturbed by
//! each other on a 2-core machine.

use std::path::PathBuf;
use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant};

use anyhow::Context;
use henre_launcher::system::{RunOptions, System};
use henre_launcher::{Backoff, Event};
use henre_runtime::clock::monotonic_ns;
use henre_runtime::{DeploymentFile, Ipc, Sample, ScopedPrefix, Tap};
use henre_shared_types::{
    CylinderCommand, Heartbeat, PlantInputs, SafetyState, SensorFrame, ServiceId, ValveCommand, topic,
};

static SERIAL: Mutex<()> = Mutex::new(());

/// The process-wide lock that runs system tests one at a time (taken by [`Harness`]; tests that
/// start processes without a harness take it themselves).
pub fn serial() -> MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

/// One received sample with the probe's receive time (`CLOCK_MONOTONIC` ns).
#[derive(Clone, Copy, Debug)]
pub struct Rx<T> {
    pub at_ns: u64,
    pub s: T,
}

/// Everything the probe saw.
#[derive(Default, Debug)]
pub struct Log {
    pub safety: Vec<Rx<SafetyState>>,
    pub inputs: Vec<Rx<PlantInputs>>,
    pub plant: Vec<Rx<SensorFrame>>,
    pub sensors: Vec<Rx<SensorFrame>>,
    pub valve: Vec<Rx<ValveCommand>>,
    pub heartbeats: Vec<Rx<Heartbeat>>,
    pub cylinder: Vec<Rx<CylinderCommand>>,
}

impl Log {
    /// Newest heartbeat of `s`.
    pub fn last_heartbeat(&self, s: ServiceId) -> Option<&Heartbeat> {
        self.heartbeats.iter().rev().map(|r| &r.s).find(|h| h.header.source == s as u32)
    }

    pub fn last_safety(&self) -> Option<&SafetyState> {
        self.safety.last().map(|r| &r.s)
    }
}

/// Records topics of a deployment (the test process's own iceoryx2 node).
pub struct Probe {
    safety: Tap<SafetyState>,
    inputs: Tap<PlantInputs>,
    plant: Tap<SensorFrame>,
    sensors: Tap<SensorFrame>,
    valve: Tap<ValveCommand>,
    heartbeats: Tap<Heartbeat>,
    cylinder: Tap<CylinderCommand>,
    pub log: Log,
    _ipc: Ipc,
}

fn drain<T: Sample>(tap: &mut Tap<T>, out: &mut Vec<Rx<T>>) -> anyhow::Result<()> {
    let at_ns = monotonic_ns();
    tap.drain(|s| out.push(Rx { at_ns, s: *s }))?;
    Ok(())
}

impl Probe {
    pub fn new(prefix: &str) -> anyhow::Result<Self> {
        let ipc = Ipc::new(prefix, "probe", None)?;
        Ok(Self {
            safety: ipc.tap(topic::SAFETY_STATE, 512)?,
            inputs: ipc.tap(topic::PLANT_INPUTS, 512)?,
            plant: ipc.tap(topic::PLANT_SENSORS, 512)?,
            sensors: ipc.tap(topic::SENSOR_FRAME, 512)?,
            valve: ipc.tap(topic::VALVE_COMMAND, 512)?,
            heartbeats: ipc.tap(topic::HEARTBEAT, 512)?,
            cylinder: ipc.tap(topic::CYLINDER_COMMAND, 512)?,
            log: Log::default(),
            _ipc: ipc,
        })
    }

    /// Drain everything that arrived.
    pub fn pump(&mut self) -> anyhow::Result<()> {
        drain(&mut self.safety, &mut self.log.safety)?;
        drain(&mut self.inputs, &mut self.log.inputs)?;
        drain(&mut self.plant, &mut self.log.plant)?;
        drain(&mut self.sensors, &mut self.log.sensors)?;
        drain(&mut self.valve, &mut self.log.valve)?;
        drain(&mut self.heartbeats, &mut self.log.heartbeats)?;
        drain(&mut self.cylinder, &mut self.log.cylinder)?;
        Ok(())
    }
}

/// What a harness starts.
#[derive(Clone, Debug)]
pub struct Spec {
    /// Services of the deployment (and the processes started).
    pub services: Vec<ServiceId>,
    /// Services the watchdog requires.
    pub required: Vec<ServiceId>,
    /// Helper executables standing in for services.
    pub programs: Vec<(ServiceId, String)>,
    pub extra_args: Vec<(ServiceId, Vec<String>)>,
    pub lockstep: bool,
    /// Appended to the generated deployment file.
    pub extra_toml: String,
}

impl Spec {
    /// The fault-test bench: test plant, valve-io, watchdog, and the producer helper standing in
    /// for the supervisor (planner and haptic are not part of it).
    pub fn fault_bench() -> Self {
        Self {
            services: vec![ServiceId::Watchdog, ServiceId::SimPlant, ServiceId::ValveIo, ServiceId::Supervisor],
            required: vec![ServiceId::SimPlant, ServiceId::ValveIo, ServiceId::Supervisor],
            programs: vec![
                (ServiceId::SimPlant, "henre-test-plant".into()),
                (ServiceId::Supervisor, "henre-test-producer".into()),
            ],
            extra_args: vec![],
            lockstep: false,
            extra_toml: String::new(),
        }
    }
}

impl Spec {
    /// Every real service (no helpers): the sim-plant (hifi) starting with the wrist at the dig
    /// path's start, valve-io, supervisor, planner, and the haptic process playing the scripted
    /// dig cycle repeatedly; the watchdog requires all of them.
    pub fn real_services() -> Self {
        let all =
            vec![ServiceId::SimPlant, ServiceId::ValveIo, ServiceId::Supervisor, ServiceId::Planner, ServiceId::Haptic];
        let mut services = vec![ServiceId::Watchdog];
        services.extend(&all);
        Self {
            services,
            required: all,
            programs: vec![],
            extra_args: vec![(
                ServiceId::Haptic,
                ["--device", "scripted", "--path", "dig", "--lead-in", "0.5", "--cycles", "100"]
                    .map(String::from)
                    .to_vec(),
            )],
            lockstep: false,
            extra_toml: "initial_wrist_pose = [0.0, 2.1, 0.6, 1.2]\n".into(),
        }
    }
}

/// Fault-bench settings that tests assert against.
pub const STALE_CYCLES: u32 = 3;
pub const SAFETY_STALE_CYCLES: u32 = 5;
/// (The bench default is 5 ms; 10 ms keeps a loaded 2-core CI machine from adding spurious holds.)
pub const HEARTBEAT_DEADLINE_MS: u64 = 10;
pub const SETTLE_MS: u64 = 100;

/// A started system plus its probe; stops and cleans up everything on drop.
pub struct Harness {
    pub system: System,
    pub probe: Probe,
    pub events: Vec<Event>,
    pub dir: PathBuf,
    prefix: ScopedPrefix,
    _serial: MutexGuard<'static, ()>,
}

fn helper(name: &str) -> anyhow::Result<PathBuf> {
    henre_launcher::find_executable(name).with_context(|| format!("helper {name}"))
}

impl Harness {
    pub fn start(tag: &str, spec: Spec) -> anyhow::Result<Self> {
        Self::start_with(tag, spec, false)
    }

    /// Start with the recorder writing `<run dir>/run.mcap` (the spec must include the recorder).
    pub fn start_recording(tag: &str, spec: Spec) -> anyhow::Result<Self> {
        Self::start_with(tag, spec, true)
    }

    fn start_with(tag: &str, spec: Spec, record: bool) -> anyhow::Result<Self> {
        let serial = serial();
        let prefix = ScopedPrefix::new(tag);
        let dir = std::env::temp_dir().join(format!("henre-systest-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let names = |v: &[ServiceId]| v.iter().map(|s| format!("{:?}", s.name())).collect::<Vec<_>>().join(", ");
        let text = format!(
            "[deployment]\nname = \"test-{tag}\"\nprefix = \"{p}\"\nclock = \"{clock}\"\nservices = [{svc}]\n\
             lockstep_stall_ms = 3000\n\n[timing.watchdog]\nspin_us = 0\n\n\
             [watchdog]\nrequired = [{req}]\nheartbeat_deadline_ms = {HEARTBEAT_DEADLINE_MS}\noutput_deadline_ms = {HEARTBEAT_DEADLINE_MS}\nsettle_ms = {SETTLE_MS}\ncleanup_period_ms = 100\n\n\
             [valve-io]\nbackend = \"sim\"\nstale_cycles = {STALE_CYCLES}\nsafety_stale_cycles = {SAFETY_STALE_CYCLES}\n\n\
             [sim-plant]\nsafety_stale_cycles = {SAFETY_STALE_CYCLES}\n{extra}",
            p = prefix.as_str(),
            clock = if spec.lockstep { "lockstep" } else { "realtime" },
            svc = names(&spec.services),
            req = names(&spec.required),
            extra = spec.extra_toml,
        );
        let file = DeploymentFile::parse(&text, "system-test deployment", &dir)?;
        let mut programs = Vec::new();
        for (s, name) in &spec.programs {
            programs.push((*s, helper(name)?));
        }
        let opts = RunOptions {
            run_dir: dir.clone(),
            record: record.then(|| dir.join("run.mcap")),
            extra_args: spec.extra_args.clone(),
            programs,
            log_to_files: true,
            backoff: Backoff {
                initial: Duration::from_millis(100),
                max: Duration::from_secs(1),
                reset_after: Duration::from_secs(10),
            },
        };
        let probe = Probe::new(prefix.as_str())?;
        let (system, events) = System::start(file, opts)?;
        Ok(Self { system, probe, events, dir, prefix, _serial: serial })
    }

    /// Pump the probe and the launcher for `d`.
    pub fn run_for(&mut self, d: Duration) -> anyhow::Result<()> {
        let end = Instant::now() + d;
        while Instant::now() < end {
            self.step()?;
        }
        Ok(())
    }

    fn step(&mut self) -> anyhow::Result<()> {
        self.probe.pump()?;
        self.events.extend(self.system.launcher.poll());
        std::thread::sleep(Duration::from_micros(300));
        Ok(())
    }

    /// Pump until `pred` holds (true) or `timeout` passes (false).
    pub fn wait_until(&mut self, timeout: Duration, mut pred: impl FnMut(&Log) -> bool) -> anyhow::Result<bool> {
        let end = Instant::now() + timeout;
        while Instant::now() < end {
            self.step()?;
            if pred(&self.probe.log) {
                return Ok(true);
            }
        }
        Ok(false)
    }

    /// Wait until the watchdog has released the machine and the boom spool is commanded away
    /// from neutral (motion), up to `timeout`.
    pub fn wait_for_motion(&mut self, timeout: Duration) -> anyhow::Result<()> {
        let ok = self.wait_until(timeout, |l| {
            l.last_safety().is_some_and(|s| s.hold == 0)
                && l.inputs.last().is_some_and(|p| p.s.enable == 1 && (p.s.spool_voltage[1] - 6.0).abs() > 0.3)
                && l.plant.last().is_some_and(|p| p.s.spool_position_m[1].abs() > 0.5e-3)
        })?;
        if !ok {
            anyhow::bail!("no motion within {timeout:?}: {}\nlogs: {}", self.system.status(), self.logs());
        }
        Ok(())
    }

    /// Supervise until the plant finished its ticks (lockstep), up to `timeout`.
    pub fn wait_run_complete(&mut self, timeout: Duration) -> anyhow::Result<bool> {
        let end = Instant::now() + timeout;
        while Instant::now() < end {
            self.step()?;
            if self.system.launcher.run_complete() {
                return Ok(true);
            }
        }
        Ok(false)
    }

    /// The recording of this run, if the recorder was started.
    pub fn recording(&self) -> Option<PathBuf> {
        self.system.opts.record.clone()
    }

    /// Send `signal` to a service's process; returns its pid.
    pub fn signal(&mut self, service: ServiceId, signal: i32) -> anyhow::Result<u32> {
        let pid =
            self.system.launcher.pid(service.name()).with_context(|| format!("{} not running", service.name()))?;
        if !self.system.launcher.signal(service.name(), signal) {
            anyhow::bail!("signal {signal} to {} failed", service.name());
        }
        Ok(pid)
    }

    pub fn pid(&self, service: ServiceId) -> Option<u32> {
        self.system.launcher.pid(service.name())
    }

    pub fn restarts(&self, service: ServiceId) -> u32 {
        self.system.launcher.restarts(service.name()).unwrap_or(0)
    }

    /// The tail of every process log (for failure messages).
    pub fn logs(&self) -> String {
        let mut s = String::new();
        if let Ok(rd) = std::fs::read_dir(&self.dir) {
            for e in rd.flatten() {
                let p = e.path();
                if p.extension().is_some_and(|x| x == "log") {
                    let text = std::fs::read_to_string(&p).unwrap_or_default();
                    let tail: Vec<&str> = text.lines().rev().take(8).collect();
                    s.push_str(&format!("\n--- {}\n", p.display()));
                    for l in tail.into_iter().rev() {
                        s.push_str(l);
                        s.push('\n');
                    }
                }
            }
        }
        s
    }

    /// A process's whole log.
    pub fn log_of(&self, service: ServiceId) -> String {
        std::fs::read_to_string(self.dir.join(format!("{}.log", service.name()))).unwrap_or_default()
    }

    pub fn prefix(&self) -> &str {
        self.prefix.as_str()
    }
}

impl Drop for Harness {
    fn drop(&mut self) {
        self.system.stop(Duration::from_millis(500));
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.dir);
        } else {
            eprintln!("system-test logs kept in {}{}", self.dir.display(), self.logs());
        }
    }
}

/// True if every spool of a plant input is at neutral.
pub fn inputs_neutral(p: &PlantInputs) -> bool {
    p.spool_voltage.iter().all(|v| *v == henre_shared_types::valve_limits::SPOOL_NEUTRAL_V)
}

/// Print one reaction-time line (collected from `--nocapture` runs for the report).
pub fn report(test: &str, what: &str, value: String) {
    println!("REACTION {test}: {what} = {value}");
}
