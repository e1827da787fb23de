//! The haptic interface: mapping (velocity scale 25, re-home / clutch without a jump, wrist or
//! tip, rate mode, swing in rate mode), the displayed force (scale, saturation with direction
//! kept, centring spring) and bad input.

use henre_haptic::config::{ModeName, PointName};
use henre_haptic::device::{DeviceSample, buttons};
use henre_haptic::{HapticConfig, HapticInterface};
use henre_shared_types::{HapticFeedback, MotionMode, SampleHeader, ServiceId, haptic_flags};

fn handle(pose: [f64; 4], engaged: bool) -> DeviceSample {
    DeviceSample {
        pose,
        velocity: [f64::NAN; 4],
        buttons: if engaged { buttons::ENGAGE } else { 0 },
        valid: true,
        task_space: false,
    }
}

fn feedback(bucket: [f64; 4], force: [f64; 4]) -> HapticFeedback {
    HapticFeedback {
        header: SampleHeader::new(ServiceId::Planner),
        coupling_force: force,
        bucket_pose: bucket,
        beta: [1.0, 1.0],
        ..HapticFeedback::default()
    }
}

const BUCKET: [f64; 4] = [0.1, 2.0, 0.3, 1.1];

#[test]
fn engaging_maps_the_handle_to_the_bucket_and_scales_motion_by_25() {
    let mut h = HapticInterface::new(&HapticConfig::default()).unwrap();
    let fb = feedback(BUCKET, [0.0; 4]);
    h.offer_feedback(&fb, 0.0);
    let p0 = [0.03, -0.02, 0.05, 0.2];
    let out = h.step(&handle(p0, true), 0.0);
    assert_eq!(out.command.task_position, BUCKET, "engaging makes no jump");
    assert_eq!(out.command.mode, MotionMode::Position as u32);
    assert!(out.command.flags & haptic_flags::ENGAGED != 0 && out.command.flags & haptic_flags::DISTAL == 0);
    // 1 cm up (+y) and 1 cm away from the operator (−z) moves the wrist 25 cm up and out
    h.offer_feedback(&fb, 0.001);
    let out = h.step(&handle([p0[0], p0[1] + 0.01, p0[2] - 0.01, p0[3]], true), 0.001);
    let x = out.command.task_position;
    assert!((x[1] - (BUCKET[1] + 0.25)).abs() < 1e-12 && (x[2] - (BUCKET[2] + 0.25)).abs() < 1e-12, "{x:?}");
    // the differentiated velocity is scaled as well: 10 m/s at the handle... filtered, positive
    assert!(out.command.task_velocity[1] > 0.0 && out.command.task_velocity[2] > 0.0);
    assert_eq!(out.command.device_pose[1], p0[1] + 0.01);
}

#[test]
fn clutch_reengages_without_a_jump() {
    let mut h = HapticInterface::new(&HapticConfig::default()).unwrap();
    let mut bucket = BUCKET;
    let mut t = 0.0;
    h.offer_feedback(&feedback(bucket, [0.0; 4]), t);
    h.step(&handle([0.0; 4], true), t);
    t += 0.001;
    h.offer_feedback(&feedback(bucket, [0.0; 4]), t);
    let moved = h.step(&handle([0.0, 0.02, 0.0, 0.0], true), t);
    assert!((moved.command.task_position[2] - (BUCKET[2] + 0.5)).abs() < 1e-12);
    bucket[2] += 0.5; // the machine got there
    // release, move the handle back down 4 cm (indexing, like lifting a mouse), engage again
    t += 0.001;
    h.offer_feedback(&feedback(bucket, [0.0; 4]), t);
    let free = h.step(&handle([0.0, -0.02, 0.0, 0.0], false), t);
    assert_eq!(free.command.mode, MotionMode::Hold as u32);
    assert_eq!(free.command.flags & haptic_flags::ENGAGED, 0);
    assert_eq!(free.display.force_n, [0.0; 3]);
    t += 0.001;
    h.offer_feedback(&feedback(bucket, [0.0; 4]), t);
    let back = h.step(&handle([0.0, -0.02, 0.0, 0.0], true), t);
    assert_eq!(back.command.task_position, bucket, "re-engaging keeps the bucket where it is");
    t += 0.001;
    h.offer_feedback(&feedback(bucket, [0.0; 4]), t);
    let up = h.step(&handle([0.0, -0.01, 0.0, 0.0], true), t);
    assert!((up.command.task_position[2] - (bucket[2] + 0.25)).abs() < 1e-12);
    assert_eq!(h.stats().engagements, 2);
}

