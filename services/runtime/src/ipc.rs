//! iceoryx2 for the HEnRE samples: one node per process under the deployment's prefix, typed
//! inputs and outputs on the `topic::*` names.
//!
//! - Every publish-subscribe service is opened with the same settings ([`PortLimits`]): more
//!   publishers/subscribers/nodes than the iceoryx2 defaults (2/8/20) so that a restarted process
//!   reconnects while the ports of its dead predecessor still exist (the watchdog and the
//!   launcher run dead-node cleanup), safe overflow (a slow reader never blocks a writer), and a
//!   history of one sample so a late subscriber (e.g. a restarted service) gets the latest state.
//! - [`Input`] keeps the last few samples in a ring. [`Input::get`] returns the newest one whose
//!   tick is at most the cycle's tick minus the input's *lag* in lockstep (so that what a service
//!   reads does not depend on how fast a peer is), and simply the newest one in real time.
//! - [`MultiInput`] does the same per publishing service (heartbeats).
//! - [`Tap`] hands every received sample to a callback (the recorder).
//! - [`Output`] stamps each sample's header with a [`Stamper`] and sends a copy, then notifies
//!   the topic's iceoryx2 *event* service (`<topic>/ev`): every awaited [`Input`] owns a
//!   listener on it, so a waiting cycle blocks in the kernel until its producer has published
//!   instead of spinning ([`Awaitable::wait_event`], used by [`crate::cycle::Cycle`]). The event
//!   protocol of iceoryx2 cannot lose a wake-up: a notification that arrives while nobody waits
//!   stays pending (the next wait returns at once — at worst one extra poll), and while one is
//!   pending further notifies cost the producer no system call. Heartbeats and taps have no
//!   events (nothing blocks on them).
//!
//! Nothing here allocates after construction; hot-path errors carry only `&'static str`.

use core::fmt::Debug;

use henre_shared_types as st;
use iceoryx2::config::Config;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use st::{SampleError, SampleHeader, ServiceId, Stamper};

use crate::cycle::Tick;

/// An IPC sample of `henre-shared-types`.
pub trait Sample: Copy + Debug + Default + ZeroCopySend + 'static {
    /// Type name used in logs and recordings.
    const TYPE: &'static str;
    fn header(&self) -> &SampleHeader;
    fn header_mut(&mut self) -> &mut SampleHeader;
    /// The sample's own validation (schema, finite, ranges).
    fn check(&self) -> Result<(), SampleError>;
}

macro_rules! impl_sample {
    ($($t:ident => $check:expr),* $(,)?) => {$(
        impl Sample for st::$t {
            const TYPE: &'static str = stringify!($t);
            #[inline]
            fn header(&self) -> &SampleHeader { &self.header }
            #[inline]
            fn header_mut(&mut self) -> &mut SampleHeader { &mut self.header }
            #[inline]
            fn check(&self) -> Result<(), SampleError> { ($check)(self) }
        }
    )*};
}

impl_sample! {
    HapticCommand => st::HapticCommand::validate,
    HapticFeedback => st::HapticFeedback::validate,
    CylinderCommand => st::CylinderCommand::validate,
    ValveCommand => st::ValveCommand::validate,
    SensorFrame => st::SensorFrame::validate,
    Heartbeat => st::Heartbeat::validate,
    SafetyState => st::SafetyState::validate,
    PlantInputs => st::PlantInputs::validate,
    PlantTruth => |_: &st::PlantTruth| Ok(()),
}

