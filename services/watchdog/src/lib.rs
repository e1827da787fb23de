//! The safety service (DESIGN §1): heartbeat and output-freshness deadlines, the safe hold
//! (spools centred, relief minimum, independent enable line dropped), release after every
//! required service is healthy and re-synchronised for a settle time, and dead-node cleanup.
//!
//! - [`Watchdog`] is the pure component: it is fed the heartbeats and output headers each tick
//!   and returns the [`SafetyState`] verdict. Ages are in ticks of the deployment clock measured
//!   from the samples' own ticks, so the verdict is the same in real time and in lockstep.
//! - [`SafetyView`] is the consumer side used by valve-io and the plant's enable relay: a
//!   `SafetyState` not renewed within N cycles counts as *relay open* (the watchdog's own
//!   liveness is fail-safe).

use henre_runtime::{ConfigError, DeploymentFile, Section, check_range, service_from_name};
use henre_shared_types::{Heartbeat, SafetyState, SampleHeader, ServiceId, ServiceState, safety_reason};
use serde::Deserialize;

/// `[watchdog]` section of the deployment file.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WatchdogConfig {
    /// Services whose heartbeat and output are watched; default: every control service of the
    /// deployment (haptic, planner, supervisor, valve-io; sim-plant on the bench).
    pub required: Option<Vec<String>>,
    /// A heartbeat older than this is a miss (ms).
    pub heartbeat_deadline_ms: u32,
    /// A primary output older than this is stale (ms).
    pub output_deadline_ms: u32,
    /// Every required service must be healthy and fresh this long before a hold is released (ms).
    pub settle_ms: u32,
    /// Period of the iceoryx2 dead-node cleanup (ms), on its own thread.
    pub cleanup_period_ms: u32,
}

impl Default for WatchdogConfig {
    fn default() -> Self {
        Self { required: None, heartbeat_deadline_ms: 5, output_deadline_ms: 5, settle_ms: 200, cleanup_period_ms: 500 }
    }
}

impl Section for WatchdogConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        check_range("heartbeat_deadline_ms", self.heartbeat_deadline_ms, 2, 10_000)?;
        check_range("output_deadline_ms", self.output_deadline_ms, 2, 10_000)?;
        check_range("settle_ms", self.settle_ms, 0, 600_000)?;
        check_range("cleanup_period_ms", self.cleanup_period_ms, 10, 600_000)?;
        if let Some(r) = &self.required {
            for (i, name) in r.iter().enumerate() {
                match service_from_name(name) {
                    Some(s) if WATCHABLE.contains(&s) => {}
                    _ => {
                        return Err(ConfigError::invalid(
                            format!("required[{i}]"),
                            format!("{name:?}"),
                            "one of \"haptic\", \"planner\", \"supervisor\", \"valve-io\", \"sim-plant\"",
                        ));
                    }
                }
            }
        }
        Ok(())
    }
}

/// Services the watchdog can watch (each has a primary output topic).
pub const WATCHABLE: [ServiceId; 5] =
    [ServiceId::Haptic, ServiceId::Planner, ServiceId::Supervisor, ServiceId::ValveIo, ServiceId::SimPlant];

impl WatchdogConfig {
    /// The [`ServiceId::bit`] mask of the required services for `file`.
    pub fn required_mask(&self, file: &DeploymentFile) -> u32 {
        match &self.required {
            Some(r) => r.iter().filter_map(|n| service_from_name(n)).fold(0, |m, s| m | s.bit()),
            None => file.services().into_iter().filter(|s| WATCHABLE.contains(s)).fold(0, |m, s| m | s.bit()),
        }
    }

    /// Convert to tick counts at `rate_hz`.
    pub fn params(&self, rate_hz: u32, required: u32) -> WatchdogParams {
        let ticks = |ms: u32| (u64::from(ms) * u64::from(rate_hz)).div_ceil(1000);
        WatchdogParams {
            required,
            heartbeat_deadline_ticks: ticks(self.heartbeat_deadline_ms),
            output_deadline_ticks: ticks(self.output_deadline_ms),
            settle_ticks: ticks(self.settle_ms),
        }
    }
}

/// The watchdog's parameters in ticks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WatchdogParams {
    /// [`ServiceId::bit`] mask of the watched services.
    pub required: u32,
    pub heartbeat_deadline_ticks: u64,
    pub output_deadline_ticks: u64,
    pub settle_ticks: u64,
}

#[derive(Clone, Copy, Debug, Default)]
struct Track {
    hb_tick: Option<u64>,
    hb_pid: u32,
    hb_seq: u64,
    state: u32,
    out_tick: Option<u64>,
    restarts: u64,
}

