//! Loading and validating machine files: the embedded default is valid, and every kind of bad
//! file is rejected with an error that names the field and the reason.

#![allow(clippy::needless_range_loop)]

use henre_machine::{JD47_TOML, Machine, MachineError};

/// The embedded file with one exact substring replaced (which must occur exactly once).
fn edited(from: &str, to: &str) -> String {
    assert_eq!(JD47_TOML.matches(from).count(), 1, "`{from}` must occur exactly once in jd47.toml");
    JD47_TOML.replacen(from, to, 1)
}

fn error_of(toml: &str) -> MachineError {
    match Machine::from_toml_str(toml) {
        Ok(_) => panic!("the edited machine file was accepted"),
        Err(e) => e,
    }
}

fn assert_invalid(toml: &str, field: &str, reason_contains: &str) {
    match error_of(toml) {
        MachineError::Invalid { field: f, reason } => {
            assert_eq!(f, field, "wrong field (reason: {reason})");
            assert!(reason.contains(reason_contains), "reason `{reason}` does not mention `{reason_contains}`");
        }
        other => panic!("expected an Invalid error on {field}, got {other}"),
    }
}

#[test]
fn embedded_jd47_is_valid() {
    let m = Machine::from_toml_str(JD47_TOML).expect("embedded machine file");
    assert_eq!(m.name, "jd47");
    assert_eq!(Machine::jd47().dh, m.dh);
    assert!((m.dh.a2_m - 48.0 * 0.0254).abs() < 1e-12, "Table 3.1");
    assert!((m.hydraulics.max_pressure_pa - 12.0e6).abs() < 1e-6);
    assert!((m.hydraulics.pump_flow_rated_m3s - 35.0 / 60_000.0).abs() < 1e-15);
    assert!((m.valves[3].dead_band_m - 0.0008).abs() < 1e-15);
    assert!((m.valves[1].dynamics.omega_n_rad_s - 44.1).abs() < 1e-12);
}

