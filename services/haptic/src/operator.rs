//! The simulated operator: a seeded model of a person holding the handle and digging a trench
//! (the task of the human-factors study, §7.3: dig as fast as possible, put the soil on the pile,
//! notice buried objects and keep the force on them low).
//!
//! **Hand.** The hand holds the handle like a mass–spring–damper about where the person wants
//! it (the hand goal): m p̈ = k (p_goal − p) + b (ṗ_goal − ṗ) + F_device + F_tremor on x, y, z;
//! the handle roll follows its goal with a first-order lag (the Omni displays no roll torque).
//! The device force therefore moves the hand at once (mechanics), while deliberate reactions —
//! backing off, judging a contact as an object — see the force only after the reaction time.
//! Tremor is band-limited (≈ 8 Hz) Gaussian force noise; the aim wanders slowly (≈ 1 s) by a
//! few millimetres; both shrink with skill.
//!
//! **Goal seeking.** The person watches the bucket on the display (the bucket pose the planner
//! reports, and optionally the fill and the ground height through [`Scene`]) and moves the hand
//! so that the bucket tip follows a carrot that walks through the dig cycle: approach above the
//! start of the trench → penetrate → drag towards the machine at the cut depth → curl → lift →
//! swing to the pile → dump → swing back, `cycles` times, each pass starting at the bottom the
//! last one reached. The hand goal is where the person believes the handle must be for the
//! bucket to be at the carrot: an internal model of the mapping (its scales, and the offset
//! learnt when the clutch closes — handle pose ↔ the bucket seen then) with a slow visual
//! correction bounded to ±5 cm; the carrot does not run more than 0.2 m (0.3 rad swing, 0.5 rad
//! bucket angle) ahead of the bucket the person sees, so a bucket held back is pushed with a
//! bounded coupling stretch. The model is of position mode.
//!
//! **Reacting to force.** Perceived (delayed) handle force above the back-off threshold — a
//! force peak — makes the person back off (lift and pull back a little for 0.4 s) and continue
//! with a shallower cut and slower. A *hard-contact cue* ([`CueRule::Stiffness`], the default)
//! is a felt force that climbs while the bucket does not give way: over the last 0.3 s the
//! perceived force rose by at least 0.2 N (on at least 0.8 N) while the bucket, seen over the
//! same (delayed) 0.3 s, moved less than 1 m per 40 N of that rise — a felt stiffness of
//! ≥ 40 N at the handle per metre of bucket motion (400 kN/m at the bucket with s_f = 10 000).
//! That is what hitting a buried object feels like: soil shears and the bucket goes on (the felt
//! force fluctuates but its rise comes with motion); an impedance-shaped bucket stalling in soil
//! stops with a force that has levelled off. The earlier rule ([`CueRule::Stall`]: a strong
//! force while the seen bucket stops) is kept for comparison — with shaping it fires in plain
//! soil. Not while the bucket is seen full. Each cue is believed with a probability that
//! grows with skill; after `cues_to_detect` believed cues the person reports a detection (the
//! study's button, with the time) and, with `stop_on_detection`, lifts out and stops. Without
//! shaping the closed-centre machine keeps its speed into a compliant object and the coupling
//! shows only the tracking error, so neither rule sees such a contact (docs/haptic-feedback.md).
//!
//! Parameters: `skill` ∈ [0, 1] (reaction time 0.30 → 0.15 s, tremor 0.15 → 0.05 N, aim wander
//! 3 → 1 mm, belief in a cue 50 → 95 %, cues needed 2 → 1 above skill 0.5) and `aggressiveness`
//! ∈ [0, 1] (speeds, cut depth 0.10 → 0.20 m, force tolerated before backing off 1.0 → 2.8 N
//! at the handle). Every value derived from them can be overridden. Same seed and same inputs ⇒
//! the same motion, bit for bit.

use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64Mcg;
use serde::{Deserialize, Serialize};

use crate::device::{DeviceDisplay, DeviceSample, HapticDevice, buttons};
use crate::mapping::{Mapping, MappingConfig};

/// Hand impedance.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HandConfig {
    /// Hand + handle mass (kg). Range (0, 5].
    pub mass_kg: f64,
    /// Grip stiffness about the hand goal (N/m). Range (0, 5000].
    pub stiffness_n_per_m: f64,
    /// Damping ratio. Range (0, 5].
    pub damping_ratio: f64,
    /// Time constant of the roll following its goal (s). Range (0, 1].
    pub roll_time_constant_s: f64,
}

impl Default for HandConfig {
    fn default() -> Self {
        // a relaxed grip: 0.25 kg, 400 N/m (human grips range ≈ 100–1000 N/m)
        Self { mass_kg: 0.25, stiffness_n_per_m: 400.0, damping_ratio: 0.7, roll_time_constant_s: 0.05 }
    }
}

/// The dig task, in backhoe task space at the bucket tip.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DigTask {
    /// Swing angle of the trench (rad).
    pub trench_swing_rad: f64,
    /// Swing angle of the pile (rad): outside the trench sector.
    pub pile_swing_rad: f64,
    /// Radius where each pass starts (m) and where a drag ends at the latest.
    pub start_r_m: f64,
    pub end_r_m: f64,
    /// Ground height when nothing is seen (m; z = 0 at the boom pin).
    pub ground_z_m: f64,
    /// Deepest cut below the original ground (m).
    pub max_depth_m: f64,
    /// Height above the ground of the approach (m) and of the carry (m).
    pub hover_m: f64,
    pub carry_height_m: f64,
    /// Bucket angles φ: digging, carrying (curled), dumping (rad).
    pub phi_dig_rad: f64,
    pub phi_carry_rad: f64,
    pub phi_dump_rad: f64,
    /// Time the bucket is held open over the pile (s).
    pub dump_time_s: f64,
    /// Longest drag per pass (m).
    pub drag_length_m: f64,
    /// Dig cycles before stopping.
    pub cycles: u32,
    /// Wrist-to-tip length a4 the person sees (m): converts the tip it aims with to the wrist
    /// when the handle drives the wrist.
    pub a4_m: f64,
}

impl Default for DigTask {
    fn default() -> Self {
        Self {
            trench_swing_rad: 0.0,
            pile_swing_rad: 1.2,
            start_r_m: 2.55,
            end_r_m: 1.8,
            ground_z_m: -0.356,
            max_depth_m: 0.9,
            hover_m: 0.12,
            carry_height_m: 0.35,
            phi_dig_rad: 2.0,
            phi_carry_rad: 0.6,
            phi_dump_rad: 2.7,
            dump_time_s: 1.2,
            drag_length_m: 0.8,
            cycles: 3,
            a4_m: 0.47,
        }
    }
}

