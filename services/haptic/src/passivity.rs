//! Time-domain passivity of the scaled teleoperator two-port (§7.5, Eq. 7.18–7.33): an
//! energy observer and the adaptive damping β1 (human port) and β2 (environment port) that
//! restore passivity when the observed energy goes negative.
//!
//! Scaled ("equivalent") port powers (Eq. 7.20–7.22), in backhoe units:
//! ```text
//! P′_h = v′_h · f′_h = s_v s_f (v_h · f_h)     v′_h = s_v v_h, f′_h = s_f f_h  (f_h: the operator's force on the handle)
//! P′_e = −v_e · f_e                             f_e: the force the machine exerts on the environment
//! V_s(t) = ∫₀ᵗ (P′_h + P′_e) dτ + V_s(0)        (Eq. 7.27)
//! ```
//! The environment port is either the end effector (v_e, F_e: Eq. 7.30, "V_se") or the
//! cylinders (ẏ, F_hydr: Eq. 7.29, "V_scyl"); [`EnvironmentPort`] builds both, the cylinder form
//! with optional gravity compensation and a friction *credit* ≤ 1 (friction dissipates, so
//! counting it is conservative; crediting more than the true friction would hide
//! non-passivity — never over-estimate friction, §7.5).
//!
//! Controller (Fig. 7.17, Eq. 7.28), the time-domain passivity scheme of Hannaford and Ryu,
//! once per cycle: with the un-damped port values of this cycle the observer predicts
//! W = V_s + (P′_h + P′_e) Δt. If W < 0 the deficit −W is dissipated in this same cycle:
//! a share α at the human port, β1 = α(−W)/(|v′_h|² Δt), applied as a damping force −β1 v′_h on
//! the handle (in backhoe units); the rest at the environment port, β2 = (1−α)(−W)/(|f_e|² Δt),
//! applied as a velocity reduction −β2 f_e of the machine's command. Then
//! V_s = W + β1 |v′_h|² Δt + β2 |f_e|² Δt ≥ 0 (unless β1, β2 hit their limits). During passive
//! operation β1 = β2 = 0. A caller that could not apply all of the damping (saturation, a port it
//! does not own) reports the difference with [`PassivityObserver::adjust`]; with
//! [`adjust_human`](PassivityObserver::adjust_human) / [`adjust_environment`](PassivityObserver::adjust_environment)
//! that energy is routed to the other port in the next cycle, and a β1 at `beta1_max` hands its
//! rest to β2 at once — so any split α ∈ [0, 1] can restore passivity while one port saturates.
//!
//! The observer is a pure component: the haptic interface runs it on the human port (it can
//! only apply β1), the planner can run it with the cylinder or end-effector power and apply β2.

use serde::{Deserialize, Serialize};

/// Observer and controller settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PassivityConfig {
    /// Run the controller (the observer always runs).
    pub enabled: bool,
    /// V_s(0) (J, scaled). Range [0, 1e4].
    pub initial_energy_j: f64,
    /// α: share of a deficit dissipated at the human port. Range [0, 1].
    pub human_share: f64,
    /// Largest β1 (N·s/m, backhoe units). Range [0, 1e7].
    pub beta1_max: f64,
    /// Largest β2 (m/(N·s)). Range [0, 1].
    pub beta2_max: f64,
    /// Below this |v′_h| (m/s) the human port cannot dissipate; the deficit goes to the other port.
    pub min_velocity_m_s: f64,
    /// Below this |f_e| (N) the environment port cannot dissipate.
    pub min_force_n: f64,
    /// β1 is applied by the caller (the haptic interface). `false` when the observer only books
    /// the human port's share as done by another component (the planner's observer, whose α part
    /// the haptic side's β1 dissipates): then no rest of β2 is handed to the human port.
    pub human_port_applied: bool,
    /// β2 is applied by the caller (one observer for both ports, e.g. a test's stand-in machine).
    /// `false` (default) in the haptic interface of the real system: the planner applies β2 from
    /// its own observer, so the interface's β2 output is not acted on and no rest of β1 is handed
    /// to it — β1 keeps its share even while the display saturates.
    pub environment_port_applied: bool,
}

impl Default for PassivityConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            initial_energy_j: 0.0,
            human_share: 0.5,
            beta1_max: 2.0e6,
            beta2_max: 1.0e-3,
            min_velocity_m_s: 1e-4,
            min_force_n: 1.0,
            human_port_applied: true,
            environment_port_applied: false,
        }
    }
}