/// The watchdog component.
#[derive(Clone, Debug)]
pub struct Watchdog {
    p: WatchdogParams,
    tracks: [Track; 8],
    hold: bool,
    released_once: bool,
    healthy_run: u64,
    hold_events: u64,
    invalid_heartbeats: u64,
}

impl Watchdog {
    /// Starts in the startup hold.
    pub fn new(p: WatchdogParams) -> Self {
        Self {
            p,
            tracks: [Track::default(); 8],
            hold: true,
            released_once: false,
            healthy_run: 0,
            hold_events: 0,
            invalid_heartbeats: 0,
        }
    }

    /// Feed a heartbeat (invalid ones are counted and ignored).
    pub fn observe_heartbeat(&mut self, hb: &Heartbeat) {
        if hb.validate().is_err() {
            self.invalid_heartbeats += 1;
            return;
        }
        let Some(id) = ServiceId::from_u32(hb.header.source) else { return };
        let t = &mut self.tracks[id as usize];
        if t.hb_tick.is_some() && t.hb_pid != hb.pid {
            t.restarts += 1;
        }
        t.hb_tick =
            Some(t.hb_tick.map_or(hb.header.tick, |old| {
                if t.hb_pid != hb.pid { hb.header.tick } else { old.max(hb.header.tick) }
            }));
        t.hb_pid = hb.pid;
        t.hb_seq = hb.header.seq;
        t.state = hb.state;
    }

    /// Feed the header of the primary output of `service`.
    pub fn observe_output(&mut self, service: ServiceId, header: &SampleHeader) {
        let t = &mut self.tracks[service as usize];
        t.out_tick = Some(t.out_tick.map_or(header.tick, |old| old.max(header.tick)));
    }

    /// The verdict at tick `k` (header left for the caller to stamp).
    pub fn step(&mut self, k: u64) -> SafetyState {
        let (mut reason, mut late) = (0u32, 0u32);
        for s in ServiceId::ALL {
            if self.p.required & s.bit() == 0 {
                continue;
            }
            let t = &self.tracks[s as usize];
            let hb_late = t.hb_tick.is_none_or(|h| k.saturating_sub(h) > self.p.heartbeat_deadline_ticks);
            let out_late = t.out_tick.is_none_or(|o| k.saturating_sub(o) > self.p.output_deadline_ticks);
            let unhealthy = t.state != ServiceState::Healthy as u32;
            if hb_late {
                reason |= safety_reason::HEARTBEAT_MISSED;
            }
            if out_late {
                reason |= safety_reason::OUTPUT_STALE;
            }
            if unhealthy && !hb_late {
                reason |= safety_reason::NOT_HEALTHY;
            }
            if hb_late || out_late || unhealthy {
                late |= s.bit();
            }
        }
        if late == 0 {
            self.healthy_run += 1;
        } else {
            self.healthy_run = 0;
        }
        if self.hold {
            if late == 0 && self.healthy_run >= self.p.settle_ticks {
                self.hold = false;
                self.released_once = true;
            }
        } else if late != 0 {
            self.hold = true;
            self.hold_events += 1;
        }
        if self.hold && !self.released_once {
            reason |= safety_reason::STARTUP;
        }
        SafetyState {
            header: SampleHeader::new(ServiceId::Watchdog),
            hold: u32::from(self.hold),
            enable_line: u32::from(!self.hold),
            reason: if self.hold { reason } else { 0 },
            late_services: late,
            hold_events: self.hold_events,
        }
    }

    pub fn is_holding(&self) -> bool {
        self.hold
    }

    /// Holds entered after the first release.
    pub fn hold_events(&self) -> u64 {
        self.hold_events
    }

    /// Restarts seen (a heartbeat from a new pid) of `service`.
    pub fn restarts(&self, service: ServiceId) -> u64 {
        self.tracks[service as usize].restarts
    }

    pub fn invalid_heartbeats(&self) -> u64 {
        self.invalid_heartbeats
    }

    pub fn params(&self) -> &WatchdogParams {
        &self.p
    }
}

/// The primary output topic of a watched service (its freshness is watched).
pub fn primary_output(service: ServiceId) -> Option<&'static str> {
    use henre_shared_types::topic;
    match service {
        ServiceId::Haptic => Some(topic::HAPTIC_COMMAND),
        ServiceId::Planner => Some(topic::CYLINDER_COMMAND),
        ServiceId::Supervisor => Some(topic::VALVE_COMMAND),
        ServiceId::ValveIo => Some(topic::SENSOR_FRAME),
        ServiceId::SimPlant => Some(topic::PLANT_SENSORS),
        _ => None,
    }
}

/// Consumer-side view of the watchdog's verdict: fail-safe on staleness.
#[derive(Clone, Copy, Debug)]
pub struct SafetyView {
    stale_cycles: u32,
    age: u32,
    last: Option<SafetyState>,
    last_key: (u64, u64),
    invalid: u64,
}