/// Which force cue makes the person think "that is an object" (see the module docs).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CueRule {
    /// The felt force climbs while the bucket barely moves: the felt stiffness (rise per metre
    /// of seen bucket motion) far above what soil gives.
    #[default]
    Stiffness,
    /// The earlier rule: a strong force while the seen bucket stops (a steep rise, or an
    /// unusually strong push on an unusually slow bucket held for 0.5 s). Kept for comparison:
    /// with shaping it fires in plain soil (a shaped bucket stalls there too).
    Stall,
}

/// Everything about the simulated person.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OperatorConfig {
    pub seed: u64,
    /// 0 novice … 1 expert.
    pub skill: f64,
    /// 0 cautious … 1 aggressive.
    pub aggressiveness: f64,
    pub hand: HandConfig,
    pub task: DigTask,
    /// Overrides of the derived values (see the module docs); `None` = derived.
    pub reaction_time_s: Option<f64>,
    pub tremor_n: Option<f64>,
    pub backoff_force_n: Option<f64>,
    pub cut_depth_m: Option<f64>,
    /// Believed hard-contact cues before a detection is reported.
    pub cues_to_detect: Option<u32>,
    /// The hard-contact cue the person goes by.
    pub cue_rule: CueRule,
    /// Stop digging after a detection (the study's trial ends there).
    pub stop_on_detection: bool,
    /// The handle is engaged from this time on (s).
    pub engage_at_s: f64,
}

impl Default for OperatorConfig {
    fn default() -> Self {
        Self {
            seed: 1,
            skill: 0.5,
            aggressiveness: 0.5,
            hand: HandConfig::default(),
            task: DigTask::default(),
            reaction_time_s: None,
            tremor_n: None,
            backoff_force_n: None,
            cut_depth_m: None,
            cues_to_detect: None,
            cue_rule: CueRule::Stiffness,
            stop_on_detection: true,
            engage_at_s: 0.2,
        }
    }
}

/// A configuration value outside its range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("operator: `{field}` = {value} is outside {range}")]
pub struct OperatorConfigError {
    pub field: &'static str,
    pub value: f64,
    pub range: &'static str,
}

/// Longest reaction time accepted (s): the perception delay line is sized for it.
pub const MAX_REACTION_S: f64 = 0.6;

impl OperatorConfig {
    pub fn validate(&self) -> Result<(), OperatorConfigError> {
        let chk = |field: &'static str, value: f64, lo: f64, hi: f64, range: &'static str| {
            if value >= lo && value <= hi { Ok(()) } else { Err(OperatorConfigError { field, value, range }) }
        };
        chk("skill", self.skill, 0.0, 1.0, "[0, 1]")?;
        chk("aggressiveness", self.aggressiveness, 0.0, 1.0, "[0, 1]")?;
        let h = &self.hand;
        chk("hand.mass_kg", h.mass_kg, 1e-3, 5.0, "(0, 5]")?;
        chk("hand.stiffness_n_per_m", h.stiffness_n_per_m, 1e-3, 5000.0, "(0, 5000]")?;
        chk("hand.damping_ratio", h.damping_ratio, 1e-3, 5.0, "(0, 5]")?;
        chk("hand.roll_time_constant_s", h.roll_time_constant_s, 1e-3, 1.0, "(0, 1]")?;
        let t = &self.task;
        for (f, v) in [
            ("task.trench_swing_rad", t.trench_swing_rad),
            ("task.pile_swing_rad", t.pile_swing_rad),
            ("task.phi_dig_rad", t.phi_dig_rad),
            ("task.phi_carry_rad", t.phi_carry_rad),
            ("task.phi_dump_rad", t.phi_dump_rad),
        ] {
            chk(f, v, -std::f64::consts::PI, std::f64::consts::PI, "[−π, π]")?;
        }
        chk("task.start_r_m", t.start_r_m, 0.5, 4.0, "[0.5, 4]")?;
        chk("task.end_r_m", t.end_r_m, 0.5, t.start_r_m - 0.1, "[0.5, start_r_m − 0.1]")?;
        chk("task.ground_z_m", t.ground_z_m, -3.0, 2.0, "[−3, 2]")?;
        chk("task.max_depth_m", t.max_depth_m, 0.05, 3.0, "[0.05, 3]")?;
        chk("task.hover_m", t.hover_m, 0.0, 1.0, "[0, 1]")?;
        chk("task.carry_height_m", t.carry_height_m, 0.0, 2.0, "[0, 2]")?;
        chk("task.dump_time_s", t.dump_time_s, 0.0, 10.0, "[0, 10]")?;
        chk("task.drag_length_m", t.drag_length_m, 0.05, 3.0, "[0.05, 3]")?;
        chk("task.cycles", t.cycles as f64, 1.0, 1000.0, "[1, 1000]")?;
        chk("task.a4_m", t.a4_m, 0.0, 2.0, "[0, 2]")?;
        if let Some(v) = self.reaction_time_s {
            chk("reaction_time_s", v, 0.0, MAX_REACTION_S, "[0, 0.6]")?;
        }
        if let Some(v) = self.tremor_n {
            chk("tremor_n", v, 0.0, 2.0, "[0, 2]")?;
        }
        if let Some(v) = self.backoff_force_n {
            chk("backoff_force_n", v, 0.05, 20.0, "[0.05, 20]")?;
        }
        if let Some(v) = self.cut_depth_m {
            chk("cut_depth_m", v, 0.01, 1.0, "[0.01, 1]")?;
        }
        if let Some(v) = self.cues_to_detect {
            chk("cues_to_detect", v as f64, 1.0, 100.0, "[1, 100]")?;
        }
        chk("engage_at_s", self.engage_at_s, 0.0, 1e6, "[0, 1e6]")?;
        Ok(())
    }
}

/// What the person sees on the display besides the bucket pose (NaN: not shown).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scene {
    /// Bucket fill V_load / V_max.
    pub bucket_fill: f64,
    /// Ground height under the bucket tip (m).
    pub ground_z_m: f64,
}

impl Default for Scene {
    fn default() -> Self {
        Self { bucket_fill: f64::NAN, ground_z_m: f64::NAN }
    }
}

/// Where in the dig cycle the person is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum DigPhase {
    /// Not engaged yet.
    #[default]
    Idle,
    Approach,
    Penetrate,
    Drag,
    /// Backing off after a force peak, then back to penetrating or dragging.
    BackOff,
    Curl,
    Lift,
    SwingOut,
    Dump,
    SwingBack,
    /// Lifting out after a detection.
    Retreat,
    Done,
}

/// A reported detection.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Detection {
    pub time_s: f64,
    /// Believed cues so far (≥ `cues_to_detect`).
    pub cues: u32,
    /// Time of the first hard-contact cue (the "first nick" the study measures from).
    pub first_cue_s: f64,
}

/// Counters of what the person did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct OperatorStats {
    pub cycles_completed: u32,
    /// Perceived force peaks above the back-off threshold.
    pub force_peaks: u32,
    /// Hard-contact cues felt, and believed.
    pub hard_cues: u32,
    pub believed_cues: u32,
    pub first_cue_s: Option<f64>,
    pub detection: Option<Detection>,
    /// Largest perceived handle force (N).
    pub max_felt_force_n: f64,
    /// Diagnostics: decision steps (ms) while digging with a felt force above half the
    /// tolerance that did not make a hard-contact cue, by the first condition that failed.
    pub cue_blocked: CueBlocked,
}