/// An error of the IPC layer. Setup errors carry text; hot-path errors only static names.
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    #[error("iceoryx2: {what} `{name}` failed: {message}")]
    Setup { what: &'static str, name: String, message: String },
    #[error("iceoryx2: receive on `{topic}` failed")]
    Receive { topic: &'static str },
    #[error("iceoryx2: send on `{topic}` failed")]
    Send { topic: &'static str },
}

type EventFactory = iceoryx2::service::port_factory::event::PortFactory<ipc::Service>;

/// Open (or create) an iceoryx2 service: one being created by a peer at the same moment can
/// report "in flux", so retry for up to 0.5 s.
fn open_retrying<S, E: Debug>(
    what: &'static str,
    name: &str,
    mut open: impl FnMut() -> Result<S, E>,
) -> Result<S, IpcError> {
    let mut last = None;
    for _ in 0..50 {
        match open() {
            Ok(s) => return Ok(s),
            Err(e) => {
                last = Some(e);
                std::thread::sleep(std::time::Duration::from_millis(10));
            }
        }
    }
    Err(setup_err(what, name, last))
}

fn setup_err(what: &'static str, name: &str, e: impl Debug) -> IpcError {
    IpcError::Setup { what, name: name.to_string(), message: format!("{e:?}") }
}

/// Port limits applied to every service (above the iceoryx2 defaults 2/8/20), publish-subscribe
/// and event alike.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PortLimits {
    pub max_publishers: usize,
    pub max_subscribers: usize,
    /// Nodes per service (publish-subscribe and event).
    pub max_nodes: usize,
    /// Largest subscriber buffer any subscriber may ask for (the recorder's).
    pub max_buffer: usize,
    pub history: usize,
    /// Notifiers per event service (one per [`Output`] of the topic, plus restarted processes
    /// whose dead predecessors are not cleaned up yet).
    pub max_notifiers: usize,
    /// Listeners per event service (one per awaited [`Input`] of the topic, plus restarts).
    pub max_listeners: usize,
}

impl Default for PortLimits {
    fn default() -> Self {
        Self {
            max_publishers: 16,
            max_subscribers: 16,
            max_nodes: 40,
            max_buffer: 512,
            history: 1,
            max_notifiers: 16,
            max_listeners: 16,
        }
    }
}

/// Name of the event service of `topic`.
pub fn event_service_name(topic: &str) -> String {
    format!("{topic}/ev")
}

/// Subscriber buffer of a control input (newest few samples).
pub const INPUT_BUFFER: usize = 16;
/// Samples an [`Input`] remembers.
pub const RING: usize = 16;

/// The iceoryx2 node of a process and the config (prefix, limits) it was created with.
pub struct Ipc {
    node: Node<ipc::Service>,
    config: Config,
    limits: PortLimits,
}

impl Ipc {
    /// A node named `node_name` under `prefix`, optionally starting from an iceoryx2 config file.
    pub fn new(prefix: &str, node_name: &str, config_file: Option<&std::path::Path>) -> Result<Self, IpcError> {
        let mut config = match config_file {
            Some(p) => {
                let fp = FilePath::new(p.as_os_str().as_encoded_bytes())
                    .map_err(|e| setup_err("config path", &p.display().to_string(), e))?;
                Config::from_file(&fp).map_err(|e| setup_err("load config", &p.display().to_string(), e))?
            }
            None => Config::default(),
        };
        let limits = PortLimits::default();
        config.global.prefix = FileName::new(prefix.as_bytes()).map_err(|e| setup_err("prefix", prefix, e))?;
        let ps = &mut config.defaults.publish_subscribe;
        ps.max_publishers = ps.max_publishers.max(limits.max_publishers);
        ps.max_subscribers = ps.max_subscribers.max(limits.max_subscribers);
        ps.max_nodes = ps.max_nodes.max(limits.max_nodes);
        ps.subscriber_max_buffer_size = ps.subscriber_max_buffer_size.max(limits.max_buffer);
        ps.publisher_history_size = ps.publisher_history_size.max(limits.history);
        let ev = &mut config.defaults.event;
        ev.max_nodes = ev.max_nodes.max(limits.max_nodes);
        ev.max_notifiers = ev.max_notifiers.max(limits.max_notifiers);
        ev.max_listeners = ev.max_listeners.max(limits.max_listeners);
        let name = NodeName::new(node_name).map_err(|e| setup_err("node name", node_name, e))?;
        let node = NodeBuilder::new()
            .name(&name)
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| setup_err("create node", node_name, e))?;
        Ok(Self { node, config, limits })
    }

    /// The iceoryx2 config in use.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// The node.
    pub fn node(&self) -> &Node<ipc::Service> {
        &self.node
    }

    fn service<T: Sample>(
        &self,
        topic: &str,
    ) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>, IpcError> {
        let name = ServiceName::new(topic).map_err(|e| setup_err("service name", topic, e))?;
        let l = self.limits;
        open_retrying("open service", topic, || {
            self.node
                .service_builder(&name)
                .publish_subscribe::<T>()
                .max_publishers(l.max_publishers)
                .max_subscribers(l.max_subscribers)
                .max_nodes(l.max_nodes)
                .subscriber_max_buffer_size(l.max_buffer)
                .history_size(l.history)
                .enable_safe_overflow(true)
                .open_or_create()
        })
    }

    /// The event service of `topic` (see the module docs), with the [`PortLimits`].
    fn event_service(&self, topic: &str) -> Result<EventFactory, IpcError> {
        let ev_name = event_service_name(topic);
        let name = ServiceName::new(&ev_name).map_err(|e| setup_err("service name", &ev_name, e))?;
        let l = self.limits;
        open_retrying("open event service", &ev_name, || {
            self.node
                .service_builder(&name)
                .event()
                .max_notifiers(l.max_notifiers)
                .max_listeners(l.max_listeners)
                .max_nodes(l.max_nodes)
                .open_or_create()
        })
    }

    /// A control input on `topic` with the given lockstep lag (see [`Input`]).
    pub fn input<T: Sample>(&self, topic: &'static str, lag: u64) -> Result<Input<T>, IpcError> {
        let sub = self.subscriber::<T>(topic, INPUT_BUFFER)?;
        let events = self.event_service(topic)?;
        Ok(Input {
            topic,
            sub,
            ring: Ring::new(),
            lag,
            trigger: false,
            awaited: false,
            received: 0,
            next_new: 0,
            events: Some(events),
            listener: None,
        })
    }

    /// A per-source input for a topic with many publishers (heartbeats).
    pub fn multi_input<T: Sample>(
        &self,
        topic: &'static str,
        lag: u64,
        buffer: usize,
    ) -> Result<MultiInput<T>, IpcError> {
        let sub = self.subscriber::<T>(topic, buffer.clamp(INPUT_BUFFER, self.limits.max_buffer))?;
        Ok(MultiInput { topic, sub, rings: [Ring::new(); 8], lag, awaited_mask: 0, received: 0 })
    }

    /// A tap that sees every sample on `topic` (buffer up to [`PortLimits::max_buffer`]).
    pub fn tap<T: Sample>(&self, topic: &'static str, buffer: usize) -> Result<Tap<T>, IpcError> {
        let sub = self.subscriber::<T>(topic, buffer.clamp(1, self.limits.max_buffer))?;
        Ok(Tap { topic, sub })
    }

    fn subscriber<T: Sample>(
        &self,
        topic: &'static str,
        buffer: usize,
    ) -> Result<Subscriber<ipc::Service, T, ()>, IpcError> {
        let svc = self.service::<T>(topic)?;
        svc.subscriber_builder()
            .buffer_size(buffer)
            .history_request(self.limits.history.min(buffer))
            .create()
            .map_err(|e| setup_err("create subscriber", topic, e))
    }

    /// An output on `topic` published as `source`; every send notifies the topic's event service.
    pub fn output<T: Sample>(&self, topic: &'static str, source: ServiceId) -> Result<Output<T>, IpcError> {
        let mut out = self.output_without_events::<T>(topic, source)?;
        let ev = self.event_service(topic)?;
        out.notifier = Some(ev.notifier_builder().create().map_err(|e| setup_err("create notifier", topic, e))?);
        out._events = Some(ev);
        Ok(out)
    }

    /// An output that sends samples without notifying anybody (heartbeats: nothing blocks on
    /// them, and one notifier per service on one topic would only cost ports).
    pub fn output_without_events<T: Sample>(
        &self,
        topic: &'static str,
        source: ServiceId,
    ) -> Result<Output<T>, IpcError> {
        let svc = self.service::<T>(topic)?;
        let publisher = svc.publisher_builder().create().map_err(|e| setup_err("create publisher", topic, e))?;
        Ok(Output { topic, publisher, stamper: Stamper::new(source), notifier: None, _events: None })
    }

    /// Remove the resources of dead nodes of this prefix (not for the 1 kHz path: file I/O).
    /// Returns (cleaned, failed).
    pub fn cleanup_dead_nodes(&self) -> (u64, u64) {
        let s = self.node.try_cleanup_dead_nodes();
        (s.cleanups, s.failed_cleanups)
    }
}

