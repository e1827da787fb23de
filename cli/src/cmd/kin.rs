//! `henre kin`: the kinematics of the machine file (thesis Ch. 3) from the command line.
//!
//! - `henre kin fk --joints θ1,θ2,θ3,θ4 [--distal] [--json]` → forward kinematics;
//!   `--json`: `{"theta","r","z","phi","x","y"}` (rad, m).
//! - `henre kin ik --theta … --r … --z … --phi … [--distal] [--method closed|gradient]
//!   [--iterations N] [--json]` → constrained inverse kinematics (§3.2.4); `--json`:
//!   `{"joints":[4],"cylinders":[5],"actuators":[4],"active_constraints":[names],
//!   "active_bits","region","achieved":{"theta","r","z","phi"},"method","point","cost",
//!   "iterations"}`. `cylinders` are the five lengths `[swing_a, swing_b, boom, stick,
//!   bucket]` (m), `actuators` the `[θ1, y2, y3, y4]` array.
//! - `henre kin cyl --joints θ1,θ2,θ3,θ4 | --actuators θ1,y2,y3,y4 [--json]` → the other
//!   side; `--json`: `{"joints","actuators","cylinders","actuator_jacobian",
//!   "swing_dlength_dtheta"}`.
//! - `henre kin workspace [--out FILE.png] [--joints …] [--json]` → the r–z workspace with the
//!   region edges of Fig. 3.4/3.5, the r_min line, the manipulator and the SPEC §4 test paths;
//!   `--json`: `{"path","r_max_m","z_min_m","regions"}`.
//!
//! Units are SI (rad, m); `--deg` reads the input angles in degrees. `--machine FILE` loads
//! another machine file instead of the embedded `jd47`. Non-finite or malformed numbers are an
//! error and a non-zero exit.

use std::collections::BTreeSet;
use std::f64::consts::{FRAC_PI_2, PI};
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use henre_machine::{
    ControlPoint, CylinderId, GradientIk, GradientIkConfig, IkSolution, Machine, TaskPose, constraint_bits,
};
use henre_plot::{Series, xy_png};
use serde_json::json;

#[derive(clap::Args)]
pub struct KinArgs {
    /// Machine file (TOML) instead of the embedded `jd47`.
    #[arg(long, global = true, value_name = "FILE")]
    pub machine: Option<PathBuf>,
    /// Print exactly one JSON object on stdout.
    #[arg(long, global = true)]
    pub json: bool,
    /// Read input angles in degrees (outputs stay SI).
    #[arg(long, global = true)]
    pub deg: bool,
    #[command(subcommand)]
    pub what: KinWhat,
}

#[derive(clap::Subcommand)]
pub enum KinWhat {
    /// Forward kinematics: joints → task pose.
    Fk(FkArgs),
    /// Constrained inverse kinematics: task pose → joints within the limits.
    Ik(IkArgs),
    /// Joint ↔ cylinder maps.
    Cyl(CylArgs),
    /// Draw the r–z workspace with the region edges (Fig. 3.4/3.5).
    Workspace(WorkspaceArgs),
}

