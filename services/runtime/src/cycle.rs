//! The cycle loop of a service, in real-time or lockstep mode, with heartbeats and deadline-miss
//! accounting.
//!
//! # Real time
//! Tick `k` is the period `[k·T, (k+1)·T)` of `CLOCK_MONOTONIC` (every process agrees on it);
//! a service's wake-up time is `k·T + phase`. Waiting is **event-driven**: every awaited input
//! owns an iceoryx2 listener that its producer notifies after each publish (see [`crate::ipc`]),
//! and a wait loops { poll every input; all satisfied → step; else block on the listener of the
//! last unsatisfied input (inputs are listed upstream first) until the deadline }. No wake-up is lost (a notification that came
//! while nobody waited is pending and ends the next wait at once: at worst one extra poll), and
//! nothing spins, so a 2-core machine is not eaten by five stages spinning for each other.
//!
//! - A service with no awaited input that has events (the plant, the clock source; the watchdog,
//!   haptic and recorder, which read the newest samples) sleeps with
//!   `clock_nanosleep(TIMER_ABSTIME)` to its wake-up time and steps (after one poll).
//! - A *follower* (an awaited input with events: valve-io, planner, supervisor) does **not**
//!   sleep to the boundary first: it blocks on its inputs right after its previous step, until
//!   they hold a sample of tick ≥ `k − lag` or the budget ends (`spin_us` after the wake-up time —
//!   the name is historic: nothing spins). A lag-0 input cannot be satisfied before its
//!   producer's tick `k` anyway, so this saves one wake-up per period and per stage; and so that a
//!   stage never steps tick `k` before `k`'s wake-up time (e.g. a lag-1 input satisfied early),
//!   it then sleeps to the wake-up time if that is still ahead.
//! - When the budget ends first the service steps with what it has (stale inputs are the
//!   components' business). After [`DEGRADE_AFTER`] consecutive timed-out waits with no sample
//!   arriving in between (the producer is dead or stopped) the budget shrinks to
//!   [`DEGRADED_SPIN_NS`], so the service's own outputs are not delayed by a dead peer every
//!   period; one satisfied wait, or a sample that arrived after a timed-out wait (the producer is
//!   alive, only late), restores it. (Degrading after a
//!   *single* timeout, as before the event-driven waits, made one late producer cascade into
//!   runs of late cycles.)
//! - Inputs without a listener (an implementation of [`Awaitable`] outside this crate, an event
//!   service that is full) are polled with `sched_yield` in between, as before.
//!
//! Deadline misses: a step may start late inside its own period (after a long previous step or a
//! late wake-up) and still counts — its inputs are there and its output still reaches the chain
//! in time; valve-io's *late cycles* measure that end to end. A tick whose whole period has
//! passed before the service got to it is skipped and counted as a **miss** (the service then
//! steps the tick of the current period). (Before the event-driven waits a step that ended after
//! the next wake-up time already counted as a miss *and* skipped that tick, so one late stage
//! cost the chain a whole cycle.)
//!
//! # Lockstep
//! The plant is the clock source: it has no trigger input and counts `k = 1, 2, …`. Every other
//! service has one *trigger* input (its lockstep clock, e.g. the sensor frame) and takes `k` from
//! it. A service steps tick `k` once each awaited input holds a sample of tick ≥ `k − lag`
//! (lag 0: computed from tick `k`'s sensors; lag 1: feedback of the previous tick), and reads
//! exactly the newest sample of tick ≤ `k − lag` ([`crate::Input::get`]), so what it computes does
//! not depend on process speed: same seed ⇒ same samples. Waiting spins with `sched_yield`, then
//! backs off to short sleeps — lockstep keeps polling: blocking on the events (which it can, with
//! `HENRE_LOCKSTEP_EVENTS=1` in the services' environment) gives the same samples but made
//! `henre demo --lockstep` 2.3× slower on the 2-vCPU bench machine (12.8 s vs 5.6 s: a wake-up per
//! hop costs more than a short spin when the CPUs are free); after `lockstep_stall_ms` of wall
//! time it proceeds without the
//! input and counts a stall (a dead peer must not freeze the machine: the watchdog then holds it
//! safe). Stamps are simulated time `k·T`. Before tick 1 the plant waits until every service of the
//! deployment has sent a heartbeat ([`Cycle::barrier`]); heartbeats have an iceoryx2 history of 1
//! and waiting services refresh their connections, so start order does not matter.
//!
//! # Heartbeats
//! At the start of every [`Cycle::next`] the heartbeat of the previous tick is published (state,
//! cycles, deadline misses, input faults); before the first tick a `Starting` heartbeat (tick 0
//! in lockstep), on stop a `Stopping` one.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use henre_shared_types::{Heartbeat, ServiceId, ServiceState, topic};

