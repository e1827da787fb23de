//! The shipped deployment files (`deploy/`) parse and validate, and the cab deployment's iceoryx2
//! config loads into a working node.

use std::path::PathBuf;

use henre_runtime::{DeploymentFile, Ipc, ScopedPrefix};

fn deploy(name: &str) -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../deploy")).join(name)
}

#[test]
fn cab_deployment_parses_and_its_iceoryx2_config_loads() {
    let file = DeploymentFile::load(&deploy("cab.toml")).expect("deploy/cab.toml is valid");
    let cfg =
        file.deployment.iceoryx2_config.as_ref().map(|p| file.resolve(p)).expect("cab.toml names an iceoryx2 config");
    assert!(cfg.is_file(), "{} exists", cfg.display());
    let prefix = ScopedPrefix::new("deploy_cfg");
    let ipc = Ipc::new(prefix.as_str(), "cfg-check", Some(&cfg)).expect("node from deploy/iceoryx2.toml");
    let c = ipc.config();
    assert!(c.global.node.cleanup_dead_nodes_on_creation);
    assert!(c.defaults.publish_subscribe.enable_safe_overflow);
    assert_eq!(c.global.creation_timeout, std::time::Duration::from_millis(500));
    drop(ipc);
}

#[test]
fn a_malformed_iceoryx2_config_is_a_clear_error() {
    let dir = std::env::temp_dir().join(format!("henre-ice-cfg-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "[global.node]\ncleanup-dead-nodes-on-creation = \"maybe\"\n").unwrap();
    let prefix = ScopedPrefix::new("deploy_bad");
    let err = Ipc::new(prefix.as_str(), "cfg-bad", Some(&bad)).err().expect("rejected");
    assert!(err.to_string().contains("bad.toml"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
