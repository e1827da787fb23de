//! The bench launcher (DESIGN §5): the supervision systemd does on the cab computer, for the
//! bench and the tests — spawn the service processes, reap them, restart a crashed one with
//! exponential back-off (never the others), run iceoryx2 dead-node cleanup before a restart,
//! report status, and stop everything cleanly (SIGTERM, then SIGKILL after a timeout).
//!
//! - [`find_executable`] locates `henre-*` executables: next to the current executable, in the
//!   cargo target directory, or — when running under cargo (`CARGO` set) — builds them first.
//! - [`Launcher`] supervises a set of [`ProcSpec`]s.
//! - [`StatusBoard`] reads heartbeats and the safety verdict for a live status line.
//! - [`system`] builds the standard process set of a deployment and supervises it (`henre up`,
//!   the demo, system tests).

pub mod bench;
pub mod system;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use henre_runtime::{DeploymentFile, Input, Ipc, IpcError, MultiInput, Tick};
use henre_shared_types::{Heartbeat, SafetyState, ServiceId, ServiceState, safety_reason, topic};

/// Exit code of a service that cannot start because of its configuration or a missing
/// capability (sysexits `EX_CONFIG`): restarting it would not help, so it is not restarted.
/// The services exit with it through `henre_runtime::exit_status` (a bad deployment file or
/// section, an unknown option, a backend that is not built in).
pub const EXIT_UNAVAILABLE: i32 = henre_runtime::EXIT_CONFIG as i32;

/// Launcher errors.
#[derive(Debug, thiserror::Error)]
pub enum LaunchError {
    #[error("cannot find executable `{name}` (looked in {looked}); build the service executables with `{hint}`")]
    NotFound { name: String, looked: String, hint: &'static str },
    #[error("`{cargo} build` for `{name}` failed: {message}")]
    Build { cargo: String, name: String, message: String },
    #[error("cannot start `{name}` ({program}): {source}")]
    Spawn { name: String, program: String, source: std::io::Error },
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error("{0}")]
    Io(#[from] std::io::Error),
}

/// The cargo package that builds executable `name`.
pub fn package_of(name: &str) -> &str {
    match name {
        "henre" => "henre-cli",
        n if n.starts_with("henre-test-") => "henre-system-tests",
        n => n,
    }
}

fn target_dirs() -> Vec<PathBuf> {
    let mut dirs = Vec::new();
    if let Ok(exe) = std::env::current_exe()
        && let Some(d) = exe.parent()
    {
        dirs.push(d.to_path_buf());
        if d.file_name().is_some_and(|n| n == "deps" || n == "examples")
            && let Some(p) = d.parent()
        {
            dirs.push(p.to_path_buf());
        }
    }
    let profile = current_profile();
    if let Some(t) = std::env::var_os("CARGO_TARGET_DIR") {
        dirs.push(PathBuf::from(t).join(profile));
    }
    if let Ok(mut d) = std::env::current_dir() {
        loop {
            let t = d.join("target").join(profile);
            if t.is_dir() {
                dirs.push(t);
                break;
            }
            if !d.pop() {
                break;
            }
        }
    }
    dirs.dedup();
    dirs
}

/// `release` if the current executable is a release build, else `debug`.
pub fn current_profile() -> &'static str {
    match std::env::current_exe() {
        Ok(p) if p.components().any(|c| c.as_os_str() == "release") => "release",
        _ => "debug",
    }
}

/// The command that builds the service executables for this profile.
pub fn build_hint() -> &'static str {
    if current_profile() == "release" { "cargo build --release --bins" } else { "cargo build --bins" }
}

fn search(name: &str) -> Result<PathBuf, String> {
    let dirs = target_dirs();
    for d in &dirs {
        let p = d.join(name);
        if p.is_file() {
            return Ok(p);
        }
    }
    Err(dirs.iter().map(|d| d.display().to_string()).collect::<Vec<_>>().join(", "))
}