use crate::clock::{monotonic_ns, sleep_ns, sleep_until_ns};
use crate::deployment::ClockMode;
use crate::ipc::{Awaitable, Ipc, IpcError, MultiInput, Output};
use crate::telemetry::Telemetry;

/// One control tick as seen by a service.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Tick {
    /// Tick number.
    pub k: u64,
    /// Lockstep (simulated clock) or real time.
    pub lockstep: bool,
    /// Control period (ns).
    pub period_ns: u64,
    /// Real time: when the cycle woke (ns, `CLOCK_MONOTONIC`). Lockstep: `k·T`.
    pub wake_ns: u64,
}

impl Tick {
    pub const fn lockstep(k: u64, period_ns: u64) -> Self {
        Self { k, lockstep: true, period_ns, wake_ns: k * period_ns }
    }

    pub const fn realtime(k: u64, period_ns: u64, wake_ns: u64) -> Self {
        Self { k, lockstep: false, period_ns, wake_ns }
    }

    /// The deployment clock now: simulated `k·T` in lockstep, `CLOCK_MONOTONIC` in real time.
    #[inline]
    pub fn now_ns(&self) -> u64 {
        if self.lockstep { self.k * self.period_ns } else { monotonic_ns() }
    }

    /// Start of this tick's period on the deployment clock.
    #[inline]
    pub const fn boundary_ns(&self) -> u64 {
        self.k * self.period_ns
    }

    /// Largest input tick a service may read at this tick for an input with `lag`.
    #[inline]
    pub const fn input_cap(&self, lag: u64) -> u64 {
        if self.lockstep { self.k.saturating_sub(lag) } else { u64::MAX }
    }
}

/// Shared stop flag set by SIGTERM/SIGINT.
#[derive(Clone, Debug, Default)]
pub struct StopFlag(Arc<AtomicBool>);

impl StopFlag {
    pub fn new() -> Self {
        Self::default()
    }

    /// Stop on SIGTERM and SIGINT (a second SIGINT while stopping exits at once).
    pub fn install_signal_handlers(&self) -> std::io::Result<()> {
        use signal_hook::consts::{SIGINT, SIGTERM};
        signal_hook::flag::register_conditional_shutdown(SIGINT, 130, self.0.clone())?;
        signal_hook::flag::register(SIGINT, self.0.clone())?;
        signal_hook::flag::register(SIGTERM, self.0.clone())?;
        Ok(())
    }

    #[inline]
    pub fn is_set(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }

    pub fn set(&self) {
        self.0.store(true, Ordering::SeqCst)
    }

    /// The flag itself (for signal-hook or threads).
    pub fn inner(&self) -> &Arc<AtomicBool> {
        &self.0
    }
}

/// Timing of a [`Cycle`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CycleTiming {
    pub mode: ClockMode,
    pub period_ns: u64,
    /// Real time: wake-up offset after the boundary.
    pub phase_ns: u64,
    /// Real time: how long after the wake-up time awaited inputs are waited for (blocking on
    /// their events; see the module docs).
    pub spin_ns: u64,
    /// Lockstep: wall time to wait for an input before proceeding without it.
    pub stall_ns: u64,
}

/// Spin iterations (each with a `sched_yield`) before lockstep waits back off to sleeps.
const SPIN_ITERATIONS: u32 = 2_000;

