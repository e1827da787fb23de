//! `henre analyze loop`: the issue-5 JSON contract, the Bode figure, bad input.

use std::process::Command;

fn henre() -> Command {
    Command::new(env!("CARGO_BIN_EXE_henre"))
}

#[test]
fn json_contract_within_10_percent_of_the_thesis_and_bode_png() {
    let png = std::env::temp_dir().join(format!("henre-bode-{}.png", std::process::id()));
    let out = henre().args(["analyze", "loop", "--json", "--png", png.to_str().unwrap()]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let o = j.as_object().unwrap();
    let mut keys: Vec<&str> = o.keys().map(String::as_str).collect();
    keys.sort_unstable();
    assert_eq!(keys, ["gain_margin", "gain_margin_hz", "phase_margin_deg", "phase_margin_hz"]);
    // thesis Fig. 4.32: Gm 8.78 @ 10.7 Hz, Pm 85.6° @ 0.8 Hz
    for (k, thesis) in
        [("gain_margin", 8.78), ("gain_margin_hz", 10.7), ("phase_margin_deg", 85.6), ("phase_margin_hz", 0.8)]
    {
        let v = o[k].as_f64().unwrap();
        assert!((v / thesis - 1.0).abs() < 0.10, "{k} = {v}, thesis {thesis}");
    }
    assert!(std::fs::metadata(&png).unwrap().len() > 10_000);
    let _ = std::fs::remove_file(&png);
}

#[test]
fn a_higher_compensator_gain_lowers_the_gain_margin() {
    let gm = |args: &[&str]| {
        let out = henre().args(["analyze", "loop", "--json"]).args(args).output().unwrap();
        assert!(out.status.success());
        serde_json::from_slice::<serde_json::Value>(&out.stdout).unwrap()["gain_margin"].as_f64().unwrap()
    };
    let base = gm(&[]);
    assert!(gm(&["--k-q", "10"]) < 0.6 * base);
    assert!(gm(&["--k-flow", "1.5"]) < base);
}

#[test]
fn bad_input_is_a_clear_error() {
    for (args, needle) in [(vec!["--k-flow", "0"], "--k-flow"), (vec!["--k-q=-1"], "k_q")] {
        let out = henre().args(["analyze", "loop", "--json"]).args(&args).output().unwrap();
        assert!(!out.status.success(), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle) && !err.contains("panicked"), "{args:?}: {err}");
    }
}
