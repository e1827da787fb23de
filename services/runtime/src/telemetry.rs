//! Counters the cycle writes (relaxed atomic stores, nothing else) and a side thread that reads
//! them: rate-limited logging of new faults and the systemd watchdog ping (`WATCHDOG=1` only
//! while the cycle is advancing). Everything that formats or does I/O lives on that thread, never
//! on the 1 kHz path.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use crate::cycle::StopFlag;

/// Counters of one process.
#[derive(Debug, Default)]
pub struct Counters {
    pub cycles: AtomicU64,
    pub deadline_misses: AtomicU64,
    pub stalls: AtomicU64,
    pub input_faults: AtomicU64,
    pub last_tick: AtomicU64,
    named: Mutex<Vec<(&'static str, Arc<AtomicU64>)>>,
}

/// Shared handle to the counters.
#[derive(Clone, Debug, Default)]
pub struct Telemetry(Arc<Counters>);

impl core::ops::Deref for Telemetry {
    type Target = Counters;
    fn deref(&self) -> &Counters {
        &self.0
    }
}

/// A named counter (e.g. `rejected_not_finite`). Updating it is one relaxed store.
#[derive(Clone, Debug)]
pub struct Counter(Arc<AtomicU64>);

impl Counter {
    #[inline]
    pub fn set(&self, v: u64) {
        self.0.store(v, Ordering::Relaxed)
    }
    #[inline]
    pub fn add(&self, v: u64) {
        self.0.fetch_add(v, Ordering::Relaxed);
    }
    pub fn get(&self) -> u64 {
        self.0.load(Ordering::Relaxed)
    }
}

impl Telemetry {
    /// Register a named counter (setup time only).
    pub fn counter(&self, name: &'static str) -> Counter {
        let c = Arc::new(AtomicU64::new(0));
        if let Ok(mut v) = self.0.named.lock() {
            v.push((name, c.clone()));
        }
        Counter(c)
    }

    /// Snapshot of the named counters.
    pub fn named(&self) -> Vec<(&'static str, u64)> {
        self.0
            .named
            .lock()
            .map(|v| v.iter().map(|(n, c)| (*n, c.load(Ordering::Relaxed))).collect())
            .unwrap_or_default()
    }

    /// Start the monitor thread for `service`: logs increases of misses, stalls, faults and named
    /// counters at most once per `log_every`, pings the systemd watchdog while cycles advance.
    pub fn spawn_monitor(
        &self,
        service: &'static str,
        stop: StopFlag,
        log_every: Duration,
    ) -> std::io::Result<std::thread::JoinHandle<()>> {
        let tel = self.clone();
        std::thread::Builder::new()
            .name(format!("{service}-monitor"))
            .spawn(move || monitor(service, tel, stop, log_every))
    }
}

fn monitor(service: &'static str, tel: Telemetry, stop: StopFlag, log_every: Duration) {
    let sd_period = sd_notify::watchdog_enabled().map(|d| d / 2);
    let tick = Duration::from_millis(50);
    let mut last_log = std::time::Instant::now();
    let mut last_ping = std::time::Instant::now();
    let mut pinged_cycles = 0u64;
    let mut logged = (0u64, 0u64, 0u64);
    let mut logged_named: Vec<(&'static str, u64)> = Vec::new();
    while !stop.is_set() {
        std::thread::sleep(tick);
        let cycles = tel.cycles.load(Ordering::Relaxed);
        if let Some(p) = sd_period
            && last_ping.elapsed() >= p
            && cycles > pinged_cycles
        {
            let _ = sd_notify::notify(&[sd_notify::NotifyState::Watchdog]);
            pinged_cycles = cycles;
            last_ping = std::time::Instant::now();
        }
        if last_log.elapsed() < log_every {
            continue;
        }
        last_log = std::time::Instant::now();
        let now = (
            tel.deadline_misses.load(Ordering::Relaxed),
            tel.stalls.load(Ordering::Relaxed),
            tel.input_faults.load(Ordering::Relaxed),
        );
        if now != logged {
            tracing::warn!(
                service,
                cycles,
                deadline_misses = now.0,
                lockstep_stalls = now.1,
                input_faults = now.2,
                "new deadline misses / stalls / rejected inputs"
            );
            logged = now;
        }
        let named = tel.named();
        for (name, v) in &named {
            let before = logged_named.iter().find(|(n, _)| n == name).map_or(0, |(_, b)| *b);
            if *v > before {
                tracing::warn!(service, counter = name, total = v, new = v - before, "counter increased");
            }
        }
        logged_named = named;
    }
}

/// Tell systemd the service is ready (no-op outside systemd).
pub fn notify_ready(status: &str) {
    let _ = sd_notify::notify(&[sd_notify::NotifyState::Ready, sd_notify::NotifyState::Status(status)]);
}

/// Tell systemd the service is stopping (no-op outside systemd).
pub fn notify_stopping() {
    let _ = sd_notify::notify(&[sd_notify::NotifyState::Stopping]);
}
