//! The deployment file (DESIGN §5): which services run, the clock mode, the rate, the iceoryx2
//! prefix, the per-service timing, and one section per service whose type is defined by that
//! service's library.
//!
//! ```toml
//! [deployment]
//! name = "bench"
//! prefix = "henre_bench_"      # iceoryx2 global prefix: one per deployment / test
//! clock = "realtime"           # or "lockstep"
//! rate_hz = 1000
//! services = ["sim-plant", "valve-io", "watchdog", "supervisor", "planner", "haptic", "recorder"]
//!
//! [timing.supervisor]          # optional, per service
//! phase_us = 0                 # wake-up offset after the 1 ms boundary (real time)
//! spin_us = 400                # how long to spin for awaited inputs after waking (real time)
//! priority = 0                 # SCHED_FIFO priority, 0 = normal scheduling
//! cpu = 1                      # CPU affinity, omitted = any
//!
//! [valve-io]                   # the section of one service, typed by its library
//! backend = "sim"
//! ```
//!
//! Parsing is two-stage: [`DeploymentFile::parse`] validates the `[deployment]` and `[timing]`
//! tables and keeps the service sections as TOML; each service then asks for its own section with
//! [`DeploymentFile::section`], which deserialises it with `deny_unknown_fields` and runs the
//! section's [`Section::validate`]. Errors name the field and the allowed range.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use henre_shared_types::ServiceId;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

/// A configuration error: names the file, the field and what is allowed.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read deployment file {path}: {source}")]
    Read { path: PathBuf, source: std::io::Error },
    #[error("{origin}: {message}")]
    Parse { origin: String, message: String },
    #[error("{origin}: field `{field}` = {value} is invalid: allowed {allowed}")]
    Invalid { origin: String, field: String, value: String, allowed: String },
}

impl ConfigError {
    /// A validation failure of `field` (dotted path) with its value and the allowed range.
    pub fn invalid(field: impl Into<String>, value: impl std::fmt::Display, allowed: impl Into<String>) -> Self {
        ConfigError::Invalid {
            origin: String::from("deployment"),
            field: field.into(),
            value: value.to_string(),
            allowed: allowed.into(),
        }
    }

    fn with_origin(self, origin: &str) -> Self {
        match self {
            ConfigError::Invalid { field, value, allowed, .. } => {
                ConfigError::Invalid { origin: origin.to_string(), field, value, allowed }
            }
            ConfigError::Parse { message, .. } => ConfigError::Parse { origin: origin.to_string(), message },
            other => other,
        }
    }

    fn prefixed(self, section: &str) -> Self {
        match self {
            ConfigError::Invalid { origin, field, value, allowed } => {
                ConfigError::Invalid { origin, field: format!("{section}.{field}"), value, allowed }
            }
            other => other,
        }
    }
}

/// Check `lo <= value <= hi` for a named field.
pub fn check_range<T: PartialOrd + std::fmt::Display + Copy>(
    field: &str,
    value: T,
    lo: T,
    hi: T,
) -> Result<(), ConfigError> {
    if value >= lo && value <= hi { Ok(()) } else { Err(ConfigError::invalid(field, value, format!("[{lo}, {hi}]"))) }
}

/// A typed section of the deployment file, defined by a service library.
pub trait Section: DeserializeOwned + Default {
    /// Checks every field; errors name the field (relative to the section) and the allowed range.
    fn validate(&self) -> Result<(), ConfigError>;
}

/// How the services are clocked.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ClockMode {
    /// Wall clock (`CLOCK_MONOTONIC`), one cycle per period, as on the machine.
    Realtime,
    /// The plant's simulated tick drives every service, as fast as the CPU allows.
    Lockstep,
}

