//! The `henre-haptic` process in lockstep over iceoryx2: the test plays the clock (sensor
//! frames) and the planner (feedback) and checks that the scripted Elbow arrives tick by tick,
//! that the feedback's force reaches the scripted device (summary), and that a bad option is a
//! configuration error (exit 78).

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use henre_haptic::paths::ScriptedPath;
use henre_runtime::{Ipc, Tick};
use henre_shared_types::{HapticCommand, HapticFeedback, MotionMode, SensorFrame, ServiceId, haptic_flags, topic};

const PERIOD_NS: u64 = 1_000_000;

struct Kill(Child);
impl Drop for Kill {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn deployment(dir: &std::path::Path, prefix: &str) -> std::path::PathBuf {
    let p = dir.join("deploy.toml");
    std::fs::write(
        &p,
        format!(
            "[deployment]\nname = \"haptic-test\"\nprefix = \"{prefix}\"\nclock = \"lockstep\"\nservices = [\"haptic\"]\nlockstep_stall_ms = 3000\n\n[haptic]\ncontroller = \"half\"\n"
        ),
    )
    .unwrap();
    p
}

fn tmpdir(tag: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("henre-haptic-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn scripted_elbow_through_the_process_in_lockstep() {
    let prefix = format!("hapt_proc_{}_", std::process::id());
    let dir = tmpdir("elbow");
    let file = deployment(&dir, &prefix);
    let summary = dir.join("summary.json");
    let child = Command::new(env!("CARGO_BIN_EXE_henre-haptic"))
        .args(["--deployment", file.to_str().unwrap(), "--device", "scripted", "--path", "elbow", "--lead-in", "0.5"])
        .args(["--summary-out", summary.to_str().unwrap()])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut child = Kill(child);
    let ipc = Ipc::new(&prefix, "haptic-test-probe", None).unwrap();
    let mut clock = ipc.output::<SensorFrame>(topic::SENSOR_FRAME, ServiceId::ValveIo).unwrap();
    let mut planner = ipc.output::<HapticFeedback>(topic::HAPTIC_FEEDBACK, ServiceId::Planner).unwrap();
    let mut commands = ipc.input::<HapticCommand>(topic::HAPTIC_COMMAND, 0).unwrap();
    let path = ScriptedPath::elbow(0.5);
    let ticks = 1500u64;
    for k in 1..=ticks {
        let tick = Tick::lockstep(k, PERIOD_NS);
        clock.publish(&mut SensorFrame::default(), &tick, 0).unwrap();
        let start = Instant::now();
        let cmd = loop {
            commands.poll().unwrap();
            if let Some(c) = commands.newest().filter(|c| c.header.tick == k) {
                break *c;
            }
            let limit = if k == 1 { 20 } else { 5 };
            assert!(start.elapsed() < Duration::from_secs(limit), "no haptic command for tick {k}");
            if let Ok(Some(st)) = child.0.try_wait() {
                panic!("henre-haptic exited: {st}");
            }
            clock.update_connections();
            planner.update_connections();
            std::thread::sleep(Duration::from_micros(200));
        };
        let t = (k - 1) as f64 * 1e-3;
        assert_eq!(cmd.task_position, path.at(t).0, "tick {k}");
        assert_eq!(cmd.mode, MotionMode::Position as u32);
        assert!(cmd.flags & haptic_flags::ENGAGED != 0);
        assert_eq!(cmd.controller, henre_shared_types::ShapingController::Half as u32, "[haptic] section applied");
        assert_eq!(cmd.header.source, ServiceId::Haptic as u32);
        // the planner answers: a coupling force of 20 kN outwards
        let mut fb = HapticFeedback {
            coupling_force: [0.0, 20_000.0, 0.0, 0.0],
            bucket_pose: cmd.task_position,
            beta: [1.0; 2],
            ..Default::default()
        };
        planner.publish(&mut fb, &tick, 0).unwrap();
    }
    let pid = child.0.id();
    let _ = Command::new("kill").args(["-INT", &pid.to_string()]).status();
    let start = Instant::now();
    while child.0.try_wait().unwrap().is_none() {
        assert!(start.elapsed() < Duration::from_secs(10), "henre-haptic did not stop on SIGINT");
        std::thread::sleep(Duration::from_millis(10));
    }
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
    assert!(s["cycles"].as_u64().unwrap() >= ticks, "{s}");
    // 20 kN / s_f = 2 N displayed on the scripted device
    assert!((s["device"]["max_force_n"].as_f64().unwrap() - 2.0).abs() < 1e-9, "{s}");
    assert_eq!(s["device"]["path"], "elbow");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_unavailable_backend_is_a_configuration_error() {
    let prefix = format!("hapt_bad_{}_", std::process::id());
    let dir = tmpdir("bad");
    let file = deployment(&dir, &prefix);
    let out = Command::new(env!("CARGO_BIN_EXE_henre-haptic"))
        .args(["--deployment", file.to_str().unwrap(), "--device", "phantom"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(78));
    assert!(String::from_utf8_lossy(&out.stderr).contains("not available"));
    let out = Command::new(env!("CARGO_BIN_EXE_henre-haptic"))
        .args(["--deployment", file.to_str().unwrap(), "--device", "operator", "--skill", "2"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(78));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--skill"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn exit_when_done_stops_after_the_scripted_path() {
    let prefix = format!("hapt_done_{}_", std::process::id());
    let dir = tmpdir("done");
    let file = deployment(&dir, &prefix);
    let child = Command::new(env!("CARGO_BIN_EXE_henre-haptic"))
        .args([
            "--deployment",
            file.to_str().unwrap(),
            "--device",
            "scripted",
            "--path",
            "arc",
            "--lead-in",
            "0.1",
            "--exit-when-done",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut child = Kill(child);
    let ipc = Ipc::new(&prefix, "haptic-done-probe", None).unwrap();
    let mut clock = ipc.output::<SensorFrame>(topic::SENSOR_FRAME, ServiceId::ValveIo).unwrap();
    let mut planner = ipc.output::<HapticFeedback>(topic::HAPTIC_FEEDBACK, ServiceId::Planner).unwrap();
    let mut commands = ipc.input::<HapticCommand>(topic::HAPTIC_COMMAND, 0).unwrap();
    let mut last_tick = 0;
    let start = Instant::now();
    let mut k = 1u64;
    let status = loop {
        if let Some(st) = child.0.try_wait().unwrap() {
            break st;
        }
        assert!(start.elapsed() < Duration::from_secs(60), "still running at tick {k}");
        commands.poll().unwrap();
        if let Some(c) = commands.newest()
            && c.header.tick > last_tick
        {
            last_tick = c.header.tick;
            // the planner answers every command (the haptic awaits it in lockstep, lag 1)
            let mut fb = HapticFeedback { bucket_pose: c.task_position, beta: [1.0; 2], ..Default::default() };
            planner.publish(&mut fb, &Tick::lockstep(last_tick, PERIOD_NS), 0).unwrap();
        }
        if last_tick + 1 >= k {
            // the previous tick is answered (or this is the first): announce the next one
            clock.publish(&mut SensorFrame::default(), &Tick::lockstep(k, PERIOD_NS), 0).unwrap();
            k += 1;
        } else {
            clock.update_connections();
            planner.update_connections();
            std::thread::sleep(Duration::from_micros(200));
        }
    };
    assert!(status.success(), "{status}");
    // the arc lasts 0.1 + 5 s: the process stops on the cycle that reaches it
    assert!((5100..=5105).contains(&last_tick), "last command at tick {last_tick}");
    let _ = std::fs::remove_dir_all(&dir);
}
