//! Shared helpers for the soil tests: kinematic drives of the tip.
#![allow(dead_code)]

pub use henre_machine::Machine;
use henre_soil::{BucketGeometry, Soil, SoilConfig, SoilWrench, TipKinematics};

/// The bucket the soil tests dig with: the JD 47 machine file's.
pub fn bucket() -> BucketGeometry {
    Machine::jd47().bucket
}

pub const GROUND: f64 = -0.356;
pub const DT: f64 = 1e-3;

/// Bucket angle at which the bucket frame lines up with (r, z): e_t = +r, e_n = +z.
pub fn phi_aligned(cfg: &SoilConfig) -> f64 {
    std::f64::consts::PI - cfg.impedance.delta_rad
}

/// One sample of a drive.
#[derive(Debug, Clone, Copy)]
pub struct Sample {
    pub t: f64,
    pub tip: TipKinematics,
    pub w: SoilWrench,
    pub v_load: f64,
}

/// Straight-line drive of (r, z) at constant velocity with fixed θ and φ.
pub fn line(
    soil: &mut Soil,
    start: [f64; 2],
    vel: [f64; 2],
    theta: f64,
    phi: f64,
    time_s: f64,
    dt: f64,
) -> Vec<Sample> {
    let n = (time_s / dt).round() as usize;
    (0..n)
        .map(|k| {
            let t = k as f64 * dt;
            let tip = TipKinematics::new(
                [theta, start[0] + vel[0] * t, start[1] + vel[1] * t, phi],
                [0.0, vel[0], vel[1], 0.0],
            );
            let w = soil.step(&tip, dt);
            Sample { t, tip, w, v_load: soil.bucket_m3() }
        })
        .collect()
}

/// Drive along a path given as a function of time returning (pose, rate).
pub fn path(soil: &mut Soil, f: impl Fn(f64) -> TipKinematics, time_s: f64, dt: f64) -> Vec<Sample> {
    let n = (time_s / dt).round() as usize;
    (0..n)
        .map(|k| {
            let t = k as f64 * dt;
            let tip = f(t);
            let w = soil.step(&tip, dt);
            Sample { t, tip, w, v_load: soil.bucket_m3() }
        })
        .collect()
}

/// Work done on the bucket along a drive (J): Σ P_k dt with the power at each sample.
pub fn work(samples: &[Sample], dt: f64, part: impl Fn(&SoilWrench) -> henre_soil::Wrench) -> f64 {
    samples.iter().map(|s| part(&s.w).power_w(&s.tip) * dt).sum()
}