impl SafetyView {
    /// `stale_cycles`: a verdict not renewed for this many cycles counts as relay open.
    pub fn new(stale_cycles: u32) -> Self {
        Self { stale_cycles: stale_cycles.max(1), age: u32::MAX, last: None, last_key: (0, 0), invalid: 0 }
    }

    /// Call once per cycle with the newest verdict at hand (the same sample again is not fresh).
    #[inline]
    pub fn observe(&mut self, s: Option<&SafetyState>) {
        self.age = self.age.saturating_add(1);
        if let Some(s) = s {
            let key = (s.header.seq, s.header.stamp_ns);
            if key != self.last_key {
                self.last_key = key;
                if s.validate().is_ok() {
                    self.last = Some(*s);
                    self.age = 0;
                } else {
                    self.invalid += 1;
                }
            }
        }
    }

    /// A valid verdict renewed within the stale limit.
    #[inline]
    pub fn fresh(&self) -> bool {
        self.last.is_some() && self.age < self.stale_cycles
    }

    /// The watchdog's half of the enable relay: fresh and `enable_line == 1`.
    #[inline]
    pub fn enable_line(&self) -> bool {
        self.fresh() && self.last.is_some_and(|s| s.enable_line == 1)
    }

    /// Motion allowed: fresh, no hold, enable line up.
    #[inline]
    pub fn motion_allowed(&self) -> bool {
        self.enable_line() && self.last.is_some_and(|s| s.hold == 0)
    }

    /// Invalid verdicts seen.
    pub fn invalid(&self) -> u64 {
        self.invalid
    }

