//! The metrics of one simulated-operator trench (§7.3, Tables 7.4–7.6), accumulated tick by
//! tick from what the plant's ground truth, the planner's feedback and the haptic display show.
//! One piece of code for both ways a trench is dug: the in-process trial
//! ([`crate::dig::run_trial`]) feeds it live, `henre dig` through the processes feeds it from the
//! recording and the processes' summaries.
//!
//! Per tick ([`TrenchTick`]): the true bucket force ‖(F_r, F_z)‖ and the soil/object contact
//! flags, β of the planner, the displayed handle force and whether the handle is engaged, and the
//! operator's [`DigPhase`]. At the end ([`TrenchOutcome`]): the soil's contact episodes and
//! removed volume, the operator's counters. See [`TrialMetrics`] for the definitions.

use henre_haptic::operator::DigPhase;
use serde::Serialize;

/// One trial's metrics (the `henre dig --json` contract plus details).
#[derive(Clone, Debug, Default, Serialize)]
pub struct TrialMetrics {
    pub controller: String,
    pub seed: u64,
    pub plant: String,
    pub duration_s: f64,
    pub cycles_completed: u32,
    pub object_largest_peak_n: f64,
    pub object_all_peaks_mean_n: f64,
    pub object_hits: u32,
    pub digging_peak_mean_n: f64,
    pub digging_force_mean_n: f64,
    pub passes: u32,
    pub removed_m3: f64,
    pub productivity_m3_per_min: f64,
    pub haptic_force_mean_n: f64,
    pub detected: bool,
    pub detection_time_s: Option<f64>,
    pub first_contact_s: Option<f64>,
    pub beta_rz_mean_in_soil: f64,
    pub planner_faults: u64,
    /// The planner's faults by kind `[sensor, command, kinematics]`.
    pub planner_fault_kinds: [u64; 3],
    pub wall_seconds: f64,
}

/// Per-tick series (every 10th tick) for the figure.
#[derive(Clone, Debug, Default)]
pub struct TrialSeries {
    pub t: Vec<f64>,
    pub force_true_n: Vec<f64>,
    pub force_estimate_n: Vec<f64>,
    pub object_force_n: Vec<f64>,
    pub beta_rz: Vec<f64>,
    pub beta_phi: Vec<f64>,
    pub haptic_force_n: Vec<f64>,
    pub tip_r: Vec<f64>,
    pub tip_z: Vec<f64>,
}

/// What one tick shows.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TrenchTick {
    /// Time of the tick (s).
    pub time_s: f64,
    /// True force of the bucket on soil and objects `[F_r, F_z]` (N).
    pub bucket_force_rz_n: [f64; 2],
    /// The bucket is in soil / touches a buried object.
    pub soil_contact: bool,
    pub object_contact: bool,
    /// Magnitude of the contact force on buried objects (N).
    pub object_force_n: f64,
    /// The planner's impedance-shaping factors β `[(r, z), φ]`.
    pub beta: [f64; 2],
    /// The planner's estimate F̂_e `[F_r, F_z]` (N).
    pub force_estimate_rz_n: [f64; 2],
    /// The force displayed on the handle (N, device frame).
    pub haptic_force_n: [f64; 3],
    /// The operator holds the handle engaged.
    pub engaged: bool,
    /// The operator's phase after this tick.
    pub phase: DigPhase,
    /// Bucket tip (r, z) (m), for the figure.
    pub tip_r_m: f64,
    pub tip_z_m: f64,
}

/// What is known at the end of a trench (soil, operator, planner).
#[derive(Clone, Debug, Default)]
pub struct TrenchOutcome {
    pub controller: String,
    pub seed: u64,
    pub plant: String,
    /// Length of the trial (s): the operator's Done, else the longest trial.
    pub duration_s: f64,
    pub cycles_completed: u32,
    /// Peak force of every contact episode on a buried object (N).
    pub episode_peaks_n: Vec<f64>,
    pub first_contact_s: Option<f64>,
    /// Soil removed from the trench (m³).
    pub removed_m3: f64,
    pub detection_time_s: Option<f64>,
    pub planner_fault_kinds: [u64; 3],
    pub wall_seconds: f64,
}

