//! The device abstraction: what a handle gives ([`DeviceSample`]) and what it is told to
//! display ([`DeviceDisplay`]), the [`HapticDevice`] trait the backends implement, and the
//! **scripted** backend that plays a task-space path given as a function of time (the Elbow,
//! Arc and dig paths of [`crate::paths`]; any `Fn(t) -> [θ, r, z, φ]` will do).
//!
//! Device frame (a PHANToM Omni's): x to the operator's right, y up, z towards the operator
//! (m); the fourth entry is the handle roll (rad), which maps to the bucket angle φ.

/// Bits of [`DeviceSample::buttons`].
pub mod buttons {
    /// The operator holds the clutch closed / the stylus button: the handle drives the machine.
    pub const ENGAGE: u32 = 1 << 0;
    /// The operator reports a buried object (the study's double press, §7.3.2).
    pub const DETECT: u32 = 1 << 1;
}

/// One reading of the handle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DeviceSample {
    /// Device pose `[x, y, z (m), roll (rad)]`, or the task pose `[θ, r, z, φ]` when
    /// `task_space` is set.
    pub pose: [f64; 4],
    /// Its velocity; NaN entries are not measured (the interface differentiates the pose).
    pub velocity: [f64; 4],
    /// [`buttons`] bits.
    pub buttons: u32,
    /// False: no reading this cycle (link lost, device fault). The interface disengages.
    pub valid: bool,
    /// The sample is already in backhoe task space (the scripted backend): no mapping.
    /// `velocity` is then `[θ̇ (rad/s), ṙ, ż, φ̇]`.
    pub task_space: bool,
}

impl DeviceSample {
    /// "No reading".
    pub const fn invalid() -> Self {
        Self { pose: [0.0; 4], velocity: [f64::NAN; 4], buttons: 0, valid: false, task_space: false }
    }
}

/// What the interface sends to the device each cycle.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct DeviceDisplay {
    /// Force on the handle, device frame (N), already saturated at the device's limit.
    pub force_n: [f64; 3],
    /// The force was limited this cycle.
    pub saturated: bool,
    /// The handle currently drives the machine.
    pub engaged: bool,
    /// Where the operator sees the bucket (task pose of the control point `[θ, r, z, φ]`):
    /// the "display" of the simulator (§6.3) for a simulated operator; ignored by hardware.
    pub bucket_pose: [f64; 4],
    /// The control point is the tip (true) or the wrist (false).
    pub distal: bool,
}

/// A haptic device backend. `read` is called once per cycle, then `display` with the force
/// for the coming cycle; neither may block or allocate.
pub trait HapticDevice {
    /// The handle state at time `t_s` (s).
    fn read(&mut self, t_s: f64) -> DeviceSample;
    /// Display `display.force_n` from now on.
    fn display(&mut self, display: &DeviceDisplay, t_s: f64);
    /// Backend name for logs.
    fn name(&self) -> &'static str;
}

impl<D: HapticDevice + ?Sized> HapticDevice for Box<D> {
    fn read(&mut self, t_s: f64) -> DeviceSample {
        (**self).read(t_s)
    }
    fn display(&mut self, display: &DeviceDisplay, t_s: f64) {
        (**self).display(display, t_s)
    }
    fn name(&self) -> &'static str {
        (**self).name()
    }
}

/// A task-space path: `t ↦ [θ, r, z, φ]` (rad, m, m, rad).
pub type TaskPath = Box<dyn Fn(f64) -> [f64; 4] + Send>;

/// How a scripted path is paced: by the clock, or following the bucket it sees.
///
/// `Follow`: the path's own clock τ runs at σ ∈ [`min_scale`, 1] of real time (dτ = σ dt; the
/// pose sent is p(τ), the velocity σ·p′(τ)), σ set by how far the bucket seen on the display
/// (`DeviceDisplay::bucket_pose`, r–z) is behind the pose sent last: 1 up to `lag_full_m`,
/// falling linearly to `min_scale` at `lag_slow_m`, moving at most `rate_per_s` per second.
/// The same geometric path, played as a patient operator would when the machine falls behind
/// (the flow limiter's γ < 1, soil holding the bucket back); the multi-process counterpart of
/// the in-process path time-scaling (closed-loop `time_scaling`), which uses the pump flow
/// instead. Without a finite bucket pose on the display σ = 1.
///
/// [`min_scale`]: Pacing::Follow::min_scale
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Pacing {
    Clock,
    Follow { lag_full_m: f64, lag_slow_m: f64, min_scale: f64, rate_per_s: f64 },
}