/// The cycle loop of one service.
pub struct Cycle {
    service: ServiceId,
    timing: CycleTiming,
    last: Option<u64>,
    heartbeat: Output<Heartbeat>,
    state: ServiceState,
    stop: StopFlag,
    telemetry: Telemetry,
    pid: u32,
    cycles: u64,
    misses: u64,
    stalls: u64,
    input_faults: u64,
    stopped: bool,
    /// Real time: consecutive timed-out waits of `next` / `await_inputs`; from
    /// [`DEGRADE_AFTER`] on the wait budget is only [`DEGRADED_SPIN_NS`] (a dead peer must not
    /// delay our outputs every period).
    next_timeouts: u32,
    mid_timeouts: u32,
    /// Samples of the awaited inputs received when the last wait of `next` / `await_inputs`
    /// timed out: more by the next wait means the producer is alive (late), not gone.
    next_seen: u64,
    mid_seen: u64,
    /// Lockstep: poll with back-off (default) or block on events (`HENRE_LOCKSTEP_EVENTS=1`; same
    /// samples either way, measured 2.3× slower, see the module docs).
    lockstep_events: bool,
}

/// Real-time wait budget once the waits keep timing out (ns).
pub const DEGRADED_SPIN_NS: u64 = 20_000;
/// Consecutive timed-out real-time waits after which the budget is [`DEGRADED_SPIN_NS`].
pub const DEGRADE_AFTER: u32 = 5;

/// Lockstep: longest single block on a listener, so the stop flag and connections are
/// looked at regularly.
const LOCKSTEP_BLOCK_NS: u64 = 10_000_000;

impl Cycle {
    pub fn new(
        ipc: &Ipc,
        service: ServiceId,
        timing: CycleTiming,
        stop: StopFlag,
        telemetry: Telemetry,
    ) -> Result<Self, IpcError> {
        let heartbeat = ipc.output_without_events::<Heartbeat>(topic::HEARTBEAT, service)?;
        Ok(Self {
            service,
            timing,
            last: None,
            heartbeat,
            state: ServiceState::Starting,
            stop,
            telemetry,
            pid: std::process::id(),
            cycles: 0,
            misses: 0,
            stalls: 0,
            input_faults: 0,
            stopped: false,
            next_timeouts: 0,
            mid_timeouts: 0,
            next_seen: 0,
            mid_seen: 0,
            lockstep_events: std::env::var_os("HENRE_LOCKSTEP_EVENTS").is_some_and(|v| v == "1"),
        })
    }

    /// The state reported in the next heartbeat.
    #[inline]
    pub fn set_state(&mut self, state: ServiceState) {
        self.state = state;
    }

    pub fn state(&self) -> ServiceState {
        self.state
    }

    /// Count rejected input samples (reported in heartbeats).
    #[inline]
    pub fn add_input_faults(&mut self, n: u64) {
        self.input_faults += n;
        self.telemetry.input_faults.store(self.input_faults, Ordering::Relaxed);
    }

    /// Input faults reported so far.
    pub fn input_faults(&self) -> u64 {
        self.input_faults
    }

    /// Set the total of rejected input samples (reported in heartbeats).
    #[inline]
    pub fn set_input_faults(&mut self, total: u64) {
        self.input_faults = total;
        self.telemetry.input_faults.store(total, Ordering::Relaxed);
    }

    pub fn timing(&self) -> &CycleTiming {
        &self.timing
    }

    pub fn is_lockstep(&self) -> bool {
        self.timing.mode == ClockMode::Lockstep
    }

    pub fn stop_flag(&self) -> &StopFlag {
        &self.stop
    }

    pub fn cycles(&self) -> u64 {
        self.cycles
    }

    pub fn deadline_misses(&self) -> u64 {
        self.misses
    }

    pub fn stalls(&self) -> u64 {
        self.stalls
    }

    pub fn last_tick(&self) -> Option<u64> {
        self.last
    }

    fn beat(&mut self, k: u64) -> Result<(), IpcError> {
        let mut hb = Heartbeat {
            state: self.state as u32,
            pid: self.pid,
            cycles: self.cycles,
            deadline_misses: self.misses + self.stalls,
            input_faults: self.input_faults,
            ..Heartbeat::default()
        };
        let tick = match self.timing.mode {
            ClockMode::Lockstep => Tick::lockstep(k, self.timing.period_ns),
            ClockMode::Realtime => Tick::realtime(k, self.timing.period_ns, 0),
        };
        self.heartbeat.publish(&mut hb, &tick, 0)
    }

    fn starting_tick(&self) -> u64 {
        match self.timing.mode {
            ClockMode::Lockstep => 0,
            ClockMode::Realtime => monotonic_ns() / self.timing.period_ns,
        }
    }