#[derive(clap::Args)]
pub struct FkArgs {
    /// θ1,θ2,θ3,θ4 (rad, or deg with --deg).
    #[arg(long, value_name = "LIST", allow_hyphen_values = true)]
    pub joints: String,
    /// The bucket tip P04 instead of the wrist P03.
    #[arg(long)]
    pub distal: bool,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Method {
    /// Closed-form region method (Fig. 3.4/3.5).
    Closed,
    /// Weighted projected descent on L (Eq. 3.47).
    Gradient,
}

#[derive(clap::Args)]
pub struct IkArgs {
    /// Swing θ (rad, or deg with --deg).
    #[arg(long, allow_hyphen_values = true)]
    pub theta: String,
    /// Radius r (m).
    #[arg(long, allow_hyphen_values = true)]
    pub r: String,
    /// Height z above the boom pin (m).
    #[arg(long, allow_hyphen_values = true)]
    pub z: String,
    /// Bucket angle φ (rad, or deg with --deg).
    #[arg(long, allow_hyphen_values = true)]
    pub phi: String,
    /// Control the bucket tip P04 instead of the wrist P03.
    #[arg(long)]
    pub distal: bool,
    #[arg(long, value_enum, default_value = "closed")]
    pub method: Method,
    /// Descent iterations for `--method gradient`.
    #[arg(long, default_value_t = GradientIkConfig::default().iterations)]
    pub iterations: u32,
    /// W_φ of Eq. 3.47 for `--method gradient` (W_r = W_z = 1 m⁻²).
    #[arg(long, default_value_t = GradientIkConfig::default().w_phi)]
    pub w_phi: f64,
}

#[derive(clap::Args)]
pub struct CylArgs {
    /// θ1,θ2,θ3,θ4 → cylinder lengths.
    #[arg(long, value_name = "LIST", allow_hyphen_values = true, conflicts_with = "actuators")]
    pub joints: Option<String>,
    /// θ1,y2,y3,y4 (rad, m) → joints.
    #[arg(long, value_name = "LIST", allow_hyphen_values = true)]
    pub actuators: Option<String>,
}

#[derive(clap::Args)]
pub struct WorkspaceArgs {
    /// Output PNG.
    #[arg(long, default_value = "workspace.png")]
    pub out: PathBuf,
    /// Pose of the manipulator drawn (θ1,θ2,θ3,θ4); default the Fig. 3.1 pose.
    #[arg(long, value_name = "LIST", allow_hyphen_values = true)]
    pub joints: Option<String>,
    /// Grid resolution of the region map (cells per axis).
    #[arg(long, default_value_t = 200)]
    pub grid: usize,
}

pub fn run(args: KinArgs) -> anyhow::Result<()> {
    let machine = match &args.machine {
        Some(p) => Machine::from_file(p).with_context(|| format!("loading machine file {}", p.display()))?,
        None => Machine::jd47(),
    };
    let angle = if args.deg { PI / 180.0 } else { 1.0 };
    match &args.what {
        KinWhat::Fk(a) => fk(&machine, a, angle, args.json),
        KinWhat::Ik(a) => ik(&machine, a, angle, args.json),
        KinWhat::Cyl(a) => cyl(&machine, a, angle, args.json),
        KinWhat::Workspace(a) => workspace(&machine, a, angle, args.json),
    }
}

fn number(name: &str, s: &str) -> anyhow::Result<f64> {
    let v: f64 = s.trim().parse().with_context(|| format!("--{name}: `{s}` is not a number"))?;
    if !v.is_finite() {
        bail!("--{name}: {v} is not a finite number");
    }
    Ok(v)
}

fn list4(name: &str, s: &str) -> anyhow::Result<[f64; 4]> {
    let parts: Vec<&str> = s.split(',').collect();
    if parts.len() != 4 {
        bail!("--{name}: expected 4 comma-separated numbers, got {} in `{s}`", parts.len());
    }
    let mut out = [0.0; 4];
    for (o, p) in out.iter_mut().zip(&parts) {
        *o = number(name, p)?;
    }
    Ok(out)
}

/// Joints from the command line: all four are angles.
fn joints_arg(name: &str, s: &str, angle: f64) -> anyhow::Result<[f64; 4]> {
    Ok(list4(name, s)?.map(|v| v * angle))
}

fn point(distal: bool) -> ControlPoint {
    if distal { ControlPoint::Distal } else { ControlPoint::Proximal }
}

fn point_name(p: ControlPoint) -> &'static str {
    match p {
        ControlPoint::Proximal => "proximal",
        ControlPoint::Distal => "distal",
    }
}

fn print_json(v: serde_json::Value) -> anyhow::Result<()> {
    println!("{}", serde_json::to_string(&v)?);
    Ok(())
}