/// A unique iceoryx2 prefix for one test or one run, cleaned up when dropped: dead nodes of the
/// prefix are removed and then its persistent global management segment (a 16-byte file per
/// prefix that iceoryx2 otherwise leaves behind). Drop it only after every process that used
/// the prefix has exited.
pub struct ScopedPrefix {
    prefix: String,
}

impl ScopedPrefix {
    /// `henre_<tag>_<pid>_<n>_`.
    pub fn new(tag: &str) -> Self {
        static N: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
        let n = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        Self { prefix: format!("henre_{tag}_{}_{n}_", std::process::id()) }
    }

    pub fn as_str(&self) -> &str {
        &self.prefix
    }
}

impl Drop for ScopedPrefix {
    fn drop(&mut self) {
        if let Ok(ipc) = Ipc::new(&self.prefix, "cleanup", None) {
            ipc.cleanup_dead_nodes();
            let config = ipc.config().clone();
            drop(ipc);
            // SAFETY: the owner of the prefix guarantees that no process uses it any more.
            let _ = unsafe { iceoryx2::testing::remove_global_mgmt_segment::<ipc::Service>(&config) };
        }
    }
}

/// A fixed ring of the newest samples of one publisher (newest at `head`).
#[derive(Clone, Copy)]
pub struct Ring<T: Copy + Default> {
    items: [T; RING],
    len: usize,
    head: usize,
    /// Samples pushed since start (the push index of the newest is `pushes − 1`).
    pushes: u64,
}