    /// Publish the heartbeat of the previous tick, wait for the next tick and the awaited
    /// `inputs` (see the module docs). `None` once a stop was requested (a `Stopping` heartbeat
    /// has then been sent).
    pub fn next(&mut self, inputs: &mut [&mut dyn Awaitable]) -> Result<Option<Tick>, IpcError> {
        match self.last {
            Some(k) => self.beat(k)?,
            None => self.beat(self.starting_tick())?,
        }
        if self.stop.is_set() {
            self.finish()?;
            return Ok(None);
        }
        let tick = match self.timing.mode {
            ClockMode::Realtime => self.next_realtime(inputs)?,
            ClockMode::Lockstep => self.next_lockstep(inputs)?,
        };
        let Some(tick) = tick else {
            self.finish()?;
            return Ok(None);
        };
        self.last = Some(tick.k);
        self.cycles += 1;
        let t = &self.telemetry;
        t.cycles.store(self.cycles, Ordering::Relaxed);
        t.deadline_misses.store(self.misses, Ordering::Relaxed);
        t.stalls.store(self.stalls, Ordering::Relaxed);
        t.last_tick.store(tick.k, Ordering::Relaxed);
        Ok(Some(tick))
    }

    fn next_realtime(&mut self, inputs: &mut [&mut dyn Awaitable]) -> Result<Option<Tick>, IpcError> {
        let CycleTiming { period_ns: p, phase_ns, spin_ns, .. } = self.timing;
        let now = monotonic_ns();
        let next = match self.last {
            Some(l) => l + 1,
            None => (now.saturating_sub(phase_ns)) / p + 1,
        };
        // the tick whose period (from its wake-up time on) we are in
        let current = if now >= phase_ns { (now - phase_ns) / p } else { 0 };
        let k = if self.last.is_some() && current > next {
            // the previous step ended after the period of tick `next` was over: those ticks are
            // skipped, a miss each. (A step that starts late *inside* its own period is not
            // skipped: its inputs are there or about to be, and its output still counts.)
            self.misses += current - next;
            current
        } else {
            next
        };
        let wake = k * p + phase_ns;
        let budget = if self.next_timeouts >= DEGRADE_AFTER { spin_ns.min(DEGRADED_SPIN_NS) } else { spin_ns };
        let follower = inputs.iter().any(|i| i.has_events());
        if !follower {
            sleep_until_ns(wake);
        }
        if self.stop.is_set() {
            return Ok(None);
        }
        let ok = self.wait_inputs(inputs, k, wake + budget, false)?;
        if self.stop.is_set() {
            return Ok(None);
        }
        (self.next_timeouts, self.next_seen) = after_wait(ok, self.next_timeouts, self.next_seen, inputs);
        if follower && monotonic_ns() < wake {
            // never step tick k before its wake-up time
            sleep_until_ns(wake);
        }
        Ok(Some(Tick::realtime(k, p, monotonic_ns())))
    }

    fn next_lockstep(&mut self, inputs: &mut [&mut dyn Awaitable]) -> Result<Option<Tick>, IpcError> {
        let p = self.timing.period_ns;
        let after = self.last.unwrap_or(0);
        let has_trigger = inputs.iter().any(|i| i.is_trigger());
        let mut trigger_stalled = false;
        let k = if !has_trigger {
            after + 1
        } else {
            match self.wait_trigger(inputs, after)? {
                Some(k) => k,
                None if self.stop.is_set() => return Ok(None),
                None => {
                    self.stalls += 1;
                    trigger_stalled = true;
                    after + 1
                }
            }
        };
        let deadline = monotonic_ns() + self.timing.stall_ns;
        if !self.wait_inputs(inputs, k, deadline, trigger_stalled)? {
            if self.stop.is_set() {
                return Ok(None);
            }
            self.stalls += 1;
        }
        Ok(Some(Tick::lockstep(k, p)))
    }