#[test]
fn from_file_reads_and_names_the_path() {
    let dir = std::env::temp_dir().join(format!("henre-machine-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let good = dir.join("good.toml");
    std::fs::write(&good, JD47_TOML).unwrap();
    assert!(Machine::from_file(&good).is_ok());
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, edited("a2_m = 1.2192", "a2_m = \"long\"")).unwrap();
    let e = Machine::from_file(&bad).unwrap_err().to_string();
    assert!(e.contains("bad.toml") && e.contains("a2_m"), "{e}");
    let missing = Machine::from_file(&dir.join("nope.toml")).unwrap_err();
    assert!(matches!(missing, MachineError::Io { .. }), "{missing}");
}

#[test]
fn missing_field_is_named() {
    let toml = edited("a3_m = 0.98298", "");
    let e = error_of(&toml);
    assert!(matches!(e, MachineError::Parse(_)));
    assert!(e.to_string().contains("a3_m"), "{e}");
}

#[test]
fn unknown_field_is_rejected() {
    let toml = edited("a3_m = 0.98298", "a3_m = 0.98298\na5_m = 0.1");
    let e = error_of(&toml).to_string();
    assert!(e.contains("a5_m"), "{e}");
}

#[test]
fn linkage_that_cannot_close_is_rejected() {
    // boom: R1A + R1B = 1.0 m, a cylinder that extends to 1.05 m cannot close the triangle
    assert_invalid(&edited("max_length_m = 0.990", "max_length_m = 1.05"), "linkage.boom", "triangle inequality");
    // stick: |R2C − R2D| = 0.69 m, retracted length 0.68 m is shorter
    assert_invalid(&edited("min_length_m = 0.703", "min_length_m = 0.68"), "linkage.stick", "triangle inequality");
    // bucket four-bar: a link GH too short to reach from H to G
    assert_invalid(&edited("r_hg_m = 0.194", "r_hg_m = 0.05"), "linkage.bucket", "");
}

#[test]
fn stroke_that_cannot_reach_a_joint_limit_is_rejected() {
    // the boom stop is at +67.9 deg: a software limit of 70 deg needs a shorter cylinder
    assert_invalid(&edited("boom_max_deg = 65.0", "boom_max_deg = 70.0"), "limits.boom_max_deg", "cannot reach");
    assert_invalid(&edited("stick_min_deg = -150.0", "stick_min_deg = -155.0"), "limits.stick_min_deg", "cannot reach");
    assert_invalid(&edited("bucket_max_deg = 10.0", "bucket_max_deg = 20.0"), "limits.bucket_max_deg", "cannot reach");
    assert_invalid(&edited("swing_max_deg = 87.0", "swing_max_deg = 95.0"), "linkage.swing", "cannot reach");
}

#[test]
fn non_physical_mass_and_inertia_are_rejected() {
    assert_invalid(&edited("mass_kg = 75.0", "mass_kg = -75.0"), "links.boom.mass_kg", "> 0");
    assert_invalid(&edited("mass_kg = 45.0", "mass_kg = nan"), "links.stick.mass_kg", "finite");
    assert_invalid(&edited("inertia_kgm2 = 0.8", "inertia_kgm2 = 0.0"), "links.bucket.inertia_kgm2", "> 0");
    assert_invalid(&edited("inertia_kgm2 = 10.0", "inertia_kgm2 = 10000.0"), "links.boom.inertia_kgm2", "gyration");
}

#[test]
fn other_inconsistencies_are_rejected() {
    assert_invalid(
        &edited("rod_m = 0.0381                     # estimate: 1.5 in", "rod_m = 0.08"),
        "cylinders.boom.rod_m",
        "bore",
    );
    assert_invalid(&edited("stick_max_deg = -20.0", "stick_max_deg = 5.0"), "limits.stick_max_deg", "[-179, -1]");
    assert_invalid(&edited("boom_min_deg = -75.0", "boom_min_deg = 66.0"), "limits.boom_max_deg", "must exceed");
    assert_invalid(&edited("r_min_m = 0.30", "r_min_m = 3.5"), "limits.r_min_m", "no workspace");
    assert_invalid(
        &edited("pump_flow_idle_lpm = 15.0", "pump_flow_idle_lpm = 40.0"),
        "hydraulics.pump_flow_idle_lpm",
        "exceeds",
    );
    assert_invalid(
        &edited("max_pressure_mpa = 12.0", "max_pressure_mpa = 20.0"),
        "hydraulics.max_pressure_mpa",
        "stock relief",
    );
    let v = JD47_TOML.replacen("full_extend_fraction = 0.75", "full_extend_fraction = 0.45", 1);
    assert_invalid(&v, "valves.swing.neutral_fraction", "full_retract_fraction < neutral_fraction");
    let v = JD47_TOML.replacen("dead_band_mm = 0.8", "dead_band_mm = 9.0", 1);
    assert_invalid(&v, "valves.swing.dead_band_mm", "");
}

#[test]
fn with_limits_revalidates() {
    let m = Machine::jd47();
    let mut l = m.limits;
    l.max[1] = 80f64.to_radians();
    assert!(matches!(m.with_limits(l), Err(MachineError::Invalid { .. })));
    let mut l = m.limits;
    l.max[1] = 60f64.to_radians();
    assert!(m.with_limits(l).is_ok());
}

#[test]
fn bucket_section_is_the_soil_bucket() {
    // the JD 47 bucket: the values the soil model was tuned with (docs/soil.md)
    let m = Machine::jd47();
    assert_eq!(m.bucket.width_m, 0.41);
    assert_eq!(m.bucket.capacity_m3, 0.07);
    assert_eq!(m.bucket.heel_in_chord_m, [0.17, -0.24]);
    // every value is read from the file
    let wide = Machine::from_toml_str(&edited("width_m = 0.41 ", "width_m = 0.6 ")).unwrap();
    assert_eq!(wide.bucket.width_m, 0.6);
    let big = Machine::from_toml_str(&edited("capacity_m3 = 0.07 ", "capacity_m3 = 0.1 ")).unwrap();
    assert_eq!(big.bucket.capacity_m3, 0.1);
    let heel =
        Machine::from_toml_str(&edited("heel_in_chord_m = [0.17, -0.24]", "heel_in_chord_m = [0.2, -0.2]")).unwrap();
    assert_eq!(heel.bucket.heel_in_chord_m, [0.2, -0.2]);
    // a file written before capacity and heel were in the schema gets the JD 47 bucket's
    let old = edited("capacity_m3 = 0.07 ", "# ").replacen("heel_in_chord_m = [0.17, -0.24]", "", 1);
    let old = Machine::from_toml_str(&old).unwrap();
    assert_eq!(old.bucket, m.bucket);
}

#[test]
fn bad_bucket_is_rejected_naming_the_field() {
    assert_invalid(&edited("width_m = 0.41 ", "width_m = 0.05 "), "bucket.width_m", "[0.1, 2]");
    assert_invalid(&edited("width_m = 0.41 ", "width_m = nan "), "bucket.width_m", "finite");
    assert_invalid(&edited("capacity_m3 = 0.07 ", "capacity_m3 = 0.0 "), "bucket.capacity_m3", "[0.001, 2]");
    assert_invalid(&edited("capacity_m3 = 0.07 ", "capacity_m3 = inf "), "bucket.capacity_m3", "finite");
    // a heel beyond the bucket's length a4 = 0.4699 m
    let far = edited("heel_in_chord_m = [0.17, -0.24]", "heel_in_chord_m = [0.17, -0.6]");
    assert_invalid(&far, "bucket.heel_in_chord_m[1]", "dh.a4_m");
    let long = edited("heel_in_chord_m = [0.17, -0.24]", "heel_in_chord_m = [0.4, -0.4]");
    assert_invalid(&long, "bucket.heel_in_chord_m", "[0.02, dh.a4_m");
    let short = edited("heel_in_chord_m = [0.17, -0.24]", "heel_in_chord_m = [0.01, 0.0]");
    assert_invalid(&short, "bucket.heel_in_chord_m", "[0.02, dh.a4_m");
    // the heel is checked against this machine's a4: a shorter bucket rejects the same heel
    let stubby = edited("a4_m = 0.4699", "a4_m = 0.25");
    assert_invalid(&stubby, "bucket.heel_in_chord_m", "0.25");
    // the heel is two numbers
    let e = error_of(&edited("heel_in_chord_m = [0.17, -0.24]", "heel_in_chord_m = [0.17]")).to_string();
    assert!(e.contains("heel_in_chord_m"), "{e}");
    // unknown bucket fields are rejected (no silent typo)
    let e = error_of(&edited("capacity_m3 = 0.07 ", "capacity_m3 = 0.07\ncapacty_m3 = 0.1 ")).to_string();
    assert!(e.contains("capacty_m3"), "{e}");
}

#[test]
fn with_bucket_revalidates() {
    let m = Machine::jd47();
    let b = henre_machine::BucketGeometry { capacity_m3: 0.2, ..m.bucket };
    let big = m.with_bucket(b).unwrap();
    assert_eq!(big.bucket.capacity_m3, 0.2);
    assert_eq!(big.dh, m.dh, "only the bucket changes");
    let nan = henre_machine::BucketGeometry { width_m: f64::NAN, ..m.bucket };
    assert!(matches!(m.with_bucket(nan), Err(MachineError::Invalid { field, .. }) if field == "bucket.width_m"));
    let off = henre_machine::BucketGeometry { heel_in_chord_m: [0.5, 0.0], ..m.bucket };
    assert!(
        matches!(m.with_bucket(off), Err(MachineError::Invalid { field, .. }) if field == "bucket.heel_in_chord_m[0]")
    );
}
