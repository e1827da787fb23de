//! Service runtime: what every HEnRE process main is built on (DESIGN §1–2, §5).
//!
//! - [`deployment`]: the deployment file (TOML; `[deployment]`, `[timing.<service>]`, one section
//!   per service typed by its library), validated with errors naming field and range.
//! - [`ipc`]: the iceoryx2 node of the process under the deployment prefix, typed inputs and
//!   outputs on the `topic::*` names.
//! - [`cycle`]: the cycle loop in real-time (absolute-time sleep to the period boundary, then poll)
//!   and lockstep mode (the plant's tick drives every service; deterministic), heartbeats and
//!   deadline-miss accounting.
//! - [`telemetry`]: counters, rate-limited fault logging and the systemd watchdog, off the cycle.
//! - [`Runtime`]: ties it together — arguments, tracing, signals, scheduling, sd_notify.
//!
//! A service main:
//!
//! ```no_run
//! use henre_runtime::{Runtime, RuntimeError};
//! use henre_shared_types::{topic, ServiceId, ServiceState, SensorFrame, CylinderCommand, ValveCommand};
//!
//! fn main() -> Result<(), RuntimeError> {
//!     let rt = Runtime::start(ServiceId::Supervisor)?;          // --deployment FILE [--prefix P] [--clock C]
//!     let mut sensors = rt.ipc.input::<SensorFrame>(topic::SENSOR_FRAME, 0)?.trigger();
//!     let mut cmd = rt.ipc.input::<CylinderCommand>(topic::CYLINDER_COMMAND, 0)?.awaited();
//!     let mut out = rt.ipc.output::<ValveCommand>(topic::VALVE_COMMAND, ServiceId::Supervisor)?;
//!     let mut cycle = rt.cycle()?;
//!     rt.ready();
//!     while let Some(tick) = cycle.next(&mut [&mut sensors, &mut cmd])? {
//!         let mut v = ValveCommand::neutral(ServiceId::Supervisor);
//!         let origin = sensors.get(&tick).map_or(0, |s| s.header.stamp_ns);
//!         // ... v = supervisor.step(sensors.get(&tick), cmd.get(&tick)) ...
//!         out.publish(&mut v, &tick, origin)?;
//!         cycle.set_state(ServiceState::Healthy);
//!     }
//!     Ok(())
//! }
//! ```

pub mod clock;
pub mod cycle;
pub mod deployment;
pub mod ipc;
pub mod stats;
pub mod telemetry;

use std::path::PathBuf;

pub use cycle::{Cycle, CycleTiming, StopFlag, Tick};
pub use deployment::{
    ClockMode, ConfigError, Deployment, DeploymentFile, Section, Timing, check_range, service_from_name,
};
/// The sample types, for crates that reach them through the runtime.
pub use henre_shared_types as shared_types;
pub use ipc::{Awaitable, Input, Ipc, IpcError, MultiInput, Output, Sample, ScopedPrefix, Tap};
pub use telemetry::{Counter, Telemetry};
/// The TOML crate the deployment file uses (for tools that edit sections).
pub use toml;

use henre_shared_types::ServiceId;

/// Why a service could not start.
#[derive(Debug, thiserror::Error)]
pub enum RuntimeError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error(transparent)]
    Sched(#[from] clock::SchedError),
    #[error("{0}")]
    Usage(String),
    #[error("cannot install signal handlers: {0}")]
    Signals(std::io::Error),
}

/// A configuration error a service finds itself (a file its section names that does not load,
/// a value only the service can check): exits [`EXIT_CONFIG`] like the runtime's own.
pub fn config_error(origin: impl Into<String>, message: impl std::fmt::Display) -> RuntimeError {
    RuntimeError::Config(ConfigError::Parse { origin: origin.into(), message: message.to_string() })
}

/// A bad command line (unknown option, missing value): exits [`EXIT_CONFIG`], not restarted.
pub fn usage_error(message: impl Into<String>) -> RuntimeError {
    RuntimeError::Usage(message.into())
}

/// Exit status of a service that cannot start because of its configuration (sysexits
/// `EX_CONFIG`): a bad deployment file or section, an unknown option, a backend that is not
/// built in. Restarting would not help, so the launcher does not restart it and the systemd
/// units say `RestartPreventExitStatus=78`.
pub const EXIT_CONFIG: u8 = 78;