/// Find the executables `names`. Under cargo (`CARGO` set, e.g. `cargo run` or `cargo test`) their
/// packages are built first — once per process, a no-op when fresh — so a test or `henre up` never
/// runs a stale service binary; elsewhere they are looked up next to the current executable and
/// in the target directory.
pub fn find_executables(names: &[&str]) -> Result<Vec<PathBuf>, LaunchError> {
    static BUILT: std::sync::Mutex<Vec<String>> = std::sync::Mutex::new(Vec::new());
    if let Some(cargo) = std::env::var_os("CARGO") {
        let mut built = BUILT.lock().unwrap_or_else(|e| e.into_inner());
        let mut pkgs: Vec<&str> =
            names.iter().map(|n| package_of(n)).filter(|p| !built.iter().any(|b| b == p)).collect();
        pkgs.sort_unstable();
        pkgs.dedup();
        if !pkgs.is_empty() {
            let mut cmd = Command::new(&cargo);
            cmd.arg("build").arg("--bins").arg("--quiet");
            if current_profile() == "release" {
                cmd.arg("--release");
            }
            for p in &pkgs {
                cmd.arg("-p").arg(p);
            }
            tracing::info!(
                packages = ?pkgs,
                "checking/building the service executables (`cargo build{} --bins`; the first time takes a few minutes)",
                if current_profile() == "release" { " --release" } else { "" }
            );
            let out = cmd.stdin(Stdio::null()).output().map_err(|e| LaunchError::Build {
                cargo: cargo.to_string_lossy().into(),
                name: pkgs.join(", "),
                message: e.to_string(),
            })?;
            if !out.status.success() {
                let err = String::from_utf8_lossy(&out.stderr);
                let tail: Vec<&str> = err.lines().rev().take(15).collect();
                let tail: Vec<&str> = tail.into_iter().rev().collect();
                return Err(LaunchError::Build {
                    cargo: cargo.to_string_lossy().into(),
                    name: pkgs.join(", "),
                    message: tail.join("\n"),
                });
            }
            built.extend(pkgs.iter().map(|p| p.to_string()));
        }
    }
    names.iter().map(|n| search(n).map_err(|looked| LaunchError::NotFound { name: n.to_string(), looked, hint: build_hint() })).collect()
}

/// Find one executable (see [`find_executables`]).
pub fn find_executable(name: &str) -> Result<PathBuf, LaunchError> {
    find_executables(&[name]).map(|mut v| v.remove(0))
}

/// What to do when a process exits.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Restart {
    /// Restart after a crash (non-zero exit or a signal) with back-off; a clean exit is final.
    OnFailure,
    /// Like `OnFailure`, and a clean exit (0) ends the run (the lockstep plant after its ticks).
    EndsRun,
    /// Never restart.
    Never,
}

/// One process to supervise.
#[derive(Clone, Debug)]
pub struct ProcSpec {
    /// Short name (the service name).
    pub name: String,
    pub program: PathBuf,
    pub args: Vec<String>,
    pub env: Vec<(String, String)>,
    pub restart: Restart,
    /// Stopped after every other process has exited (the recorder, so it sees everything).
    pub stop_last: bool,
}

impl ProcSpec {
    pub fn new(name: impl Into<String>, program: impl Into<PathBuf>, args: Vec<String>) -> Self {
        Self {
            name: name.into(),
            program: program.into(),
            args,
            env: Vec::new(),
            restart: Restart::OnFailure,
            stop_last: false,
        }
    }
}

/// Restart back-off.
#[derive(Clone, Copy, Debug)]
pub struct Backoff {
    pub initial: Duration,
    pub max: Duration,
    /// A process that ran this long since its last start gets the initial back-off again.
    pub reset_after: Duration,
}

impl Default for Backoff {
    fn default() -> Self {
        Self { initial: Duration::from_millis(100), max: Duration::from_secs(5), reset_after: Duration::from_secs(10) }
    }
}

/// Where a supervised process is.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ProcState {
    Running {
        pid: u32,
    },
    /// Crashed; restarts at the instant.
    Waiting {
        until: Instant,
        last: String,
    },
    /// Exited and not restarted.
    Exited {
        status: String,
    },
}

struct Supervised {
    spec: ProcSpec,
    child: Option<Child>,
    state: ProcState,
    restarts: u32,
    delay: Duration,
    started: Instant,
}

/// Something the launcher did or saw.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Event {
    Started {
        name: String,
        pid: u32,
    },
    Exited {
        name: String,
        pid: u32,
        status: String,
        restart_in: Option<Duration>,
    },
    Restarted {
        name: String,
        pid: u32,
        restarts: u32,
    },
    /// A clean exit of an [`Restart::EndsRun`] process: the run is over.
    RunComplete {
        name: String,
    },
    /// A process could not be (re)started.
    Failed {
        name: String,
        reason: String,
    },
}

/// Supervises processes.
pub struct Launcher {
    procs: Vec<Supervised>,
    backoff: Backoff,
    log_dir: Option<PathBuf>,
    cleanup: Option<Ipc>,
    cleaned: u64,
    complete: bool,
}