/// Keep every `SERIES_EVERY`th tick in the series.
pub const SERIES_EVERY: u64 = 10;

/// The per-tick accumulator (pure: no clock, no I/O).
#[derive(Clone, Debug, Default)]
pub struct TrenchMetrics {
    keep_series: bool,
    ticks: u64,
    hf_sum: f64,
    hf_n: u64,
    dig_sum: f64,
    dig_n: u64,
    beta_sum: f64,
    beta_n: u64,
    pass_peaks: Vec<f64>,
    in_pass: bool,
    series: TrialSeries,
}

impl TrenchMetrics {
    /// `keep_series`: keep every [`SERIES_EVERY`]th tick for the figure.
    pub fn new(keep_series: bool) -> Self {
        Self { keep_series, ..Self::default() }
    }

    /// Ticks pushed so far.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// One tick.
    ///
    /// - haptic force: mean ‖F_device‖ over the engaged ticks;
    /// - a pass starts when the phase enters penetrate/drag/back-off and ends when it leaves
    ///   them; its peak is the largest ‖(F_r, F_z)‖ in soil without object contact;
    /// - digging force and β: means over the ticks in soil without object contact.
    pub fn push(&mut self, t: &TrenchTick) {
        let f = t.bucket_force_rz_n[0].hypot(t.bucket_force_rz_n[1]);
        let h = t.haptic_force_n;
        let hf = (h[0] * h[0] + h[1] * h[1] + h[2] * h[2]).sqrt();
        if t.engaged {
            self.hf_sum += hf;
            self.hf_n += 1;
        }
        let digging = matches!(t.phase, DigPhase::Penetrate | DigPhase::Drag | DigPhase::BackOff);
        if digging && !self.in_pass {
            self.pass_peaks.push(0.0);
        }
        self.in_pass = digging;
        if t.soil_contact && !t.object_contact {
            self.dig_sum += f;
            self.dig_n += 1;
            self.beta_sum += t.beta[0];
            self.beta_n += 1;
            if self.in_pass
                && let Some(p) = self.pass_peaks.last_mut()
            {
                *p = p.max(f);
            }
        }
        if self.keep_series && self.ticks.is_multiple_of(SERIES_EVERY) {
            let s = &mut self.series;
            s.t.push(t.time_s);
            s.force_true_n.push(f);
            s.force_estimate_n.push(t.force_estimate_rz_n[0].hypot(t.force_estimate_rz_n[1]));
            s.object_force_n.push(t.object_force_n);
            s.beta_rz.push(t.beta[0]);
            s.beta_phi.push(t.beta[1]);
            s.haptic_force_n.push(hf);
            s.tip_r.push(t.tip_r_m);
            s.tip_z.push(t.tip_z_m);
        }
        self.ticks += 1;
    }

    /// The metrics of the trench with what is known at its end.
    pub fn finish(&self, o: &TrenchOutcome) -> TrialMetrics {
        let peaks = &o.episode_peaks_n;
        let largest = peaks.iter().copied().fold(0.0, f64::max);
        let all_mean = if peaks.is_empty() { 0.0 } else { peaks.iter().sum::<f64>() / peaks.len() as f64 };
        let passes: Vec<f64> = self.pass_peaks.iter().copied().filter(|p| *p > 0.0).collect();
        let mean = |s: f64, n: u64, empty: f64| if n > 0 { s / n as f64 } else { empty };
        TrialMetrics {
            controller: o.controller.clone(),
            seed: o.seed,
            plant: o.plant.clone(),
            duration_s: o.duration_s,
            cycles_completed: o.cycles_completed,
            object_largest_peak_n: largest,
            object_all_peaks_mean_n: all_mean,
            object_hits: peaks.len() as u32,
            digging_peak_mean_n: if passes.is_empty() { 0.0 } else { passes.iter().sum::<f64>() / passes.len() as f64 },
            digging_force_mean_n: mean(self.dig_sum, self.dig_n, 0.0),
            passes: passes.len() as u32,
            removed_m3: o.removed_m3,
            productivity_m3_per_min: if o.duration_s > 0.0 { o.removed_m3 / (o.duration_s / 60.0) } else { 0.0 },
            haptic_force_mean_n: mean(self.hf_sum, self.hf_n, 0.0),
            detected: o.detection_time_s.is_some(),
            detection_time_s: o.detection_time_s,
            first_contact_s: o.first_contact_s,
            beta_rz_mean_in_soil: mean(self.beta_sum, self.beta_n, 1.0),
            planner_faults: o.planner_fault_kinds.iter().sum(),
            planner_fault_kinds: o.planner_fault_kinds,
            wall_seconds: o.wall_seconds,
        }
    }