    /// Lockstep: wait until a trigger input announces a tick after `after`.
    fn wait_trigger(&mut self, inputs: &mut [&mut dyn Awaitable], after: u64) -> Result<Option<u64>, IpcError> {
        let start = monotonic_ns();
        let deadline = start + self.timing.stall_ns;
        let mut iter = 0u32;
        let mut last_refresh = start;
        loop {
            for i in inputs.iter_mut() {
                if i.is_trigger() {
                    i.poll()?;
                }
            }
            let next = inputs.iter().filter(|i| i.is_trigger()).filter_map(|i| i.trigger_after(after)).min();
            if next.is_some() {
                return Ok(next);
            }
            if self.stop.is_set() {
                return Ok(None);
            }
            let now = monotonic_ns();
            let block_ns = if self.last.is_none() {
                // Not started yet: the clock source may not exist yet. Keep the connections fresh
                // so late subscribers get our Starting heartbeat, and wait without a deadline.
                if now - last_refresh > 10_000_000 {
                    self.heartbeat.update_connections();
                    last_refresh = now;
                }
                LOCKSTEP_BLOCK_NS
            } else if now >= deadline {
                return Ok(None);
            } else {
                (deadline - now).min(LOCKSTEP_BLOCK_NS)
            };
            let blocked = match inputs.iter_mut().find(|i| i.is_trigger() && i.has_events()) {
                Some(i) if self.lockstep_events => i.wait_event(block_ns)?,
                _ => false,
            };
            if !blocked {
                backoff(&mut iter, now - start);
            }
        }
    }

    /// Wait until every input is satisfied for tick `k` or `deadline_ns` passes.
    /// With `skip_triggers`, trigger inputs are not required (their stall was counted already).
    fn wait_inputs(
        &mut self,
        inputs: &mut [&mut dyn Awaitable],
        k: u64,
        deadline_ns: u64,
        skip_triggers: bool,
    ) -> Result<bool, IpcError> {
        let start = monotonic_ns();
        let mut iter = 0u32;
        loop {
            for i in inputs.iter_mut() {
                i.poll()?;
            }
            if inputs.iter().all(|i| (skip_triggers && i.is_trigger()) || i.satisfied(k)) {
                return Ok(true);
            }
            let now = monotonic_ns();
            if now >= deadline_ns || self.stop.is_set() {
                return Ok(false);
            }
            // block on the last unsatisfied input that has events (inputs are listed upstream
            // first, e.g. the supervisor's [sensor frame, cylinder command]: the last is the one
            // that comes latest, so one wake-up usually finds everything); the others are polled
            // again when it returns (their notifications stay pending meanwhile). Only inputs
            // without events left: poll with back-off.
            let realtime = self.timing.mode == ClockMode::Realtime;
            let block_ns = if realtime { deadline_ns - now } else { (deadline_ns - now).min(LOCKSTEP_BLOCK_NS) };
            let first = inputs
                .iter_mut()
                .rev()
                .find(|i| i.has_events() && !((skip_triggers && i.is_trigger()) || i.satisfied(k)));
            let blocked = match first {
                Some(i) if realtime || self.lockstep_events => i.wait_event(block_ns)?,
                _ => false,
            };
            if !blocked {
                if realtime {
                    std::thread::yield_now();
                } else {
                    backoff(&mut iter, now - start);
                }
            }
        }
    }

    /// Mid-cycle wait for more inputs of `tick` (e.g. valve-io waiting for the valve command
    /// after publishing the sensor frame). Real time: until `offset_ns` after the tick's boundary;
    /// lockstep: until satisfied or the stall timeout (counted). Returns whether all arrived.
    pub fn await_inputs(
        &mut self,
        tick: &Tick,
        inputs: &mut [&mut dyn Awaitable],
        offset_ns: u64,
    ) -> Result<bool, IpcError> {
        let deadline = if tick.lockstep {
            monotonic_ns() + self.timing.stall_ns
        } else if self.mid_timeouts >= DEGRADE_AFTER {
            (tick.boundary_ns() + offset_ns).min(monotonic_ns() + DEGRADED_SPIN_NS)
        } else {
            tick.boundary_ns() + offset_ns
        };
        let ok = self.wait_inputs(inputs, tick.k, deadline, false)?;
        if tick.lockstep {
            if !ok && !self.stop.is_set() {
                self.stalls += 1;
            }
        } else {
            (self.mid_timeouts, self.mid_seen) = after_wait(ok, self.mid_timeouts, self.mid_seen, inputs);
        }
        Ok(ok)
    }

