//! End-to-end: synthetic withheld-effect logs → blind diagnosis, and the input checks.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use henre_gap::diagnose::{DiagnoseOptions, OffsetMode};
use henre_gap::{Data, GapError, Verdict, diagnose, load};
use henre_machine::Machine;
use henre_sim_plant::{EffectId, Effects};

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("henre-gap-test-{}-{name}", std::process::id()));
    let _ = std::fs::create_dir_all(&d);
    d
}

/// A deadband case (withheld), synthesised once.
fn deadband_case() -> &'static (PathBuf, PathBuf) {
    static CASE: OnceLock<(PathBuf, PathBuf)> = OnceLock::new();
    CASE.get_or_init(|| {
        let mut e = Effects::none();
        e.apply_spec("deadband=width_scale:2.2;offset_m:0.0006").unwrap();
        let out =
            henre_gap::synth::synth(&e, true, &Machine::jd47(), 5, ("excite-a", "excite-b"), &dir("deadband")).unwrap();
        (out.real, out.holdout)
    })
}

fn quick_opts() -> DiagnoseOptions {
    DiagnoseOptions {
        candidates: vec![EffectId::FlowGain, EffectId::Deadband, EffectId::Friction, EffectId::Leakage],
        train_budget_s: 8.0,
        evals_per_param: 10,
        ..DiagnoseOptions::default()
    }
}

fn load_pair(p: &(PathBuf, PathBuf)) -> Data {
    let m = Machine::jd47();
    Data::new(load(&p.0, &m).unwrap(), Some(load(&p.1, &m).unwrap()), 0.6, "real", Some("holdout"))
}

#[test]
fn withheld_deadband_is_named_located_and_shrinks() {
    let m = Machine::jd47();
    let data = load_pair(deadband_case());
    let (d, _) = diagnose(&data, &m, &quick_opts()).unwrap();
    assert_eq!(d.verdict, Verdict::Explained, "{:?}", d.details.candidates);
    assert_eq!(d.effects[0].name, "deadband");
    let w = d.effects[0].params["width_scale"];
    assert!((w - 2.2).abs() < 0.3, "width_scale fitted {w}");
    let shrink = 1.0 - d.heldout_nrmse_after / d.heldout_nrmse_before;
    assert!(shrink > 0.7, "held-out shrink {shrink}");
    assert_eq!(d.location.kind, "velocity");
    // the truth file exists but the diagnosis only got the logs
    assert!(deadband_case().0.parent().unwrap().join("truth.json").exists());
}

#[test]
fn null_case_is_unexplained() {
    let m = Machine::jd47();
    let out = henre_gap::synth::synth(&Effects::none(), true, &m, 11, ("excite-a", "excite-b"), &dir("null")).unwrap();
    let data = load_pair(&(out.real, out.holdout));
    let (d, _) = diagnose(&data, &m, &quick_opts()).unwrap();
    assert_eq!(d.verdict, Verdict::Unexplained, "{:?}", d.details.candidates);
    assert!(d.effects.is_empty(), "{:?}", d.effects);
}

/// Rewrites a CSV run log: keep every `step`-th row, drop columns, shift the measurements.
fn rewrite(src: &Path, dst: &Path, step: usize, drop: &[&str], shift_rows: usize) {
    let text = std::fs::read_to_string(src).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let keep: Vec<usize> = (0..header.len()).filter(|&i| !drop.iter().any(|d| header[i].starts_with(d))).collect();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    let sensor = |name: &str| {
        !name.starts_with("time")
            && !name.starts_with("v_in")
            && !name.starts_with("v_p")
            && !name.starts_with("pump")
            && name != "enable"
    };
    let mut out = keep.iter().map(|&i| header[i]).collect::<Vec<_>>().join(",");
    out.push('\n');
    for k in (0..rows.len().saturating_sub(shift_rows)).step_by(step) {
        let line: Vec<&str> =
            keep.iter().map(|&i| if sensor(header[i]) { rows[k + shift_rows][i] } else { rows[k][i] }).collect();
        out += &line.join(",");
        out.push('\n');
    }
    std::fs::write(dst, out).unwrap();
}

#[test]
fn hundred_hertz_without_work_port_pressures_still_finds_the_deadband() {
    let m = Machine::jd47();
    let (r, h) = deadband_case();
    let d = dir("100hz");
    let (r2, h2) = (d.join("real.csv"), d.join("holdout.csv"));
    rewrite(r, &r2, 10, &["p_c", "p_r"], 0);
    rewrite(h, &h2, 10, &["p_c", "p_r"], 0);
    let data = load_pair(&(r2, h2));
    assert!((data.train.rate_hz - 100.0).abs() < 1.0);
    assert!(data.train.notes.iter().any(|n| n.contains("work-port pressures")), "{:?}", data.train.notes);
    let (dg, _) = diagnose(&data, &m, &quick_opts()).unwrap();
    assert!(!dg.details.measured_channels.iter().any(|c| c.contains("_p_")), "{:?}", dg.details.measured_channels);
    assert_eq!(dg.effects.first().map(|e| e.name.as_str()), Some("deadband"), "{:?}", dg.details.candidates);
}