/// Why a felt force did not count as a hard-contact cue (decision steps while digging with a
/// felt force ≥ [`STIFF_MIN_FELT_N`] for [`CueRule::Stiffness`], above half the tolerance for
/// [`CueRule::Stall`]), by the first condition that failed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CueBlocked {
    /// A cue was already counted and the force has not dropped below 0.3 × tolerance (nor the
    /// person backed off) since.
    pub disarmed: u32,
    /// Stiffness: the felt force did not rise by [`STIFF_RISE_N`] over [`STIFF_WINDOW_S`].
    /// Stall: the bucket stood still but the force neither rose by 0.2 N within 0.2 s nor was
    /// held for the stall time yet.
    pub no_rise: u32,
    /// Stiffness: the force rose but the bucket moved on with it (felt stiffness below
    /// [`STIFF_N_PER_M`]). Stall: the bucket was seen moving.
    pub moving: u32,
    /// The bucket was seen (almost) full.
    pub full: u32,
}

/// Derived behaviour numbers (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Derived {
    reaction_s: f64,
    tremor_n: f64,
    wander_m: f64,
    backoff_n: f64,
    cut_m: f64,
    belief: f64,
    cues_needed: u32,
    v_move: f64,
    v_pen: f64,
    v_drag: f64,
    curl_rate: f64,
    swing_rate: f64,
}

fn derive(c: &OperatorConfig) -> Derived {
    let (s, a) = (c.skill, c.aggressiveness);
    Derived {
        reaction_s: c.reaction_time_s.unwrap_or(0.30 - 0.15 * s),
        tremor_n: c.tremor_n.unwrap_or(0.15 - 0.10 * s),
        wander_m: 0.003 - 0.002 * s,
        backoff_n: c.backoff_force_n.unwrap_or(1.0 + 1.8 * a),
        cut_m: c.cut_depth_m.unwrap_or(0.10 + 0.10 * a),
        belief: 0.5 + 0.45 * s,
        cues_needed: c.cues_to_detect.unwrap_or(if s > 0.5 { 1 } else { 2 }),
        v_move: 0.35 + 0.25 * a,
        v_pen: 0.10 + 0.10 * a,
        v_drag: 0.15 + 0.15 * a,
        curl_rate: 0.8 + 0.6 * a,
        swing_rate: 0.5 + 0.4 * a,
    }
}

/// Capacity of the perception delay line (1 kHz × the longest reaction time, plus margin).
const DELAY_LEN: usize = 1024;
/// Perceived force below this counts as "nothing felt" (N).
const TOUCH_N: f64 = 0.25;
/// Visual correction gain (1/s) and its largest error (m, rad).
const K_VISUAL: f64 = 0.3;
const VISUAL_ERR_MAX: f64 = 0.15;
/// Largest visual correction of the internal mapping model (m; twice that in rad).
const MODEL_CORRECTION_MAX: f64 = 0.05;
/// A strong push that does not move the bucket for this long is a hard-contact cue (s).
const STALL_CUE_S: f64 = 0.5;
/// The seen bucket speed: tip positions every 10 ms, displacement over 20 of them (0.2 s).
const SPEED_SAMPLE_S: f64 = 0.01;
const SPEED_RING: usize = 21;
/// The seen bucket path (tip r, z every `SPEED_SAMPLE_S`) kept for the stiffness cue: the longest
/// reaction time plus the cue's window, with margin.
const PATH_RING: usize = 128;
/// Stiffness cue: the felt force rise over this window (s) is compared with how far the bucket
/// was seen to move over the same (delayed) window.
pub const STIFF_WINDOW_S: f64 = 0.3;
/// … the rise must be at least this (N at the handle; tremor is ≈ 0.1 N) …
pub const STIFF_RISE_N: f64 = 0.2;
/// … on a felt force of at least this (N) …
pub const STIFF_MIN_FELT_N: f64 = 0.8;
/// … and the felt stiffness, rise per metre of seen bucket motion, at least this (N at the handle
/// per m of bucket; × s_f = 10 000 → 400 kN/m at the bucket). Soil felt through the coupling
/// stays below ≈ 20 N/m over such windows (it shears and the bucket keeps going).
pub const STIFF_N_PER_M: f64 = 40.0;

/// The simulated operator. A [`HapticDevice`]: `read` advances the person and the handle to
/// `t_s`, `display` is the force the handle pushes with and the bucket shown on the screen.
pub struct SimulatedOperator {
    cfg: OperatorConfig,
    d: Derived,
    mapping: Mapping,
    rng: Pcg64Mcg,
    // hand and handle
    p: [f64; 4],
    v: [f64; 4],
    goal: [f64; 4],
    goal_v: [f64; 4],
    tremor: [f64; 3],
    wander: [f64; 3],
    // what arrives from the device side
    force_n: [f64; 3],
    seen_pose: [f64; 4],
    seen_distal: bool,
    seen_valid: bool,
    scene: Scene,
    // perception
    felt: Vec<f64>,
    felt_head: usize,
    felt_count: usize,
    seen_tip: [f64; 4],
    seen_tip_prev: Option<[f64; 4]>,
    seen_speed: f64,
    // plan
    t: f64,
    phase: DigPhase,
    phase_t0: f64,
    resume: DigPhase,
    carrot: [f64; 4],
    carrot_v: [f64; 4],
    carrot_init: bool,
    intended_speed: f64,
    surface_est: f64,
    bottom_z: f64,
    z_cut: f64,
    speed_factor: f64,
    drag_start_r: f64,
    backoff_goal: [f64; 4],
    stall_s: f64,
    cue_armed: bool,
    peak_armed: bool,
    detect_until: f64,
    stats: OperatorStats,
    transitions: [(f64, DigPhase); MAX_TRANSITIONS],
    n_transitions: usize,
    model_offset: [f64; 4],
    dig_since_s: f64,
    stall_cue_s: f64,
    typical_felt_n: f64,
    typical_speed: f64,
    typical_init: bool,
    speed_ring: [[f64; 2]; SPEED_RING],
    speed_head: usize,
    speed_count: usize,
    speed_clock_s: f64,
    path_ring: [[f64; 2]; PATH_RING],
    path_count: usize,
}

/// Phase transitions kept for the summary (the first ones; later ones are counted only).
pub const MAX_TRANSITIONS: usize = 256;

#[inline]
fn ou(x: f64, a: f64, sigma: f64, xi: f64) -> f64 {
    a * x + sigma * (1.0 - a * a).sqrt() * xi
}