    /// Lockstep start barrier (the clock source calls it before tick 1): wait until every service
    /// in `required` ([`ServiceId::bit`] mask) has sent a heartbeat, up to `timeout_ns`. Returns
    /// the mask of services still missing (0 = all present).
    pub fn barrier(
        &mut self,
        heartbeats: &mut MultiInput<Heartbeat>,
        required: u32,
        timeout_ns: u64,
    ) -> Result<u32, IpcError> {
        self.beat(self.starting_tick())?;
        let start = monotonic_ns();
        let mut iter = 0u32;
        loop {
            heartbeats.poll()?;
            let missing = required & !heartbeats.seen_mask();
            if missing == 0 || self.stop.is_set() {
                return Ok(missing);
            }
            let now = monotonic_ns();
            if now - start >= timeout_ns {
                return Ok(missing);
            }
            backoff(&mut iter, now - start);
        }
    }

    /// Publish the `Stopping` heartbeat (idempotent; also done by `next` on stop and on drop).
    pub fn finish(&mut self) -> Result<(), IpcError> {
        if self.stopped {
            return Ok(());
        }
        self.stopped = true;
        self.state = ServiceState::Stopping;
        let k = self.last.unwrap_or_else(|| self.starting_tick());
        self.beat(k)
    }

    /// Which service this cycle belongs to.
    pub fn service(&self) -> ServiceId {
        self.service
    }
}

impl Drop for Cycle {
    fn drop(&mut self) {
        let _ = self.finish();
    }
}

/// Samples the awaited `inputs` received so far.
fn received(inputs: &[&mut dyn Awaitable]) -> u64 {
    inputs.iter().map(|i| i.received_count()).sum()
}

/// Consecutive timed-out waits and the sample count after a real-time wait: a satisfied wait
/// resets them; a timed-out one counts only if no awaited sample arrived since the previous
/// timed-out wait (a producer that is alive but late must keep the full budget, or it would
/// never be caught again).
fn after_wait(ok: bool, timeouts: u32, seen: u64, inputs: &[&mut dyn Awaitable]) -> (u32, u64) {
    let now_seen = received(inputs);
    if ok {
        (0, now_seen)
    } else if timeouts > 0 && now_seen > seen {
        (1, now_seen)
    } else {
        (timeouts.saturating_add(1), now_seen)
    }
}