fn describe(status: &ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exit {c}"),
        (None, Some(s)) => format!("signal {s}"),
        _ => "unknown".into(),
    }
}

impl Launcher {
    /// `prefix`: the deployment's iceoryx2 prefix for dead-node cleanup (None: no cleanup).
    /// `log_dir`: each process's stdout/stderr go to `<name>.log` there (None: inherited).
    pub fn new(
        specs: Vec<ProcSpec>,
        backoff: Backoff,
        prefix: Option<&str>,
        log_dir: Option<PathBuf>,
    ) -> Result<Self, LaunchError> {
        let cleanup = match prefix {
            Some(p) => Some(Ipc::new(p, &format!("launcher-{}", std::process::id()), None)?),
            None => None,
        };
        if let Some(d) = &log_dir {
            std::fs::create_dir_all(d)?;
        }
        let now = Instant::now();
        Ok(Self {
            procs: specs
                .into_iter()
                .map(|spec| Supervised {
                    state: ProcState::Exited { status: "not started".into() },
                    spec,
                    child: None,
                    restarts: 0,
                    delay: backoff.initial,
                    started: now,
                })
                .collect(),
            backoff,
            log_dir,
            cleanup,
            cleaned: 0,
            complete: false,
        })
    }

    fn spawn(&mut self, i: usize) -> Result<u32, LaunchError> {
        let p = &mut self.procs[i];
        let mut cmd = Command::new(&p.spec.program);
        cmd.args(&p.spec.args).stdin(Stdio::null());
        for (k, v) in &p.spec.env {
            cmd.env(k, v);
        }
        if let Some(d) = &self.log_dir {
            let f =
                std::fs::OpenOptions::new().create(true).append(true).open(d.join(format!("{}.log", p.spec.name)))?;
            cmd.stdout(f.try_clone()?).stderr(f);
        }
        // SAFETY: only async-signal-safe calls between fork and exec: own process group (a
        // terminal Ctrl-C reaches the launcher, which stops the children in order) and SIGKILL
        // if the launcher dies, so no process outlives its supervisor.
        unsafe {
            use std::os::unix::process::CommandExt;
            cmd.pre_exec(|| {
                libc::setpgid(0, 0);
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL as libc::c_ulong, 0, 0, 0);
                Ok(())
            });
        }
        let child = cmd.spawn().map_err(|source| LaunchError::Spawn {
            name: p.spec.name.clone(),
            program: p.spec.program.display().to_string(),
            source,
        })?;
        let pid = child.id();
        p.child = Some(child);
        p.state = ProcState::Running { pid };
        p.started = Instant::now();
        Ok(pid)
    }

    /// Start every process in order.
    pub fn start(&mut self) -> Result<Vec<Event>, LaunchError> {
        let mut ev = Vec::new();
        for i in 0..self.procs.len() {
            let pid = self.spawn(i)?;
            ev.push(Event::Started { name: self.procs[i].spec.name.clone(), pid });
        }
        Ok(ev)
    }

    /// Reap exited processes and restart the ones whose back-off has passed. Non-blocking.
    pub fn poll(&mut self) -> Vec<Event> {
        let mut ev = Vec::new();
        let now = Instant::now();
        for i in 0..self.procs.len() {
            let reaped = {
                let p = &mut self.procs[i];
                match p.child.as_mut().map(|c| (c.id(), c.try_wait())) {
                    Some((pid, Ok(Some(status)))) => Some((pid, status)),
                    _ => None,
                }
            };
            if let Some((pid, status)) = reaped {
                let crashed = !status.success();
                let code = status.code();
                let desc = describe(&status);
                let p = &mut self.procs[i];
                p.child = None;
                if p.started.elapsed() >= self.backoff.reset_after {
                    p.delay = self.backoff.initial;
                }
                let restart =
                    crashed && p.spec.restart != Restart::Never && code != Some(EXIT_UNAVAILABLE) && !self.complete;
                if restart {
                    p.state = ProcState::Waiting { until: now + p.delay, last: desc.clone() };
                    ev.push(Event::Exited { name: p.spec.name.clone(), pid, status: desc, restart_in: Some(p.delay) });
                    p.delay = (p.delay * 2).min(self.backoff.max);
                } else {
                    p.state = ProcState::Exited { status: desc.clone() };
                    ev.push(Event::Exited { name: p.spec.name.clone(), pid, status: desc.clone(), restart_in: None });
                    if code == Some(EXIT_UNAVAILABLE) {
                        ev.push(Event::Failed {
                            name: p.spec.name.clone(),
                            reason: format!("{desc}: configuration error or unavailable backend, not restarted (see its log)"),
                        });
                    }
                    if !crashed && p.spec.restart == Restart::EndsRun {
                        self.complete = true;
                        ev.push(Event::RunComplete { name: p.spec.name.clone() });
                    }
                }
                // The dead process's iceoryx2 node: remove it before a successor connects.
                if let Some(ipc) = &self.cleanup {
                    let (c, _) = ipc.cleanup_dead_nodes();
                    self.cleaned += c;
                }
            }
            let due = matches!(self.procs[i].state, ProcState::Waiting { until, .. } if until <= now);
            if due && !self.complete {
                if let Some(ipc) = &self.cleanup {
                    let (c, _) = ipc.cleanup_dead_nodes();
                    self.cleaned += c;
                }
                match self.spawn(i) {
                    Ok(pid) => {
                        let p = &mut self.procs[i];
                        p.restarts += 1;
                        ev.push(Event::Restarted { name: p.spec.name.clone(), pid, restarts: p.restarts });
                    }
                    Err(e) => {
                        let p = &mut self.procs[i];
                        p.state = ProcState::Exited { status: "spawn failed".into() };
                        ev.push(Event::Failed { name: p.spec.name.clone(), reason: e.to_string() });
                    }
                }
            }
        }
        ev
    }

    /// Whether an [`Restart::EndsRun`] process finished cleanly.
    pub fn run_complete(&self) -> bool {
        self.complete
    }

    /// Whether any process is running or waiting for a restart.
    pub fn any_alive(&self) -> bool {
        self.procs.iter().any(|p| !matches!(p.state, ProcState::Exited { .. }))
    }

    pub fn pid(&self, name: &str) -> Option<u32> {
        self.procs.iter().find(|p| p.spec.name == name).and_then(|p| match p.state {
            ProcState::Running { pid } => Some(pid),
            _ => None,
        })
    }

    pub fn restarts(&self, name: &str) -> Option<u32> {
        self.procs.iter().find(|p| p.spec.name == name).map(|p| p.restarts)
    }

    pub fn state(&self, name: &str) -> Option<&ProcState> {
        self.procs.iter().find(|p| p.spec.name == name).map(|p| &p.state)
    }

    /// Dead nodes removed so far.
    pub fn cleaned_nodes(&self) -> u64 {
        self.cleaned
    }

    /// (name, state, restarts) of every process.
    pub fn states(&self) -> Vec<(String, ProcState, u32)> {
        self.procs.iter().map(|p| (p.spec.name.clone(), p.state.clone(), p.restarts)).collect()
    }

    /// Send `signal` to a running process (fault injection in tests, `henre up` stop).
    pub fn signal(&self, name: &str, signal: i32) -> bool {
        match self.pid(name) {
            // SAFETY: kill(2) with a pid we spawned and have not reaped yet.
            Some(pid) => unsafe { libc::kill(pid as libc::pid_t, signal) == 0 },
            None => false,
        }
    }

    /// Stop everything: SIGTERM (stop-last processes after the others), wait up to `timeout`
    /// per group, then SIGKILL. Returns (name, final status) of the processes that were running.
    pub fn stop(&mut self, timeout: Duration) -> Vec<(String, String)> {
        self.complete = true;
        let mut out = Vec::new();
        for last in [false, true] {
            let idx: Vec<usize> = (0..self.procs.len()).filter(|&i| self.procs[i].spec.stop_last == last).collect();
            for &i in &idx {
                if let Some(c) = &self.procs[i].child {
                    // SAFETY: pid of our unreaped child.
                    unsafe {
                        libc::kill(c.id() as libc::pid_t, libc::SIGTERM);
                    }
                }
            }
            let deadline = Instant::now() + timeout;
            loop {
                let mut alive = false;
                for &i in &idx {
                    let p = &mut self.procs[i];
                    if let Some(c) = p.child.as_mut() {
                        match c.try_wait() {
                            Ok(Some(st)) => {
                                out.push((p.spec.name.clone(), describe(&st)));
                                p.state = ProcState::Exited { status: describe(&st) };
                                p.child = None;
                            }
                            _ => alive = true,
                        }
                    }
                }
                if !alive {
                    break;
                }
                if Instant::now() >= deadline {
                    for &i in &idx {
                        let p = &mut self.procs[i];
                        if let Some(mut c) = p.child.take() {
                            kill_group(&mut c);
                            let st = c.wait().map(|s| describe(&s)).unwrap_or_else(|_| "unknown".into());
                            out.push((p.spec.name.clone(), format!("{st} (SIGKILL after {timeout:?})")));
                            p.state = ProcState::Exited { status: st };
                        }
                    }
                    break;
                }
                std::thread::sleep(Duration::from_millis(5));
            }
            for p in &mut self.procs {
                if p.spec.stop_last == last && matches!(p.state, ProcState::Waiting { .. }) {
                    p.state = ProcState::Exited { status: "stopped while waiting to restart".into() };
                }
            }
        }
        if let Some(ipc) = &self.cleanup {
            let (c, _) = ipc.cleanup_dead_nodes();
            self.cleaned += c;
        }
        out
    }
}