impl SimulatedOperator {
    /// A person with `cfg` using a handle mapped by `mapping` (only its scales and axes matter:
    /// the person steers by what it sees).
    pub fn new(cfg: &OperatorConfig, mapping: &MappingConfig) -> Result<Self, OperatorConfigError> {
        cfg.validate()?;
        let d = derive(cfg);
        Ok(Self {
            cfg: cfg.clone(),
            d,
            mapping: Mapping::new(mapping),
            rng: Pcg64Mcg::seed_from_u64(cfg.seed),
            p: [0.0; 4],
            v: [0.0; 4],
            goal: [0.0; 4],
            goal_v: [0.0; 4],
            tremor: [0.0; 3],
            wander: [0.0; 3],
            force_n: [0.0; 3],
            seen_pose: [0.0; 4],
            seen_distal: false,
            seen_valid: false,
            scene: Scene::default(),
            felt: vec![0.0; 3 * DELAY_LEN],
            felt_head: 0,
            felt_count: 0,
            seen_tip: [0.0; 4],
            seen_tip_prev: None,
            seen_speed: 0.0,
            t: f64::NAN,
            phase: DigPhase::Idle,
            phase_t0: 0.0,
            resume: DigPhase::Drag,
            carrot: [0.0; 4],
            carrot_v: [0.0; 4],
            carrot_init: false,
            intended_speed: 0.0,
            surface_est: cfg.task.ground_z_m,
            bottom_z: cfg.task.ground_z_m,
            z_cut: cfg.task.ground_z_m,
            speed_factor: 1.0,
            drag_start_r: cfg.task.start_r_m,
            backoff_goal: [0.0; 4],
            stall_s: 0.0,
            cue_armed: true,
            peak_armed: true,
            detect_until: f64::NEG_INFINITY,
            stats: OperatorStats::default(),
            transitions: [(0.0, DigPhase::Idle); MAX_TRANSITIONS],
            n_transitions: 0,
            model_offset: [0.0; 4],
            dig_since_s: 0.0,
            stall_cue_s: 0.0,
            typical_felt_n: 0.0,
            typical_speed: 0.0,
            typical_init: false,
            speed_ring: [[0.0; 2]; SPEED_RING],
            speed_head: 0,
            speed_count: 0,
            speed_clock_s: 0.0,
            path_ring: [[0.0; 2]; PATH_RING],
            path_count: 0,
        })
    }

    pub fn config(&self) -> &OperatorConfig {
        &self.cfg
    }

    /// What the person sees besides the bucket (fill, ground), from the simulator's display.
    pub fn set_scene(&mut self, scene: &Scene) {
        self.scene = *scene;
    }

    pub fn phase(&self) -> DigPhase {
        self.phase
    }

    /// The first [`MAX_TRANSITIONS`] phase changes `(time (s), phase entered)`.
    pub fn transitions(&self) -> &[(f64, DigPhase)] {
        &self.transitions[..self.n_transitions.min(MAX_TRANSITIONS)]
    }

    pub fn stats(&self) -> &OperatorStats {
        &self.stats
    }

    /// Handle pose `[x, y, z, roll]` (device frame).
    pub fn handle_pose(&self) -> [f64; 4] {
        self.p
    }

    /// Reaction time, back-off force and cut depth in use (derived or overridden).
    pub fn behaviour(&self) -> (f64, f64, f64) {
        (self.d.reaction_s, self.d.backoff_n, self.d.cut_m)
    }

    fn normal(&mut self) -> f64 {
        StandardNormal.sample(&mut self.rng)
    }

    /// The perceived handle force: the displayed force `reaction_s` ago.
    fn perceived(&self, dt: f64) -> [f64; 3] {
        let lag = ((self.d.reaction_s / dt.max(1e-4)).round() as usize)
            .min(DELAY_LEN - 1)
            .min(self.felt_count.saturating_sub(1));
        let i = (self.felt_head + DELAY_LEN - lag) % DELAY_LEN;
        [self.felt[3 * i], self.felt[3 * i + 1], self.felt[3 * i + 2]]
    }

    fn perceived_at(&self, dt: f64, extra_s: f64) -> f64 {
        let lag = (((self.d.reaction_s + extra_s) / dt.max(1e-4)).round() as usize)
            .min(DELAY_LEN - 1)
            .min(self.felt_count.saturating_sub(1));
        let i = (self.felt_head + DELAY_LEN - lag) % DELAY_LEN;
        (self.felt[3 * i].powi(2) + self.felt[3 * i + 1].powi(2) + self.felt[3 * i + 2].powi(2)).sqrt()
    }

    /// Tip pose from the seen control-point pose.
    fn tip_of(&self, cp: &[f64; 4]) -> [f64; 4] {
        if self.seen_distal {
            *cp
        } else {
            let (s, c) = cp[3].sin_cos();
            [cp[0], cp[1] - self.cfg.task.a4_m * c, cp[2] - self.cfg.task.a4_m * s, cp[3]]
        }
    }

    /// Control-point pose and velocity of a tip pose and velocity.
    fn control_point_of(&self, tip: &[f64; 4], tip_v: &[f64; 4]) -> ([f64; 4], [f64; 4]) {
        if self.seen_distal {
            (*tip, *tip_v)
        } else {
            let a4 = self.cfg.task.a4_m;
            let (s, c) = tip[3].sin_cos();
            (
                [tip[0], tip[1] + a4 * c, tip[2] + a4 * s, tip[3]],
                [tip_v[0], tip_v[1] - a4 * s * tip_v[3], tip_v[2] + a4 * c * tip_v[3], tip_v[3]],
            )
        }
    }

    fn enter(&mut self, phase: DigPhase) {
        if self.n_transitions < MAX_TRANSITIONS {
            self.transitions[self.n_transitions] = (self.t, phase);
        }
        self.n_transitions += 1;
        self.phase = phase;
        self.phase_t0 = self.t;
        self.stall_s = 0.0;
    }