/// The `[deployment]` table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Deployment {
    /// Human name of the deployment (logs, status).
    #[serde(default = "default_name")]
    pub name: String,
    /// iceoryx2 global prefix: every deployment and every test uses its own.
    pub prefix: String,
    /// Clock mode.
    #[serde(default = "default_clock")]
    pub clock: ClockMode,
    /// Control rate (Hz). 1000 on the machine.
    #[serde(default = "default_rate")]
    pub rate_hz: u32,
    /// Services that run in this deployment (names as [`ServiceId::name`]). In lockstep the plant
    /// waits for a heartbeat of each before the first tick.
    #[serde(default = "default_services")]
    pub services: Vec<String>,
    /// Lockstep: how long (wall ms) a service waits for an awaited input before it proceeds
    /// without it and counts a stall (a dead peer must not freeze the system).
    #[serde(default = "default_stall_ms")]
    pub lockstep_stall_ms: u32,
    /// Lockstep: how long (wall ms) the plant waits for every service before the first tick.
    #[serde(default = "default_startup_ms")]
    pub lockstep_startup_ms: u32,
    /// Lockstep: the plant never runs more than this many ticks ahead of the recorder.
    #[serde(default = "default_recorder_window")]
    pub lockstep_recorder_window: u32,
    /// Real time: default spin budget (µs) for awaited inputs after the wake-up.
    #[serde(default = "default_spin_us")]
    pub spin_us: u32,
    /// Optional iceoryx2 config file (TOML) whose defaults are used before the runtime applies
    /// the prefix and its port limits.
    #[serde(default)]
    pub iceoryx2_config: Option<PathBuf>,
    /// The machine file (geometry, hydraulics, limits), relative to the deployment file.
    #[serde(default)]
    pub machine: Option<PathBuf>,
    /// The directory every relative path in the file (here and in the service sections, e.g.
    /// `[sim-plant] scenario = "soil.toml"`) resolves against; relative to the file's own
    /// directory; default: that directory. An effective deployment written elsewhere (the
    /// launcher's run directory) carries the original one, so its paths still point where they did.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base_dir: Option<PathBuf>,
}

fn default_name() -> String {
    "bench".into()
}
fn default_clock() -> ClockMode {
    ClockMode::Realtime
}
fn default_rate() -> u32 {
    1000
}
fn default_services() -> Vec<String> {
    ["sim-plant", "valve-io", "watchdog"].iter().map(|s| s.to_string()).collect()
}
fn default_stall_ms() -> u32 {
    500
}
fn default_startup_ms() -> u32 {
    20_000
}
fn default_recorder_window() -> u32 {
    32
}
fn default_spin_us() -> u32 {
    400
}

/// Per-service timing (`[timing.<service>]`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Timing {
    /// Wake-up offset after the period boundary (µs, real time).
    #[serde(default)]
    pub phase_us: u32,
    /// Spin budget for awaited inputs (µs, real time); default `[deployment].spin_us`.
    #[serde(default)]
    pub spin_us: Option<u32>,
    /// SCHED_FIFO priority 1–99, 0 = normal scheduling.
    #[serde(default)]
    pub priority: u32,
    /// CPU to pin the process to.
    #[serde(default)]
    pub cpu: Option<u32>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Head {
    deployment: Deployment,
    #[serde(default)]
    timing: BTreeMap<String, Timing>,
}

/// A parsed and validated deployment file.
#[derive(Clone, Debug)]
pub struct DeploymentFile {
    pub deployment: Deployment,
    pub timing: BTreeMap<String, Timing>,
    sections: toml::Table,
    origin: String,
    dir: PathBuf,
}

const SERVICE_SECTIONS: [&str; 8] =
    ["haptic", "planner", "supervisor", "valve-io", "watchdog", "sim-plant", "recorder", "launcher"];