fn fk(m: &Machine, a: &FkArgs, angle: f64, json: bool) -> anyhow::Result<()> {
    let q = joints_arg("joints", &a.joints, angle)?;
    let p = point(a.distal);
    let pose = m.forward(&q, p);
    let c = pose.cartesian();
    if json {
        return print_json(json!({"theta": pose.theta, "r": pose.r, "z": pose.z, "phi": pose.phi, "x": c.x, "y": c.y}));
    }
    println!("{} of {} at joints {}", if a.distal { "tip P04" } else { "wrist P03" }, m.name, fmt_angles(&q));
    println!("  θ = {:.6} rad ({:.3}°)", pose.theta, pose.theta.to_degrees());
    println!("  r = {:.6} m   z = {:.6} m", pose.r, pose.z);
    println!("  φ = {:.6} rad ({:.3}°)", pose.phi, pose.phi.to_degrees());
    println!("  x = {:.6} m   y = {:.6} m", c.x, c.y);
    if !m.limits.contains(&q, 0.0) {
        println!("  note: outside the software joint limits");
    }
    Ok(())
}

fn fmt_angles(q: &[f64; 4]) -> String {
    let d: Vec<String> = q.iter().map(|v| format!("{:.3}°", v.to_degrees())).collect();
    format!("[{}]", d.join(", "))
}

fn active_names(bits: u32) -> Vec<&'static str> {
    constraint_bits::names(bits).collect()
}

fn ik(m: &Machine, a: &IkArgs, angle: f64, json: bool) -> anyhow::Result<()> {
    let target = TaskPose::new(
        number("theta", &a.theta)? * angle,
        number("r", &a.r)?,
        number("z", &a.z)?,
        number("phi", &a.phi)? * angle,
    );
    let p = point(a.distal);
    let sol: IkSolution = match a.method {
        Method::Closed => m.constrained_inverse(&target, p)?,
        Method::Gradient => {
            let cfg = GradientIkConfig { iterations: a.iterations, w_phi: a.w_phi, ..GradientIkConfig::default() };
            let mut g = GradientIk::new(cfg)?;
            g.solve(m, &target, p)?
        }
    };
    let actuators = m.actuators_from_joints(&sol.joints);
    let cylinders = m.cylinder_lengths(&sol.joints);
    let method = match a.method {
        Method::Closed => "closed",
        Method::Gradient => "gradient",
    };
    if json {
        return print_json(json!({
            "joints": sol.joints,
            "cylinders": cylinders,
            "actuators": actuators,
            "active_constraints": active_names(sol.active),
            "active_bits": sol.active,
            "region": sol.region.name(),
            "achieved": {"theta": sol.pose.theta, "r": sol.pose.r, "z": sol.pose.z, "phi": sol.pose.phi},
            "method": method,
            "point": point_name(p),
            "cost": sol.cost,
            "iterations": sol.iterations,
        }));
    }
    println!("{method} constrained IK ({}) on {}", point_name(p), m.name);
    println!("  joints    {:?} rad", sol.joints);
    println!("            {}", fmt_angles(&sol.joints));
    println!("  region    {}   active {:?}", sol.region.name(), active_names(sol.active));
    println!(
        "  achieved  θ {:.6}  r {:.6} m  z {:.6} m  φ {:.6} rad ({:.3}°)",
        sol.pose.theta,
        sol.pose.r,
        sol.pose.z,
        sol.pose.phi,
        sol.pose.phi.to_degrees()
    );
    println!(
        "  error     r {:+.6} m  z {:+.6} m  φ {:+.6} rad   L = {:.3e}",
        target.r - sol.pose.r,
        target.z - sol.pose.z,
        henre_machine::wrap_angle(target.phi - sol.pose.phi),
        sol.cost
    );
    println!("  cylinders {:?} m (swing_a, swing_b, boom, stick, bucket)", cylinders);
    Ok(())
}