    /// The phase's carrot goal and speed limits `[θ (rad/s), r, z (m/s), φ (rad/s)]`.
    fn phase_goal(&mut self) -> ([f64; 4], [f64; 4]) {
        let k = self.cfg.task;
        let d = self.d;
        let sf = self.speed_factor;
        let tip = self.seen_tip;
        let mv = [d.swing_rate, d.v_move, d.v_move, d.curl_rate];
        match self.phase {
            DigPhase::Idle | DigPhase::Done => (self.carrot, [0.0; 4]),
            DigPhase::Approach => ([k.trench_swing_rad, k.start_r_m, self.surface_est + k.hover_m, k.phi_dig_rad], mv),
            DigPhase::Penetrate => (
                [k.trench_swing_rad, tip[1] - 0.02, self.z_cut, k.phi_dig_rad],
                [d.swing_rate, 0.05, d.v_pen * sf, d.curl_rate * 0.5],
            ),
            DigPhase::Drag => (
                [k.trench_swing_rad, (self.drag_start_r - k.drag_length_m).max(k.end_r_m), self.z_cut, k.phi_dig_rad],
                [d.swing_rate, d.v_drag * sf, d.v_pen, d.curl_rate * 0.5],
            ),
            DigPhase::BackOff => (self.backoff_goal, [d.swing_rate, 0.15, 0.15, d.curl_rate]),
            DigPhase::Curl => (
                [k.trench_swing_rad, tip[1], self.z_cut + 0.15, k.phi_carry_rad],
                [d.swing_rate, 0.05, 0.08, d.curl_rate],
            ),
            DigPhase::Lift => ([k.trench_swing_rad, tip[1], k.ground_z_m + k.carry_height_m, k.phi_carry_rad], mv),
            DigPhase::SwingOut => ([k.pile_swing_rad, tip[1], k.ground_z_m + k.carry_height_m, k.phi_carry_rad], mv),
            DigPhase::Dump => ([k.pile_swing_rad, tip[1], k.ground_z_m + k.carry_height_m, k.phi_dump_rad], mv),
            DigPhase::SwingBack => {
                ([k.trench_swing_rad, k.start_r_m, k.ground_z_m + k.carry_height_m, k.phi_dig_rad], mv)
            }
            DigPhase::Retreat => {
                ([tip[0], tip[1], k.ground_z_m + k.carry_height_m, tip[3]], [0.0, 0.0, d.v_move * 0.5, 0.0])
            }
        }
    }

    fn near(a: &[f64; 4], b: &[f64; 4], lin: f64, ang: f64) -> bool {
        (a[0] - b[0]).abs() <= ang
            && (a[1] - b[1]).abs() <= lin
            && (a[2] - b[2]).abs() <= lin
            && (a[3] - b[3]).abs() <= ang
    }

    /// Phase transitions and force reactions.
    fn decide(&mut self, dt: f64) {
        let k = self.cfg.task;
        let in_phase = self.t - self.phase_t0;
        let felt = self.perceived(dt);
        let felt_mag = (felt[0] * felt[0] + felt[1] * felt[1] + felt[2] * felt[2]).sqrt();
        self.stats.max_felt_force_n = self.stats.max_felt_force_n.max(felt_mag);
        let digging = matches!(self.phase, DigPhase::Penetrate | DigPhase::Drag);
        // ---- force reactions
        // react only to force felt in this pass (what is perceived now was displayed a reaction
        // time ago: before that it is the approach's)
        if digging && self.t - self.dig_since_s >= self.d.reaction_s {
            let full = self.scene.bucket_fill.is_finite() && self.scene.bucket_fill > 0.8;
            let cue = match self.cfg.cue_rule {
                CueRule::Stiffness => self.stiffness_cue(dt, felt_mag, full),
                CueRule::Stall => self.stall_cue(dt, felt_mag, full),
            };
            if cue {
                self.hard_cue();
                return;
            }
            if felt_mag < 0.3 * self.d.backoff_n {
                self.cue_armed = true;
            }
            if self.peak_armed && felt_mag > self.d.backoff_n {
                self.peak_armed = false;
                self.stats.force_peaks += 1;
                self.start_backoff();
                return;
            }
            if felt_mag < 0.6 * self.d.backoff_n {
                self.peak_armed = true;
            }
        }
        // ---- transitions
        let tip = self.seen_tip;
        match self.phase {
            DigPhase::Idle => {
                if self.t >= self.cfg.engage_at_s && self.seen_valid {
                    // the clutch closes: this handle pose is the bucket the person sees
                    self.mapping.rehome(&self.p, &self.seen_pose);
                    self.goal = self.p;
                    self.model_offset = [0.0; 4];
                    // the carrot starts at the bucket the person sees
                    self.carrot = self.seen_tip;
                    self.carrot_init = true;
                    self.enter(DigPhase::Approach);
                }
            }
            DigPhase::Approach => {
                if self.scene.ground_z_m.is_finite() {
                    self.surface_est = self.scene.ground_z_m;
                }
                let goal = [k.trench_swing_rad, k.start_r_m, self.surface_est + k.hover_m, k.phi_dig_rad];
                if Self::near(&tip, &goal, 0.04, 0.08) {
                    let depth = (k.ground_z_m - self.bottom_z) + self.d.cut_m;
                    self.z_cut = k.ground_z_m - depth.min(k.max_depth_m);
                    self.speed_factor = 1.0;
                    self.dig_since_s = self.t;
                    self.enter(DigPhase::Penetrate);
                }
            }
            DigPhase::Penetrate => {
                if tip[2] <= self.z_cut + 0.02 || in_phase > 4.0 {
                    self.drag_start_r = tip[1];
                    self.enter(DigPhase::Drag);
                }
            }
            DigPhase::Drag => {
                let full = self.scene.bucket_fill.is_finite() && self.scene.bucket_fill >= 0.95;
                let end_r = (self.drag_start_r - k.drag_length_m).max(k.end_r_m);
                if self.seen_speed < 0.25 * self.intended_speed.max(0.02) && felt_mag > TOUCH_N {
                    self.stall_s += dt;
                } else {
                    self.stall_s = 0.0;
                }
                if full || tip[1] <= end_r + 0.03 || self.stall_s > 0.6 || in_phase > 12.0 {
                    self.bottom_z = self.bottom_z.min(tip[2]);
                    self.enter(DigPhase::Curl);
                }
            }
            DigPhase::BackOff => {
                if in_phase > 0.4 {
                    // continue shallower and slower
                    self.z_cut += 0.3 * self.d.cut_m;
                    self.z_cut = self.z_cut.min(self.surface_est - 0.02);
                    self.speed_factor = (self.speed_factor * 0.8).max(0.4);
                    // trying again: a new contact may give a new cue
                    self.cue_armed = true;
                    self.stall_cue_s = 0.0;
                    let r = self.resume;
                    self.enter(r);
                }
            }
            DigPhase::Curl => {
                if tip[3] <= k.phi_carry_rad + 0.1 || in_phase > 3.0 {
                    self.enter(DigPhase::Lift);
                }
            }
            DigPhase::Lift => {
                if tip[2] >= k.ground_z_m + k.carry_height_m - 0.05 {
                    self.enter(DigPhase::SwingOut);
                }
            }
            DigPhase::SwingOut => {
                if (tip[0] - k.pile_swing_rad).abs() < 0.05 {
                    self.enter(DigPhase::Dump);
                }
            }
            DigPhase::Dump => {
                let open = (tip[3] - k.phi_dump_rad).abs() < 0.1;
                if (open && in_phase > k.dump_time_s) || in_phase > k.dump_time_s + 3.0 {
                    self.enter(DigPhase::SwingBack);
                }
            }
            DigPhase::SwingBack => {
                if (tip[0] - k.trench_swing_rad).abs() < 0.05 {
                    self.stats.cycles_completed += 1;
                    self.surface_est = self.bottom_z;
                    if self.stats.cycles_completed >= k.cycles {
                        self.enter(DigPhase::Done);
                    } else {
                        self.enter(DigPhase::Approach);
                    }
                }
            }
            DigPhase::Retreat => {
                if tip[2] >= k.ground_z_m + k.carry_height_m - 0.05 || in_phase > 5.0 {
                    self.enter(DigPhase::Done);
                }
            }
            DigPhase::Done => {}
        }
    }