#[test]
fn a_logging_offset_is_estimated_and_removed() {
    let m = Machine::jd47();
    let (r, h) = deadband_case();
    let d = dir("offset");
    let (r2, h2) = (d.join("real.csv"), d.join("holdout.csv"));
    // the logger writes each measurement 80 ms late relative to its command
    rewrite(r, &r2, 1, &[], 0);
    rewrite(h, &h2, 1, &[], 0);
    let shift = |p: &Path| {
        let text = std::fs::read_to_string(p).unwrap();
        let mut lines: Vec<String> = text.lines().map(String::from).collect();
        let header: Vec<String> = lines[0].split(',').map(String::from).collect();
        let cmd: Vec<bool> = header
            .iter()
            .map(|c| c.starts_with("v_in") || c == "v_p_v" || c == "pump_speed_frac" || c == "enable" || c == "time_s")
            .collect();
        let rows: Vec<Vec<String>> = lines[1..].iter().map(|l| l.split(',').map(String::from).collect()).collect();
        let n = rows.len();
        for k in 0..n {
            let src = k.saturating_sub(80);
            let row: Vec<String> =
                (0..header.len()).map(|i| if cmd[i] { rows[k][i].clone() } else { rows[src][i].clone() }).collect();
            lines[k + 1] = row.join(",");
        }
        std::fs::write(p, lines.join("\n") + "\n").unwrap();
    };
    shift(&r2);
    shift(&h2);
    let data = load_pair(&(r2, h2));
    let opts = DiagnoseOptions { candidates: vec![EffectId::Deadband], ..quick_opts() };
    let (dg, _) = diagnose(&data, &m, &opts).unwrap();
    let o = dg.details.time_offset_s;
    assert!((o - 0.080).abs() <= 0.005, "offset {o}");
    assert_eq!(dg.effects.first().map(|e| e.name.as_str()), Some("deadband"));
}

#[test]
fn bad_logs_are_clear_errors() {
    let m = Machine::jd47();
    let d = dir("bad");
    // missing replay columns
    let p = d.join("missing.csv");
    std::fs::write(&p, "time_s,v_in1_v,theta1_rad\n0,6,0\n0.001,6,0\n").unwrap();
    let e = load(&p, &m).unwrap_err().to_string();
    assert!(e.contains("v_in2_v") && e.contains("y2_m"), "{e}");
    // non-monotonic time
    let p = d.join("time.csv");
    std::fs::write(&p, "time_s,v_in1_v\n0,6\n0.002,6\n0.001,6\n").unwrap();
    let e = load(&p, &m).unwrap_err().to_string();
    assert!(e.contains("does not increase"), "{e}");
    // positions in cm instead of m
    let (r, _) = deadband_case();
    let text = std::fs::read_to_string(r).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    let y2 = header.split(',').position(|c| c == "y2_m").unwrap();
    let mut out = String::from(header) + "\n";
    for l in lines.take(2000) {
        let mut f: Vec<String> = l.split(',').map(String::from).collect();
        f[y2] = format!("{}", 100.0 * f[y2].parse::<f64>().unwrap());
        out += &(f.join(",") + "\n");
    }
    let p = d.join("cm.csv");
    std::fs::write(&p, out).unwrap();
    let e = load(&p, &m).unwrap_err().to_string();
    assert!(e.contains("y2_m") && e.contains("units"), "{e}");
}

#[test]
fn nan_runs_are_excluded_and_reported() {
    let m = Machine::jd47();
    let (r, _) = deadband_case();
    let text = std::fs::read_to_string(r).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let header: Vec<&str> = lines[0].split(',').collect();
    let y3 = header.iter().position(|c| *c == "y3_m").unwrap();
    for l in lines.iter_mut().skip(5001).take(300) {
        let mut f: Vec<String> = l.split(',').map(String::from).collect();
        f[y3] = "NaN".into();
        *l = f.join(",");
    }
    let p = dir("nan").join("nan.csv");
    std::fs::write(&p, lines.join("\n") + "\n").unwrap();
    let t = load(&p, &m).unwrap();
    assert_eq!(t.ok.iter().filter(|o| !**o).count(), 300);
    assert!(t.notes.iter().any(|n| n.contains("excluded 300 rows")), "{:?}", t.notes);
    let ws = henre_gap::replay::windows(&t, 0.5, 0, t.len());
    assert!(ws.iter().all(|w| (w.a..=w.b).all(|k| t.ok[k])), "no window spans an excluded row");
    let _: Option<GapError> = None;
    let _ = OffsetMode::Auto;
}