    pub fn last(&self) -> Option<&SafetyState> {
        self.last.as_ref()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const REQ: u32 = (1 << 2) | (1 << 3); // supervisor, valve-io

    fn params(settle: u64) -> WatchdogParams {
        WatchdogParams { required: REQ, heartbeat_deadline_ticks: 5, output_deadline_ticks: 5, settle_ticks: settle }
    }

    fn hb(s: ServiceId, tick: u64, pid: u32, state: ServiceState) -> Heartbeat {
        let mut h = Heartbeat { state: state as u32, pid, ..Default::default() };
        h.header = SampleHeader { tick, seq: tick + 1, ..SampleHeader::new(s) };
        h
    }

    fn feed(w: &mut Watchdog, k: u64, state: ServiceState, pids: (u32, u32)) {
        w.observe_heartbeat(&hb(ServiceId::Supervisor, k, pids.0, state));
        w.observe_heartbeat(&hb(ServiceId::ValveIo, k, pids.1, ServiceState::Healthy));
        let h = SampleHeader { tick: k, ..Default::default() };
        w.observe_output(ServiceId::Supervisor, &h);
        w.observe_output(ServiceId::ValveIo, &h);
    }

    #[test]
    fn starts_held_then_releases_after_settle_and_holds_on_a_missed_heartbeat() {
        let mut w = Watchdog::new(params(10));
        let s = w.step(1);
        assert_eq!((s.hold, s.enable_line), (1, 0));
        assert_ne!(s.reason & safety_reason::STARTUP, 0);
        assert_ne!(s.reason & safety_reason::HEARTBEAT_MISSED, 0);
        let mut released_at = None;
        for k in 2..40 {
            feed(&mut w, k, ServiceState::Healthy, (10, 11));
            let s = w.step(k);
            if s.hold == 0 && released_at.is_none() {
                released_at = Some(k);
                assert_eq!((s.enable_line, s.reason, s.late_services), (1, 0, 0));
            }
        }
        assert_eq!(released_at, Some(11), "released after settle_ticks healthy ticks (2..=11)");
        assert_eq!(w.hold_events(), 0);
        // supervisor stops: valve-io keeps going
        let mut held_at = None;
        for k in 40..60 {
            w.observe_heartbeat(&hb(ServiceId::ValveIo, k, 11, ServiceState::Healthy));
            w.observe_output(ServiceId::ValveIo, &SampleHeader { tick: k, ..Default::default() });
            let s = w.step(k);
            if s.hold == 1 && held_at.is_none() {
                held_at = Some(k);
                assert_eq!(s.late_services, ServiceId::Supervisor.bit());
                assert_ne!(s.reason & safety_reason::HEARTBEAT_MISSED, 0);
                assert_eq!(s.reason & safety_reason::STARTUP, 0);
                assert_eq!(s.enable_line, 0);
            }
        }
        // last heartbeat at tick 39: late once age > 5, i.e. at tick 45
        assert_eq!(held_at, Some(45));
        assert_eq!(w.hold_events(), 1);
    }

    #[test]
    fn restarted_service_must_be_healthy_for_the_settle_time() {
        let mut w = Watchdog::new(params(5));
        for k in 1..20 {
            feed(&mut w, k, ServiceState::Healthy, (10, 11));
            w.step(k);
        }
        assert!(!w.is_holding());
        // restart: new pid, syncing for a while
        for k in 20..30 {
            feed(&mut w, k, ServiceState::Syncing, (99, 11));
            let s = w.step(k);
            assert_eq!(s.hold, 1, "tick {k}");
            assert_ne!(s.reason & safety_reason::NOT_HEALTHY, 0);
        }
        assert_eq!(w.restarts(ServiceId::Supervisor), 1);
        let mut release = None;
        for k in 30..45 {
            feed(&mut w, k, ServiceState::Healthy, (99, 11));
            if w.step(k).hold == 0 && release.is_none() {
                release = Some(k);
            }
        }
        assert_eq!(release, Some(34));
        assert_eq!(w.hold_events(), 1);
    }

    #[test]
    fn stale_output_holds_even_with_heartbeats() {
        let mut w = Watchdog::new(params(0));
        for k in 1..10 {
            feed(&mut w, k, ServiceState::Healthy, (1, 2));
            w.step(k);
        }
        assert!(!w.is_holding());
        for k in 10..20 {
            w.observe_heartbeat(&hb(ServiceId::Supervisor, k, 1, ServiceState::Healthy));
            w.observe_heartbeat(&hb(ServiceId::ValveIo, k, 2, ServiceState::Healthy));
            w.observe_output(ServiceId::ValveIo, &SampleHeader { tick: k, ..Default::default() });
            w.step(k);
        }
        assert!(w.is_holding());
    }

    #[test]
    fn invalid_heartbeats_are_ignored_and_counted() {
        let mut w = Watchdog::new(params(0));
        let mut h = hb(ServiceId::Supervisor, 5, 1, ServiceState::Healthy);
        h.state = 42;
        w.observe_heartbeat(&h);
        assert_eq!(w.invalid_heartbeats(), 1);
        assert!(w.tracks[ServiceId::Supervisor as usize].hb_tick.is_none());
    }

    #[test]
    fn safety_view_is_fail_safe() {
        let mut v = SafetyView::new(3);
        v.observe(None);
        assert!(!v.enable_line() && !v.motion_allowed());
        let mut s = SafetyState { hold: 0, enable_line: 1, ..Default::default() };
        s.header = SampleHeader { seq: 1, stamp_ns: 1, ..SampleHeader::new(ServiceId::Watchdog) };
        v.observe(Some(&s));
        assert!(v.enable_line() && v.motion_allowed());
        // the same sample again is not fresh: after 3 cycles the relay opens
        v.observe(Some(&s));
        v.observe(Some(&s));
        assert!(v.enable_line());
        v.observe(Some(&s));
        assert!(!v.enable_line(), "stale verdict = relay open");
        // a hold keeps the line only if enable_line says so
        s.header.seq = 2;
        s.hold = 1;
        s.enable_line = 0;
        v.observe(Some(&s));
        assert!(!v.enable_line() && !v.motion_allowed());
        // an invalid verdict does not refresh
        s.header.seq = 3;
        s.hold = 7;
        for _ in 0..3 {
            v.observe(Some(&s));
        }
        assert_eq!(v.invalid(), 1);
        assert!(!v.fresh());
    }

    #[test]
    fn config_validation_and_required_default() {
        let text = "[deployment]\nprefix = \"p_\"\nservices = [\"sim-plant\", \"valve-io\", \"watchdog\", \"supervisor\", \"recorder\"]\n[watchdog]\nsettle_ms = 100\n";
        let f = DeploymentFile::parse(text, "t", std::path::Path::new(".")).expect("valid");
        let c: WatchdogConfig = f.section(ServiceId::Watchdog).expect("section");
        assert_eq!(
            c.required_mask(&f),
            ServiceId::SimPlant.bit() | ServiceId::ValveIo.bit() | ServiceId::Supervisor.bit()
        );
        let p = c.params(1000, 0);
        assert_eq!((p.heartbeat_deadline_ticks, p.settle_ticks), (5, 100));
        let bad = text.replace("settle_ms = 100", "required = [\"recorder\"]");
        let f = DeploymentFile::parse(&bad, "t", std::path::Path::new(".")).expect("head valid");
        let e = f.section::<WatchdogConfig>(ServiceId::Watchdog).expect_err("recorder not watchable").to_string();
        assert!(e.contains("watchdog.required[0]"), "{e}");
        let bad = text.replace("settle_ms = 100", "heartbeat_deadline_ms = 1");
        let f = DeploymentFile::parse(&bad, "t", std::path::Path::new(".")).expect("head valid");
        assert!(f.section::<WatchdogConfig>(ServiceId::Watchdog).is_err());
    }
}