/// Spin with `sched_yield` first, then back off to sleeps so a long wait does not burn a core.
#[inline]
fn backoff(iter: &mut u32, waited_ns: u64) {
    *iter = iter.saturating_add(1);
    if *iter < SPIN_ITERATIONS {
        std::thread::yield_now();
    } else if waited_ns < 50_000_000 {
        sleep_ns(20_000);
    } else {
        sleep_ns(1_000_000);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use henre_shared_types::SensorFrame;

    fn timing(mode: ClockMode) -> CycleTiming {
        CycleTiming { mode, period_ns: 1_000_000, phase_ns: 0, spin_ns: 200_000, stall_ns: 50_000_000 }
    }

    /// The prefix guard comes first so it is dropped after the node.
    fn ipc(tag: &str) -> (crate::ipc::ScopedPrefix, Ipc) {
        let p = crate::ipc::ScopedPrefix::new(tag);
        let ipc = Ipc::new(p.as_str(), "test", None).expect("node");
        (p, ipc)
    }

    #[test]
    fn realtime_cycles_are_consecutive_and_on_the_boundary() {
        let (_prefix, ipc) = ipc("rt");
        let mut c =
            Cycle::new(&ipc, ServiceId::Watchdog, timing(ClockMode::Realtime), StopFlag::new(), Telemetry::default())
                .expect("cycle");
        let mut hb = ipc.multi_input::<Heartbeat>(topic::HEARTBEAT, 0, 64).expect("sub");
        let first = c.next(&mut []).expect("next").expect("tick");
        let mut prev = first.k;
        let mut before = first.k;
        for _ in 0..20 {
            let t = c.next(&mut []).expect("next").expect("tick");
            assert!(t.k > prev);
            assert!(t.wake_ns >= t.boundary_ns(), "woke before the boundary");
            before = prev;
            prev = t.k;
        }
        // 20 cycles ≈ 20 ms: almost always consecutive even on a loaded machine
        assert!(prev - first.k >= 20 && prev - first.k < 200);
        hb.poll().expect("poll");
        let last = hb.newest(ServiceId::Watchdog).expect("heartbeats published");
        assert_eq!(last.state, ServiceState::Starting as u32);
        // the heartbeat sent by the last `next` is the one of the tick before (a miss skips ticks)
        assert_eq!(last.header.tick, before);
    }

    #[test]
    fn lockstep_follower_takes_the_trigger_tick_and_stalls_without_it() {
        let (_prefix, ipc) = ipc("ls");
        let stop = StopFlag::new();
        let mut c =
            Cycle::new(&ipc, ServiceId::ValveIo, timing(ClockMode::Lockstep), stop.clone(), Telemetry::default())
                .expect("cycle");
        let mut plant = ipc.output::<SensorFrame>(topic::PLANT_SENSORS, ServiceId::SimPlant).expect("pub");
        let mut trig = ipc.input::<SensorFrame>(topic::PLANT_SENSORS, 0).expect("sub").trigger();
        for k in 1..=2 {
            plant.publish(&mut SensorFrame::default(), &Tick::lockstep(k, 1_000_000), 0).expect("send");
        }
        let t = c.next(&mut [&mut trig]).expect("next").expect("tick");
        assert_eq!((t.k, t.lockstep, t.now_ns()), (1, true, 1_000_000));
        let t = c.next(&mut [&mut trig]).expect("next").expect("tick");
        assert_eq!(t.k, 2);
        // no tick 3: after the stall timeout the service proceeds and counts a stall
        let t0 = monotonic_ns();
        let t = c.next(&mut [&mut trig]).expect("next").expect("tick");
        assert_eq!(t.k, 3);
        assert_eq!(c.stalls(), 1);
        assert!(monotonic_ns() - t0 >= 50_000_000);
        stop.set();
        assert!(c.next(&mut [&mut trig]).expect("next").is_none());
    }

    #[test]
    fn lockstep_clock_source_waits_for_lagged_inputs() {
        let (_prefix, ipc) = ipc("src");
        let mut c =
            Cycle::new(&ipc, ServiceId::SimPlant, timing(ClockMode::Lockstep), StopFlag::new(), Telemetry::default())
                .expect("cycle");
        let mut vio = ipc.output::<SensorFrame>(topic::SENSOR_FRAME, ServiceId::ValveIo).expect("pub");
        let mut inp = ipc.input::<SensorFrame>(topic::SENSOR_FRAME, 1).expect("sub").awaited();
        // tick 1 needs nothing (tick 0 does not exist)
        assert_eq!(c.next(&mut [&mut inp]).expect("next").map(|t| t.k), Some(1));
        vio.publish(&mut SensorFrame::default(), &Tick::lockstep(1, 1_000_000), 0).expect("send");
        assert_eq!(c.next(&mut [&mut inp]).expect("next").map(|t| t.k), Some(2));
        assert_eq!(c.stalls(), 0);
        // tick 3 needs tick 2, which never comes → stall
        assert_eq!(c.next(&mut [&mut inp]).expect("next").map(|t| t.k), Some(3));
        assert_eq!(c.stalls(), 1);
    }

    #[test]
    fn realtime_overrun_counts_misses() {
        let (_prefix, ipc) = ipc("miss");
        let mut c =
            Cycle::new(&ipc, ServiceId::Planner, timing(ClockMode::Realtime), StopFlag::new(), Telemetry::default())
                .expect("cycle");
        let a = c.next(&mut []).expect("next").expect("tick");
        std::thread::sleep(std::time::Duration::from_millis(5));
        let b = c.next(&mut []).expect("next").expect("tick");
        assert!(c.deadline_misses() >= 4, "misses {}", c.deadline_misses());
        assert!(b.k >= a.k + 5);
    }

    /// CPU time of the calling thread (ns).
    fn thread_cpu_ns() -> u64 {
        let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
        // SAFETY: a valid timespec pointer for the calling thread's CPU clock.
        unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
        ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
    }

    /// A real-time follower blocks on its producer's notifications instead of spinning: it steps
    /// tick k only after the producer published tick k (and never before k's boundary), and
    /// burns almost no CPU while the producer is 300 µs late every period. (With the former
    /// spin-wait the follower used ≈ the whole 300 µs of every period.)
    #[test]
    fn realtime_follower_blocks_on_events_instead_of_spinning() {
        let (prefix, ipc) = ipc("ev");
        let stop = StopFlag::new();
        let p = prefix.as_str().to_string();
        let stop2 = stop.clone();
        let producer = std::thread::spawn(move || {
            let ipc = Ipc::new(&p, "producer", None).expect("node");
            let mut out = ipc.output::<SensorFrame>(topic::SENSOR_FRAME, ServiceId::ValveIo).expect("pub");
            let mut k = monotonic_ns() / 1_000_000 + 1;
            while !stop2.is_set() {
                sleep_until_ns(k * 1_000_000 + 300_000);
                out.publish(&mut SensorFrame::default(), &Tick::realtime(k, 1_000_000, monotonic_ns()), 0)
                    .expect("send");
                k = (monotonic_ns() / 1_000_000).max(k) + 1;
            }
        });
        let mut t = timing(ClockMode::Realtime);
        t.spin_ns = 900_000;
        let mut c = Cycle::new(&ipc, ServiceId::Planner, t, stop.clone(), Telemetry::default()).expect("cycle");
        let mut input = ipc.input::<SensorFrame>(topic::SENSOR_FRAME, 0).expect("sub").awaited();
        assert!(input.has_listener());
        // settle: the producer's notifier connects to our listener at its next publish
        for _ in 0..20 {
            c.next(&mut [&mut input]).expect("next");
        }
        let (cpu0, wall0) = (thread_cpu_ns(), monotonic_ns());
        let n = 100;
        let mut fresh = 0;
        let mut last = Vec::new();
        for _ in 0..n {
            let tick = c.next(&mut [&mut input]).expect("next").expect("tick");
            last.push((tick.k, input.newest().map(|s| s.header.tick), (tick.wake_ns - tick.boundary_ns()) / 1000));
            if last.len() > 5 {
                last.remove(0);
            }
            assert!(tick.wake_ns >= tick.boundary_ns(), "stepped tick {} before its boundary", tick.k);
            if input.get(&tick).is_some_and(|s| s.header.tick == tick.k) {
                fresh += 1;
                let stamp = input.get(&tick).expect("sample").header.stamp_ns;
                assert!(tick.wake_ns >= stamp, "stepped before the sample of its tick was published");
            }
        }
        let (cpu, wall) = (thread_cpu_ns() - cpu0, monotonic_ns() - wall0);
        stop.set();
        producer.join().expect("producer");
        // on a loaded machine a few periods may be late; most must see their tick's sample
        assert!(
            fresh >= n * 8 / 10,
            "{fresh} of {n} cycles saw the sample of their tick; last (k, sample tick, µs after the boundary): {last:?}"
        );
        // waiting ≈ 30 % of the wall time: spinning would burn it, blocking costs a few µs a cycle
        assert!(cpu < wall / 10, "follower used {cpu} ns CPU in {wall} ns");
    }

    /// A notification that arrives while nobody waits is not lost: the next wait returns at once.
    #[test]
    fn pending_notification_ends_the_next_wait_at_once() {
        let (_prefix, ipc) = ipc("pend");
        let mut out = ipc.output::<SensorFrame>(topic::SENSOR_FRAME, ServiceId::ValveIo).expect("pub");
        let mut input = ipc.input::<SensorFrame>(topic::SENSOR_FRAME, 0).expect("sub").awaited();
        out.publish(&mut SensorFrame::default(), &Tick::lockstep(1, 1_000_000), 0).expect("send");
        let t0 = monotonic_ns();
        assert!(input.wait_event(500_000_000).expect("wait"));
        assert!(monotonic_ns() - t0 < 100_000_000, "a pending notification must end the wait at once");
        // consumed: the next wait times out
        let t0 = monotonic_ns();
        assert!(input.wait_event(20_000_000).expect("wait"));
        assert!(monotonic_ns() - t0 >= 15_000_000, "no notification pending: the wait blocks");
        // an input without events does not block
        let mut plain = ipc.input::<SensorFrame>(topic::SENSOR_FRAME, 0).expect("sub");
        assert!(!plain.has_events());
        assert!(!plain.wait_event(20_000_000).expect("wait"));
    }
}