#[test]
fn tip_control_sets_the_distal_flag() {
    let cfg = HapticConfig { control_point: PointName::Tip, force_feedforward: true, ..Default::default() };
    let mut h = HapticInterface::new(&cfg).unwrap();
    let out = h.step(&handle([0.0; 4], true), 0.0);
    assert!(out.command.flags & haptic_flags::DISTAL != 0 && out.display.distal);
    assert!(out.command.flags & haptic_flags::FORCE_FEEDFORWARD != 0);
    assert_eq!(out.command.flags & haptic_flags::PASSIVITY, 0);
}

#[test]
fn coupling_force_is_scaled_to_the_device_and_saturated_with_its_direction() {
    let mut h = HapticInterface::new(&HapticConfig::default()).unwrap();
    // 10 kN outwards (+r) and 5 kN down: −z and −y on the device, 1 N and 0.5 N
    h.offer_feedback(&feedback(BUCKET, [0.0, 10_000.0, -5_000.0, 300.0]), 0.0);
    let out = h.step(&handle([0.0; 4], true), 0.0);
    let f = out.display.force_n;
    assert!((f[2] + 1.0).abs() < 1e-9 && (f[1] + 0.5).abs() < 1e-9 && f[0].abs() < 1e-12, "{f:?}");
    assert!(!out.display.saturated);
    // 100 kN: limited to 3.3 N, same direction
    h.offer_feedback(&feedback(BUCKET, [0.0, 80_000.0, -40_000.0, 0.0]), 0.001);
    let out = h.step(&handle([0.0; 4], true), 0.001);
    let f = out.display.force_n;
    let m = (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt();
    assert!((m - 3.3).abs() < 1e-9 && out.display.saturated, "{f:?}");
    assert!((f[2] / f[1] - 2.0).abs() < 1e-9, "direction kept: {f:?}");
    assert_eq!(h.stats().saturated_cycles, 1);
}

#[test]
fn stale_or_invalid_feedback_displays_nothing() {
    let mut h = HapticInterface::new(&HapticConfig::default()).unwrap();
    h.offer_feedback(&feedback(BUCKET, [0.0, 10_000.0, 0.0, 0.0]), 0.0);
    assert!(h.step(&handle([0.0; 4], true), 0.0).display.force_n[2] != 0.0);
    // 0.2 s later without news: no force
    assert_eq!(h.step(&handle([0.0; 4], true), 0.2).display.force_n, [0.0; 3]);
    let mut bad = feedback(BUCKET, [0.0, f64::NAN, 0.0, 0.0]);
    h.offer_feedback(&bad, 0.2);
    bad.beta = [2.0, 1.0];
    h.offer_feedback(&bad, 0.2);
    assert_eq!(h.stats().invalid_feedback, 2);
    assert_eq!(h.step(&handle([0.0; 4], true), 0.201).display.force_n, [0.0; 3]);
}

#[test]
fn a_bad_device_sample_disengages_safely() {
    let mut h = HapticInterface::new(&HapticConfig::default()).unwrap();
    h.offer_feedback(&feedback(BUCKET, [0.0, 10_000.0, 0.0, 0.0]), 0.0);
    h.step(&handle([0.0; 4], true), 0.0);
    for (k, s) in [
        handle([f64::NAN, 0.0, 0.0, 0.0], true),
        DeviceSample { velocity: [f64::INFINITY; 4], ..handle([0.0; 4], true) },
        DeviceSample::invalid(),
    ]
    .iter()
    .enumerate()
    {
        let t = 0.001 * (k + 1) as f64;
        h.offer_feedback(&feedback(BUCKET, [0.0, 10_000.0, 0.0, 0.0]), t);
        let out = h.step(s, t);
        assert_eq!(out.command.mode, MotionMode::Hold as u32);
        assert_eq!(out.command.flags & haptic_flags::ENGAGED, 0);
        assert!(out.command.validate().is_ok(), "the command stays a valid sample: {:?}", out.command);
        assert_eq!(out.display.force_n, [0.0; 3]);
    }
    assert_eq!(h.stats().invalid_samples, 3);
}

#[test]
fn rate_mode_integrates_the_displacement_and_displays_a_centring_spring() {
    let cfg = HapticConfig { mode: ModeName::Rate, ..Default::default() };
    let mut h = HapticInterface::new(&cfg).unwrap();
    h.offer_feedback(&feedback(BUCKET, [0.0; 4]), 0.0);
    let c = [0.0, 0.0, 0.0, 0.0];
    let out = h.step(&handle(c, true), 0.0);
    assert_eq!(out.command.mode, MotionMode::Rate as u32);
    assert_eq!(out.command.task_velocity, [0.0; 4]);
    // 4.2 cm away from the operator (−z): ṙ = 12.5 · (0.042 − 0.002) = 0.5 m/s
    let mut last = out;
    for k in 1..=1000 {
        let t = k as f64 * 1e-3;
        h.offer_feedback(&feedback(BUCKET, [0.0; 4]), t);
        last = h.step(&handle([0.0, 0.0, -0.042, 0.0], true), t);
    }
    assert!((last.command.task_velocity[1] - 0.5).abs() < 1e-12, "{:?}", last.command.task_velocity);
    assert!(
        (last.command.task_position[1] - (BUCKET[1] + 0.5)).abs() < 1e-9,
        "1 s at 0.5 m/s: {:?}",
        last.command.task_position
    );
    // centring spring 150 N/m pulls the handle back (+z): 6.3 N, limited to 3.3 N
    assert!(last.display.force_n[2] > 3.29 && last.display.force_n[0].abs() < 1e-12);
}

#[test]
fn swing_in_rate_mode_while_the_rest_follows_the_handle() {
    let cfg = HapticConfig { swing_rate: true, ..Default::default() };
    let mut h = HapticInterface::new(&cfg).unwrap();
    h.offer_feedback(&feedback(BUCKET, [5000.0, 0.0, 0.0, 0.0]), 0.0);
    let first = h.step(&handle([0.0; 4], true), 0.0);
    assert!(first.command.flags & haptic_flags::SWING_RATE != 0);
    let mut last = first;
    for k in 1..=500 {
        let t = k as f64 * 1e-3;
        h.offer_feedback(&feedback(BUCKET, [5000.0, 0.0, 0.0, 0.0]), t);
        // 2.2 cm to the right, 1 cm up
        last = h.step(&handle([0.022, 0.01, 0.0, 0.0], true), t);
    }
    let x = last.command.task_position;
    // θ̇ = 15 rad/s/m · (0.022 − 0.002) = 0.3 rad/s for 0.5 s
    assert!((last.command.task_velocity[0] - 0.3).abs() < 1e-12, "{:?}", last.command.task_velocity);
    assert!((x[0] - (BUCKET[0] + 0.15)).abs() < 1e-9, "{x:?}");
    assert!((x[2] - (BUCKET[2] + 0.25)).abs() < 1e-12, "z follows the handle: {x:?}");
    // the swing coupling force is not displayed in swing-rate mode; the centring spring is
    // (150 N/m · 2.2 cm = 3.3 N to the left)
    assert!((last.display.force_n[0] + 3.3).abs() < 1e-6, "{:?}", last.display.force_n);
}

#[test]
fn a_scripted_task_space_sample_passes_unmapped() {
    let mut h = HapticInterface::new(&HapticConfig::default()).unwrap();
    let s = DeviceSample {
        pose: BUCKET,
        velocity: [0.0, 0.1, 0.0, 0.0],
        buttons: buttons::ENGAGE,
        valid: true,
        task_space: true,
    };
    let out = h.step(&s, 0.0);
    assert_eq!(out.command.task_position, BUCKET);
    assert_eq!(out.command.task_velocity, [0.0, 0.1, 0.0, 0.0]);
}

#[test]
fn controller_is_selectable_at_run_time() {
    use henre_shared_types::ShapingController;
    let mut h = HapticInterface::new(&HapticConfig::default()).unwrap();
    assert_eq!(h.step(&handle([0.0; 4], true), 0.0).command.controller, ShapingController::Full as u32);
    h.set_controller(ShapingController::Half);
    assert_eq!(h.step(&handle([0.0; 4], true), 0.001).command.controller, ShapingController::Half as u32);
    h.set_passivity(true);
    assert!(h.step(&handle([0.0; 4], true), 0.002).command.flags & haptic_flags::PASSIVITY != 0);
}

mod mapping_laws {
    use henre_haptic::mapping::{DeviceAxis, Mapping, MappingConfig};
    use proptest::prelude::*;

    fn axes() -> impl Strategy<Value = [DeviceAxis; 3]> {
        use DeviceAxis::*;
        let all = [[PlusX, MinusZ, PlusY], [MinusX, PlusZ, MinusY], [PlusY, PlusX, PlusZ], [MinusZ, MinusY, PlusX]];
        (0..all.len()).prop_map(move |i| all[i])
    }

    proptest! {
        /// Position mode and its inverse, velocities and forces are consistent for any axes,
        /// scales and origins (and re-homing maps the handle exactly to the given pose).
        #[test]
        fn mapping_round_trips(
            ax in axes(),
            s_v in 1.0f64..50.0,
            s_f in 100.0f64..1e5,
            home in prop::array::uniform4(-2.0f64..2.0),
            dev in prop::array::uniform4(-0.1f64..0.1),
            d in prop::array::uniform4(-0.05f64..0.05),
        ) {
            let cfg = MappingConfig { axes: ax, velocity_scale: s_v, force_scale: s_f, ..MappingConfig::default() };
            let mut m = Mapping::new(&cfg);
            m.rehome(&dev, &home);
            let x = m.task_from_device(&dev);
            for i in 0..4 {
                prop_assert!((x[i] - home[i]).abs() < 1e-12);
            }
            let moved = [dev[0] + d[0], dev[1] + d[1], dev[2] + d[2], dev[3] + d[3]];
            let back = m.device_from_task(&m.task_from_device(&moved));
            for i in 0..4 {
                prop_assert!((back[i] - moved[i]).abs() < 1e-12);
            }
            // a velocity maps like a displacement, r and z by s_v
            let v = m.task_velocity(&d);
            let x2 = m.task_from_device(&moved);
            for i in 0..4 {
                prop_assert!((v[i] - (x2[i] - x[i])).abs() < 1e-9);
            }
            let dv = m.device_velocity(&v);
            for i in 0..4 {
                prop_assert!((dv[i] - d[i]).abs() < 1e-12);
            }
            // forces: divided by s_f, and back
            let f = [d[0] * 1e5, d[1] * 1e5, d[2] * 1e5, 0.0];
            let fd = m.device_force(&f);
            let tf = m.task_force(&fd);
            for i in 0..3 {
                prop_assert!((tf[i] - f[i]).abs() < 1e-6);
            }
            let mag = |a: &[f64]| a.iter().map(|x| x * x).sum::<f64>().sqrt();
            prop_assert!((mag(&fd) - mag(&f[..3]) / s_f).abs() < 1e-9);
        }
    }
}
