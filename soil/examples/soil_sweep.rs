//! Force levels of the default soil under simple kinematic bucket motions — the numbers behind
//! the parameter choices in `docs/soil.md`.
//!
//! `cargo run -p henre-soil --release --example soil_sweep`
//!
//! The bucket tip is driven kinematically at 1 kHz (no plant): a penetration, drags at several
//! depths and bucket angles, and a crude stall-limited dig cycle (speed falls linearly to zero
//! as the resisting force reaches F_stall = 5 kN, the boom+stick limit at 12 MPa, SPEC §1) to
//! put the productivity on the thesis's scale (0.26–0.34 m³/min).

use henre_machine::Machine;
use henre_soil::{Soil, SoilConfig, TipKinematics, bucket_axes};

const DT: f64 = 1e-3;
const GROUND: f64 = -0.356;

struct Stats {
    peak_n: f64,
    mean_n: f64,
    shears: u64,
    fill_m3: f64,
}

/// Drive the tip along `vel` (r, z) at bucket angle `phi` from `start` for `time_s`.
fn drive(soil: &mut Soil, start: [f64; 2], vel: [f64; 2], phi: f64, time_s: f64) -> Stats {
    let n = (time_s / DT) as usize;
    let (mut peak, mut sum, mut cnt) = (0.0f64, 0.0, 0usize);
    let s0 = soil.shear_count();
    for k in 0..n {
        let t = k as f64 * DT;
        let tip =
            TipKinematics::new([0.0, start[0] + vel[0] * t, start[1] + vel[1] * t, phi], [0.0, vel[0], vel[1], 0.0]);
        let w = soil.step(&tip, DT);
        if w.in_soil {
            let f = w.total().planar_force_n();
            peak = peak.max(f);
            sum += f;
            cnt += 1;
        }
    }
    Stats { peak_n: peak, mean_n: sum / cnt.max(1) as f64, shears: soil.shear_count() - s0, fill_m3: soil.bucket_m3() }
}

/// A stall-limited drag: commanded speed `v_cmd` along `dir`, scaled by (1 − F_resist/F_stall).
/// Runs until the bucket is full, or the operator gives up (speed under 20 % of the command for
/// 0.5 s: time to curl), or `t_max` passes; returns (time, peak, mean force, distance).
fn stall_drag(
    soil: &mut Soil,
    start: [f64; 2],
    dir: [f64; 2],
    v_cmd: f64,
    phi: f64,
    t_max: f64,
) -> (f64, f64, f64, f64) {
    let f_stall = 5000.0;
    let mut p = start;
    let mut v = 0.0;
    let (mut peak, mut sum, mut cnt, mut dist) = (0.0f64, 0.0, 0usize, 0.0);
    let mut t = 0.0;
    let mut slow_s = 0.0;
    while t < t_max && soil.bucket_m3() < soil.capacity_m3() - 1e-9 && slow_s < 0.5 {
        let tip = TipKinematics::new([0.0, p[0], p[1], phi], [0.0, v * dir[0], v * dir[1], 0.0]);
        let w = soil.step(&tip, DT);
        let f = w.total();
        let resist = -(f.f_r_n * dir[0] + f.f_z_n * dir[1]);
        v = v_cmd * (1.0 - resist / f_stall).clamp(0.0, 1.0);
        p = [p[0] + v * dir[0] * DT, p[1] + v * dir[1] * DT];
        dist += v * DT;
        slow_s = if v < 0.2 * v_cmd && t > 0.2 { slow_s + DT } else { 0.0 };
        if w.in_soil {
            peak = peak.max(f.planar_force_n());
            sum += f.planar_force_n();
            cnt += 1;
        }
        t += DT;
    }
    (t, peak, sum / cnt.max(1) as f64, dist)
}