/// The small version of `henre gap evaluate` (the full one: DIAGNOSIS.md): two single-effect
/// cases, a pair and a null case, diagnosed blind.
#[test]
fn small_blind_evaluation() {
    let m = Machine::jd47();
    let opts = DiagnoseOptions {
        candidates: henre_gap::synth::EVAL_POOL.to_vec(),
        train_budget_s: 10.0,
        evals_per_param: 10,
        ..DiagnoseOptions::default()
    };
    let ev = henre_gap::evaluate::evaluate(4, 77, &m, &opts, &dir("eval"), &mut |_| {}).unwrap();
    assert_eq!((ev.single_cases, ev.pair_cases, ev.null_cases), (2, 1, 1));
    assert_eq!(ev.null_correct_rate, 1.0, "{:#?}", ev.results);
    assert_eq!(ev.single_effect_accuracy, 1.0, "{:#?}", ev.results);
    assert!(ev.median_heldout_shrink > 0.5, "{:#?}", ev.results);
    let json = serde_json::to_value(&ev).unwrap();
    for k in [
        "cases",
        "single_effect_accuracy",
        "pair_accuracy",
        "location_accuracy",
        "median_heldout_shrink",
        "null_correct_rate",
        "wall_seconds",
    ] {
        assert!(json.get(k).is_some(), "{k}");
    }
}

/// An MCAP recording of the same samples gives the same trace (to the last bits: the MCAP JSON
/// and the CSV text differ by an ulp in a few values).
#[test]
fn an_mcap_recording_reads_like_its_csv() {
    use henre_runlog::mcap::{Compression, LogWriter, Recorded};
    let m = Machine::jd47();
    let (r, _) = deadband_case();
    let log = henre_runlog::csv::read_log(r).unwrap();
    let p = dir("mcap").join("rec.mcap");
    let mut w = LogWriter::create(&p, Compression::Zstd).unwrap();
    // the recorder's convention: the frame of tick k, the plant inputs valve-io sent at k − 1
    for (k, rec) in log.records.iter().enumerate().take(3000) {
        let mut inp = rec.inputs;
        inp.header.tick = k as u64;
        w.write(&Recorded::PlantInputs(inp)).unwrap();
        let mut f = rec.sensors;
        f.header.tick = k as u64 + 1;
        w.write(&Recorded::SensorFrame(f)).unwrap();
    }
    w.finish().unwrap();
    let from_mcap = load(&p, &m).unwrap();
    let from_csv = henre_gap::data::from_log(&log, &m).unwrap();
    assert_eq!(from_mcap.len(), 3000);
    for k in 0..3000 {
        for i in 0..4 {
            let (a, b) = (from_mcap.sensors[k].position[i], from_csv.sensors[k].position[i]);
            assert!((a - b).abs() <= 1e-12 * b.abs().max(1.0), "row {k}: {a} vs {b}");
        }
        for i in 0..4 {
            let (a, b) = (from_mcap.inputs[k].spool_voltage[i], from_csv.inputs[k].spool_voltage[i]);
            assert!((a - b).abs() <= 1e-12 * b.abs(), "row {k}: {a} vs {b}");
        }
        assert_eq!(from_mcap.tick[k], from_csv.tick[k]);
    }
}

#[test]
fn a_replay_with_the_true_spool_delay_matches_its_noise_free_log() {
    // The spool delay lines are filled from the logged commands at every reset (PWM at
    // log-absolute instants): the true model then reproduces a delayed valve's log, spools
    // included, instead of acting on each window's first command one delay early.
    let m = Machine::jd47();
    let mut e = Effects::none();
    e.apply_spec("spool_delay=pwm_hz:31;delay_s:0.032").unwrap();
    let out = henre_gap::synth::synth(&e, false, &m, 11, ("excite-a", "excite-b"), &dir("spool-delay")).unwrap();
    let tr = load(&out.real, &m).unwrap();
    let scales = tr.scales();
    let ws = henre_gap::replay::windows(&tr, 0.5, 0, tr.len());
    let ws = &ws[..ws.len().min(16)];
    let sim = DiagnoseOptions::default().sim;
    let mut truth = henre_gap::replay::Replayer::new(&sim, &e, &m).unwrap();
    let mut nominal = henre_gap::replay::Replayer::new(&sim, &Effects::none(), &m).unwrap();
    let rt = truth.residual(&tr, ws, &scales);
    let rn = nominal.residual(&tr, ws, &scales);
    let (jt, jn) = (rt.nrmse(&scales), rn.nrmse(&scales));
    // measured: 0.002 vs 0.093 with the history fill, 0.020 without it
    assert!(jt < 0.05 * jn, "true model NRMSE {jt} vs nominal {jn}");
    let ct = rt.channel_nrmse(&scales);
    let cn = rn.channel_nrmse(&scales);
    for c in 18..22 {
        assert!(ct[c] < 0.2 * cn[c], "spool channel {c}: true {} vs nominal {}", ct[c], cn[c]);
    }
}