/// SIGKILL a child and its process group (it is the group leader: `setpgid(0, 0)` at spawn).
fn kill_group(c: &mut Child) {
    // SAFETY: kill(2) on the process group of our own unreaped child.
    unsafe {
        libc::kill(-(c.id() as libc::pid_t), libc::SIGKILL);
    }
    let _ = c.kill();
}

impl Drop for Launcher {
    fn drop(&mut self) {
        for p in &mut self.procs {
            if let Some(mut c) = p.child.take() {
                kill_group(&mut c);
                let _ = c.wait();
            }
        }
    }
}

/// Live status from heartbeats and the safety verdict.
pub struct StatusBoard {
    heartbeats: MultiInput<Heartbeat>,
    safety: Input<SafetyState>,
    tick: Tick,
}

impl StatusBoard {
    pub fn new(ipc: &Ipc) -> Result<Self, IpcError> {
        Ok(Self {
            heartbeats: ipc.multi_input::<Heartbeat>(topic::HEARTBEAT, 0, 512)?,
            safety: ipc.input::<SafetyState>(topic::SAFETY_STATE, 0)?,
            tick: Tick::realtime(0, 1, 0),
        })
    }

    /// Drain what arrived.
    pub fn poll(&mut self) -> Result<(), IpcError> {
        self.heartbeats.poll()?;
        self.safety.poll()?;
        Ok(())
    }