impl Pacing {
    /// Following the bucket: full speed within 1 cm, slowest (10 %) 3 cm behind, σ moving at
    /// most 2 per second.
    pub const FOLLOW: Pacing = Pacing::Follow { lag_full_m: 0.01, lag_slow_m: 0.03, min_scale: 0.1, rate_per_s: 2.0 };
}

/// Plays a task-space path. The handle is engaged inside `[engage_from_s, engage_until_s)`;
/// the velocity is the path's central difference (times σ when paced, [`Pacing`]). The force it
/// is shown is recorded (the last one and the largest magnitude) for tests.
pub struct ScriptedDevice {
    path: TaskPath,
    engage_from_s: f64,
    engage_until_s: f64,
    pacing: Pacing,
    /// Path time τ and the time of the last read (s); σ.
    tau_s: f64,
    last_t_s: Option<f64>,
    scale: f64,
    /// The pose sent last, and the bucket seen last (NaN before any).
    sent_pose: [f64; 4],
    seen_bucket: [f64; 4],
    /// Last displayed force (N).
    pub last_force_n: [f64; 3],
    /// Largest displayed force magnitude (N).
    pub max_force_n: f64,
}

impl ScriptedDevice {
    /// Engaged from t = 0 on.
    pub fn new(path: impl Fn(f64) -> [f64; 4] + Send + 'static) -> Self {
        Self {
            path: Box::new(path),
            engage_from_s: 0.0,
            engage_until_s: f64::INFINITY,
            pacing: Pacing::Clock,
            tau_s: 0.0,
            last_t_s: None,
            scale: 1.0,
            sent_pose: [f64::NAN; 4],
            seen_bucket: [f64::NAN; 4],
            last_force_n: [0.0; 3],
            max_force_n: 0.0,
        }
    }

    /// Paced as `pacing` (default [`Pacing::Clock`]).
    pub fn with_pacing(mut self, pacing: Pacing) -> Self {
        self.pacing = pacing;
        self
    }

    /// Path time τ reached (s; = the read time when paced by the clock) and σ.
    pub fn path_time_s(&self) -> f64 {
        self.tau_s
    }

    pub fn scale(&self) -> f64 {
        self.scale
    }

    /// σ's target from the bucket's lag behind the pose sent (r–z, m).
    fn scale_target(&self) -> f64 {
        let Pacing::Follow { lag_full_m, lag_slow_m, min_scale, .. } = self.pacing else { return 1.0 };
        let lag = (self.sent_pose[1] - self.seen_bucket[1]).hypot(self.sent_pose[2] - self.seen_bucket[2]);
        if !lag.is_finite() {
            return 1.0;
        }
        let w = ((lag - lag_full_m) / (lag_slow_m - lag_full_m)).clamp(0.0, 1.0);
        1.0 - w * (1.0 - min_scale)
    }

    /// Plays a [`crate::paths::ScriptedPath`] (engaged from t = 0 on; the path itself begins at
    /// rest for its lead-in).
    pub fn from_path(path: crate::paths::ScriptedPath) -> Self {
        Self::new(move |t| path.at(t).0)
    }

    /// Engaged only in `[from_s, until_s)`.
    pub fn with_engagement(mut self, from_s: f64, until_s: f64) -> Self {
        self.engage_from_s = from_s;
        self.engage_until_s = until_s;
        self
    }
}