fn cyl(m: &Machine, a: &CylArgs, angle: f64, json: bool) -> anyhow::Result<()> {
    let joints = match (&a.joints, &a.actuators) {
        (Some(j), None) => {
            let q = joints_arg("joints", j, angle)?;
            m.try_actuators_from_joints(&q)?;
            q
        }
        (None, Some(y)) => {
            let mut v = list4("actuators", y)?;
            v[0] *= angle;
            m.joints_from_actuators(&v)?
        }
        _ => bail!("give exactly one of --joints or --actuators"),
    };
    let actuators = m.actuators_from_joints(&joints);
    let cylinders = m.cylinder_lengths(&joints);
    let jac = m.actuator_jacobian(&joints);
    let swing = m.swing_cylinders(joints[0]);
    if json {
        return print_json(json!({
            "joints": joints,
            "actuators": actuators,
            "cylinders": cylinders,
            "actuator_jacobian": jac,
            "swing_dlength_dtheta": swing.dlength_dtheta,
        }));
    }
    println!("{}: joints {} = {:?} rad", m.name, fmt_angles(&joints), joints);
    for (k, id) in CylinderId::ALL.iter().enumerate() {
        let c = m.cylinder(*id);
        let inside = cylinders[k] >= c.min_length_m && cylinders[k] <= c.max_length_m;
        println!(
            "  {:8} {:.5} m  (stroke {:.3}–{:.3} m{})",
            id.name(),
            cylinders[k],
            c.min_length_m,
            c.max_length_m,
            if inside { "" } else { ", OUTSIDE the stroke" }
        );
    }
    println!(
        "  ∂y/∂θ    [1, {:.5}, {:.5}, {:.5}] m/rad; swing {:?} m/rad",
        jac[1], jac[2], jac[3], swing.dlength_dtheta
    );
    Ok(())
}

/// The boundary of R00 (four arcs) as one closed polyline, and the limit poses.
fn workspace_edge(m: &Machine) -> (Vec<f64>, Vec<f64>) {
    let l = m.limits;
    let n = 200;
    let mut r = Vec::new();
    let mut z = Vec::new();
    let mut push = |t2: f64, t3: f64| {
        let p = m.forward(&[0.0, t2, t3, 0.0], ControlPoint::Proximal);
        r.push(p.r);
        z.push(p.z);
    };
    let lerp = |a: f64, b: f64, k: usize| a + (b - a) * k as f64 / n as f64;
    for k in 0..=n {
        push(lerp(l.min[1], l.max[1], k), l.max[2]);
    }
    for k in 0..=n {
        push(l.max[1], lerp(l.max[2], l.min[2], k));
    }
    for k in 0..=n {
        push(lerp(l.max[1], l.min[1], k), l.min[2]);
    }
    for k in 0..=n {
        push(l.min[1], lerp(l.min[2], l.max[2], k));
    }
    (r, z)
}

