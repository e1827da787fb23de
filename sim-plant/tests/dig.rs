//! The dig scenario on both plant levels (issue 4, "What it must show", plant side): the soil's
//! force acts on the bucket of the reduced and the hifi plant, the load cells measure it, a
//! bucket held still in the soil does not accelerate, the volume balances over full dig cycles,
//! and the hifi dig cycle removes soil at the thesis's rate with forces of its order.
//! (The soil model's own laws are tested in `soil/tests`.)

mod common;

use common::*;
use henre_machine::{ControlPoint, Machine};
use henre_runlog::csv::{LogRecord, read_log};
use henre_shared_types::{SensorFrame, sensor_bits, valve_limits};
use henre_sim_plant::dig::{self, DigController, DigParams, DigPhase, DigRunOptions, DigScript, DigSummary};
use henre_sim_plant::soil::{Soil, SoilConfig};
use henre_sim_plant::{Plant, Regulator};

const LEVELS: [(&str, &str); 2] = [("reduced", "none"), ("hifi", "all")];

fn dig_plant(spec: &str, params: &DigParams) -> Plant {
    let start = dig::start_actuators(&machine(), params).unwrap();
    plant_with(spec, Regulator::ElectroProportional, |c| c.initial.actuators = Some(start))
}

/// Soil whose trench sector is behind the machine: the same script in free air.
fn air() -> Soil {
    let mut c = SoilConfig::default();
    c.ground.trench_swing_rad = 3.0;
    Soil::new(&c, &machine()).unwrap()
}

fn soil() -> Soil {
    Soil::new(&SoilConfig::default(), &machine()).unwrap()
}