impl PassivityConfig {
    pub fn validate(&self) -> Result<(), (&'static str, f64, &'static str)> {
        let checks: [(&'static str, f64, f64, f64, &'static str); 6] = [
            ("initial_energy_j", self.initial_energy_j, 0.0, 1e4, "[0, 1e4]"),
            ("human_share", self.human_share, 0.0, 1.0, "[0, 1]"),
            ("beta1_max", self.beta1_max, 0.0, 1e7, "[0, 1e7]"),
            ("beta2_max", self.beta2_max, 0.0, 1.0, "[0, 1]"),
            ("min_velocity_m_s", self.min_velocity_m_s, 0.0, 1.0, "[0, 1]"),
            ("min_force_n", self.min_force_n, 0.0, 1e4, "[0, 1e4]"),
        ];
        for (name, v, lo, hi, range) in checks {
            if !(v >= lo && v <= hi) {
                return Err((name, v, range));
            }
        }
        Ok(())
    }
}

/// The human port in backhoe units: v′_h and f′_h (the operator's force into the system).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct HumanPort {
    pub velocity: [f64; 4],
    pub force: [f64; 4],
}

impl HumanPort {
    /// From device-frame handle velocity (m/s) and the force the operator applies (N):
    /// v′_h = s_v v_h, f′_h = s_f f_h, so P′_h = s_v s_f P_h (Eq. 7.20).
    pub fn scaled(device_velocity: &[f64; 3], operator_force_n: &[f64; 3], s_v: f64, s_f: f64) -> Self {
        Self {
            velocity: [s_v * device_velocity[0], s_v * device_velocity[1], s_v * device_velocity[2], 0.0],
            force: [s_f * operator_force_n[0], s_f * operator_force_n[1], s_f * operator_force_n[2], 0.0],
        }
    }

    #[inline]
    pub fn power_w(&self) -> f64 {
        dot(&self.velocity, &self.force)
    }
}

/// The environment port: a velocity and the force the machine exerts on the environment.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct EnvironmentPort {
    pub velocity: [f64; 4],
    pub force: [f64; 4],
}

impl EnvironmentPort {
    /// End-effector form (Eq. 7.30): task velocity `[v_θ, ṙ, ż, φ̇]` and F_e `[F_θ, F_r, F_z, τ_φ]`.
    pub fn end_effector(velocity: [f64; 4], force: [f64; 4]) -> Self {
        Self { velocity, force }
    }

    /// Cylinder form (Eq. 7.29): rod speeds ẏ and hydraulic forces F_hydr, minus the gravity
    /// part (cylinder forces Ĝ/J, a storage element) and minus `friction_credit` × the friction
    /// estimate — but only where that estimate opposes the motion, and never more than
    /// |F_hydr| (so the credited friction never exceeds what the cylinder pushes).
    pub fn cylinder(
        rates: [f64; 4],
        hydraulic_force_n: [f64; 4],
        gravity_force_n: [f64; 4],
        friction_force_n: [f64; 4],
        friction_credit: f64,
    ) -> Self {
        let credit = friction_credit.clamp(0.0, 1.0);
        let mut force = [0.0; 4];
        for i in 0..4 {
            let mut ff = friction_force_n[i] * credit;
            if ff * rates[i] < 0.0 {
                ff = 0.0;
            }
            let lim = hydraulic_force_n[i].abs();
            ff = ff.clamp(-lim, lim);
            force[i] = hydraulic_force_n[i] - gravity_force_n[i] - ff;
        }
        Self { velocity: rates, force }
    }

    /// P′_e = −v_e · f_e (Eq. 7.19/7.21).
    #[inline]
    pub fn power_w(&self) -> f64 {
        -dot(&self.velocity, &self.force)
    }
}

#[inline]
fn dot(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]
}

/// One cycle's result.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct PassivityOutput {
    /// β1 (N·s/m): damping force −β1 v′_h at the human port.
    pub beta1: f64,
    /// β2 (m/(N·s)): velocity reduction −β2 f_e at the environment port.
    pub beta2: f64,
    /// W: the observed energy before the controller (J).
    pub observed_j: f64,
    /// V_s after the controller's dissipation (J).
    pub energy_j: f64,
    /// P′_h, P′_e (W).
    pub human_power_w: f64,
    pub env_power_w: f64,
}

/// Energy observer + passivity controller (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PassivityObserver {
    cfg: PassivityConfig,
    v_s: f64,
    min_v_s: f64,
    dissipated_j: f64,
    last: PassivityOutput,
    /// Damping a port could not apply last cycle (J), re-routed in the next one.
    human_cut_j: f64,
    env_cut_j: f64,
}