impl DeploymentFile {
    /// Read and validate a deployment file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text =
            std::fs::read_to_string(path).map_err(|source| ConfigError::Read { path: path.to_path_buf(), source })?;
        let dir = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
            _ => PathBuf::from("."),
        };
        // absolute, so that a copy written elsewhere (`to_toml`) still resolves to the same files
        let dir = std::fs::canonicalize(&dir).unwrap_or(dir);
        Self::parse(&text, &path.display().to_string(), &dir)
    }

    /// Parse and validate deployment text; `origin` names it in errors, `dir` resolves relative
    /// paths in it (and a relative `[deployment] base_dir`).
    pub fn parse(text: &str, origin: &str, dir: &Path) -> Result<Self, ConfigError> {
        let mut table: toml::Table = toml::from_str(text)
            .map_err(|e| ConfigError::Parse { origin: origin.to_string(), message: e.to_string() })?;
        let mut head = toml::Table::new();
        for key in ["deployment", "timing"] {
            if let Some(v) = table.remove(key) {
                head.insert(key.to_string(), v);
            }
        }
        for key in table.keys() {
            if !SERVICE_SECTIONS.contains(&key.as_str()) {
                return Err(ConfigError::invalid(
                    key.clone(),
                    "(a section)",
                    format!("one of [deployment], [timing.<service>], or a service section {SERVICE_SECTIONS:?}"),
                )
                .with_origin(origin));
            }
        }
        let head: Head = head
            .try_into()
            .map_err(|e: toml::de::Error| ConfigError::Parse { origin: origin.to_string(), message: e.to_string() })?;
        let base = match &head.deployment.base_dir {
            Some(b) if b.is_absolute() => b.clone(),
            Some(b) => dir.join(b),
            None => dir.to_path_buf(),
        };
        let file = DeploymentFile {
            deployment: head.deployment,
            timing: head.timing,
            sections: table,
            origin: origin.to_string(),
            dir: base,
        };
        file.validate().map_err(|e| e.with_origin(origin))?;
        Ok(file)
    }

    fn validate(&self) -> Result<(), ConfigError> {
        let d = &self.deployment;
        if d.prefix.is_empty()
            || d.prefix.len() > 64
            || !d.prefix.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-' || b == b'.')
        {
            return Err(ConfigError::invalid(
                "deployment.prefix",
                format!("{:?}", d.prefix),
                "1–64 characters of [A-Za-z0-9_.-]",
            ));
        }
        check_range("deployment.rate_hz", d.rate_hz, 10, 10_000)?;
        check_range("deployment.lockstep_stall_ms", d.lockstep_stall_ms, 1, 600_000)?;
        check_range("deployment.lockstep_startup_ms", d.lockstep_startup_ms, 1, 600_000)?;
        check_range("deployment.lockstep_recorder_window", d.lockstep_recorder_window, 1, 64)?;
        let period_us = 1_000_000 / d.rate_hz;
        check_range("deployment.spin_us", d.spin_us, 0, period_us)?;
        for (i, s) in d.services.iter().enumerate() {
            if service_from_name(s).is_none() {
                return Err(ConfigError::invalid(
                    format!("deployment.services[{i}]"),
                    format!("{s:?}"),
                    format!("one of {SERVICE_SECTIONS:?}"),
                ));
            }
        }
        for (name, t) in &self.timing {
            if service_from_name(name).is_none() {
                return Err(ConfigError::invalid(
                    format!("timing.{name}"),
                    "(a section)",
                    format!("timing for one of {SERVICE_SECTIONS:?}"),
                ));
            }
            check_range(&format!("timing.{name}.phase_us"), t.phase_us, 0, period_us.saturating_sub(1))?;
            if let Some(s) = t.spin_us {
                check_range(&format!("timing.{name}.spin_us"), s, 0, period_us)?;
            }
            check_range(&format!("timing.{name}.priority"), t.priority, 0, 99)?;
            if let Some(cpu) = t.cpu {
                check_range(&format!("timing.{name}.cpu"), cpu, 0, 1023)?;
            }
        }
        Ok(())
    }

    /// The typed, validated section of `service` (its defaults if the file has none).
    pub fn section<T: Section>(&self, service: ServiceId) -> Result<T, ConfigError> {
        let name = service.name();
        let value: T = match self.sections.get(name) {
            None => T::default(),
            Some(v) => v.clone().try_into().map_err(|e: toml::de::Error| ConfigError::Parse {
                origin: self.origin.clone(),
                message: format!("[{name}]: {e}"),
            })?,
        };
        value.validate().map_err(|e| e.prefixed(name).with_origin(&self.origin))?;
        Ok(value)
    }

    /// A service section of a type that does not implement [`Section`] (its library validates
    /// it its own way): deserialised only, defaults if absent; the caller validates.
    pub fn section_as<T: DeserializeOwned + Default>(&self, service: ServiceId) -> Result<T, ConfigError> {
        let name = service.name();
        match self.sections.get(name) {
            None => Ok(T::default()),
            Some(v) => v.clone().try_into().map_err(|e: toml::de::Error| ConfigError::Parse {
                origin: self.origin.clone(),
                message: format!("[{name}]: {e}"),
            }),
        }
    }

    /// A section error found by a library's own validation, attributed to this file and section.
    pub fn section_error(&self, service: ServiceId, message: impl std::fmt::Display) -> ConfigError {
        ConfigError::Parse { origin: self.origin.clone(), message: format!("[{}]: {message}", service.name()) }
    }

    /// The machine file named in `[deployment].machine`, resolved, if any.
    pub fn machine_path(&self) -> Option<PathBuf> {
        self.deployment.machine.as_ref().map(|m| self.resolve(m))
    }

    /// The raw TOML of a service section, if present (for tools that re-emit it).
    pub fn raw_section(&self, service: ServiceId) -> Option<&toml::Value> {
        self.sections.get(service.name())
    }

    /// Replace a service section (used by the launcher to apply command-line overrides).
    pub fn set_raw_section(&mut self, service: ServiceId, value: toml::Value) {
        self.sections.insert(service.name().to_string(), value);
    }

    /// Set one key of a service section (created if absent), e.g. the launcher's `--plant hifi`.
    /// The section is validated when the service reads it.
    pub fn set_field(&mut self, service: ServiceId, key: &str, value: toml::Value) {
        let entry =
            self.sections.entry(service.name().to_string()).or_insert_with(|| toml::Value::Table(toml::Table::new()));
        if let toml::Value::Table(t) = entry {
            t.insert(key.to_string(), value);
        }
    }

    /// Timing of one service (defaults if not given).
    pub fn timing(&self, service: ServiceId) -> Timing {
        let mut t = self.timing.get(service.name()).cloned().unwrap_or_default();
        if t.spin_us.is_none() {
            t.spin_us = Some(self.deployment.spin_us);
        }
        t
    }

    /// The services listed in `[deployment].services`.
    pub fn services(&self) -> Vec<ServiceId> {
        self.deployment.services.iter().filter_map(|s| service_from_name(s)).collect()
    }

    /// Control period (ns).
    pub fn period_ns(&self) -> u64 {
        1_000_000_000 / u64::from(self.deployment.rate_hz)
    }

    /// Resolve a path given in the file relative to the file's directory.
    pub fn resolve(&self, p: &Path) -> PathBuf {
        if p.is_absolute() { p.to_path_buf() } else { self.dir.join(p) }
    }

    /// The directory relative paths in the file resolve against (the file's own directory).
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Where the file came from (for messages).
    pub fn origin(&self) -> &str {
        &self.origin
    }

    /// Serialise back to TOML (the launcher writes the effective deployment of a run).
    pub fn to_toml(&self) -> Result<String, ConfigError> {
        let mut t = self.sections.clone();
        let enc = |e: toml::ser::Error| ConfigError::Parse { origin: self.origin.clone(), message: e.to_string() };
        let mut dep = toml::Table::try_from(&self.deployment).map_err(enc)?;
        if let Some(m) = &self.deployment.machine {
            dep.insert("machine".into(), toml::Value::String(self.resolve(m).display().to_string()));
        }
        if let Some(c) = &self.deployment.iceoryx2_config {
            dep.insert("iceoryx2_config".into(), toml::Value::String(self.resolve(c).display().to_string()));
        }
        dep.insert("base_dir".into(), toml::Value::String(self.dir.display().to_string()));
        t.insert("deployment".into(), toml::Value::Table(dep));
        if !self.timing.is_empty() {
            t.insert("timing".into(), toml::Value::try_from(&self.timing).map_err(enc)?);
        }
        toml::to_string(&t).map_err(enc)
    }
}