    /// A hard-contact cue: believed with the skill's probability; enough believed cues make a
    /// detection (and, with `stop_on_detection`, the retreat); otherwise the person backs off.
    fn hard_cue(&mut self) {
        self.stall_cue_s = 0.0;
        self.cue_armed = false;
        self.stats.hard_cues += 1;
        if self.stats.first_cue_s.is_none() {
            self.stats.first_cue_s = Some(self.t);
        }
        let u: f64 = self.rng.random();
        if u < self.d.belief {
            self.stats.believed_cues += 1;
            if self.stats.believed_cues >= self.d.cues_needed && self.stats.detection.is_none() {
                self.stats.detection = Some(Detection {
                    time_s: self.t,
                    cues: self.stats.believed_cues,
                    first_cue_s: self.stats.first_cue_s.unwrap_or(self.t),
                });
                self.detect_until = self.t + 0.1;
                if self.cfg.stop_on_detection {
                    self.enter(DigPhase::Retreat);
                    return;
                }
            }
        }
        self.start_backoff();
    }

    /// [`CueRule::Stiffness`]: the felt force rose by at least [`STIFF_RISE_N`] over the last
    /// [`STIFF_WINDOW_S`] (what is felt now was displayed a reaction time ago) while the bucket,
    /// seen over that same displayed window, moved less than rise / [`STIFF_N_PER_M`]: pushing
    /// on something that does not give way. Soil shears and the bucket keeps going; shaping that
    /// stalls the bucket in soil does so while the felt force levels off, not while it climbs.
    /// Counts the decision steps with a felt force ≥ [`STIFF_MIN_FELT_N`] that did not make a
    /// cue in [`CueBlocked`].
    fn stiffness_cue(&mut self, dt: f64, felt_mag: f64, full: bool) -> bool {
        if felt_mag < STIFF_MIN_FELT_N {
            return false;
        }
        let b = &mut self.stats.cue_blocked;
        if !self.cue_armed {
            b.disarmed += 1;
            return false;
        }
        if full {
            b.full += 1;
            return false;
        }
        let rise = felt_mag - self.perceived_at(dt, STIFF_WINDOW_S);
        let lag_a = (self.d.reaction_s / SPEED_SAMPLE_S).round() as usize;
        let lag_b = lag_a + (STIFF_WINDOW_S / SPEED_SAMPLE_S).round() as usize;
        // not seen for long enough yet (the ring holds the longest reaction time + the window)
        if rise < STIFF_RISE_N || self.path_count <= lag_b {
            self.stats.cue_blocked.no_rise += 1;
            return false;
        }
        let at = |lag: usize| self.path_ring[(self.path_count - 1 - lag) % PATH_RING];
        let (a, b) = (at(lag_a), at(lag_b));
        let moved_m = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
        if rise < STIFF_N_PER_M * moved_m {
            self.stats.cue_blocked.moving += 1;
            return false;
        }
        true
    }

    /// [`CueRule::Stall`], the earlier rule: a strong force (above half the tolerance) while the
    /// bucket stops although the hand is pushing — rising by 0.2 N within 0.2 s to above what
    /// digging felt like so far, or clearly larger than usual while the bucket goes clearly
    /// slower for [`STALL_CUE_S`]. Learns "what digging felt like" (3 s memory) outside those
    /// conditions (the stiffness rule learns nothing).
    fn stall_cue(&mut self, dt: f64, felt_mag: f64, full: bool) -> bool {
        let rise = felt_mag - self.perceived_at(dt, 0.2);
        let stopped = self.seen_speed < 0.3 * self.intended_speed.max(0.02);
        let strong = felt_mag > 0.5 * self.d.backoff_n;
        if strong {
            let b = &mut self.stats.cue_blocked;
            if !self.cue_armed {
                b.disarmed += 1;
            } else if full {
                b.full += 1;
            } else if !(stopped || (self.typical_init && self.seen_speed < 0.5 * self.typical_speed)) {
                b.moving += 1;
            } else if rise <= 0.2 && self.stall_cue_s + dt < STALL_CUE_S {
                b.no_rise += 1;
            }
        }
        let unusual = self.typical_init
            && felt_mag > 1.3 * self.typical_felt_n + 0.1
            && self.seen_speed < 0.5 * self.typical_speed;
        if strong && unusual && !full {
            self.stall_cue_s += dt;
        } else {
            self.stall_cue_s = 0.0;
            let a = (dt / 3.0).min(1.0);
            if self.typical_init {
                self.typical_felt_n += a * (felt_mag - self.typical_felt_n);
                self.typical_speed += a * (self.seen_speed - self.typical_speed);
            } else {
                self.typical_felt_n = felt_mag;
                self.typical_speed = self.seen_speed;
                self.typical_init = true;
            }
        }
        let above_typical = !self.typical_init || felt_mag > 1.3 * self.typical_felt_n + 0.1;
        let steep = rise > 0.2 && stopped && above_typical;
        self.cue_armed && strong && !full && (steep || self.stall_cue_s >= STALL_CUE_S)
    }

    fn start_backoff(&mut self) {
        self.resume = if self.phase == DigPhase::BackOff { self.resume } else { self.phase };
        let tip = self.seen_tip;
        // up and away from the direction of the drag (back out towards the start)
        self.backoff_goal = [tip[0], tip[1] + 0.04, tip[2] + 0.05, tip[3]];
        self.enter(DigPhase::BackOff);
    }

    /// Advance the carrot towards the phase goal (rate limited), not more than `max_lead`
    /// ahead of the seen tip.
    fn move_carrot(&mut self, dt: f64) {
        if self.phase == DigPhase::Idle {
            // nothing to aim at before the clutch closes (the display may not show the bucket yet)
            self.carrot_v = [0.0; 4];
            return;
        }
        if !self.carrot_init {
            self.carrot = self.seen_tip;
            self.carrot_init = true;
        }
        let (goal, speed) = self.phase_goal();
        let max_lead = [0.3, 0.2, 0.2, 0.5];
        let mut v = [0.0; 4];
        let mut sp2 = 0.0;
        for i in 0..4 {
            let lim = speed[i] * dt;
            let step = (goal[i] - self.carrot[i]).clamp(-lim, lim);
            let next = self.carrot[i] + step;
            // do not run ahead of what the bucket does
            let lead = next - self.seen_tip[i];
            let ok = lead.abs() <= max_lead[i] || (lead.abs() < (self.carrot[i] - self.seen_tip[i]).abs());
            if ok {
                self.carrot[i] = next;
                v[i] = step / dt;
            }
            if i == 1 || i == 2 {
                sp2 += v[i] * v[i];
            }
        }
        self.carrot_v = v;
        self.intended_speed = sp2.sqrt();
    }