    pub fn heartbeat(&self, s: ServiceId) -> Option<&Heartbeat> {
        self.heartbeats.newest(s)
    }

    pub fn safety(&self) -> Option<&SafetyState> {
        self.safety.get(&self.tick)
    }

    /// One status line per service plus the verdict.
    pub fn render(&self, launcher: &Launcher) -> String {
        let mut s = String::new();
        for (name, state, restarts) in launcher.states() {
            let hb = henre_runtime::service_from_name(&name).and_then(|id| self.heartbeat(id));
            let st = match &state {
                ProcState::Running { pid } => format!("running pid {pid}"),
                ProcState::Waiting { last, .. } => format!("restarting ({last})"),
                ProcState::Exited { status } => format!("exited ({status})"),
            };
            let hb = hb.map_or_else(
                || "no heartbeat".to_string(),
                |h| {
                    let state = ServiceState::from_u32(h.state).map_or("?".to_string(), |s| format!("{s:?}"));
                    format!(
                        "{state:<8} cycles {:>8} misses {:>4} faults {:>4}",
                        h.cycles, h.deadline_misses, h.input_faults
                    )
                },
            );
            s.push_str(&format!("  {name:<11} {st:<24} restarts {restarts:<2} {hb}\n"));
        }
        match self.safety() {
            Some(v) => {
                let reasons = reason_names(v.reason);
                let late: Vec<&str> =
                    ServiceId::ALL.iter().filter(|x| v.late_services & x.bit() != 0).map(|x| x.name()).collect();
                s.push_str(&format!(
                    "  safety: {} enable_line {} hold_events {} {}{}\n",
                    if v.hold == 1 { "HOLD" } else { "released" },
                    v.enable_line,
                    v.hold_events,
                    if reasons.is_empty() { String::new() } else { format!("reasons {reasons:?} ") },
                    if late.is_empty() { String::new() } else { format!("late {late:?}") },
                ));
            }
            None => s.push_str("  safety: no verdict (relay open)\n"),
        }
        s
    }
}