fn main() {
    let mut cfg = SoilConfig::default();
    // Quick what-ifs: SOIL_K, SOIL_TRT, SOIL_TRN, SOIL_S override k, T_rt, T_rn, S.
    let env = |name: &str| std::env::var(name).ok().and_then(|v| v.parse::<f64>().ok());
    if let Some(v) = env("SOIL_K") {
        cfg.impedance.stiffness_n_per_m = v;
    }
    if let Some(v) = env("SOIL_TRT") {
        cfg.impedance.t_rt_s = v;
    }
    if let Some(v) = env("SOIL_TRN") {
        cfg.impedance.t_rn_s = v;
    }
    if let Some(v) = env("SOIL_S") {
        cfg.impedance.shear_strength_pa = v;
    }
    cfg.validate().expect("overrides out of range");
    let delta = cfg.impedance.delta_rad;
    let phi_tangential = std::f64::consts::PI - delta; // e_t = +r: a drag inwards runs along −e_t
    println!("default impedance: {:?}", cfg.impedance);
    let (et, en) = bucket_axes(phi_tangential, delta);
    println!("phi = {phi_tangential:.3} rad: e_t = {et:.3?}, e_n = {en:.3?}");

    println!("\n# penetration straight down at 0.1 m/s for 3 s from the surface");
    for phi in [phi_tangential, 2.0, 1.2] {
        let mut soil = Soil::new(&cfg, &Machine::jd47()).unwrap();
        let s = drive(&mut soil, [2.2, GROUND + 0.01], [0.0, -0.1], phi, 3.0);
        println!(
            "phi {phi:.2}: peak {:.0} N, mean {:.0} N, shears {}, fill {:.4} m3",
            s.peak_n, s.mean_n, s.shears, s.fill_m3
        );
    }

    println!("\n# drag inwards (−r) at constant depth, 0.2 m/s, until full or 6 s");
    for depth in [0.1, 0.15, 0.2, 0.3] {
        for phi in [phi_tangential, 2.0, 1.2] {
            let mut soil = Soil::new(&cfg, &Machine::jd47()).unwrap();
            // Sink in first (0.5 s), then drag.
            drive(&mut soil, [2.8, GROUND + 0.01], [0.0, -(depth + 0.01) / 0.5], phi, 0.5);
            let mut peak = 0.0f64;
            let (mut sum, mut cnt) = (0.0, 0);
            let mut full_at = None;
            let n = (6.0 / DT) as usize;
            for k in 0..n {
                let t = k as f64 * DT;
                let tip = TipKinematics::new([0.0, 2.8 - 0.2 * t, GROUND - depth, phi], [0.0, -0.2, 0.0, 0.0]);
                let w = soil.step(&tip, DT);
                if full_at.is_none() {
                    let f = w.total().planar_force_n();
                    peak = peak.max(f);
                    sum += f;
                    cnt += 1;
                    if soil.bucket_m3() >= soil.capacity_m3() - 1e-12 {
                        full_at = Some(t);
                    }
                }
            }
            println!(
                "depth {depth:.2} m, phi {phi:.2}: until full peak {peak:.0} N, mean {:.0} N, full after {}",
                sum / cnt.max(1) as f64,
                full_at.map_or("never".into(), |t| format!("{t:.2} s"))
            );
        }
    }

    println!("\n# stall-limited dig: sink 0.25 s, drag inwards at 0.3 m/s commanded (F_stall 5 kN) until full");
    for depth in [0.15, 0.2, 0.25] {
        for phi in [phi_tangential, 2.0] {
            let mut soil = Soil::new(&cfg, &Machine::jd47()).unwrap();
            drive(&mut soil, [2.7, GROUND + 0.01], [0.0, -(depth + 0.01) / 0.25], phi, 0.25);
            let (t, peak, mean, dist) = stall_drag(&mut soil, [2.7, GROUND - depth], [-1.0, 0.0], 0.3, phi, 20.0);
            // Rest of the cycle (curl, lift, swing, dump, return) ≈ 8 s for a practiced operator.
            let cycle = 0.25 + t + 8.0;
            println!(
                "depth {depth:.2}, phi {phi:.2}: fill {:.3} m3 in {t:.2} s over {dist:.2} m, peak {peak:.0} N, mean {mean:.0} N → {:.3} m3/min at a {cycle:.1} s cycle",
                soil.bucket_m3(),
                soil.bucket_m3() / cycle * 60.0
            );
        }
    }
}
