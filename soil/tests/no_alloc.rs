//! The per-step path allocates nothing: a counting global allocator around a whole dig cycle
//! (in soil, shear, fill, object contact, episodes ending, dumping, spilling, bad input).

use henre_machine::Machine;
use henre_soil::{BuriedPlaneConfig, Soil, SoilConfig, TipKinematics};

use henre_alloc_counter::allocations_during;

#[global_allocator]
static GLOBAL: henre_alloc_counter::CountingAllocator = henre_alloc_counter::CountingAllocator;

#[test]
fn step_does_not_allocate() {
    let mut cfg = SoilConfig::default();
    cfg.objects.planes =
        vec![BuriedPlaneConfig { r_m: 2.0, depth_m: 0.3, angle_rad: 0.1, length_m: 0.5, thickness_m: 0.1 }];
    let mut soil = Soil::new(&cfg, &Machine::jd47()).unwrap();
    let g = -0.356;
    let mut tips = [TipKinematics::default(); 8000];
    for (k, tip) in tips.iter_mut().enumerate() {
        let t = k as f64 * 1e-3;
        *tip = if t < 1.0 {
            TipKinematics::new([0.0, 2.4, g - 0.35 * t, 2.0], [0.0, 0.0, -0.35, 0.0])
        } else if t < 4.0 {
            TipKinematics::new([0.0, 2.4 - 0.25 * (t - 1.0), g - 0.35, 2.0], [0.0, -0.25, 0.0, 0.0])
        } else if t < 5.0 {
            TipKinematics::new([0.0, 1.65, g - 0.35 + 0.8 * (t - 4.0), 2.0], [0.0, 0.0, 0.8, 0.0])
        } else if t < 5.3 {
            TipKinematics::new([0.0, 1.65, 0.3, 2.9], [0.0; 4]) // spill back over the trench
        } else {
            TipKinematics::new([1.0, 1.65, 0.3, 2.9], [0.0; 4]) // dump on the pile
        };
    }
    let mut bad = tips[10];
    bad.pose[2] = f64::NAN;
    assert!(henre_alloc_counter::counter_works());
    let mut sum = 0.0;
    let n = allocations_during(|| {
        for tip in &tips {
            sum += soil.step(tip, 1e-3).total().f_z_n;
        }
        sum += soil.step(&bad, 1e-3).total().f_z_n;
    });
    assert!(sum.is_finite());
    assert!(soil.object_stats(0).unwrap().episodes >= 1 && soil.pile_m3() > 0.0 && soil.shear_count() > 0);
    assert_eq!(n, 0, "Soil::step allocated {n} times");
}