impl<T: Sample> Ring<T> {
    fn new() -> Self {
        Self { items: [T::default(); RING], len: 0, head: 0, pushes: 0 }
    }

    #[inline]
    fn push(&mut self, v: T) {
        self.head = (self.head + 1) % RING;
        self.items[self.head] = v;
        self.len = (self.len + 1).min(RING);
        self.pushes += 1;
    }

    /// Visit, oldest first, the remembered samples with push index ≥ `from` and tick ≤ `cap`;
    /// returns the push index to continue from (the first sample not visited because of `cap`,
    /// or the next push).
    #[inline]
    fn visit_from(&self, from: u64, cap: u64, mut f: impl FnMut(&T)) -> u64 {
        let oldest = self.pushes - self.len as u64;
        let mut idx = from.max(oldest);
        while idx < self.pushes {
            let back = (self.pushes - 1 - idx) as usize;
            let item = &self.items[(self.head + RING - back) % RING];
            if item.header().tick > cap {
                return idx;
            }
            f(item);
            idx += 1;
        }
        idx
    }

    /// Newest sample with `tick <= cap`.
    #[inline]
    pub fn newest_at_most(&self, cap: u64) -> Option<&T> {
        (0..self.len).map(|i| &self.items[(self.head + RING - i) % RING]).find(|s| s.header().tick <= cap)
    }

    /// Newest sample.
    #[inline]
    pub fn newest(&self) -> Option<&T> {
        if self.len == 0 { None } else { Some(&self.items[self.head]) }
    }

    /// Smallest tick greater than `after` among the remembered samples.
    #[inline]
    fn next_tick_after(&self, after: u64) -> Option<u64> {
        (0..self.len).map(|i| self.items[(self.head + RING - i) % RING].header().tick).filter(|&t| t > after).min()
    }

    #[inline]
    fn newest_tick(&self) -> Option<u64> {
        self.newest().map(|s| s.header().tick)
    }

    fn clear(&mut self) {
        self.len = 0;
    }
}

/// Something a cycle can wait for (see [`crate::cycle::Cycle::next`]).
pub trait Awaitable {
    /// Drain newly arrived samples.
    fn poll(&mut self) -> Result<(), IpcError>;
    /// Whether the input required for tick `k` is present.
    fn satisfied(&self, k: u64) -> bool;
    /// Lockstep trigger: the tick after `after` this input announces, if any.
    fn trigger_after(&self, after: u64) -> Option<u64>;
    /// Whether this input is the lockstep clock of its service.
    fn is_trigger(&self) -> bool;
    /// Topic, for stall diagnostics.
    fn topic(&self) -> &'static str;
    /// Whether [`Awaitable::wait_event`] can block on a notification of this input's producer.
    fn has_events(&self) -> bool {
        false
    }
    /// Samples received so far while awaited (0 when not awaited or unknown): lets a cycle see
    /// that a producer it gave up on is alive (only late) rather than gone.
    fn received_count(&self) -> u64 {
        0
    }
    /// Block until the producer notifies (or a notification is pending) or `timeout_ns` has
    /// passed; then the caller polls. Returns `false` without waiting when this input has no
    /// listener (the caller then polls and backs off by itself). Spurious returns are allowed.
    fn wait_event(&mut self, timeout_ns: u64) -> Result<bool, IpcError> {
        let _ = timeout_ns;
        Ok(false)
    }
}

/// Shortest timeout handed to a listener's timed wait: the socket timeout has µs resolution
/// and a zero timeout would block forever. Below it the wait only collects pending events.
const MIN_BLOCK_NS: u64 = 2_000;