fn workspace(m: &Machine, a: &WorkspaceArgs, angle: f64, json: bool) -> anyhow::Result<()> {
    if a.grid < 20 || a.grid > 4000 {
        bail!("--grid: {} is outside [20, 4000]", a.grid);
    }
    let pose = match &a.joints {
        Some(s) => joints_arg("joints", s, angle)?,
        None => [20f64, 60.0, -80.0, -50.0].map(f64::to_radians),
    };
    let (edge_r, edge_z) = workspace_edge(m);
    let (r_lo, r_hi) = (-0.8, 3.0);
    let (z_lo, z_hi) = (-3.0, 2.8);
    // region map: boundaries between the regions of Fig. 3.4/3.5 on a grid
    let n = a.grid;
    let nz = ((z_hi - z_lo) / (r_hi - r_lo) * n as f64) as usize;
    let cell =
        |i: usize, j: usize| (r_lo + (r_hi - r_lo) * i as f64 / n as f64, z_lo + (z_hi - z_lo) * j as f64 / nz as f64);
    let mut names = vec![vec![""; nz + 1]; n + 1];
    let mut seen = BTreeSet::new();
    for (i, col) in names.iter_mut().enumerate() {
        for (j, name) in col.iter_mut().enumerate() {
            let (r, z) = cell(i, j);
            let s = m.constrained_inverse(&TaskPose::new(0.0, r, z, FRAC_PI_2), ControlPoint::Proximal)?;
            *name = s.region.name();
            seen.insert(*name);
        }
    }
    let (mut br, mut bz) = (Vec::new(), Vec::new());
    for i in 0..n {
        for j in 0..nz {
            // edges between two outside regions (the R00 edge is drawn as a line)
            let differs = |a: &str, b: &str| a != b && a != "R00" && b != "R00";
            if differs(names[i][j], names[i + 1][j]) || differs(names[i][j], names[i][j + 1]) {
                let (r, z) = cell(i, j);
                br.push(r + 0.5 * (r_hi - r_lo) / n as f64);
                bz.push(z + 0.5 * (z_hi - z_lo) / nz as f64);
            }
        }
    }
    // r_min line (wrist), manipulator, test paths, ground, boom at its limits
    let rmin = m.limits.r_min_m;
    let (rmin_r, rmin_z) = (vec![rmin, rmin], vec![z_lo, z_hi]);
    let d = m.dh;
    let (s2, c2) = pose[1].sin_cos();
    let (s23, c23) = (pose[1] + pose[2]).sin_cos();
    let (s24, c24) = (pose[1] + pose[2] + pose[3]).sin_cos();
    let o2 = (d.a1_m + d.a2_m * c2, d.a2_m * s2);
    let o3 = (o2.0 + d.a3_m * c23, o2.1 + d.a3_m * s23);
    let o4 = (o3.0 + d.a4_m * c24, o3.1 + d.a4_m * s24);
    let man_r = vec![0.0, d.a1_m, o2.0, o3.0, o4.0];
    let man_z = vec![0.0, 0.0, o2.1, o3.1, o4.1];
    let mut elbow_r = Vec::new();
    let mut elbow_z = Vec::new();
    let mut arc_r = Vec::new();
    let mut arc_z = Vec::new();
    for k in 0..=100 {
        let s = k as f64 / 100.0;
        elbow_r.push(2.10);
        elbow_z.push(0.60 - 0.40 * s);
        let t = s * FRAC_PI_2;
        arc_r.push(1.70 + 0.40 * t.cos());
        arc_z.push(0.20 + 0.40 * t.sin());
    }
    for k in 0..=100 {
        elbow_r.push(2.10 - 0.70 * k as f64 / 100.0);
        elbow_z.push(0.20);
    }
    let ground = -14.0 * 0.0254;
    let (ground_r, ground_z) = (vec![r_lo, r_hi], vec![ground, ground]);
    let l = m.limits;
    let o2p = (d.a1_m + d.a2_m * l.max[1].cos(), d.a2_m * l.max[1].sin());
    let o2m = (d.a1_m + d.a2_m * l.min[1].cos(), d.a2_m * l.min[1].sin());
    let (boom_r, boom_z) = (vec![o2p.0, d.a1_m, o2m.0], vec![o2p.1, 0.0, o2m.1]);
    let series = [
        Series::line("workspace edge R00 (wrist P03)", &edge_r, &edge_z),
        Series::points("region edges R_ij (Fig. 3.4/3.5)", &br, &bz),
        Series::dashed("r_min", &rmin_r, &rmin_z),
        Series::line("manipulator O0-O1-O2-O3-O4", &man_r, &man_z),
        Series::dashed("Elbow path (SPEC §4)", &elbow_r, &elbow_z),
        Series::dashed("Arc path (SPEC §4)", &arc_r, &arc_z),
        Series::dashed("ground (boom pin 14 in up)", &ground_r, &ground_z),
        Series::dashed("boom at its limits", &boom_r, &boom_z),
    ];
    let title = format!("{}: r-z workspace and constrained-IK regions", m.name);
    xy_png(&a.out, &title, "r (m)", "z (m)", &series, (900, 1200), true)
        .with_context(|| format!("writing {}", a.out.display()))?;
    let r_max = edge_r.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let z_min = edge_z.iter().cloned().fold(f64::INFINITY, f64::min);
    if json {
        return print_json(json!({
            "path": path_str(&a.out),
            "r_max_m": r_max,
            "z_min_m": z_min,
            "regions": seen.iter().collect::<Vec<_>>(),
        }));
    }
    println!("wrote {} (wrist reaches r ≤ {:.3} m, z ≥ {:.3} m; regions {:?})", a.out.display(), r_max, z_min, seen);
    Ok(())
}

