//! Zero heap allocations per `Supervisor::step` after construction, counted by a global
//! allocator wrapper (only on this test's thread, so the harness cannot disturb the count).

mod common;

use common::{LPM, command, frame, mid_pose};
use henre_machine::Machine;
use henre_shared_types::CylinderMode;
use henre_supervisor::config::{RegulatorMode, SupervisorConfig};
use henre_supervisor::supervisor::Supervisor;

use henre_alloc_counter::allocations_during;

#[global_allocator]
static GLOBAL: henre_alloc_counter::CountingAllocator = henre_alloc_counter::CountingAllocator;

#[test]
fn step_never_allocates() {
    let machine = Machine::jd47();
    for regulator in [RegulatorMode::ElectronicLs, RegulatorMode::ConstantPressure, RegulatorMode::HydroMechanicalLs] {
        for (compensated, preset) in [(true, false), (false, false), (true, true)] {
            let base = SupervisorConfig { regulator, pressure_compensated: compensated, ..Default::default() };
            // the overrunning-load preset (its filters, the dead-band search) needs compensators
            let cfg = if preset { base.with_overrunning_load_preset() } else { base };
            let mut s = Supervisor::new(&cfg, &machine).unwrap();
            let y0 = mid_pose(&machine);
            // The counter itself works: a Vec allocates.
            assert!(allocations_during(|| drop(std::hint::black_box(vec![1u8; 16]))) > 0);
            let n = allocations_during(|| {
                for k in 0..5000 {
                    let t = k as f64 * 1e-3;
                    let v = [0.3 * (2.0 * t).sin(), 0.05 * t.sin(), -0.04 * (1.5 * t).cos(), 0.03 * (3.0 * t).sin()];
                    let mut f = frame([y0[0] + 0.01 * t, y0[1] + 0.001 * t, y0[2], y0[3]]);
                    f.pump_flow_m3s = (15.0 + 10.0 * t.sin().abs()) * LPM;
                    if k % 997 == 0 {
                        f.position[2] = f64::NAN; // fault path
                    }
                    let mode = if k % 1500 < 50 { CylinderMode::Hold } else { CylinderMode::Position };
                    std::hint::black_box(s.step(&f, &command(y0, v, mode)));
                    if k == 2500 {
                        s.reset();
                    }
                }
            });
            assert_eq!(
                n, 0,
                "{regulator:?}, compensated = {compensated}, overrunning-load preset = {preset}: {n} allocations in 5000 steps"
            );
            assert!(s.faults().sensor >= 5);
        }
    }
}