/// Wait on `listener` (see [`Awaitable::wait_event`]).
///
/// First collect a pending notification (then the caller polls at once). Otherwise block on the
/// listener's socket with `ppoll` and a nanosecond timeout (hrtimer): the listener's own
/// `timed_wait` uses the socket receive timeout, which the kernel rounds up to whole jiffies
/// (4 ms at HZ = 250) — a wait for a producer that is late or gone would overrun the period by
/// several ms. When the socket becomes readable the notification is collected. No wake-up is
/// lost: a notification whose datagram a previous collection already consumed belongs to a
/// sample the caller's poll after that collection saw.
#[inline]
fn wait_listener(listener: &Listener<ipc::Service>, timeout_ns: u64) -> bool {
    use iceoryx2_bb_posix::file_descriptor::FileDescriptorBased;
    let backoff = || std::thread::sleep(core::time::Duration::from_micros(20));
    match listener.try_wait(|_| {}) {
        Ok(n) if n > 0 => return true,
        Ok(_) => {}
        // interrupted by a signal (SIGTERM: the stop flag) or a broken socket: back to polling,
        // without spinning if it keeps failing
        Err(_) => {
            backoff();
            return true;
        }
    }
    if timeout_ns < MIN_BLOCK_NS {
        return true;
    }
    // SAFETY: the descriptor stays owned by the listener, which outlives this call.
    let fd = unsafe { listener.file_descriptor().native_handle() };
    let mut pfd = libc::pollfd { fd, events: libc::POLLIN, revents: 0 };
    let ts = libc::timespec {
        tv_sec: (timeout_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (timeout_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: one valid pollfd, a valid timespec, no signal mask change.
    let rc = unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) };
    if rc > 0 {
        if pfd.revents & (libc::POLLERR | libc::POLLHUP | libc::POLLNVAL) != 0 {
            backoff();
        }
        let _ = listener.try_wait(|_| {});
    }
    true
}

/// A control input: the newest few samples of one topic.
///
/// *Lag* (lockstep): at tick `k` the input is satisfied when it holds a sample of tick ≥ `k − lag`
/// and [`Input::get`] returns the newest sample of tick ≤ `k − lag`. Inputs computed from the same
/// tick's sensors have lag 0; feedback from the previous cycle (and the plant's inputs) lag 1.
/// Requirements for ticks < 1 are always satisfied (the first lockstep tick is 1).
pub struct Input<T: Sample> {
    topic: &'static str,
    sub: Subscriber<ipc::Service, T, ()>,
    ring: Ring<T>,
    lag: u64,
    trigger: bool,
    awaited: bool,
    received: u64,
    /// Push index of the first sample not yet handed out by [`Input::for_each_new`].
    next_new: u64,
    /// The topic's event service (kept open for the listener).
    events: Option<EventFactory>,
    /// Awaited inputs: notified by every [`Output`] of the topic.
    listener: Option<Listener<ipc::Service>>,
}

impl<T: Sample> Input<T> {
    /// Mark as the lockstep clock of this service: its tick defines the service's tick.
    pub fn trigger(mut self) -> Self {
        self.trigger = true;
        self.awaited = true;
        self.ensure_listener();
        self
    }

    /// Mark as awaited: the cycle waits (bounded) for this input each tick.
    pub fn awaited(mut self) -> Self {
        self.awaited = true;
        self.ensure_listener();
        self
    }

    /// Create the listener of an awaited input (setup). Without one (the event service is full)
    /// the cycle polls this input instead of blocking: slower, never wrong.
    fn ensure_listener(&mut self) {
        if self.listener.is_some() {
            return;
        }
        if let Some(ev) = &self.events {
            match ev.listener_builder().create() {
                Ok(l) => self.listener = Some(l),
                Err(e) => tracing::warn!(topic = self.topic, error = ?e, "no event listener: this input is polled"),
            }
        }
    }

    /// Whether waits on this input block on its producer's notifications.
    pub fn has_listener(&self) -> bool {
        self.listener.is_some()
    }

    /// [`Input::trigger`] if `cond` (e.g. only in lockstep).
    pub fn trigger_if(self, cond: bool) -> Self {
        if cond { self.trigger() } else { self }
    }

    /// [`Input::awaited`] if `cond`.
    pub fn awaited_if(self, cond: bool) -> Self {
        if cond { self.awaited() } else { self }
    }

    /// Drain the subscriber into the ring. Returns how many samples arrived.
    #[inline]
    pub fn poll(&mut self) -> Result<usize, IpcError> {
        let mut n = 0;
        loop {
            match self.sub.receive() {
                Ok(Some(s)) => {
                    self.ring.push(*s.payload());
                    n += 1;
                }
                Ok(None) => break,
                Err(_) => return Err(IpcError::Receive { topic: self.topic }),
            }
        }
        self.received += n as u64;
        Ok(n)
    }

    /// The sample to use at `tick` (see the type docs).
    #[inline]
    pub fn get(&self, tick: &Tick) -> Option<&T> {
        self.ring.newest_at_most(tick.input_cap(self.lag))
    }

    /// The newest sample regardless of tick.
    #[inline]
    pub fn newest(&self) -> Option<&T> {
        self.ring.newest()
    }

    /// Hand every sample not handed out before, oldest first, to `f` (those usable at `tick`,
    /// see [`Input::get`]). For consumers that check sequence numbers (valve-io): a sample that
    /// was overwritten before being handed out is lost and shows up as a sequence gap.
    /// Returns how many were handed out.
    #[inline]
    pub fn for_each_new(&mut self, tick: &Tick, mut f: impl FnMut(&T)) -> usize {
        let mut n = 0;
        self.next_new = self.ring.visit_from(self.next_new, tick.input_cap(self.lag), |s| {
            n += 1;
            f(s)
        });
        n
    }

    /// Samples received since start.
    pub fn received(&self) -> u64 {
        self.received
    }

    /// Forget remembered samples.
    pub fn clear(&mut self) {
        self.ring.clear();
    }

    pub fn lag(&self) -> u64 {
        self.lag
    }
}

impl<T: Sample> Awaitable for Input<T> {
    #[inline]
    fn poll(&mut self) -> Result<(), IpcError> {
        Input::poll(self).map(|_| ())
    }
    #[inline]
    fn satisfied(&self, k: u64) -> bool {
        if !self.awaited || k <= self.lag {
            return true;
        }
        self.ring.newest_tick().is_some_and(|t| t >= k - self.lag)
    }
    #[inline]
    fn trigger_after(&self, after: u64) -> Option<u64> {
        self.ring.next_tick_after(after)
    }
    fn is_trigger(&self) -> bool {
        self.trigger
    }
    fn topic(&self) -> &'static str {
        self.topic
    }
    #[inline]
    fn has_events(&self) -> bool {
        self.awaited && self.listener.is_some()
    }
    #[inline]
    fn received_count(&self) -> u64 {
        if self.awaited { self.received } else { 0 }
    }
    #[inline]
    fn wait_event(&mut self, timeout_ns: u64) -> Result<bool, IpcError> {
        match &self.listener {
            Some(l) => Ok(wait_listener(l, timeout_ns)),
            None => Ok(false),
        }
    }
}