/// The [`ServiceId`] of a service name (`"valve-io"` …).
pub fn service_from_name(name: &str) -> Option<ServiceId> {
    ServiceId::ALL.into_iter().find(|s| s.name() == name)
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
[deployment]
prefix = "henre_test_"
clock = "lockstep"
services = ["sim-plant", "valve-io"]

[timing.valve-io]
phase_us = 10
priority = 0

[valve-io]
backend = "sim"
stale_cycles = 4
"#;

    #[derive(Debug, Deserialize, PartialEq)]
    #[serde(deny_unknown_fields, default)]
    struct VioSection {
        backend: String,
        stale_cycles: u32,
    }
    impl Default for VioSection {
        fn default() -> Self {
            Self { backend: "sim".into(), stale_cycles: 3 }
        }
    }
    impl Section for VioSection {
        fn validate(&self) -> Result<(), ConfigError> {
            check_range("stale_cycles", self.stale_cycles, 1, 100)
        }
    }

    #[test]
    fn parses_and_types_a_section() {
        let f = DeploymentFile::parse(GOOD, "test.toml", Path::new("/etc/henre")).expect("valid file");
        assert_eq!(f.deployment.clock, ClockMode::Lockstep);
        assert_eq!(f.deployment.rate_hz, 1000);
        assert_eq!(f.period_ns(), 1_000_000);
        assert_eq!(f.services(), vec![ServiceId::SimPlant, ServiceId::ValveIo]);
        assert_eq!(f.timing(ServiceId::ValveIo).phase_us, 10);
        assert_eq!(f.timing(ServiceId::Supervisor).spin_us, Some(400));
        let s: VioSection = f.section(ServiceId::ValveIo).expect("section");
        assert_eq!(s, VioSection { backend: "sim".into(), stale_cycles: 4 });
        let missing: VioSection = f.section(ServiceId::Watchdog).expect("defaults");
        assert_eq!(missing, VioSection::default());
    }

    #[test]
    fn section_validation_names_the_field() {
        let text = GOOD.replace("stale_cycles = 4", "stale_cycles = 0");
        let f = DeploymentFile::parse(&text, "test.toml", Path::new(".")).expect("head is valid");
        let err = f.section::<VioSection>(ServiceId::ValveIo).expect_err("0 is out of range");
        let msg = err.to_string();
        assert!(
            msg.contains("valve-io.stale_cycles") && msg.contains("[1, 100]") && msg.contains("test.toml"),
            "{msg}"
        );
    }

    #[test]
    fn unknown_fields_and_sections_are_rejected() {
        let bad = GOOD.replace("clock = \"lockstep\"", "clock = \"lockstep\"\nclok = 1");
        assert!(DeploymentFile::parse(&bad, "t", Path::new(".")).is_err());
        let bad = format!("{GOOD}\n[bogus]\nx = 1\n");
        let msg = DeploymentFile::parse(&bad, "t", Path::new(".")).expect_err("unknown section").to_string();
        assert!(msg.contains("bogus"), "{msg}");
        let bad = GOOD.replace("backend = \"sim\"", "backend = \"sim\"\nwhat = 2");
        let f = DeploymentFile::parse(&bad, "t", Path::new(".")).expect("head ok");
        assert!(f.section::<VioSection>(ServiceId::ValveIo).is_err());
    }

    #[test]
    fn head_validation_names_field_and_range() {
        let bad = GOOD.replace("prefix = \"henre_test_\"", "prefix = \"has space\"");
        let msg = DeploymentFile::parse(&bad, "t", Path::new(".")).expect_err("bad prefix").to_string();
        assert!(msg.contains("deployment.prefix"), "{msg}");
        let bad = GOOD.replace("clock = \"lockstep\"", "clock = \"lockstep\"\nrate_hz = 5");
        let msg = DeploymentFile::parse(&bad, "t", Path::new(".")).expect_err("rate").to_string();
        assert!(msg.contains("deployment.rate_hz") && msg.contains("[10, 10000]"), "{msg}");
        let bad = GOOD.replace("\"sim-plant\", \"valve-io\"", "\"sim-plant\", \"valveio\"");
        let msg = DeploymentFile::parse(&bad, "t", Path::new(".")).expect_err("service").to_string();
        assert!(msg.contains("deployment.services[1]"), "{msg}");
        let bad = GOOD.replace("phase_us = 10", "phase_us = 1000");
        let msg = DeploymentFile::parse(&bad, "t", Path::new(".")).expect_err("phase").to_string();
        assert!(msg.contains("timing.valve-io.phase_us"), "{msg}");
    }

    #[test]
    fn a_copy_written_elsewhere_resolves_relative_paths_where_the_original_did() {
        let text = format!("{GOOD}\n[sim-plant]\nscenario = \"soil.toml\"\n");
        let f = DeploymentFile::parse(&text, "t", Path::new("/etc/henre")).expect("valid");
        assert_eq!(f.resolve(Path::new("soil.toml")), Path::new("/etc/henre/soil.toml"));
        // the launcher writes the effective deployment into a run directory and the services
        // load it from there (here: parsed with a different directory)
        let copy =
            DeploymentFile::parse(&f.to_toml().expect("serialises"), "copy", Path::new("/run/x")).expect("re-parses");
        assert_eq!(copy.resolve(Path::new("soil.toml")), Path::new("/etc/henre/soil.toml"));
        assert_eq!(copy.dir(), f.dir());
        // a relative base_dir is relative to the file's directory; absolute paths stay as they are
        let rel = GOOD.replace("prefix = ", "base_dir = \"../share\"\nprefix = ");
        let r = DeploymentFile::parse(&rel, "t", Path::new("/etc/henre")).expect("valid");
        assert_eq!(r.resolve(Path::new("a.toml")), Path::new("/etc/henre/../share/a.toml"));
        assert_eq!(r.resolve(Path::new("/abs/a.toml")), Path::new("/abs/a.toml"));
    }

    #[test]
    fn round_trips_through_toml() {
        let f = DeploymentFile::parse(GOOD, "t", Path::new("/x")).expect("valid");
        let text = f.to_toml().expect("serialises");
        let g = DeploymentFile::parse(&text, "t2", Path::new("/x")).expect("re-parses");
        assert_eq!(g.deployment.base_dir.as_deref(), Some(Path::new("/x")), "the copy records its base");
        let mut g_dep = g.deployment.clone();
        g_dep.base_dir = None;
        assert_eq!(f.deployment, g_dep);
        assert_eq!(f.timing, g.timing);
        assert_eq!(f.raw_section(ServiceId::ValveIo), g.raw_section(ServiceId::ValveIo));
    }
}
