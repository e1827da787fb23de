//! `henre calibrate relief` end to end on the hifi plant with a small sweep (3 × 5 points,
//! ≈ 15 s simulated, well under a second of wall time).

use std::path::{Path, PathBuf};
use std::process::Command;

use henre_runtime::deployment::DeploymentFile;
use henre_supervisor::SupervisorConfig;

fn henre() -> Command {
    Command::new(env!("CARGO_BIN_EXE_henre"))
}

fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("henre-cal-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

const SMALL: [&str; 8] =
    ["--voltages", "3,6,9", "--flows-lpm", "0,6,12,18,24", "--settle-s", "0.6", "--measure-s", "0.3"];

fn run_json(args: &[&str]) -> serde_json::Value {
    let out =
        henre().args(["calibrate", "relief", "--plant", "hifi", "--json"]).args(SMALL).args(args).output().unwrap();
    assert!(out.status.success(), "stderr: {}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    assert_eq!(text.lines().count(), 1, "one JSON object: {text}");
    serde_json::from_str(&text).unwrap()
}

/// The `[supervisor]` section as the supervisor process reads it (deny_unknown_fields, validate).
fn supervisor_of(path: &Path) -> SupervisorConfig {
    let text = std::fs::read_to_string(path).unwrap();
    let t: toml::Table = toml::from_str(&text).unwrap();
    let section = toml::to_string(&t["supervisor"]).unwrap();
    SupervisorConfig::from_toml_str(&section).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn writes_the_map_into_a_given_deployment_file_and_reports_held_out_error() {
    let d = temp_dir("into");
    let deploy = d.join("deploy.toml");
    let original = "# my machine\n[deployment]\nname = \"test\" # keep this comment\nprefix = \"cal_test_\"\n\
                    services = [\"supervisor\"]\n\n[supervisor]\nk_p = 4.0\n\n[watchdog]\nsettle_ms = 100\n";
    std::fs::write(&deploy, original).unwrap();
    let j = run_json(&["--write-into", deploy.to_str().unwrap(), "--out", d.to_str().unwrap(), "--no-plot"]);
    assert_eq!(j["points"], 15);
    assert_eq!(j["skipped_points"], 0);
    assert_eq!(j["deployment"], deploy.display().to_string());
    // every 5th fitted point is held out; the error is reported where the map is used
    let held = &j["held_out"];
    assert!(held["n"].as_u64().unwrap() >= 2, "{j}");
    assert!(held["n_inverse"].as_u64().unwrap() >= 1, "{j}");
    let rms = held["pressure_rmse_regulating_pa"].as_f64().unwrap();
    assert!(rms.is_finite() && rms < 1.0e6, "held-out P error at Q ≥ Q_min {rms} Pa");
    assert!(held["voltage_rmse_v"].as_f64().unwrap() < 0.5, "{j}");
    // the file keeps everything else and now carries a valid map
    let text = std::fs::read_to_string(&deploy).unwrap();
    assert!(text.starts_with("# my machine\n[deployment]\nname = \"test\" # keep this comment\n"), "{text}");
    assert!(text.contains("[watchdog]\nsettle_ms = 100") && text.contains("[supervisor.relief_map]"), "{text}");
    let c = supervisor_of(&deploy);
    assert_eq!(c.k_p, 4.0);
    let map = c.relief_map.expect("relief map written");
    // the map follows the measured points: V_p = 6 V at a regulating bypass flow gives what was
    // measured there (points.csv)
    let pts = std::fs::read_to_string(d.join("points.csv")).unwrap();
    let mut checked = 0;
    for line in pts.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let (v, q, p): (f64, f64, f64) = (f[0].parse().unwrap(), f[1].parse().unwrap(), f[2].parse().unwrap());
        if f[3] == "fit" && q >= 10.0 / 60_000.0 {
            assert!((map.pressure_pa(v, q) - p).abs() < 0.3e6, "{line}: map {}", map.pressure_pa(v, q));
            checked += 1;
        }
    }
    assert!(checked >= 5, "{pts}");
    // same seed ⇒ the same map
    let again = d.join("again.toml");
    std::fs::write(&again, original).unwrap();
    run_json(&["--write-into", again.to_str().unwrap(), "--out", d.join("b").to_str().unwrap(), "--no-plot"]);
    assert_eq!(std::fs::read_to_string(&again).unwrap(), text);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn default_output_is_a_bench_deployment_copy_under_out() {
    let d = temp_dir("default");
    let j = run_json(&["--out", d.to_str().unwrap()]);
    let deploy = d.join("deploy.toml");
    assert_eq!(j["deployment"], deploy.display().to_string());
    // a valid deployment file that names the embedded machine (no relative path to break)
    let f = DeploymentFile::load(&deploy).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(f.machine_path(), None);
    assert!(supervisor_of(&deploy).relief_map.is_some());
    for k in ["map_file", "points_file", "plot"] {
        let p = PathBuf::from(j[k].as_str().unwrap());
        assert!(std::fs::metadata(&p).unwrap().len() > 100, "{k}: {}", p.display());
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn bad_input_is_a_clear_error() {
    for (args, needle) in [
        (vec!["--voltages", "3,11"], "--voltages"),
        (vec!["--voltages", "5"], "--voltages"),
        (vec!["--flows-lpm", "0,-3"], "--flows-lpm"),
        (vec!["--settle-s", "NaN"], "--settle-s"),
        (vec!["--plant", "medium"], "--plant"),
        (vec!["--write-into", "/nonexistent/deploy.toml"], "--write-into"),
    ] {
        let out = henre().args(["calibrate", "relief"]).args(&args).output().unwrap();
        assert!(!out.status.success(), "{args:?} succeeded");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle) && !err.contains("panicked"), "{args:?}: {err}");
    }
}