impl PassivityObserver {
    pub fn new(cfg: &PassivityConfig) -> Self {
        Self {
            cfg: *cfg,
            v_s: cfg.initial_energy_j,
            min_v_s: cfg.initial_energy_j,
            dissipated_j: 0.0,
            last: PassivityOutput::default(),
            human_cut_j: 0.0,
            env_cut_j: 0.0,
        }
    }

    pub fn config(&self) -> &PassivityConfig {
        &self.cfg
    }

    pub fn set_enabled(&mut self, on: bool) {
        self.cfg.enabled = on;
    }

    /// V_s now (J).
    pub fn energy_j(&self) -> f64 {
        self.v_s
    }

    /// Lowest V_s seen since the last reset (J).
    pub fn min_energy_j(&self) -> f64 {
        self.min_v_s
    }

    /// Energy dissipated by the controller since the last reset (J).
    pub fn dissipated_j(&self) -> f64 {
        self.dissipated_j
    }

    pub fn last(&self) -> &PassivityOutput {
        &self.last
    }

    /// V_s back to V_s(0) (a new engagement).
    pub fn reset(&mut self) {
        self.v_s = self.cfg.initial_energy_j;
        self.min_v_s = self.v_s;
        self.dissipated_j = 0.0;
        self.last = PassivityOutput::default();
        self.human_cut_j = 0.0;
        self.env_cut_j = 0.0;
    }

    /// One cycle of length `dt_s` with this cycle's un-damped port values. Non-finite input or
    /// a non-positive step leaves V_s unchanged and returns β = 0.
    pub fn step(&mut self, human: &HumanPort, env: &EnvironmentPort, dt_s: f64) -> PassivityOutput {
        let ph = human.power_w();
        let pe = env.power_w();
        if !(ph.is_finite() && pe.is_finite() && dt_s > 0.0 && dt_s.is_finite()) {
            self.last = PassivityOutput { energy_j: self.v_s, observed_j: self.v_s, ..PassivityOutput::default() };
            return self.last;
        }
        let w = self.v_s + (ph + pe) * dt_s;
        let mut out =
            PassivityOutput { observed_j: w, human_power_w: ph, env_power_w: pe, ..PassivityOutput::default() };
        let mut v = w;
        if self.cfg.enabled && w < 0.0 {
            let deficit = -w;
            let vh2 = dot(&human.velocity, &human.velocity);
            let fe2 = dot(&env.force, &env.force);
            let h_ok = vh2.sqrt() > self.cfg.min_velocity_m_s;
            let e_ok = fe2.sqrt() > self.cfg.min_force_n;
            let share = match (h_ok, e_ok) {
                (true, true) => self.cfg.human_share,
                (true, false) => 1.0,
                (false, true) => 0.0,
                (false, false) => 0.0,
            };
            let mut to_h = share * deficit;
            let mut to_e = deficit - to_h;
            // what a port could not dissipate last cycle (its caller's `adjust_*`) is the other
            // port's now, if that one can act: with one port saturated (the display's force limit,
            // a rod-speed limit) the split alone would leave V_s negative cycle after cycle
            if e_ok && self.cfg.environment_port_applied {
                let moved = self.human_cut_j.min(to_h);
                to_h -= moved;
                to_e += moved;
            }
            if h_ok && self.cfg.human_port_applied {
                let moved = self.env_cut_j.min(to_e);
                to_e -= moved;
                to_h += moved;
            }
            self.human_cut_j = 0.0;
            self.env_cut_j = 0.0;
            // a β at its limit hands the rest of its share to the other port at once
            let cap1 = if h_ok { self.cfg.beta1_max * vh2 * dt_s } else { 0.0 };
            let cap2 = if e_ok { self.cfg.beta2_max * fe2 * dt_s } else { 0.0 };
            let (mut d1, mut d2) = (to_h.min(cap1), to_e.min(cap2));
            let (rest1, rest2) = (to_h - d1, to_e - d2);
            if self.cfg.environment_port_applied {
                d2 = (d2 + rest1).min(cap2);
            }
            if self.cfg.human_port_applied {
                d1 = (d1 + rest2).min(cap1);
            }
            if h_ok {
                out.beta1 = d1 / (vh2 * dt_s);
            }
            if e_ok {
                out.beta2 = d2 / (fe2 * dt_s);
            }
            let diss = (out.beta1 * vh2 + out.beta2 * fe2) * dt_s;
            self.dissipated_j += diss;
            v = w + diss;
        }
        self.v_s = v;
        self.min_v_s = self.min_v_s.min(v);
        out.energy_j = v;
        self.last = out;
        out
    }

    /// [`adjust`](Self::adjust) for damping the human port could not apply (β1 cut off by the
    /// display's force limit): the next deficit goes that much to the environment port first.
    pub fn adjust_human(&mut self, delta_j: f64) {
        self.adjust(delta_j);
        if delta_j.is_finite() && delta_j < 0.0 {
            self.human_cut_j += -delta_j;
        }
    }