impl HapticDevice for ScriptedDevice {
    fn read(&mut self, t_s: f64) -> DeviceSample {
        const H: f64 = 1e-4;
        match self.pacing {
            Pacing::Clock => self.tau_s = t_s,
            Pacing::Follow { rate_per_s, .. } => {
                let dt = self.last_t_s.map_or(0.0, |last| t_s - last);
                if self.last_t_s.is_none() {
                    self.tau_s = t_s;
                }
                if dt.is_finite() && dt > 0.0 {
                    let step = rate_per_s * dt;
                    self.scale += (self.scale_target() - self.scale).clamp(-step, step);
                    self.tau_s += self.scale * dt;
                }
                self.last_t_s = Some(t_s);
            }
        }
        let tau = self.tau_s;
        let p = (self.path)(tau);
        let (a, b) = ((self.path)(tau - H), (self.path)(tau + H));
        let sigma = if matches!(self.pacing, Pacing::Clock) { 1.0 } else { self.scale };
        let v: [f64; 4] = core::array::from_fn(|i| sigma * (b[i] - a[i]) / (2.0 * H));
        self.sent_pose = p;
        let ok = p.iter().chain(&v).all(|x| x.is_finite());
        let engaged = t_s >= self.engage_from_s && t_s < self.engage_until_s;
        DeviceSample {
            pose: p,
            velocity: v,
            buttons: if engaged { buttons::ENGAGE } else { 0 },
            valid: ok,
            task_space: true,
        }
    }

    fn display(&mut self, display: &DeviceDisplay, _t_s: f64) {
        if display.bucket_pose.iter().all(|x| x.is_finite()) {
            self.seen_bucket = display.bucket_pose;
        }
        self.last_force_n = display.force_n;
        let [x, y, z] = display.force_n;
        self.max_force_n = self.max_force_n.max((x * x + y * y + z * z).sqrt());
    }

    fn name(&self) -> &'static str {
        "scripted"
    }
}

#[cfg(test)]
mod pacing_tests {
    use super::*;

    /// A 1 m/s line in r from r = 1 m: the bucket seen either keeps up or is held.
    fn line() -> ScriptedDevice {
        ScriptedDevice::new(|t| [0.0, 1.0 + t, 0.5, 1.2]).with_pacing(Pacing::FOLLOW)
    }

    fn show(d: &mut ScriptedDevice, bucket: [f64; 4]) {
        let disp =
            DeviceDisplay { force_n: [0.0; 3], saturated: false, engaged: true, bucket_pose: bucket, distal: false };
        d.display(&disp, 0.0);
    }

    #[test]
    fn a_bucket_that_keeps_up_gets_the_path_by_the_clock() {
        let mut d = line();
        for k in 0..=2000 {
            let t = k as f64 * 1e-3;
            let s = d.read(t);
            show(&mut d, s.pose); // the machine is exactly where it was sent
        }
        assert!((d.path_time_s() - 2.0).abs() < 1e-9, "{}", d.path_time_s());
        assert_eq!(d.scale(), 1.0);
    }

    #[test]
    fn a_held_bucket_slows_the_path_to_its_minimum_and_a_released_one_catches_up() {
        let mut d = line();
        let held = [0.0, 1.0, 0.5, 1.2];
        let mut t = 0.0;
        for _ in 0..3000 {
            let s = d.read(t);
            assert!(s.valid);
            // the velocity sent is σ times the path's
            assert!((s.velocity[1] - d.scale()).abs() < 1e-6, "{:?} σ {}", s.velocity, d.scale());
            show(&mut d, held);
            t += 1e-3;
        }
        // 3 cm behind the path slows to 10 % (it creeps on: a stuck machine never freezes the
        // script): after 3 s it is ≈ 0.5 m ahead of the held bucket, not 3 m as by the clock
        assert!((d.scale() - 0.1).abs() < 1e-9, "σ {}", d.scale());
        let lag = d.path_time_s(); // 1 m/s line: path time = distance from the held bucket
        assert!(lag > 0.3 && lag < 0.6, "path time {lag} s (by the clock: 3 s)");
        // σ moves at most 2 per second
        let mut d2 = line();
        let _ = d2.read(0.0);
        show(&mut d2, [0.0, 0.0, 0.5, 1.2]); // 1 m behind at once
        let _ = d2.read(0.1);
        assert!((d2.scale() - 0.8).abs() < 1e-9, "σ {}", d2.scale());
        // released: the bucket follows again and σ returns to 1
        for _ in 0..2000 {
            let s = d.read(t);
            show(&mut d, s.pose);
            t += 1e-3;
        }
        assert_eq!(d.scale(), 1.0);
        // no bucket on the display (NaN): by the clock
        let mut d3 = line();
        let _ = d3.read(0.0);
        show(&mut d3, [f64::NAN; 4]);
        let _ = d3.read(0.5);
        assert!((d3.path_time_s() - 0.5).abs() < 1e-12);
    }
}