/// Names of [`safety_reason`] bits.
pub fn reason_names(bits: u32) -> Vec<&'static str> {
    [
        (safety_reason::HEARTBEAT_MISSED, "heartbeat_missed"),
        (safety_reason::OUTPUT_STALE, "output_stale"),
        (safety_reason::NOT_HEALTHY, "not_healthy"),
        (safety_reason::REQUESTED, "requested"),
        (safety_reason::STARTUP, "startup"),
    ]
    .iter()
    .filter(|(b, _)| bits & b != 0)
    .map(|(_, n)| *n)
    .collect()
}

/// Write `file` as the effective deployment of a run into `dir/deployment.toml`.
pub fn write_deployment(file: &DeploymentFile, dir: &Path) -> Result<PathBuf, LaunchError> {
    std::fs::create_dir_all(dir)?;
    let p = dir.join("deployment.toml");
    let text = file.to_toml().map_err(|e| LaunchError::Io(std::io::Error::other(e.to_string())))?;
    std::fs::write(&p, text)?;
    Ok(p)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sh(name: &str, script: &str) -> ProcSpec {
        ProcSpec::new(name, "/bin/sh", vec!["-c".into(), script.into()])
    }

    fn wait_for(l: &mut Launcher, mut f: impl FnMut(&Launcher, &[Event]) -> bool, secs: u64) -> Vec<Event> {
        let deadline = Instant::now() + Duration::from_secs(secs);
        let mut all = Vec::new();
        while Instant::now() < deadline {
            let ev = l.poll();
            all.extend(ev);
            if f(l, &all) {
                return all;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        panic!("condition not reached; events {all:?}");
    }

    #[test]
    fn restarts_only_the_crashed_process_with_backoff() {
        let backoff = Backoff {
            initial: Duration::from_millis(50),
            max: Duration::from_millis(400),
            reset_after: Duration::from_secs(60),
        };
        let mut l =
            Launcher::new(vec![sh("crasher", "sleep 0.05; exit 3"), sh("steady", "sleep 30")], backoff, None, None)
                .expect("launcher");
        l.start().expect("start");
        let steady = l.pid("steady").expect("running");
        let ev = wait_for(&mut l, |l, _| l.restarts("crasher") >= Some(3), 10);
        assert_eq!(l.pid("steady"), Some(steady), "the other process is never restarted");
        let delays: Vec<Duration> = ev
            .iter()
            .filter_map(|e| match e {
                Event::Exited { name, restart_in: Some(d), .. } if name == "crasher" => Some(*d),
                _ => None,
            })
            .collect();
        assert_eq!(&delays[..3], &[Duration::from_millis(50), Duration::from_millis(100), Duration::from_millis(200)]);
        let stopped = l.stop(Duration::from_secs(2));
        assert!(stopped.iter().any(|(n, st)| n == "steady" && st.starts_with("signal 15")), "{stopped:?}");
    }

    #[test]
    fn unavailable_exit_is_not_restarted_and_ends_run_stops_restarts() {
        let mut l = Launcher::new(
            vec![sh("unavail", "exit 78"), {
                let mut p = sh("plant", "sleep 0.1");
                p.restart = Restart::EndsRun;
                p
            }],
            Backoff::default(),
            None,
            None,
        )
        .expect("launcher");
        l.start().expect("start");
        let ev = wait_for(&mut l, |l, _| l.run_complete(), 10);
        assert!(ev.iter().any(|e| matches!(e, Event::Failed { name, .. } if name == "unavail")), "{ev:?}");
        assert_eq!(l.restarts("unavail"), Some(0));
        assert!(!l.any_alive());
    }

    #[test]
    fn stop_escalates_to_sigkill_for_a_process_ignoring_sigterm() {
        let mut l = Launcher::new(
            vec![sh("stubborn", "trap '' TERM; sleep 30 & wait; sleep 30")],
            Backoff::default(),
            None,
            None,
        )
        .expect("launcher");
        l.start().expect("start");
        std::thread::sleep(Duration::from_millis(100));
        let t = Instant::now();
        let out = l.stop(Duration::from_millis(300));
        assert!(t.elapsed() < Duration::from_secs(3));
        assert!(out.iter().any(|(n, st)| n == "stubborn" && st.contains("SIGKILL")), "{out:?}");
    }

    #[test]
    fn packages_of_executables() {
        assert_eq!(package_of("henre-valve-io"), "henre-valve-io");
        assert_eq!(package_of("henre-test-producer"), "henre-system-tests");
        assert_eq!(package_of("henre"), "henre-cli");
    }
}