/// Per-source input for a topic with one publisher per service (heartbeats).
pub struct MultiInput<T: Sample> {
    topic: &'static str,
    sub: Subscriber<ipc::Service, T, ()>,
    rings: [Ring<T>; 8],
    lag: u64,
    awaited_mask: u32,
    received: u64,
}

impl<T: Sample> MultiInput<T> {
    /// Await the sources in `mask` ([`ServiceId::bit`]s) each tick with this input's lag.
    pub fn set_awaited(&mut self, mask: u32) {
        self.awaited_mask = mask;
    }

    /// Change the lag (e.g. the recorder window of the plant).
    pub fn set_lag(&mut self, lag: u64) {
        self.lag = lag;
    }

    /// Drain the subscriber. Samples with an unknown source are dropped (and counted as returned
    /// second value).
    #[inline]
    pub fn poll(&mut self) -> Result<(usize, usize), IpcError> {
        let (mut n, mut bad) = (0, 0);
        loop {
            match self.sub.receive() {
                Ok(Some(s)) => {
                    let v = *s.payload();
                    match ServiceId::from_u32(v.header().source) {
                        Some(id) => {
                            self.rings[id as usize].push(v);
                            n += 1;
                        }
                        None => bad += 1,
                    }
                }
                Ok(None) => break,
                Err(_) => return Err(IpcError::Receive { topic: self.topic }),
            }
        }
        self.received += n as u64;
        Ok((n, bad))
    }

    /// The sample of `source` to use at `tick`.
    #[inline]
    pub fn get(&self, source: ServiceId, tick: &Tick) -> Option<&T> {
        self.rings[source as usize].newest_at_most(tick.input_cap(self.lag))
    }

    /// The newest sample of `source`.
    #[inline]
    pub fn newest(&self, source: ServiceId) -> Option<&T> {
        self.rings[source as usize].newest()
    }