/// Whether `e` or any error in its `source()` chain is a configuration error ([`ConfigError`],
/// [`RuntimeError::Config`] / [`RuntimeError::Usage`]).
pub fn is_config_error(e: &(dyn std::error::Error + 'static)) -> bool {
    is_config_error_with(e, |_| false)
}

fn is_config_error_with(
    e: &(dyn std::error::Error + 'static),
    extra: impl Fn(&(dyn std::error::Error + 'static)) -> bool,
) -> bool {
    let mut cur = Some(e);
    while let Some(err) = cur {
        if err.is::<ConfigError>()
            || matches!(err.downcast_ref::<RuntimeError>(), Some(RuntimeError::Config(_) | RuntimeError::Usage(_)))
            || extra(err)
        {
            return true;
        }
        cur = err.source();
    }
    false
}

/// The exit of a service `main`: `Ok` → 0; otherwise the error and its causes on stderr and
/// [`EXIT_CONFIG`] for a configuration error ([`is_config_error`]), 1 for anything else.
///
/// ```no_run
/// fn run() -> Result<(), Box<dyn std::error::Error + Send + Sync>> { Ok(()) } // or anyhow::Result<()>
/// fn main() -> std::process::ExitCode { henre_runtime::exit_status(run()) }
/// ```
pub fn exit_status<E: AsRef<dyn std::error::Error + Send + Sync + 'static>>(
    result: Result<(), E>,
) -> std::process::ExitCode {
    exit_status_with(result, |_| false)
}

/// [`exit_status`] with a service's own configuration errors (`extra` says which errors of the
/// chain are, e.g. valve-io's "backend not available").
///
/// `E` is `anyhow::Error` (its `as_ref()` is the error itself, so a `ConfigError` returned with
/// `?` is found), [`RuntimeError`] or a `Box<dyn Error + Send + Sync>`.
pub fn exit_status_with<E: AsRef<dyn std::error::Error + Send + Sync + 'static>>(
    result: Result<(), E>,
    extra: impl Fn(&(dyn std::error::Error + 'static)) -> bool,
) -> std::process::ExitCode {
    let Err(e) = result else { return std::process::ExitCode::SUCCESS };
    let e: &(dyn std::error::Error + 'static) = e.as_ref();
    let config = is_config_error_with(e, extra);
    let mut text = format!("Error: {e}");
    let mut cur = e.source();
    if cur.is_some() {
        text.push_str("\n\nCaused by:");
    }
    while let Some(c) = cur {
        text.push_str(&format!("\n    {c}"));
        cur = c.source();
    }
    if config {
        text.push_str(&format!("\n(configuration error: exit {EXIT_CONFIG}, not restarted)"));
    }
    eprintln!("{text}");
    std::process::ExitCode::from(if config { EXIT_CONFIG } else { 1 })
}

impl AsRef<dyn std::error::Error + Send + Sync + 'static> for RuntimeError {
    fn as_ref(&self) -> &(dyn std::error::Error + Send + Sync + 'static) {
        self
    }
}

/// The common command line of every service:
/// `--deployment FILE` (or env `HENRE_DEPLOYMENT`), `--prefix P` and `--clock realtime|lockstep`
/// overrides; anything else is left in [`ServiceArgs::rest`] for the service.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ServiceArgs {
    pub deployment: Option<PathBuf>,
    pub prefix: Option<String>,
    pub clock: Option<ClockMode>,
    pub rest: Vec<String>,
}

impl ServiceArgs {
    pub fn parse(service: &str, args: impl IntoIterator<Item = String>) -> Result<Self, RuntimeError> {
        let usage = || {
            RuntimeError::Usage(format!(
                "usage: henre-{service} --deployment FILE [--prefix PREFIX] [--clock realtime|lockstep] [service options]"
            ))
        };
        let mut out = ServiceArgs::default();
        let mut it = args.into_iter();
        while let Some(a) = it.next() {
            match a.as_str() {
                "--deployment" => out.deployment = Some(PathBuf::from(it.next().ok_or_else(usage)?)),
                "--prefix" => out.prefix = Some(it.next().ok_or_else(usage)?),
                "--clock" => {
                    out.clock = Some(match it.next().as_deref() {
                        Some("realtime") => ClockMode::Realtime,
                        Some("lockstep") => ClockMode::Lockstep,
                        _ => return Err(usage()),
                    })
                }
                "-h" | "--help" => return Err(usage()),
                _ => out.rest.push(a),
            }
        }
        if out.deployment.is_none() {
            out.deployment = std::env::var_os("HENRE_DEPLOYMENT").map(PathBuf::from);
        }
        Ok(out)
    }
}

/// Initialise tracing to stderr (`RUST_LOG`, default `info` with iceoryx2 at `warn`; colours only
/// on a terminal, so log files and the journal stay plain). Safe to call more than once.
pub fn init_tracing() {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info,iceoryx2=warn"));
    use std::io::IsTerminal;
    let ansi = std::io::stderr().is_terminal();
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .with_ansi(ansi)
        .try_init();
}

/// A started service: its deployment, node, stop flag and counters.
pub struct Runtime {
    pub service: ServiceId,
    pub file: DeploymentFile,
    pub ipc: Ipc,
    pub stop: StopFlag,
    pub telemetry: Telemetry,
    /// Command-line arguments the runtime did not consume.
    pub args: Vec<String>,
    monitor: Option<std::thread::JoinHandle<()>>,
}

impl Runtime {
    /// Start `service` from the process's command line.
    pub fn start(service: ServiceId) -> Result<Self, RuntimeError> {
        let args = ServiceArgs::parse(service.name(), std::env::args().skip(1))?;
        Self::from_args(service, args)
    }

    /// Start `service` with parsed arguments.
    pub fn from_args(service: ServiceId, args: ServiceArgs) -> Result<Self, RuntimeError> {
        init_tracing();
        let path = args.deployment.clone().ok_or_else(|| {
            RuntimeError::Usage(format!(
                "henre-{}: no deployment file: pass --deployment FILE (or set HENRE_DEPLOYMENT)",
                service.name()
            ))
        })?;
        let mut file = DeploymentFile::load(&path)?;
        if let Some(p) = &args.prefix {
            file.deployment.prefix = p.clone();
        }
        if let Some(c) = args.clock {
            file.deployment.clock = c;
        }
        // re-validate with the overrides; relative paths keep resolving against the file's directory
        let file = DeploymentFile::parse(&file.to_toml()?, file.origin(), file.dir())?;
        Self::with_file(service, file, args.rest)
    }

    /// Start `service` with a deployment already in hand.
    pub fn with_file(service: ServiceId, file: DeploymentFile, rest: Vec<String>) -> Result<Self, RuntimeError> {
        init_tracing();
        let stop = StopFlag::new();
        stop.install_signal_handlers().map_err(RuntimeError::Signals)?;
        clock::set_min_timer_slack();
        let timing = file.timing(service);
        clock::apply_scheduling(timing.priority, timing.cpu)?;
        let node_name = format!("{}-{}", service.name(), std::process::id());
        let cfg = file.deployment.iceoryx2_config.as_ref().map(|p| file.resolve(p));
        let ipc = Ipc::new(&file.deployment.prefix, &node_name, cfg.as_deref())?;
        let telemetry = Telemetry::default();
        let monitor = telemetry.spawn_monitor(service.name(), stop.clone(), std::time::Duration::from_secs(1)).ok();
        tracing::info!(
            service = service.name(),
            deployment = %file.deployment.name,
            prefix = %file.deployment.prefix,
            clock = ?file.deployment.clock,
            rate_hz = file.deployment.rate_hz,
            pid = std::process::id(),
            "starting"
        );
        Ok(Self { service, file, ipc, stop, telemetry, args: rest, monitor })
    }

    /// The cycle loop of this service with its timing from the deployment.
    pub fn cycle(&self) -> Result<Cycle, IpcError> {
        Cycle::new(&self.ipc, self.service, self.cycle_timing(), self.stop.clone(), self.telemetry.clone())
    }

    /// Timing of this service's cycle.
    pub fn cycle_timing(&self) -> CycleTiming {
        let t = self.file.timing(self.service);
        CycleTiming {
            mode: self.file.deployment.clock,
            period_ns: self.file.period_ns(),
            phase_ns: u64::from(t.phase_us) * 1000,
            spin_ns: u64::from(t.spin_us.unwrap_or(self.file.deployment.spin_us)) * 1000,
            stall_ns: u64::from(self.file.deployment.lockstep_stall_ms) * 1_000_000,
        }
    }

    /// This service's section of the deployment file.
    pub fn section<T: Section>(&self) -> Result<T, ConfigError> {
        self.file.section(self.service)
    }

    /// Ports are up: tell systemd (READY=1) and the log.
    pub fn ready(&self) {
        telemetry::notify_ready("cycling");
        tracing::info!(service = self.service.name(), "ready");
    }

    pub fn is_lockstep(&self) -> bool {
        self.file.deployment.clock == ClockMode::Lockstep
    }

    /// Run iceoryx2 dead-node cleanup for this deployment every `period` on its own thread
    /// (file I/O: never on the cycle).
    pub fn spawn_dead_node_cleanup(&self, period: std::time::Duration) -> std::io::Result<std::thread::JoinHandle<()>> {
        spawn_dead_node_cleanup(&self.file, self.service.name(), period, self.stop.clone())
    }
}

/// Run iceoryx2 dead-node cleanup for `file`'s prefix every `period` until `stop`.
pub fn spawn_dead_node_cleanup(
    file: &DeploymentFile,
    owner: &'static str,
    period: std::time::Duration,
    stop: StopFlag,
) -> std::io::Result<std::thread::JoinHandle<()>> {
    let prefix = file.deployment.prefix.clone();
    let cfg = file.deployment.iceoryx2_config.as_ref().map(|p| file.resolve(p));
    std::thread::Builder::new().name(format!("{owner}-cleanup")).spawn(move || {
        let ipc = match Ipc::new(&prefix, &format!("{owner}-cleanup-{}", std::process::id()), cfg.as_deref()) {
            Ok(i) => i,
            Err(e) => {
                tracing::error!(owner, error = %e, "dead-node cleanup disabled");
                return;
            }
        };
        let step = std::time::Duration::from_millis(20).min(period);
        let mut waited = std::time::Duration::ZERO;
        while !stop.is_set() {
            std::thread::sleep(step);
            waited += step;
            if waited < period {
                continue;
            }
            waited = std::time::Duration::ZERO;
            let (cleaned, failed) = ipc.cleanup_dead_nodes();
            if cleaned > 0 || failed > 0 {
                tracing::info!(owner, cleaned, failed, "iceoryx2 dead-node cleanup");
            }
        }
    })
}

impl Drop for Runtime {
    fn drop(&mut self) {
        telemetry::notify_stopping();
        self.stop.set();
        if let Some(h) = self.monitor.take() {
            let _ = h.join();
        }
        tracing::info!(service = self.service.name(), "stopped");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_errors_are_found_through_the_chain() {
        let cfg = ConfigError::invalid("valve-io.stale_cycles", 0, "[1, 100]");
        assert!(is_config_error(&cfg));
        let rt = RuntimeError::Config(ConfigError::invalid("x", 1, "[2, 3]"));
        assert!(is_config_error(&rt));
        assert!(is_config_error(&RuntimeError::Usage("usage".into())));
        let ipc = RuntimeError::Ipc(IpcError::Send { topic: "t" });
        assert!(!is_config_error(&ipc));
        // wrapped: found through source()
        #[derive(Debug, thiserror::Error)]
        #[error("starting")]
        struct Wrap(#[source] ConfigError);
        assert!(is_config_error(&Wrap(ConfigError::invalid("a", 1, "b"))));
        type Boxed = Box<dyn std::error::Error + Send + Sync>;
        assert_eq!(exit_status::<RuntimeError>(Ok(())), std::process::ExitCode::SUCCESS);
        let wrapped: Boxed = Box::new(Wrap(ConfigError::invalid("a", 1, "b")));
        assert_eq!(exit_status(Err(wrapped)), std::process::ExitCode::from(EXIT_CONFIG));
        assert_eq!(
            exit_status(Err(RuntimeError::Config(ConfigError::invalid("a", 1, "b")))),
            std::process::ExitCode::from(EXIT_CONFIG)
        );
        assert_eq!(exit_status(Err(ipc)), std::process::ExitCode::from(1));
        // what the service mains return: a ConfigError raised with `?`, with or without context
        let direct: anyhow::Result<()> = Err(ConfigError::invalid("a", 1, "b").into());
        assert_eq!(exit_status(direct), std::process::ExitCode::from(EXIT_CONFIG));
        let ctx: anyhow::Result<()> =
            Err(anyhow::Error::from(ConfigError::invalid("a", 1, "b")).context("reading the section"));
        assert_eq!(exit_status(ctx), std::process::ExitCode::from(EXIT_CONFIG));
        let plain: anyhow::Result<()> = Err(anyhow::anyhow!("plant model diverged"));
        assert_eq!(exit_status(plain), std::process::ExitCode::from(1));
        let other: Boxed = Box::new(std::io::Error::other("backend missing"));
        assert_eq!(
            exit_status_with(Err(other), |e| e.to_string().contains("backend")),
            std::process::ExitCode::from(EXIT_CONFIG)
        );
    }

    #[test]
    fn service_args_split_common_and_rest() {
        let a = ServiceArgs::parse(
            "x",
            ["--deployment", "d.toml", "--mode", "hang", "--clock", "lockstep", "--prefix", "p_"].map(String::from),
        )
        .expect("parses");
        assert_eq!(a.deployment, Some(PathBuf::from("d.toml")));
        assert_eq!(a.clock, Some(ClockMode::Lockstep));
        assert_eq!(a.prefix.as_deref(), Some("p_"));
        assert_eq!(a.rest, vec!["--mode".to_string(), "hang".to_string()]);
        assert!(ServiceArgs::parse("x", ["--clock", "fast"].map(String::from)).is_err());
        assert!(ServiceArgs::parse("x", ["--deployment"].map(String::from)).is_err());
    }
}