    fn perceive(&mut self, dt: f64) {
        self.felt_head = (self.felt_head + 1) % DELAY_LEN;
        self.felt[3 * self.felt_head] = self.force_n[0];
        self.felt[3 * self.felt_head + 1] = self.force_n[1];
        self.felt[3 * self.felt_head + 2] = self.force_n[2];
        self.felt_count = (self.felt_count + 1).min(DELAY_LEN);
        if self.seen_valid {
            let tip = self.tip_of(&self.seen_pose);
            // the speed a person sees: the displacement over the last 0.2 s (a per-cycle
            // difference of a measured pose would be mostly sensor noise)
            self.speed_clock_s += dt;
            if self.speed_clock_s >= SPEED_SAMPLE_S || self.seen_tip_prev.is_none() {
                self.speed_clock_s = 0.0;
                self.speed_head = (self.speed_head + 1) % SPEED_RING;
                self.speed_ring[self.speed_head] = [tip[1], tip[2]];
                self.path_ring[self.path_count % PATH_RING] = [tip[1], tip[2]];
                self.path_count += 1;
                self.speed_count = (self.speed_count + 1).min(SPEED_RING);
                if self.speed_count > 1 {
                    let back = (self.speed_count - 1).min(SPEED_RING - 1);
                    let old = self.speed_ring[(self.speed_head + SPEED_RING - back) % SPEED_RING];
                    let d = ((tip[1] - old[0]).powi(2) + (tip[2] - old[1]).powi(2)).sqrt();
                    self.seen_speed = d / (back as f64 * SPEED_SAMPLE_S);
                }
            }
            self.seen_tip_prev = Some(tip);
            self.seen_tip = tip;
        }
    }

    /// The hand goal: where the person believes the handle must be for the control point to be
    /// at the carrot — its internal model of the mapping (the scales, and the offset learnt at
    /// engagement, when the handle's pose and the bucket it sees coincide) — plus a slow,
    /// bounded visual correction of that model from the difference between where the bucket
    /// should be and where it is seen. A position target, so a bucket held back (soil, an
    /// object, a workspace limit) is pushed with the coupling stretch to the carrot (which
    /// itself stays within `max_lead` of the bucket), never with a wound-up hand.
    fn move_hand_goal(&mut self, dt: f64) {
        if !self.carrot_init || matches!(self.phase, DigPhase::Idle) {
            self.goal_v = [0.0; 4];
            return;
        }
        let (cp, cp_v) = self.control_point_of(&self.carrot, &self.carrot_v);
        let mut target = [0.0; 4];
        for i in 0..4 {
            let e = (cp[i] - self.seen_pose[i]).clamp(-VISUAL_ERR_MAX, VISUAL_ERR_MAX);
            let lim = if i == 0 || i == 3 { 2.0 * MODEL_CORRECTION_MAX } else { MODEL_CORRECTION_MAX };
            self.model_offset[i] = (self.model_offset[i] + K_VISUAL * e * dt).clamp(-lim, lim);
            target[i] = cp[i] + self.model_offset[i];
        }
        self.goal = self.mapping.device_from_task(&target);
        self.goal_v = self.mapping.device_velocity(&cp_v);
    }

    fn integrate_hand(&mut self, dt: f64) {
        let h = self.cfg.hand;
        let k = h.stiffness_n_per_m;
        let b = 2.0 * h.damping_ratio * (k * h.mass_kg).sqrt();
        let a_t = (-dt / 0.02).exp();
        let a_w = (-dt / 1.0).exp();
        for i in 0..3 {
            let (x1, x2) = (self.normal(), self.normal());
            self.tremor[i] = ou(self.tremor[i], a_t, self.d.tremor_n, x1);
            self.wander[i] = ou(self.wander[i], a_w, self.d.wander_m, x2);
            let f = k * (self.goal[i] + self.wander[i] - self.p[i])
                + b * (self.goal_v[i] - self.v[i])
                + self.force_n[i]
                + self.tremor[i];
            // semi-implicit Euler, the damping implicit
            let f = f + b * self.v[i]; // the explicit part without the damping on v
            self.v[i] = (self.v[i] + dt * f / h.mass_kg) / (1.0 + dt * b / h.mass_kg);
            self.p[i] += dt * self.v[i];
        }
        let a_r = (dt / h.roll_time_constant_s).min(1.0);
        let roll_prev = self.p[3];
        self.p[3] += a_r * (self.goal[3] - self.p[3]);
        self.v[3] = (self.p[3] - roll_prev) / dt;
    }
}

impl HapticDevice for SimulatedOperator {
    fn read(&mut self, t_s: f64) -> DeviceSample {
        if !t_s.is_finite() {
            return DeviceSample::invalid();
        }
        if self.t.is_nan() {
            self.t = t_s;
        }
        let span = t_s - self.t;
        if span > 0.0 {
            // 1 ms sub-steps (a longer call is split, a shorter one is one step). A 1 ms tick
            // whose time stamps differ by 1 ms + rounding is one step, not two: the perception
            // delay lines count steps, so their length in time must not depend on rounding.
            let n = ((span / 1e-3 - 1e-6).ceil() as usize).clamp(1, 1000);
            let dt = span / n as f64;
            for _ in 0..n {
                self.t += dt;
                self.perceive(dt);
                self.decide(dt);
                self.move_carrot(dt);
                self.move_hand_goal(dt);
                self.integrate_hand(dt);
            }
        }
        let engaged = self.t >= self.cfg.engage_at_s;
        let mut b = if engaged { buttons::ENGAGE } else { 0 };
        if self.t < self.detect_until {
            b |= buttons::DETECT;
        }
        DeviceSample { pose: self.p, velocity: self.v, buttons: b, valid: true, task_space: false }
    }

    fn display(&mut self, display: &DeviceDisplay, _t_s: f64) {
        self.force_n = if display.force_n.iter().all(|v| v.is_finite()) { display.force_n } else { [0.0; 3] };
        if display.bucket_pose.iter().all(|v| v.is_finite()) && display.engaged {
            self.seen_pose = display.bucket_pose;
            self.seen_distal = display.distal;
            self.seen_valid = true;
        }
    }