    /// Mask of the sources seen at least once.
    pub fn seen_mask(&self) -> u32 {
        ServiceId::ALL.iter().filter(|s| self.rings[**s as usize].len > 0).fold(0, |m, s| m | s.bit())
    }

    /// Forget everything remembered of `source` (e.g. after it restarted).
    pub fn clear(&mut self, source: ServiceId) {
        self.rings[source as usize].clear();
    }
}

impl<T: Sample> Awaitable for MultiInput<T> {
    #[inline]
    fn poll(&mut self) -> Result<(), IpcError> {
        MultiInput::poll(self).map(|_| ())
    }
    #[inline]
    fn satisfied(&self, k: u64) -> bool {
        if k <= self.lag {
            return true;
        }
        ServiceId::ALL
            .iter()
            .filter(|s| self.awaited_mask & s.bit() != 0)
            .all(|s| self.rings[*s as usize].newest_tick().is_some_and(|t| t >= k - self.lag))
    }
    fn trigger_after(&self, _after: u64) -> Option<u64> {
        None
    }
    fn is_trigger(&self) -> bool {
        false
    }
    fn topic(&self) -> &'static str {
        self.topic
    }
    fn received_count(&self) -> u64 {
        if self.awaited_mask != 0 { self.received } else { 0 }
    }
}

/// Sees every sample of a topic (the recorder).
pub struct Tap<T: Sample> {
    topic: &'static str,
    sub: Subscriber<ipc::Service, T, ()>,
}

impl<T: Sample> Tap<T> {
    /// Hand every pending sample to `f`. Returns how many.
    pub fn drain(&mut self, mut f: impl FnMut(&T)) -> Result<usize, IpcError> {
        let mut n = 0;
        loop {
            match self.sub.receive() {
                Ok(Some(s)) => {
                    f(s.payload());
                    n += 1;
                }
                Ok(None) => return Ok(n),
                Err(_) => return Err(IpcError::Receive { topic: self.topic }),
            }
        }
    }

    pub fn topic(&self) -> &'static str {
        self.topic
    }
}

/// A typed publisher that stamps headers (and notifies the topic's listeners after each send).
pub struct Output<T: Sample> {
    topic: &'static str,
    publisher: Publisher<ipc::Service, T, ()>,
    stamper: Stamper,
    notifier: Option<Notifier<ipc::Service>>,
    _events: Option<EventFactory>,
}

impl<T: Sample> Output<T> {
    /// Stamp `sample` as the next sample of this output at `tick` (stamp = the deployment clock
    /// now) with `origin_ns` (the sensor frame it was computed from) and send it.
    #[inline]
    pub fn publish(&mut self, sample: &mut T, tick: &Tick, origin_ns: u64) -> Result<(), IpcError> {
        self.stamper.stamp(sample.header_mut(), tick.k, tick.now_ns(), origin_ns);
        self.send_raw(sample)
    }

    /// Stamp `sample` as the next sample without sending it (test helpers that forge faults).
    #[inline]
    pub fn stamp(&mut self, sample: &mut T, tick: &Tick, origin_ns: u64) {
        self.stamper.stamp(sample.header_mut(), tick.k, tick.now_ns(), origin_ns);
    }

    /// Send `sample` exactly as given (header untouched): test helpers and re-publishers.
    #[inline]
    pub fn send_raw(&self, sample: &T) -> Result<(), IpcError> {
        self.publisher.send_copy(*sample).map_err(|_| IpcError::Send { topic: self.topic })?;
        if let Some(n) = &self.notifier {
            // a listener that is gone or has a full queue only misses a wake-up it does not need
            let _ = n.notify();
        }
        Ok(())
    }

    /// Deliver history to subscribers that connected since the last send.
    pub fn update_connections(&self) {
        let _ = self.publisher.update_connections();
    }

    /// Sequence number of the last published sample.
    pub fn last_seq(&self) -> u64 {
        self.stamper.last_seq()
    }

    pub fn topic(&self) -> &'static str {
        self.topic
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cycle::Tick;
    use st::{CylinderCommand, Heartbeat, topic};

    fn prefix(tag: &str) -> ScopedPrefix {
        ScopedPrefix::new(tag)
    }