/// Runs `duration` s of the default script, returns the summary and every tick of the log.
fn run(spec: &str, soil: &mut Soil, duration: f64, name: &str) -> (DigSummary, Vec<LogRecord>) {
    let params = DigParams::default();
    let mut p = dig_plant(spec, &params);
    let dir = std::env::temp_dir().join(format!("henre-dig-test-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let log = dir.join("log.csv");
    let o = DigRunOptions {
        duration_s: duration,
        log: Some(log.clone()),
        plot: None,
        trench_plot: None,
        title: name.into(),
    };
    let s = dig::run_dig(&mut p, soil, &params, &o).unwrap();
    let rows = read_log(&log).unwrap().records;
    let _ = std::fs::remove_dir_all(&dir);
    (s, rows)
}

fn phase_of(params: &DigParams, t: f64) -> DigPhase {
    let s = DigScript::new(params, &soil());
    s.phase_at(t).1
}

fn cyl_force(m: &Machine, r: &LogRecord, j: usize) -> f64 {
    let c = m.cylinder(
        [henre_machine::CylinderId::Boom, henre_machine::CylinderId::Stick, henre_machine::CylinderId::Bucket][j - 1],
    );
    c.cap_area_m2 * r.sensors.cap_pressure_pa[j] - c.rod_area_m2 * r.sensors.rod_pressure_pa[j]
}

/// One full cycle on each level: the bucket meets soil during the penetrate and drag phases,
/// the force of several kN acts on the arm (the cylinder forces differ from the same script in
/// free air by the soil force through the Jacobian), the bucket fills, dumps onto the pile and
/// removed = bucket + pile at every logged tick.
#[test]
fn one_dig_cycle_on_both_levels_loads_the_arm_and_balances_the_volume() {
    let m = machine();
    let params = DigParams::default();
    let t_cycle = params.cycle_s();
    for (level, spec) in LEVELS {
        let (s, rows) = run(spec, &mut soil(), t_cycle, level);
        let (_, air_rows) = run(spec, &mut air(), t_cycle, &format!("{level}-air"));
        assert_eq!(s.cycles, 1, "{level}");
        assert_eq!(s.ik_failures, 0, "{level}");
        // the truth carries the ground under the tip (what the simulator's display shows): known
        // on every tick, never above the untouched surface, and lowered by the cut somewhere
        let surface = SoilConfig::default().ground.surface_z_m;
        assert!(rows[1..].iter().all(|r| r.truth.ground_known == 1), "{level}");
        assert!(rows[1..].iter().all(|r| r.truth.ground_z_under_tip_m <= surface + 1e-9), "{level}");
        assert!(rows.iter().any(|r| r.truth.ground_z_under_tip_m < surface - 0.05), "{level}: no cut seen");
        assert!(air_rows[1..].iter().all(|r| r.truth.ground_known == 1), "{level}: the trench is elsewhere, the ground is still there");
        assert_eq!(s.input_faults, 0, "{level}");
        assert!(s.removed_m3 > 0.03, "{level}: removed {}", s.removed_m3);
        assert!(s.bucket_m3 < 1e-6 && (s.pile_m3 - s.removed_m3).abs() < 1e-9, "{level}: dumped: {s:?}");
        assert!(s.cycle_fill_m3[0] > 0.03, "{level}: filled {:?}", s.cycle_fill_m3);
        let mut max_bal: f64 = 0.0;
        for r in &rows {
            let t = r.truth;
            max_bal = max_bal.max((t.removed_volume_m3 - t.bucket_volume_m3 - t.pile_volume_m3).abs());
        }
        assert!(max_bal < 1e-9, "{level}: volume balance {max_bal} m³");
        // the soil's force acts on the plant: during the drag, the stick cylinder (which drags
        // the bucket in) pushes harder than in free air; the difference is of the soil force's
        // order (the lever of the stick cylinder is shorter than the tip's: > 1×)
        let drag: Vec<(&LogRecord, &LogRecord)> = rows
            .iter()
            .zip(&air_rows)
            .filter(|(r, _)| phase_of(&params, r.time_s) == DigPhase::Drag && r.truth.soil_contact == 1)
            .collect();
        assert!(drag.len() > 1000, "{level}: {} drag ticks in soil", drag.len());
        let n = drag.len() as f64;
        let f_soil = drag.iter().map(|(r, _)| r.truth.bucket_force[0].hypot(r.truth.bucket_force[1])).sum::<f64>() / n;
        let df_stick = drag.iter().map(|(r, a)| (cyl_force(&m, r, 2) - cyl_force(&m, a, 2)).abs()).sum::<f64>() / n;
        assert!(f_soil > 1500.0, "{level}: mean drag force {f_soil} N");
        assert!(df_stick > f_soil, "{level}: stick cylinder force change {df_stick} N vs soil force {f_soil} N");
        let air_peak =
            air_rows.iter().map(|r| r.truth.bucket_force[0].hypot(r.truth.bucket_force[1])).fold(0.0, f64::max);
        assert_eq!(air_peak, 0.0, "{level}: the air run never touches soil");
    }
}

/// The load cells (2-axis pin at C3 + link GH, Eq. 5.39–5.43) measure the digging force: the
/// environment force reconstructed from the three readings and the bucket's weight equals the
/// true force on the bucket at every tick in the soil (sensor noise off, below the 20 kN range).
#[test]
fn load_cells_measure_the_digging_force() {
    let m = machine();
    for (level, spec) in [("reduced", "none"), ("hifi", "all,-sensor_noise")] {
        let (_, rows) = run(spec, &mut soil(), 8.0, &format!("lc-{level}"));
        let w = m.links[3].mass_kg * henre_machine::GRAVITY_M_S2;
        let mut n = 0;
        let mut peak: f64 = 0.0;
        for r in rows.iter().filter(|r| r.truth.soil_contact == 1) {
            let lc = r.sensors.load_cell_n;
            if r.sensors.valid & sensor_bits::LOAD_CELL == 0 || lc.iter().any(|v| v.abs() > 19_000.0) {
                continue;
            }
            let q = r.truth.joint_position;
            let pins = m.bucket_pins(&q).unwrap();
            // stick frame → r–z (the reflection of the plant's load-cell model, its own inverse)
            let (s23, c23) = (q[1] + q[2]).sin_cos();
            let pin_rz = [-(lc[0] * c23 + lc[1] * s23), -lc[0] * s23 + lc[1] * c23];
            // pin = link + weight + environment (force of the bucket on the pin)
            let env = [pin_rz[0] - lc[2] * pins.gh_unit[0], pin_rz[1] - lc[2] * pins.gh_unit[1] + w];
            let truth = [-r.truth.bucket_force[0], -r.truth.bucket_force[1]];
            let err = (env[0] - truth[0]).hypot(env[1] - truth[1]);
            let f = truth[0].hypot(truth[1]);
            assert!(err < 1.0 + 1e-3 * f, "{level} at {} s: load cells {env:?} vs truth {truth:?}", r.time_s);
            peak = peak.max(f);
            n += 1;
        }
        assert!(n > 2000 && peak > 2000.0, "{level}: {n} ticks in soil, peak {peak} N");
    }
}

/// A bucket held still in the soil does not accelerate (no energy from nothing): penetrate
/// and drag for a while, then all spools neutral: the tip comes to rest and stays there; the
/// kinetic energy never rises above what it was when the valves closed.
#[test]
fn held_bucket_in_soil_does_not_accelerate() {
    let m = machine();
    let params = DigParams::default();
    for (level, spec) in [("reduced", "none"), ("hifi", "all,-sensor_noise,-leakage")] {
        let mut p = dig_plant(spec, &params);
        let mut sl = soil();
        let mut script = DigScript::new(&params, &sl);
        let mut ctl = DigController::new(&m, &params);
        let mut sensors = SensorFrame { position: p.actuators(), valid: sensor_bits::POSITION, ..Default::default() };
        let hold_at = 3.0;
        let mut ke_at_hold = 0.0;
        let mut ke_max_late: f64 = 0.0;
        let (mut speed_a, mut speed_b): (f64, f64) = (0.0, 0.0);
        let mut in_soil_late = true;
        let mut pos_late = Vec::new();
        for k in 0..7000 {
            let t = k as f64 * 1e-3;
            script.update(t, &sl);
            let v = if t < hold_at {
                ctl.voltages(&script.target(t), &script.target(t + 0.01), &sensors)
            } else {
                [valve_limits::SPOOL_NEUTRAL_V; 4]
            };
            let (s, truth) = p.step(&inputs(v, params.relief_voltage_v), true, &mut sl);
            sensors = s;
            if (t - hold_at).abs() < 0.5e-3 {
                ke_at_hold = p.kinetic_energy();
                assert!(truth.soil_contact == 1, "{level}: in the soil when the valves close");
            }
            if t > hold_at + 0.5 {
                ke_max_late = ke_max_late.max(p.kinetic_energy());
                in_soil_late &= truth.soil_contact == 1;
                let (_, jac) = m.forward_and_jacobian(&truth.joint_position, ControlPoint::Distal);
                let tv = jac.task_velocity(&truth.joint_velocity);
                let speed = tv[1].hypot(tv[2]);
                if t < hold_at + 1.5 {
                    speed_a = speed_a.max(speed);
                } else if t >= hold_at + 3.0 {
                    speed_b = speed_b.max(speed);
                    pos_late.push(m.forward(&truth.joint_position, ControlPoint::Distal));
                }
            }
        }
        // the soil force relaxes (the stiffness centre follows the still tip) and the arm
        // settles on its oil springs: a creep that only slows down
        assert!(in_soil_late, "{level}: the bucket stays in the soil");
        assert!(ke_max_late <= ke_at_hold + 1e-9, "{level}: KE {ke_max_late} J after the hold vs {ke_at_hold} J at it");
        assert!(speed_b <= 0.2 * speed_a + 1e-9, "{level}: tip speed {speed_a} → {speed_b} m/s while held");
        assert!(speed_b < 5e-4, "{level}: tip speed {speed_b} m/s 3 s after the hold");
        let (a, b) = (pos_late[0], pos_late[pos_late.len() - 1]);
        let drift = (b.r - a.r).hypot(b.z - a.z);
        assert!(drift < 1e-3, "{level}: the held tip drifts {drift} m in the last second");
    }
}

/// The hifi plant digs a trench at the thesis's scale: four cycles remove soil at
/// 0.2–0.4 m³/min (thesis: 0.26–0.34 for practiced operators), the digging force (penetrate
/// and drag) peaks at a few kN (thesis 3.3–6.2 kN), every bucket is dumped, the volume
/// balances, and the same seed gives the same result.
#[test]
fn hifi_dig_cycles_at_the_thesis_scale() {
    let params = DigParams::default();
    let dur = f64::from(params.cycles) * params.cycle_s();
    let (s, _) = run("all", &mut soil(), dur, "hifi-4");
    eprintln!("{s:#?}");
    assert_eq!(s.cycles, u64::from(params.cycles));
    assert!((0.2..0.4).contains(&s.productivity_m3_per_min), "{} m³/min", s.productivity_m3_per_min);
    let dig_peak =
        s.phase_force_peaks_n[DigPhase::Penetrate.index()].max(s.phase_force_peaks_n[DigPhase::Drag.index()]);
    assert!((2000.0..8000.0).contains(&dig_peak), "digging force peak {dig_peak} N");
    assert!(s.bucket_force_peak_n < 25_000.0, "overall peak {} N", s.bucket_force_peak_n);
    assert!(s.bucket_force_mean_in_soil_n > 1500.0, "mean force in soil {} N", s.bucket_force_mean_in_soil_n);
    assert!(s.cycle_fill_m3.iter().all(|&v| v > 0.03), "every cycle fills: {:?}", s.cycle_fill_m3);
    assert!(s.bucket_m3 < 1e-6, "last bucket dumped: {}", s.bucket_m3);
    assert!(s.volume_balance_error_m3.abs() < 1e-9);
    assert!(s.trench_depth_m > 0.4, "a trench was dug: {} m", s.trench_depth_m);
    let (again, _) = run("all", &mut soil(), dur, "hifi-4b");
    assert_eq!(again.removed_m3, s.removed_m3);
    assert_eq!(again.bucket_force_peak_n, s.bucket_force_peak_n);
}

/// The script's poses are validated: an unreachable dump or a bad number is an error that
/// names it, never a panic.
#[test]
fn dig_parameters_are_validated() {
    let m = machine();
    assert!(DigParams::default().validate(&m).is_ok());
    let bad = DigParams { cut_depth_m: f64::NAN, ..DigParams::default() };
    assert!(bad.validate(&m).unwrap_err().to_string().contains("cut_depth_m"));
    let far = DigParams { dump_r_m: 2.9, carry_z_m: 1.4, ..DigParams::default() };
    let e = far.validate(&m).unwrap_err().to_string();
    assert!(e.contains("not reachable"), "{e}");
    let mut p = DigParams::default();
    p.phase_s[1] = 0.0;
    assert!(p.validate(&m).unwrap_err().to_string().contains("phase_s.drag"));
}

/// The controller tracks the script in free air on both levels: a few centimetres on average,
/// never more than 15 cm.
#[test]
fn the_script_is_tracked_in_free_air() {
    let m = machine();
    let params = DigParams::default();
    for (level, spec) in LEVELS {
        let mut p = dig_plant(spec, &params);
        let mut sl = air();
        let script = DigScript::new(&params, &sl);
        let mut ctl = DigController::new(&m, &params);
        let mut sensors = SensorFrame { position: p.actuators(), valid: sensor_bits::POSITION, ..Default::default() };
        let mut err_sum = 0.0;
        let mut n = 0.0;
        let mut err_max: f64 = 0.0;
        let mut phase_max = [0.0f64; 7];
        for k in 0..(params.cycle_s() * 1000.0) as usize {
            let t = k as f64 * 1e-3;
            let target = script.target(t);
            let v = ctl.voltages(&target, &script.target(t + 0.01), &sensors);
            let (s, truth) = p.step(&inputs(v, params.relief_voltage_v), true, &mut sl);
            sensors = s;
            let tip = m.forward(&truth.joint_position, ControlPoint::Distal);
            let e = (tip.r - target.r).hypot(tip.z - target.z);
            err_sum += e;
            n += 1.0;
            err_max = err_max.max(e);
            let ph = script.phase_at(t).1.index();
            phase_max[ph] = phase_max[ph].max(e);
        }
        eprintln!("{level}: per-phase max tracking error {phase_max:?} m");
        let mean = err_sum / n;
        eprintln!("{level}: tip tracking error mean {mean} m, max {err_max} m");
        assert!(mean < 0.05, "{level}: mean tracking error {mean} m");
        // the lag peaks where the script asks for the most flow (drag at full reach, swing,
        // dump: turning the bucket moves the tip by a4 = 0.47 m per rad of lag)
        for ph in DigPhase::ALL {
            assert!(phase_max[ph.index()] < 0.15, "{level}: {} error {} m", ph.name(), phase_max[ph.index()]);
        }
    }
}

/// λ (Eq. 6.10) on the plant: with a small bucket that fills early in the drag, the soil can no
/// longer relieve tangentially, the force on the bucket builds well above the empty-bucket drag
/// force until the hydraulics stall (the tip stops although the script keeps pulling and the
/// stick's loaded port approaches the supply pressure).
#[test]
fn full_bucket_force_builds_until_the_hydraulics_stall() {
    let m = machine();
    // teeth first: the drag runs along −e_t (φ near π − δ), where the soil relieves only
    // tangentially (T_rt) — the relief that λ stops
    let params = DigParams {
        r_far_m: 2.65,
        r_near_m: 2.3,
        dig_phi_rad: 2.6,
        cut_depth_m: 0.12,
        z_min_m: -0.5,
        ..DigParams::default()
    };
    // a small bucket (machine file [bucket] capacity_m3) that fills during the drag
    let small = m.with_bucket(henre_machine::BucketGeometry { capacity_m3: 0.008, ..m.bucket }).unwrap();
    for (level, spec) in [("reduced", "none"), ("hifi", "all,-sensor_noise")] {
        let mut sl = Soil::new(&SoilConfig::default(), &small).unwrap();
        // (only penetrate and drag are run: the rest of this script need not be reachable)
        let start = DigController::new(&m, &params).actuator_target(&params.start_pose()).unwrap();
        let mut p = plant_with(spec, Regulator::ElectroProportional, |c| c.initial.actuators = Some(start));
        let script = DigScript::new(&params, &sl);
        let mut ctl = DigController::new(&m, &params);
        let mut sensors = SensorFrame { position: p.actuators(), valid: sensor_bits::POSITION, ..Default::default() };
        let t_end = params.phase_s[0] + params.phase_s[1];
        let (mut before, mut n_before): (f64, f64) = (0.0, 0.0);
        let mut t_full = f64::NAN;
        let mut peak_after: f64 = 0.0;
        let mut r_late = Vec::new();
        let mut p_margin_late: f64 = f64::INFINITY;
        for k in 0..(t_end * 1000.0) as usize {
            let t = k as f64 * 1e-3;
            let v = ctl.voltages(&script.target(t), &script.target(t + 0.01), &sensors);
            let (s, truth) = p.step(&inputs(v, params.relief_voltage_v), true, &mut sl);
            sensors = s;
            let f = truth.bucket_force[0].hypot(truth.bucket_force[1]);
            let drag = t >= params.phase_s[0];
            if truth.bucket_volume_m3 >= small.bucket.capacity_m3 - 1e-12 {
                if t_full.is_nan() {
                    t_full = t;
                }
                peak_after = peak_after.max(f);
            } else if drag && truth.soil_contact == 1 {
                before += f;
                n_before += 1.0;
            }
            if t > t_end - 0.5 {
                r_late.push(m.forward(&truth.joint_position, ControlPoint::Distal).r);
                // the stick drags in (cylinder extends): its cap side is the loaded port
                p_margin_late = p_margin_late.min(s.supply_pressure_pa - s.cap_pressure_pa[2]);
            }
        }
        let mean_before = before / n_before.max(1.0);
        eprintln!(
            "{level}: full at {t_full} s, empty drag {mean_before} N, after {peak_after} N, P_s − P_c3 {p_margin_late} Pa"
        );
        assert!(t_full < t_end - 1.0, "{level}: the small bucket fills during the drag ({t_full} s)");
        assert!(n_before > 100.0, "{level}: dragged before filling");
        assert!(peak_after > 2.0 * mean_before, "{level}: force builds: {peak_after} N vs {mean_before} N empty");
        let speed = (r_late[0] - r_late[r_late.len() - 1]) / 0.5;
        let script_speed = (params.r_far_m - params.r_near_m) / params.phase_s[1];
        assert!(speed < 0.15 * script_speed, "{level}: stalled: {speed} m/s vs the script's {script_speed} m/s");
        assert!(p_margin_late < 1.5e6, "{level}: the stick's loaded port near P_s: margin {p_margin_late} Pa");
    }
}
