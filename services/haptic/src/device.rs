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

/// Plays a task-space path. The handle is engaged inside `[engage_from_s, engage_until_s)`;
/// the velocity is the path's central difference. The force it is shown is recorded (the
/// last one and the largest magnitude) for tests.
pub struct ScriptedDevice {
    path: TaskPath,
    engage_from_s: f64,
    engage_until_s: f64,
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
            last_force_n: [0.0; 3],
            max_force_n: 0.0,
        }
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
        let p = (self.path)(t_s);
        let (a, b) = ((self.path)(t_s - H), (self.path)(t_s + H));
        let v: [f64; 4] = core::array::from_fn(|i| (b[i] - a[i]) / (2.0 * H));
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
        self.last_force_n = display.force_n;
        let [x, y, z] = display.force_n;
        self.max_force_n = self.max_force_n.max((x * x + y * y + z * z).sqrt());
    }

    fn name(&self) -> &'static str {
        "scripted"
    }
}
