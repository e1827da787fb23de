//! The standard process set of a deployment and a supervised run of it (`henre up`, the demo,
//! system tests).

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use henre_runtime::{ClockMode, ConfigError, DeploymentFile, Ipc, StopFlag};
use henre_shared_types::ServiceId;

use crate::{
    Backoff, Event, LaunchError, Launcher, ProcSpec, Restart, StatusBoard, find_executables, write_deployment,
};

/// The bench deployment file, embedded (`deploy/bench.toml`).
pub const BENCH_TOML: &str = include_str!("../../../deploy/bench.toml");

/// Directory the embedded deployment's relative paths resolve against (the repo's `deploy/`).
pub fn deploy_dir() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../deploy"))
}

/// The embedded bench deployment.
pub fn bench_deployment() -> Result<DeploymentFile, ConfigError> {
    DeploymentFile::parse(BENCH_TOML, "deploy/bench.toml (embedded)", &deploy_dir())
}

/// Start order: the watchdog first (it holds the machine until everyone is healthy), the
/// recorder early (it must see the first samples), then the machine side up the chain.
pub const START_ORDER: [ServiceId; 7] = [
    ServiceId::Watchdog,
    ServiceId::Recorder,
    ServiceId::SimPlant,
    ServiceId::ValveIo,
    ServiceId::Supervisor,
    ServiceId::Planner,
    ServiceId::Haptic,
];

/// Options of a supervised run.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// Where the effective deployment, the logs and the recording go.
    pub run_dir: PathBuf,
    /// MCAP file for the recorder (if the recorder is in the deployment).
    pub record: Option<PathBuf>,
    /// Extra arguments per service.
    pub extra_args: Vec<(ServiceId, Vec<String>)>,
    /// Replace a service's executable (tests: a misbehaving helper standing in for it).
    pub programs: Vec<(ServiceId, PathBuf)>,
    /// Each process's output to `<run_dir>/<name>.log` instead of the terminal.
    pub log_to_files: bool,
    pub backoff: Backoff,
}

/// The process specs for `file` (written to `run_dir/deployment.toml`).
pub fn service_specs(file: &DeploymentFile, opts: &RunOptions) -> Result<Vec<ProcSpec>, LaunchError> {
    let dep_path = write_deployment(file, &opts.run_dir)?;
    let services = file.services();
    let order: Vec<ServiceId> = START_ORDER.iter().copied().filter(|s| services.contains(s)).collect();
    let names: Vec<String> = order
        .iter()
        .filter(|s| !opts.programs.iter().any(|(p, _)| p == *s))
        .map(|s| format!("henre-{}", s.name()))
        .collect();
    let found = find_executables(&names.iter().map(String::as_str).collect::<Vec<_>>())?;
    let mut found = names.into_iter().zip(found).collect::<Vec<_>>();
    let mut specs = Vec::new();
    for s in order {
        let program = match opts.programs.iter().find(|(p, _)| *p == s) {
            Some((_, prog)) => prog.clone(),
            None => {
                let exe = format!("henre-{}", s.name());
                let i = found
                    .iter()
                    .position(|(n, _)| *n == exe)
                    .ok_or_else(|| LaunchError::NotFound { name: exe.clone(), looked: String::new(), hint: crate::build_hint() })?;
                found.remove(i).1
            }
        };
        let mut args = vec!["--deployment".to_string(), dep_path.display().to_string()];
        if s == ServiceId::Recorder
            && let Some(r) = &opts.record
        {
            args.push("--out".into());
            args.push(r.display().to_string());
        }
        for (svc, extra) in &opts.extra_args {
            if *svc == s {
                args.extend(extra.iter().cloned());
            }
        }
        let mut spec = ProcSpec::new(s.name(), program, args);
        spec.restart = if s == ServiceId::SimPlant { Restart::EndsRun } else { Restart::OnFailure };
        spec.stop_last = s == ServiceId::Recorder;
        specs.push(spec);
    }
    Ok(specs)
}

/// A running system under the launcher.
pub struct System {
    pub launcher: Launcher,
    pub file: DeploymentFile,
    pub opts: RunOptions,
    board: Option<StatusBoard>,
    _ipc: Option<Ipc>,
}