    /// [`adjust`](Self::adjust) for damping the environment port could not apply (β2 cut off by
    /// a speed limit): the next deficit goes that much to the human port first.
    pub fn adjust_environment(&mut self, delta_j: f64) {
        self.adjust(delta_j);
        if delta_j.is_finite() && delta_j < 0.0 {
            self.env_cut_j += -delta_j;
        }
    }

    /// Correct V_s by `delta_j` (J): the actual dissipation differed from what `step` assumed
    /// (negative when part of the damping could not be applied).
    pub fn adjust(&mut self, delta_j: f64) {
        if delta_j.is_finite() {
            self.v_s += delta_j;
            self.dissipated_j += delta_j;
            self.min_v_s = self.min_v_s.min(self.v_s);
            self.last.energy_j = self.v_s;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn passive_exchange_accumulates_and_needs_no_damping() {
        let mut o = PassivityObserver::new(&PassivityConfig { enabled: true, ..Default::default() });
        // the operator pushes (power in), the machine does less work on the environment
        let h = HumanPort { velocity: [0.0, 0.1, 0.0, 0.0], force: [0.0, 1000.0, 0.0, 0.0] };
        let e = EnvironmentPort::end_effector([0.0, 0.1, 0.0, 0.0], [0.0, 600.0, 0.0, 0.0]);
        for _ in 0..100 {
            let out = o.step(&h, &e, 1e-3);
            assert_eq!((out.beta1, out.beta2), (0.0, 0.0));
        }
        assert!((o.energy_j() - 100.0 * (100.0 - 60.0) * 1e-3).abs() < 1e-9);
    }

    #[test]
    fn deficit_is_dissipated_in_the_same_cycle_and_split() {
        let cfg = PassivityConfig { enabled: true, human_share: 0.5, ..Default::default() };
        let mut o = PassivityObserver::new(&cfg);
        // the environment port returns energy: P′_e = −v_e·f_e > 0 … and the handle moves
        // against the force it feels: the system gives energy to the operator, P′_h < 0
        let h = HumanPort { velocity: [0.0, 0.2, 0.0, 0.0], force: [0.0, -3000.0, 0.0, 0.0] };
        let e = EnvironmentPort::end_effector([0.0, 0.05, 0.0, 0.0], [0.0, 2000.0, 0.0, 0.0]);
        let out = o.step(&h, &e, 1e-3);
        assert!(out.observed_j < 0.0);
        assert!(out.beta1 > 0.0 && out.beta2 > 0.0);
        assert!(out.energy_j.abs() < 1e-12, "{out:?}");
        // half each: β1 |v|² = β2 |f|²
        assert!((out.beta1 * 0.04 - out.beta2 * 4.0e6).abs() < 1e-9);
        // with the controller off the observer only watches
        let mut off = PassivityObserver::new(&PassivityConfig::default());
        let out = off.step(&h, &e, 1e-3);
        assert!(out.energy_j < 0.0 && out.beta1 == 0.0 && out.beta2 == 0.0);
    }

    #[test]
    fn cylinder_port_never_credits_more_friction_than_is_there() {
        // friction estimate with the wrong sign or larger than the hydraulic force is not credited
        let e = EnvironmentPort::cylinder(
            [0.0, 0.1, -0.1, 0.0],
            [0.0, 500.0, 800.0, 0.0],
            [0.0; 4],
            [0.0, 2000.0, 300.0, 0.0],
            1.0,
        );
        assert_eq!(e.force[1], 0.0); // credited at most |F_hydr| = 500
        assert_eq!(e.force[2], 800.0); // +300 while retracting: not a dissipation, not credited
        let half = EnvironmentPort::cylinder(
            [0.0, 0.1, 0.0, 0.0],
            [0.0, 5000.0, 0.0, 0.0],
            [0.0, 1000.0, 0.0, 0.0],
            [0.0, 400.0, 0.0, 0.0],
            0.5,
        );
        assert_eq!(half.force[1], 5000.0 - 1000.0 - 200.0);
    }

    #[test]
    fn non_finite_input_leaves_the_state() {
        let mut o =
            PassivityObserver::new(&PassivityConfig { enabled: true, initial_energy_j: 1.0, ..Default::default() });
        let h = HumanPort { velocity: [f64::NAN; 4], force: [0.0; 4] };
        let out = o.step(&h, &EnvironmentPort::default(), 1e-3);
        assert_eq!((out.beta1, out.beta2, o.energy_j()), (0.0, 0.0, 1.0));
    }
}