    fn name(&self) -> &'static str {
        "simulated-operator"
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A person in the middle of a drag, fed a scripted display for `t_end_s` at 1 kHz: the
    /// handle force `force(t)` (along the device's y) and the bucket tip moving towards the
    /// machine at `speed(t)` (m/s) at a constant depth. Returns the operator afterwards and the
    /// time of the first hard-contact cue. The person's own phase logic runs (`decide`), the
    /// hand does not matter here.
    fn drag(
        rule: CueRule,
        t_end_s: f64,
        force: impl Fn(f64) -> f64,
        speed: impl Fn(f64) -> f64,
    ) -> (SimulatedOperator, Option<f64>) {
        // a person who tolerates 3 N before backing off (the force peaks stay out of the way)
        let cfg = OperatorConfig {
            seed: 7,
            cue_rule: rule,
            cues_to_detect: Some(100),
            backoff_force_n: Some(3.0),
            ..OperatorConfig::default()
        };
        let mut op = SimulatedOperator::new(&cfg, &MappingConfig::default()).unwrap();
        let dt = 1e-3;
        op.t = 0.0;
        op.phase = DigPhase::Drag;
        op.phase_t0 = 0.0;
        op.dig_since_s = 0.0;
        op.drag_start_r = 2.6;
        op.seen_distal = true;
        op.seen_valid = true;
        op.z_cut = -0.6;
        op.scene = Scene { bucket_fill: 0.2, ground_z_m: -0.356 };
        let mut r = 2.6;
        let mut first = None;
        let n = (t_end_s / dt) as usize;
        for _ in 0..n {
            let t = op.t + dt;
            r -= speed(t) * dt;
            op.seen_pose = [0.0, r, -0.6, 2.0];
            op.force_n = [0.0, force(t), 0.0];
            op.t = t;
            op.intended_speed = 0.2;
            op.perceive(dt);
            op.decide(dt);
            if first.is_none() && op.stats.hard_cues > 0 {
                first = Some(t);
            }
            if op.phase != DigPhase::Drag {
                // a back-off or the end of the drag: keep dragging for the test
                op.phase = DigPhase::Drag;
                op.phase_t0 = t;
            }
        }
        (op, first)
    }

    /// Soil felt through the coupling: a mean push with slow ±0.3 N swings (the soil shearing)
    /// and a faster ripple.
    fn soil(t: f64) -> f64 {
        1.3 + 0.3 * (2.0 * std::f64::consts::PI * 0.7 * t).sin() + 0.05 * (2.0 * std::f64::consts::PI * 9.0 * t).sin()
    }

    #[test]
    fn stiffness_cue_fires_on_a_stiff_contact_while_the_bucket_still_creeps() {
        // drag through soil for 3 s, then the bucket meets something that does not give way:
        // it creeps on at 1 cm/s while the felt force climbs 1.2 N/s (from the soil's level)
        let hit = 3.0;
        let force = |t: f64| if t < hit { soil(t) } else { soil(hit) + 1.2 * (t - hit) };
        let speed = |t: f64| if t < hit { 0.15 } else { 0.01 };
        let (op, first) = drag(CueRule::Stiffness, 4.0, force, speed);
        let first = first.unwrap_or_else(|| panic!("no cue: {:?}", op.stats));
        // not before the contact could be felt (reaction 0.225 s), and within the window after
        let (reaction, _, _) = op.behaviour();
        assert!(first >= hit + reaction, "cue at {first} s, contact at {hit} s");
        assert!(first <= hit + reaction + STIFF_WINDOW_S + 0.05, "cue at {first} s, contact at {hit} s");
        assert_eq!((op.stats.hard_cues, op.stats.force_peaks), (1, 0), "{:?}", op.stats);
    }

    #[test]
    fn stiffness_cue_does_not_fire_in_soil() {
        // 20 s of soil at drag speed (the swings rise 0.2 N in ≈ 0.2 s, with the bucket moving)
        let (op, first) = drag(CueRule::Stiffness, 20.0, soil, |_| 0.15);
        assert_eq!(first, None, "{:?}", op.stats);
        assert!(op.stats.cue_blocked.moving > 100, "the soil's rises were judged: {:?}", op.stats.cue_blocked);
        // the same force rise as on the object, but the bucket goes on at drag speed: soil
        let hit = 3.0;
        let ramp = |t: f64| if t < hit { soil(t) } else { soil(hit) + 1.2 * (t - hit).min(0.6) };
        let (op, first) = drag(CueRule::Stiffness, 6.0, ramp, |_| 0.15);
        assert_eq!(first, None, "{:?}", op.stats);
    }

    #[test]
    fn a_shaped_bucket_stalling_in_soil_is_no_cue_for_the_stiffness_rule_but_was_for_the_stall_rule() {
        // impedance shaping stalls the bucket in soil: the felt force builds from 1.0 to 2.0 N
        // over 2 s as the bucket fills and goes deeper, the bucket stops at the end of it, and
        // then it stands with the force level — the earlier rule took that for an object (a
        // strong push on a stopped bucket, well above the usual)
        let ripple = |t: f64| 0.02 * (2.0 * std::f64::consts::PI * 9.0 * t).sin();
        let stall = 4.0;
        let force = |t: f64| {
            if t < stall {
                1.0 + 0.2 * (2.0 * std::f64::consts::PI * 0.7 * t).sin() + ripple(t)
            } else {
                1.0 + 0.2 * (2.0 * std::f64::consts::PI * 0.7 * stall).sin() + 0.5 * (t - stall).min(2.0) + ripple(t)
            }
        };
        let speed = |t: f64| if t < stall + 1.7 { 0.15 } else { 0.15 * (1.0 - (t - stall - 1.7) / 0.3).max(0.0) };
        let (stiff, first) = drag(CueRule::Stiffness, 8.0, force, speed);
        assert_eq!(first, None, "{:?}", stiff.stats);
        let (old, first) = drag(CueRule::Stall, 8.0, force, speed);
        let first = first.unwrap_or_else(|| panic!("the stall rule fires on the stalled bucket: {:?}", old.stats));
        assert!(first > stall, "{first}");
    }

    #[test]
    fn the_cue_is_deterministic() {
        let hit = 3.0;
        let force = |t: f64| if t < hit { soil(t) } else { soil(hit) + 1.2 * (t - hit) };
        let speed = |t: f64| if t < hit { 0.15 } else { 0.01 };
        let (a, fa) = drag(CueRule::Stiffness, 4.0, force, speed);
        let (b, fb) = drag(CueRule::Stiffness, 4.0, force, speed);
        assert_eq!((fa, a.stats), (fb, b.stats));
    }

    #[test]
    fn a_tick_of_one_millisecond_plus_rounding_is_one_step() {
        // time stamps k · 1 ms differ by 1 ms ± rounding; each call must be one 1 ms step so the
        // perception delay lines (counted in steps) keep their length in time
        let cfg = OperatorConfig::default();
        let mut op = SimulatedOperator::new(&cfg, &MappingConfig::default()).unwrap();
        for k in 0..5000u64 {
            op.read(k as f64 * 1e-3);
        }
        // 4 999 steps of 1 ms, not more (the head of the force delay line counts them)
        assert_eq!(op.felt_head, 4999 % DELAY_LEN);
        assert!((op.t - 4.999).abs() < 1e-9);
    }

    #[test]
    fn the_cue_rule_reads_from_toml() {
        let c: OperatorConfig = toml::from_str("cue_rule = \"stall\"").unwrap();
        assert_eq!(c.cue_rule, CueRule::Stall);
        assert_eq!(OperatorConfig::default().cue_rule, CueRule::Stiffness);
        assert!(toml::from_str::<OperatorConfig>("cue_rule = \"guess\"").is_err());
    }
}