impl System {
    /// Spawn every service of `file`.
    pub fn start(file: DeploymentFile, opts: RunOptions) -> Result<(Self, Vec<Event>), LaunchError> {
        let specs = service_specs(&file, &opts)?;
        let log_dir = opts.log_to_files.then(|| opts.run_dir.clone());
        let mut launcher = Launcher::new(specs, opts.backoff, Some(&file.deployment.prefix), log_dir)?;
        let ipc = Ipc::new(&file.deployment.prefix, &format!("launcher-status-{}", std::process::id()), None)?;
        let board = StatusBoard::new(&ipc)?;
        let ev = launcher.start()?;
        Ok((Self { launcher, file, opts, board: Some(board), _ipc: Some(ipc) }, ev))
    }

    /// Supervise until `stop` is set, the run completes (lockstep plant done) or `limit` passes;
    /// `on_event` sees every event, `on_status` gets a status text every `status_every`.
    pub fn supervise(
        &mut self,
        stop: &StopFlag,
        limit: Option<Duration>,
        status_every: Option<Duration>,
        mut on_event: impl FnMut(&Event),
        mut on_status: impl FnMut(&str),
    ) -> Outcome {
        let start = Instant::now();
        let mut last_status = Instant::now();
        loop {
            for e in self.launcher.poll() {
                on_event(&e);
            }
            if let Some(b) = &mut self.board {
                let _ = b.poll();
            }
            if stop.is_set() {
                return Outcome::Stopped;
            }
            if self.launcher.run_complete() {
                return Outcome::RunComplete;
            }
            if !self.launcher.any_alive() {
                return Outcome::AllExited;
            }
            if limit.is_some_and(|l| start.elapsed() >= l) {
                return Outcome::TimeLimit;
            }
            if let (Some(every), Some(b)) = (status_every, &self.board)
                && last_status.elapsed() >= every
            {
                on_status(&b.render(&self.launcher));
                last_status = Instant::now();
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// After a lockstep run completed (the plant finished its `ticks`): wait, up to `timeout`,
    /// until every other running service has sent the heartbeat of the last tick, i.e. has
    /// finished its work for it, so that stopping them now loses nothing. Returns whether all
    /// did.
    pub fn wait_final_tick(&mut self, final_tick: u64, timeout: Duration) -> bool {
        let end = Instant::now() + timeout;
        loop {
            let _ = self.launcher.poll();
            let Some(b) = &mut self.board else { return false };
            let _ = b.poll();
            let pending = self.file.services().into_iter().filter(|s| *s != ServiceId::SimPlant).any(|s| {
                self.launcher.pid(s.name()).is_some() && b.heartbeat(s).is_none_or(|h| h.header.tick < final_tick)
            });
            if !pending {
                return true;
            }
            if Instant::now() >= end {
                return false;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// Current status text.
    pub fn status(&mut self) -> String {
        match &mut self.board {
            Some(b) => {
                let _ = b.poll();
                b.render(&self.launcher)
            }
            None => String::new(),
        }
    }

    pub fn board(&self) -> Option<&StatusBoard> {
        self.board.as_ref()
    }

    /// Stop every process (SIGTERM, SIGKILL after `timeout`; the recorder last).
    pub fn stop(&mut self, timeout: Duration) -> Vec<(String, String)> {
        self.launcher.stop(timeout)
    }

    pub fn is_lockstep(&self) -> bool {
        self.file.deployment.clock == ClockMode::Lockstep
    }

    pub fn run_dir(&self) -> &Path {
        &self.opts.run_dir
    }
}

/// Why [`System::supervise`] returned.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    Stopped,
    RunComplete,
    AllExited,
    TimeLimit,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_bench_deployment_is_valid() {
        let f = bench_deployment().expect("deploy/bench.toml parses and validates");
        assert_eq!(f.deployment.clock, ClockMode::Realtime);
        assert!(f.services().contains(&ServiceId::Watchdog));
        assert!(f.machine_path().is_some_and(|p| p.is_file()), "machine file resolves");
    }
}
