//! A service whose section of the deployment file is bad exits with EX_CONFIG (78), says which
//! key was wrong, and is not restarted by the launcher (a restart loop would never fix a file);
//! the others keep running and the machine stays safe.

use std::time::Duration;

use henre_launcher::{Event, ProcState};
use henre_shared_types::ServiceId;
use henre_system_tests::{Harness, Spec};

#[test]
fn a_bad_config_section_exits_78_names_the_key_and_is_not_restarted() -> anyhow::Result<()> {
    let mut spec = Spec::fault_bench();
    // the real supervisor (not the producer helper) with a key its section does not have
    spec.programs.retain(|(s, _)| *s != ServiceId::Supervisor);
    spec.extra_toml = "\n[supervisor]\nbogus_gain_typo = 1.0\n".into();
    let mut h = Harness::start("badcfg", spec)?;
    let exited = |h: &Harness| {
        h.events.iter().any(|e| matches!(e, Event::Exited { name, .. } if name == ServiceId::Supervisor.name()))
    };
    let end = std::time::Instant::now() + Duration::from_secs(20);
    while !exited(&h) && std::time::Instant::now() < end {
        h.run_for(Duration::from_millis(50))?;
    }
    assert!(exited(&h), "the supervisor did not exit: {}\n{}", h.system.status(), h.logs());
    // give a (wrong) restart time to happen: the back-off of the harness is 100 ms
    h.run_for(Duration::from_secs(1))?;

    let exit = h
        .events
        .iter()
        .find_map(|e| match e {
            Event::Exited { name, status, restart_in, .. } if name == ServiceId::Supervisor.name() => {
                Some((status.clone(), *restart_in))
            }
            _ => None,
        })
        .expect("exit event");
    assert_eq!(exit.0, "exit 78", "{exit:?}");
    assert_eq!(exit.1, None, "a configuration error must not be scheduled for a restart");
    assert_eq!(h.restarts(ServiceId::Supervisor), 0);
    let state = h.system.launcher.states().into_iter().find(|(n, ..)| n == ServiceId::Supervisor.name());
    assert!(matches!(state, Some((_, ProcState::Exited { .. }, 0))), "{state:?}");
    let starts = h
        .events
        .iter()
        .filter(|e| matches!(e, Event::Restarted { name, .. } if name == ServiceId::Supervisor.name()))
        .count();
    assert_eq!(starts, 0);

    // the error names the section and the key
    let log = h.log_of(ServiceId::Supervisor);
    assert!(log.contains("bogus_gain_typo"), "the error must name the key:\n{log}");
    assert!(log.contains("supervisor"), "the error must name the section:\n{log}");
    assert!(log.contains("exit 78"), "{log}");

    // the rest of the system runs on (and the watchdog holds: its supervisor is missing)
    for s in [ServiceId::Watchdog, ServiceId::ValveIo, ServiceId::SimPlant] {
        assert!(h.pid(s).is_some(), "{} not running: {}", s.name(), h.system.status());
        assert_eq!(h.restarts(s), 0, "{} restarted", s.name());
    }
    assert!(h.probe.log.last_safety().is_some_and(|s| s.hold == 1), "the watchdog must hold without the supervisor");
    Ok(())
}

/// Errors a service finds itself — an unknown option, a scenario its section cannot validate, a
/// machine or soil file that does not load — exit 78 too and name what was wrong; relative paths
/// in a service section resolve against the deployment file's directory, also when the service
/// runs in another working directory.
#[test]
fn service_found_errors_exit_78_and_relative_paths_resolve_against_the_deployment() -> anyhow::Result<()> {
    let prefix = henre_runtime::ScopedPrefix::new("svccfg");
    let dir = std::env::temp_dir().join(prefix.as_str());
    std::fs::create_dir_all(&dir)?;
    // a soil file next to the deployment with a key the soil does not have: the error names the
    // key, so the service found the file in the deployment's directory (not in its cwd or `/`)
    std::fs::write(dir.join("my-soil.toml"), "no_such_soil_key = 1\n")?;
    let machine = "machine = \"missing-machine.toml\"\n";
    let cases: [(&str, &[&str], &str, &[&str]); 6] = [
        ("henre-sim-plant", &["--bogus"], "", &["unknown option", "--bogus"]),
        ("henre-sim-plant", &[], "[sim-plant]\nscenario = \"moon\"\n", &["scenario", "moon"]),
        ("henre-sim-plant", &[], "[sim-plant]\nscenario = \"my-soil.toml\"\n", &["my-soil.toml", "no_such_soil_key"]),
        ("henre-supervisor", &["--fast"], "", &["unknown option", "--fast"]),
        ("henre-planner", &[], machine, &["machine file", "missing-machine.toml"]),
        ("henre-recorder", &["--out"], "", &["--out needs a file"]),
    ];
    // one build check for all of them (under cargo each check is a `cargo build`)
    let exes =
        henre_launcher::find_executables(&["henre-sim-plant", "henre-supervisor", "henre-planner", "henre-recorder"])?;
    let exe_path = |name: &str| exes.iter().find(|p| p.ends_with(name)).cloned().expect("looked up above");
    let p = dir.join("deployment.toml");
    for (exe, args, extra, needles) in cases {
        // `extra` goes right after the [deployment] keys (the machine line belongs there)
        let text = format!(
            "[deployment]\nprefix = \"{}\"\nclock = \"lockstep\"\nservices = [\"sim-plant\"]\n{extra}",
            prefix.as_str()
        );
        std::fs::write(&p, text)?;
        let out = std::process::Command::new(exe_path(exe))
            .arg("--deployment")
            .arg(&p)
            .args(args)
            .current_dir(std::env::temp_dir())
            .output()?;
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(78), "{exe} {args:?} with {extra:?}: {:?}\n{stderr}", out.status);
        for n in needles {
            assert!(stderr.contains(n), "{exe} {args:?}: the error must name {n:?}:\n{stderr}");
        }
    }
    std::fs::remove_dir_all(&dir)?;
    Ok(())
}
