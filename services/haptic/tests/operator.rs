//! The simulated operator on the toy backhoe: it digs (penetrate, drag, curl, lift, dump) and
//! returns for every cycle, reacts to force, detects a buried object from force cues, and is
//! deterministic per seed.

mod common;

use common::{GROUND_Z_M, Object, ToyMachine};
use henre_haptic::device::HapticDevice;
use henre_haptic::operator::{DigPhase, OperatorConfig, SimulatedOperator};
use henre_haptic::{HapticConfig, HapticInterface};

pub struct Run {
    pub phases: Vec<DigPhase>,
    pub machine: ToyMachine,
    pub stats: henre_haptic::operator::OperatorStats,
    pub handle: Vec<[f64; 4]>,
    pub done_s: Option<f64>,
    pub max_display_n: f64,
}

pub fn run(op: &OperatorConfig, object: Option<Object>, t_end_s: f64) -> Run {
    run_in(op, object, 60e3, t_end_s)
}

/// `soil_n_per_m`: soil resistance per metre of depth.
pub fn run_in(op: &OperatorConfig, object: Option<Object>, soil_n_per_m: f64, t_end_s: f64) -> Run {
    let hc = HapticConfig::default();
    let mut iface = HapticInterface::new(&hc).unwrap();
    let mut person = SimulatedOperator::new(op, &hc.mapping).unwrap();
    let mut m = ToyMachine::new([0.0, 2.1, 0.6, 1.2]);
    m.object = object;
    m.soil_n_per_m = soil_n_per_m;
    let dt = 1e-3;
    let mut phases = vec![DigPhase::Idle];
    let mut handle = Vec::new();
    let mut done_s = None;
    let mut max_display_n: f64 = 0.0;
    let mut fb = m.feedback(&Default::default());
    let n = (t_end_s / dt) as usize;
    for k in 0..n {
        let t = k as f64 * dt;
        iface.offer_feedback(&fb, t);
        let s = person.read(t);
        let out = iface.step(&s, t);
        m.step(&out.command, dt);
        fb = m.feedback(&out.command);
        person.display(&out.display, t);
        let f = out.display.force_n;
        max_display_n = max_display_n.max((f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt());
        if phases.last() != Some(&person.phase()) {
            phases.push(person.phase());
        }
        if k % 100 == 0 {
            handle.push(s.pose);
        }
        if person.phase() == DigPhase::Done {
            done_s = Some(t);
            break;
        }
    }
    Run { phases, machine: m, stats: *person.stats(), handle, done_s, max_display_n }
}

fn op(seed: u64) -> OperatorConfig {
    let mut o = OperatorConfig { seed, ..OperatorConfig::default() };
    o.task.cycles = 2;
    o
}

#[test]
fn digs_every_cycle_and_returns() {
    let r = run(&op(3), None, 120.0);
    let done = r.done_s.unwrap_or_else(|| panic!("not done in 120 s: phases {:?}, stats {:?}", r.phases, r.stats));
    assert_eq!(r.stats.cycles_completed, 2, "{:?}", r.phases);
    for p in [
        DigPhase::Approach,
        DigPhase::Penetrate,
        DigPhase::Drag,
        DigPhase::Curl,
        DigPhase::Lift,
        DigPhase::SwingOut,
        DigPhase::Dump,
        DigPhase::SwingBack,
    ] {
        assert!(r.phases.contains(&p), "{p:?} missing: {:?}", r.phases);
    }
    assert!(
        r.machine.deepest_tip_z < GROUND_Z_M - 0.08,
        "the bucket must cut into the soil: tip z {}",
        r.machine.deepest_tip_z
    );
    assert!(r.stats.detection.is_none(), "no object, no detection: {:?}", r.stats);
    assert!(r.machine.soil_peak_n > 3e3, "digging loads the machine: {}", r.machine.soil_peak_n);
    assert!(r.max_display_n > 0.2 && r.max_display_n <= 3.3 + 1e-9, "felt force {}", r.max_display_n);
    eprintln!("2 cycles in {done:.1} s, deepest tip {:.3} m, phases {:?}", r.machine.deepest_tip_z, r.phases.len());
}

#[test]
fn same_seed_same_motion_other_seed_other_motion() {
    let a = run(&op(11), None, 15.0);
    let b = run(&op(11), None, 15.0);
    let c = run(&op(12), None, 15.0);
    assert_eq!(a.handle, b.handle, "same seed must give the same handle motion bit for bit");
    assert_ne!(a.handle, c.handle, "another seed, another tremor");
}

#[test]
fn detects_a_buried_object_from_force_cues() {
    let object = Some(Object { r_min: 2.2, r_max: 2.3, z_top: GROUND_Z_M - 0.08 });
    let mut o = op(5);
    o.skill = 0.9;
    let r = run(&o, object, 120.0);
    let d = r.stats.detection.unwrap_or_else(|| panic!("no detection: {:?} phases {:?}", r.stats, r.phases));
    assert!(r.machine.object_contact_s > 0.0, "the bucket met the object");
    assert!(r.stats.hard_cues >= 1 && d.first_cue_s <= d.time_s);
    assert!(r.phases.contains(&DigPhase::Retreat), "stops after the detection: {:?}", r.phases);
}

#[test]
fn skilled_operators_detect_sooner_than_novices() {
    // a skilled person believes the first cue (95 %, one cue needed); a novice needs two
    // believed cues at 50 % each — it keeps hitting the object before it reports
    let object = Some(Object { r_min: 2.2, r_max: 2.3, z_top: GROUND_Z_M - 0.08 });
    let trial = |skill: f64| {
        let (mut n, mut hits, mut delay) = (0, 0, 0.0);
        for seed in 1..=8 {
            let mut o = op(seed);
            o.skill = skill;
            let r = run(&o, object, 90.0);
            hits += r.stats.hard_cues;
            if let Some(d) = r.stats.detection {
                n += 1;
                delay += d.time_s - d.first_cue_s;
            }
        }
        (n, hits, delay / n.max(1) as f64)
    };
    let (novice, expert) = (trial(0.1), trial(0.9));
    eprintln!(
        "8 trenches (detections, cues felt, mean s from the first cue to the report): novice {novice:?}, expert {expert:?}"
    );
    assert!(expert.0 >= novice.0 && expert.0 >= 6, "{novice:?} vs {expert:?}");
    assert!(expert.2 + 0.5 < novice.2, "experts report sooner: {novice:?} vs {expert:?}");
    assert!(expert.1 < novice.1, "and hit the object fewer times before: {novice:?} vs {expert:?}");
}

#[test]
fn aggressive_operators_cut_deeper_and_push_harder() {
    let mut calm = op(8);
    calm.aggressiveness = 0.0;
    calm.task.cycles = 1;
    let mut wild = calm.clone();
    wild.aggressiveness = 1.0;
    let (a, b) = (run(&calm, None, 60.0), run(&wild, None, 60.0));
    assert!(
        b.machine.deepest_tip_z < a.machine.deepest_tip_z - 0.015,
        "{} vs {}",
        b.machine.deepest_tip_z,
        a.machine.deepest_tip_z
    );
    assert!(b.machine.soil_peak_n > a.machine.soil_peak_n, "{} vs {}", b.machine.soil_peak_n, a.machine.soil_peak_n);
}

#[test]
#[ignore]
fn print_runs() {
    let object = Some(Object { r_min: 2.2, r_max: 2.3, z_top: GROUND_Z_M - 0.08 });
    for skill in [0.1, 0.5, 0.9] {
        for seed in 1..4 {
            let mut o = op(seed);
            o.skill = skill;
            let r = run(&o, object, 120.0);
            eprintln!(
                "skill {skill} seed {seed}: done {:?} stats {:?} object peak {:.0} N contact {:.2} s phases {:?}",
                r.done_s, r.stats, r.machine.object_peak_n, r.machine.object_contact_s, r.phases
            );
        }
    }
}

#[test]
fn force_above_the_tolerance_makes_the_person_back_off_after_the_reaction_time() {
    // the same trench; a person who tolerates little force backs off, one who tolerates a lot
    // does not
    let mut touchy = op(4);
    touchy.task.cycles = 1;
    touchy.backoff_force_n = Some(0.6);
    let mut tough = touchy.clone();
    tough.backoff_force_n = Some(20.0);
    let (a, b) = (run_in(&touchy, None, 150e3, 60.0), run_in(&tough, None, 150e3, 60.0));
    assert!(a.stats.force_peaks >= 1 && a.phases.contains(&DigPhase::BackOff), "{:?} {:?}", a.stats, a.phases);
    assert_eq!(b.stats.force_peaks, 0, "{:?}", b.stats);
    assert!(!b.phases.contains(&DigPhase::BackOff));
    // backing off makes the cut shallower
    assert!(
        a.machine.deepest_tip_z > b.machine.deepest_tip_z,
        "{} vs {}",
        a.machine.deepest_tip_z,
        b.machine.deepest_tip_z
    );
}

#[test]
fn reaction_time_delays_the_reaction() {
    // the first back-off comes later for a slower person (same seed, same trench)
    let first_backoff = |reaction_s: f64| {
        let mut o = op(4);
        o.task.cycles = 1;
        o.backoff_force_n = Some(0.6);
        o.reaction_time_s = Some(reaction_s);
        o.tremor_n = Some(0.0);
        let hc = HapticConfig::default();
        let mut iface = HapticInterface::new(&hc).unwrap();
        let mut person = SimulatedOperator::new(&o, &hc.mapping).unwrap();
        let mut m = ToyMachine::new([0.0, 2.1, 0.6, 1.2]);
        m.soil_n_per_m = 150e3;
        let mut fb = m.feedback(&Default::default());
        let mut over_since = None;
        for k in 0..60_000 {
            let t = k as f64 * 1e-3;
            iface.offer_feedback(&fb, t);
            let s = person.read(t);
            let out = iface.step(&s, t);
            m.step(&out.command, 1e-3);
            fb = m.feedback(&out.command);
            person.display(&out.display, t);
            let f = out.display.force_n;
            let digging = matches!(person.phase(), DigPhase::Penetrate | DigPhase::Drag);
            // the lowest force any reaction needs: half the tolerance (a hard-contact cue)
            if over_since.is_none() && digging && (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt() > 0.3 {
                over_since = Some(t);
            }
            if person.phase() == DigPhase::BackOff {
                return (over_since.unwrap(), t);
            }
        }
        panic!("no back-off");
    };
    let (over_fast, back_fast) = first_backoff(0.1);
    let (over_slow, back_slow) = first_backoff(0.3);
    // nothing reacts before the force could have been perceived
    assert!(back_fast - over_fast >= 0.1 - 2e-3, "{over_fast} → {back_fast}");
    assert!(back_slow - over_slow >= 0.3 - 2e-3, "{over_slow} → {back_slow}");
    // up to the first reaction both persons move alike: the slow one reacts ≈ 0.2 s later
    assert_eq!(over_fast, over_slow);
    let lag = back_slow - back_fast;
    assert!((0.1..=0.35).contains(&lag), "slow − fast reaction = {lag} s");
}
