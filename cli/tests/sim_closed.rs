//! `henre sim run --scenario <closed-loop scenario> … --json`: the issue-5 contract, the log and
//! the figures, and clear errors for bad options.

use std::path::PathBuf;
use std::process::Command;

fn henre() -> Command {
    Command::new(env!("CARGO_BIN_EXE_henre"))
}

fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("henre-simcl-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn run_json(args: &[&str]) -> serde_json::Value {
    let out = henre().args(["sim", "run", "--json"]).args(args).output().unwrap();
    assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    assert_eq!(text.lines().count(), 1, "one JSON object: {text}");
    serde_json::from_str(&text).unwrap()
}

#[test]
fn arc_on_the_hifi_plant_meets_the_contract_and_writes_log_and_figures() {
    let d = temp_dir("arc");
    let j = run_json(&[
        "--scenario",
        "arc",
        "--plant",
        "hifi",
        "--controller",
        "pi-lead",
        "--regulator",
        "els",
        "--seed",
        "3",
        "--out",
        d.to_str().unwrap(),
    ]);
    for k in ["max_abs_dr_m", "max_abs_dz_m", "max_abs_dphi_rad", "min_ps_pa", "max_ps_pa", "min_gamma"] {
        assert!(j[k].as_f64().is_some_and(f64::is_finite), "{k}: {j}");
    }
    let dy = j["max_abs_dy_m"].as_array().expect("max_abs_dy_m is an array");
    assert_eq!(dy.len(), 3);
    // the thesis's envelopes after the first second
    assert!(j["max_abs_dr_m"].as_f64().unwrap() <= 0.02 && j["max_abs_dz_m"].as_f64().unwrap() <= 0.02, "{j}");
    assert!(j["max_abs_dphi_rad"].as_f64().unwrap() <= 1f64.to_radians(), "{j}");
    assert!(dy.iter().all(|e| e.as_f64().unwrap() <= 0.005), "{j}");
    assert_eq!((j["scenario"].as_str(), j["seed"].as_u64()), (Some("arc"), Some(3)));
    let log = PathBuf::from(j["log"].as_str().unwrap());
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(text.lines().count() > 5000, "log rows");
    let plots = j["plots"].as_array().unwrap();
    assert_eq!(plots.len(), 4, "tracking, hydraulics, pressure, path: {j}");
    for p in plots {
        assert!(std::fs::metadata(p.as_str().unwrap()).unwrap().len() > 10_000, "{p}");
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn cylinder_scenarios_give_null_task_errors_and_p_only_runs() {
    let d = temp_dir("ramp");
    let j = run_json(&[
        "--scenario",
        "direction-change",
        "--plant",
        "reduced",
        "--controller",
        "p-only",
        "--no-plot",
        "--out",
        d.to_str().unwrap(),
    ]);
    assert!(j["max_abs_dr_m"].is_null() && j["max_abs_dy_m"][1].is_null(), "{j}");
    assert!(j["max_abs_dy_m"][0].as_f64().is_some(), "{j}");
    assert_eq!(j["controller"], "p-only");
    assert_eq!(j["plots"].as_array().unwrap().len(), 0);
    assert!(PathBuf::from(j["log"].as_str().unwrap()).exists());
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn closed_loop_scenarios_are_listed() {
    let out = henre().args(["sim", "scenarios", "--json"]).output().unwrap();
    assert!(out.status.success());
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let names: Vec<&str> = j["closed_loop"].as_array().unwrap().iter().map(|s| s["name"].as_str().unwrap()).collect();
    for n in ["elbow", "arc", "boom-sine-cl", "flow-low", "direction-change", "boom-ramp"] {
        assert!(names.contains(&n), "{names:?}");
    }
    assert!(j["scenarios"].as_array().unwrap().len() > 3, "the open-loop list is still there");
}

#[test]
fn a_supervisor_config_file_applies_and_a_bad_one_is_named() {
    let d = temp_dir("supcfg");
    std::fs::create_dir_all(&d).unwrap();
    let good = d.join("sup.toml");
    // a larger input dead-zone: the error at rest may grow to Δ_v/K_p = 2 mm, spools stay quiet
    std::fs::write(&good, "[dead_zone]\ndelta_v_m_s = 0.01\n").unwrap();
    let j = run_json(&[
        "--scenario",
        "direction-change",
        "--plant",
        "reduced",
        "--supervisor-config",
        good.to_str().unwrap(),
        "--no-plot",
        "--out",
        d.join("run").to_str().unwrap(),
    ]);
    let e = j["rest_max_abs_error"][1].as_f64().unwrap();
    assert!(e > 0.3e-3 && e <= 2.1e-3, "rest error {e} with Δ_v = 10 mm/s");
    let bad = d.join("bad.toml");
    std::fs::write(&bad, "k_pp = 5.0\n").unwrap();
    let out = henre()
        .args(["sim", "run", "--scenario", "arc", "--supervisor-config", bad.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("k_pp") && err.contains("bad.toml"), "{err}");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn bad_options_are_clear_errors() {
    for (args, needle) in [
        (vec!["--scenario", "arc", "--controller", "pid"], "--controller"),
        (vec!["--scenario", "arc", "--regulator", "load_sensing"], "--regulator"),
        (vec!["--scenario", "arc", "--plant", "medium"], "--plant"),
        (vec!["--scenario", "boom-ramp", "--k-flow", "3"], "k_flow"),
        (vec!["--scenario", "arc", "--duration", "2"], "--duration"),
        (vec!["--scenario", "nope"], "elbow"),
    ] {
        let out = henre().args(["sim", "run"]).args(&args).output().unwrap();
        assert!(!out.status.success(), "{args:?} succeeded");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle) && !err.contains("panicked"), "{args:?}: {err}");
    }
}