    /// The series kept (empty without `keep_series`).
    pub fn series(&self) -> &TrialSeries {
        &self.series
    }

    pub fn into_series(self) -> TrialSeries {
        self.series
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tick(phase: DigPhase, f_n: f64, soil: bool, object: bool) -> TrenchTick {
        TrenchTick {
            bucket_force_rz_n: [f_n, 0.0],
            soil_contact: soil,
            object_contact: object,
            beta: [0.5, 1.0],
            haptic_force_n: [0.0, 3.0, 4.0],
            engaged: true,
            phase,
            ..TrenchTick::default()
        }
    }

    #[test]
    fn passes_peaks_and_means() {
        let mut m = TrenchMetrics::new(true);
        // pass 1: peak 300 N in soil (the 900 N tick touches the object and does not count)
        m.push(&tick(DigPhase::Approach, 50.0, false, false));
        m.push(&tick(DigPhase::Penetrate, 100.0, true, false));
        m.push(&tick(DigPhase::Drag, 300.0, true, false));
        m.push(&tick(DigPhase::BackOff, 900.0, true, true));
        m.push(&tick(DigPhase::Curl, 700.0, true, false));
        // pass 2: peak 200 N; a pass without soil contact is not a pass
        m.push(&tick(DigPhase::Penetrate, 200.0, true, false));
        m.push(&tick(DigPhase::Lift, 0.0, false, false));
        m.push(&tick(DigPhase::Penetrate, 0.0, false, false));
        m.push(&TrenchTick { engaged: false, haptic_force_n: [100.0; 3], ..tick(DigPhase::Done, 0.0, false, false) });
        let o = TrenchOutcome {
            duration_s: 30.0,
            episode_peaks_n: vec![900.0, 500.0],
            removed_m3: 0.1,
            detection_time_s: Some(12.0),
            planner_fault_kinds: [1, 2, 3],
            ..TrenchOutcome::default()
        };
        let r = m.finish(&o);
        assert_eq!(r.passes, 2);
        assert_eq!(r.digging_peak_mean_n, 250.0);
        // in soil without object: 100, 300, 700, 200
        assert_eq!(r.digging_force_mean_n, 325.0);
        assert_eq!(r.beta_rz_mean_in_soil, 0.5);
        assert_eq!(r.haptic_force_mean_n, 5.0, "engaged ticks only");
        assert_eq!((r.object_largest_peak_n, r.object_all_peaks_mean_n, r.object_hits), (900.0, 700.0, 2));
        assert!((r.productivity_m3_per_min - 0.2).abs() < 1e-12);
        assert!(r.detected);
        assert_eq!(r.planner_faults, 6);
        assert_eq!(m.series().t.len(), 1, "every 10th tick");
    }

    #[test]
    fn empty_trench_has_neutral_metrics() {
        let r = TrenchMetrics::new(false).finish(&TrenchOutcome::default());
        assert_eq!((r.object_largest_peak_n, r.object_all_peaks_mean_n, r.passes), (0.0, 0.0, 0));
        assert_eq!(r.productivity_m3_per_min, 0.0, "zero duration is not a division by zero");
        assert_eq!(r.beta_rz_mean_in_soil, 1.0);
        assert!(!r.detected);
    }
}