    #[test]
    fn output_to_input_with_lockstep_cap() {
        let p = prefix("io");
        let ipc = Ipc::new(p.as_str(), "test", None).expect("node");
        let mut out = ipc.output::<CylinderCommand>(topic::CYLINDER_COMMAND, ServiceId::Planner).expect("pub");
        let mut inp = ipc.input::<CylinderCommand>(topic::CYLINDER_COMMAND, 1).expect("sub").awaited();
        for k in 1..=3u64 {
            let mut c = CylinderCommand::default();
            c.position[0] = k as f64;
            out.publish(&mut c, &Tick::lockstep(k, 1_000_000), 0).expect("send");
        }
        assert_eq!(inp.poll().expect("poll"), 3);
        // lag 1 at tick 3 → the sample of tick 2
        let t3 = Tick::lockstep(3, 1_000_000);
        let s = inp.get(&t3).expect("sample");
        assert_eq!((s.header.tick, s.header.seq, s.position[0]), (2, 2, 2.0));
        assert_eq!(s.header.stamp_ns, 2_000_000);
        assert!(Awaitable::satisfied(&inp, 4));
        assert!(!Awaitable::satisfied(&inp, 5));
        assert_eq!(Awaitable::trigger_after(&inp, 1), Some(2));
        // real time: the newest regardless of tick
        let rt = Tick::realtime(1, 1_000_000, 0);
        assert_eq!(inp.get(&rt).map(|s| s.header.tick), Some(3));
        // every new sample once, oldest first, respecting the lockstep cap
        let mut seen = Vec::new();
        assert_eq!(inp.for_each_new(&t3, |s| seen.push(s.header.seq)), 2);
        assert_eq!(seen, vec![1, 2]);
        seen.clear();
        assert_eq!(inp.for_each_new(&Tick::lockstep(4, 1_000_000), |s| seen.push(s.header.seq)), 1);
        assert_eq!(seen, vec![3]);
        assert_eq!(inp.for_each_new(&Tick::lockstep(9, 1_000_000), |_| ()), 0);
        // more than the ring holds between two calls: the overwritten ones are lost
        let n = RING as u64 + 3;
        for k in 4..4 + n {
            out.publish(&mut CylinderCommand::default(), &Tick::lockstep(k, 1_000_000), 0).expect("send");
        }
        inp.poll().expect("poll");
        seen.clear();
        inp.for_each_new(&rt, |s| seen.push(s.header.seq));
        let last = 3 + n;
        assert_eq!(seen, (last + 1 - RING as u64..=last).collect::<Vec<_>>());
    }

    #[test]
    fn multi_input_tracks_sources() {
        let p = prefix("multi");
        let ipc = Ipc::new(p.as_str(), "test", None).expect("node");
        let mut a = ipc.output::<Heartbeat>(topic::HEARTBEAT, ServiceId::Planner).expect("pub");
        let mut b = ipc.output::<Heartbeat>(topic::HEARTBEAT, ServiceId::Supervisor).expect("pub");
        let mut hb = ipc.multi_input::<Heartbeat>(topic::HEARTBEAT, 1, 64).expect("sub");
        hb.set_awaited(ServiceId::Planner.bit() | ServiceId::Supervisor.bit());
        a.publish(&mut Heartbeat::default(), &Tick::lockstep(5, 1_000_000), 0).expect("send");
        hb.poll().expect("poll");
        assert!(!Awaitable::satisfied(&hb, 6), "supervisor missing");
        b.publish(&mut Heartbeat::default(), &Tick::lockstep(5, 1_000_000), 0).expect("send");
        hb.poll().expect("poll");
        assert!(Awaitable::satisfied(&hb, 6));
        assert_eq!(hb.seen_mask(), ServiceId::Planner.bit() | ServiceId::Supervisor.bit());
        let mut bad = Heartbeat::default();
        bad.header.source = 77;
        a.send_raw(&bad).expect("send");
        assert_eq!(hb.poll().expect("poll"), (0, 1));
    }

    #[test]
    fn late_subscriber_gets_history() {
        let p = prefix("hist");
        let ipc = Ipc::new(p.as_str(), "test", None).expect("node");
        let mut out = ipc.output::<Heartbeat>(topic::HEARTBEAT, ServiceId::Haptic).expect("pub");
        out.publish(&mut Heartbeat::default(), &Tick::lockstep(0, 1_000_000), 0).expect("send");
        let mut late = ipc.multi_input::<Heartbeat>(topic::HEARTBEAT, 0, 16).expect("sub");
        out.update_connections();
        late.poll().expect("poll");
        assert_eq!(late.seen_mask(), ServiceId::Haptic.bit());
    }
}