fn path_str(p: &Path) -> String {
    p.display().to_string()
}

#[cfg(test)]
mod tests {
    use clap::Parser;

    use super::*;

    #[derive(Parser)]
    struct T {
        #[command(flatten)]
        kin: KinArgs,
    }

    fn run_args(args: &[&str]) -> anyhow::Result<()> {
        let mut v = vec!["kin"];
        v.extend_from_slice(args);
        let t = T::try_parse_from(v).map_err(|e| anyhow::anyhow!("{e}"))?;
        run(t.kin)
    }

    #[test]
    fn numbers_are_checked() {
        assert_eq!(list4("joints", "0, -1.5,2e-1,3").unwrap(), [0.0, -1.5, 0.2, 3.0]);
        assert!(list4("joints", "1,2,3").unwrap_err().to_string().contains("expected 4"));
        assert!(list4("joints", "1,2,NaN,3").unwrap_err().to_string().contains("not a finite"));
        assert!(list4("joints", "1,2,-inf,3").unwrap_err().to_string().contains("not a finite"));
        assert!(number("r", "1.0.0").unwrap_err().to_string().contains("--r"));
    }

    #[test]
    fn subcommands_run_and_reject_bad_input() {
        run_args(&["fk", "--joints", "0.3,1.0,-1.4,-0.9", "--json"]).unwrap();
        run_args(&["--deg", "fk", "--joints", "20,60,-80,-50", "--distal"]).unwrap();
        run_args(&["ik", "--theta", "0", "--r", "3", "--z", "-0.2", "--phi", "1.5", "--json"]).unwrap();
        run_args(&["ik", "--theta", "-0.2", "--r", "1.6", "--z", "0", "--phi", "-1.5", "--distal", "--method", "gradient"])
            .unwrap();
        run_args(&["cyl", "--joints", "0,0.5,-1.2,-0.9", "--json"]).unwrap();
        run_args(&["cyl", "--actuators", "0,0.77,0.9,0.8"]).unwrap();
        assert!(run_args(&["ik", "--theta", "0", "--r", "nan", "--z", "0", "--phi", "0"]).is_err());
        assert!(run_args(&["fk", "--joints", "0,0,0"]).is_err());
        assert!(run_args(&["cyl", "--actuators", "0,2.0,0.9,0.8"]).is_err());
        assert!(run_args(&["cyl"]).is_err());
        assert!(run_args(&["ik", "--theta", "0", "--r", "1", "--z", "0", "--phi", "0", "--method", "gradient", "--iterations", "0"]).is_err());
        assert!(run_args(&["--machine", "/nonexistent/machine.toml", "fk", "--joints", "0,0,0,0"]).is_err());
    }

    #[test]
    fn workspace_png_is_written() {
        let dir = std::env::temp_dir().join(format!("henre-kin-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let out = dir.join("ws.png");
        run_args(&["workspace", "--out", out.to_str().unwrap(), "--grid", "60", "--json"]).unwrap();
        assert!(std::fs::metadata(&out).unwrap().len() > 10_000);
        assert!(run_args(&["workspace", "--out", out.to_str().unwrap(), "--grid", "5"]).is_err());
    }
}
