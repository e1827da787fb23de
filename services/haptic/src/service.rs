//! What `henre-haptic` is started with: the service options on its command line (after the
//! runtime's `--deployment/--prefix/--clock`), applied over the `[haptic]` section, and the
//! [`Backend`] they select.
//!
//! ```text
//! --device scripted --path elbow|arc|dig [--lead-in S] [--cycles N] [--pace clock|follow]
//! --device operator [--seed N] [--skill X] [--aggressiveness X] [--cycles N]
//! --device udp --bind ADDR --peer ADDR
//! --device gamepad [--js /dev/input/js0]          (resolved rate mode; no force display)
//! --controller off|half|full   --mode position|rate   --point wrist|tip
//! --swing-rate   --feedforward   --passivity on|off   --summary-out FILE
//! ```
//!
//! Without `--device` the backend comes from `[haptic.device]`; `backend = "none"` there and no
//! `--device` is an error naming both ways to choose one. A backend this build cannot provide
//! (e.g. `--device phantom`) is an error listing the available ones.

use std::net::SocketAddr;

use crate::config::{ControllerName, DeviceConfig, HapticConfig, ModeName, PointName};
use crate::device::{DeviceDisplay, DeviceSample, HapticDevice, ScriptedDevice};
use crate::operator::{OperatorConfig, SimulatedOperator};
use crate::paths::{PathName, ScriptedPath};
use crate::udp::{BridgeConfig, UdpDevice, UdpDeviceConfig};

/// Default lead-in of a scripted path (s): at rest at the start while the planner synchronises.
pub const DEFAULT_LEAD_IN_S: f64 = 3.0;

/// A bad service option.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OptionError {
    #[error("henre-haptic: {0} needs a value")]
    Missing(&'static str),
    #[error("henre-haptic: {option} {value:?}: {reason}")]
    Bad { option: &'static str, value: String, reason: &'static str },
    #[error("henre-haptic: unknown option {0:?} (see `henre-haptic --help` in docs/haptic.md)")]
    Unknown(String),
    #[error("henre-haptic: device backend {0:?} is not available in this build (available: scripted, operator, udp)")]
    Unavailable(String),
    #[error(
        "henre-haptic: no device: pass --device scripted|operator|udp or set [haptic.device] backend in the deployment"
    )]
    NoDevice,
    #[error("henre-haptic: {0}")]
    Config(String),
}

/// The scripted backend's choice.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScriptedChoice {
    pub path: PathName,
    pub lead_in_s: f64,
    pub cycles: u32,
    /// `--pace clock` (default) or `follow` ([`crate::device::Pacing`]).
    pub pacing: crate::device::Pacing,
}

/// Which backend to open.
#[derive(Clone, Debug, PartialEq)]
pub enum DeviceChoice {
    Scripted(ScriptedChoice),
    Operator(OperatorConfig),
    Udp {
        bind: SocketAddr,
        peer: SocketAddr,
        timeout_s: f64,
        max_latency_s: f64,
    },
    /// A Linux joystick device, in rate mode.
    Gamepad {
        path: std::path::PathBuf,
    },
}

/// Parsed service options.
#[derive(Clone, Debug, PartialEq)]
pub struct ServiceOptions {
    /// The `[haptic]` configuration with the options applied (validated).
    pub config: HapticConfig,
    pub device: DeviceChoice,
    /// Write a JSON summary (counters, operator statistics) here at exit.
    pub summary_out: Option<String>,
}

fn value<'a>(it: &mut impl Iterator<Item = &'a String>, opt: &'static str) -> Result<&'a String, OptionError> {
    it.next().ok_or(OptionError::Missing(opt))
}

fn number<T: std::str::FromStr>(v: &str, opt: &'static str, reason: &'static str) -> Result<T, OptionError> {
    v.parse().map_err(|_| OptionError::Bad { option: opt, value: v.to_string(), reason })
}

fn unit(v: &str, opt: &'static str) -> Result<f64, OptionError> {
    let x: f64 = number(v, opt, "expected a number in [0, 1]")?;
    if (0.0..=1.0).contains(&x) {
        Ok(x)
    } else {
        Err(OptionError::Bad { option: opt, value: v.to_string(), reason: "expected a number in [0, 1]" })
    }
}

impl ServiceOptions {
    /// Apply `args` over `config` (the `[haptic]` section).
    pub fn parse(args: &[String], config: &HapticConfig) -> Result<Self, OptionError> {
        let mut cfg = config.clone();
        let mut device: Option<String> = None;
        let (mut path, mut lead_in, mut cycles) = (None, DEFAULT_LEAD_IN_S, None::<u32>);
        let mut pacing = crate::device::Pacing::Clock;
        let (mut seed, mut skill, mut aggr) = (None::<u64>, None, None);
        let (mut bind, mut peer) = (None::<SocketAddr>, None::<SocketAddr>);
        let mut summary_out = None;
        let mut js = None;
        let mut mode_given = false;
        let mut it = args.iter();
        while let Some(a) = it.next() {
            match a.as_str() {
                "--device" => device = Some(value(&mut it, "--device")?.clone()),
                "--path" => {
                    let v = value(&mut it, "--path")?;
                    path = Some(PathName::parse(v).ok_or(OptionError::Bad {
                        option: "--path",
                        value: v.clone(),
                        reason: "expected elbow, arc or dig",
                    })?);
                }
                "--lead-in" => {
                    let v = value(&mut it, "--lead-in")?;
                    lead_in = number(v, "--lead-in", "expected seconds in [0, 600]")?;
                    if !(0.0..=600.0).contains(&lead_in) {
                        return Err(OptionError::Bad {
                            option: "--lead-in",
                            value: v.clone(),
                            reason: "expected seconds in [0, 600]",
                        });
                    }
                }
                "--pace" => {
                    let v = value(&mut it, "--pace")?;
                    pacing = match v.as_str() {
                        "clock" => crate::device::Pacing::Clock,
                        "follow" => crate::device::Pacing::FOLLOW,
                        _ => {
                            return Err(OptionError::Bad {
                                option: "--pace",
                                value: v.clone(),
                                reason: "expected clock or follow",
                            });
                        }
                    };
                }
                "--cycles" => {
                    let v = value(&mut it, "--cycles")?;
                    let n: u32 = number(v, "--cycles", "expected an integer in [1, 1000]")?;
                    if !(1..=1000).contains(&n) {
                        return Err(OptionError::Bad {
                            option: "--cycles",
                            value: v.clone(),
                            reason: "expected an integer in [1, 1000]",
                        });
                    }
                    cycles = Some(n);
                }
                "--seed" => seed = Some(number(value(&mut it, "--seed")?, "--seed", "expected an unsigned integer")?),
                "--skill" => skill = Some(unit(value(&mut it, "--skill")?, "--skill")?),
                "--aggressiveness" => aggr = Some(unit(value(&mut it, "--aggressiveness")?, "--aggressiveness")?),
                "--bind" => {
                    bind = Some(number(value(&mut it, "--bind")?, "--bind", "expected HOST:PORT, e.g. 0.0.0.0:47110")?)
                }
                "--peer" => {
                    peer = Some(number(value(&mut it, "--peer")?, "--peer", "expected HOST:PORT of the device host")?)
                }
                "--controller" => {
                    let v = value(&mut it, "--controller")?;
                    cfg.controller = match v.as_str() {
                        "off" => ControllerName::Off,
                        "half" => ControllerName::Half,
                        "full" => ControllerName::Full,
                        _ => {
                            return Err(OptionError::Bad {
                                option: "--controller",
                                value: v.clone(),
                                reason: "expected off, half or full",
                            });
                        }
                    };
                }
                "--mode" => {
                    mode_given = true;
                    let v = value(&mut it, "--mode")?;
                    cfg.mode = match v.as_str() {
                        "position" => ModeName::Position,
                        "rate" => ModeName::Rate,
                        _ => {
                            return Err(OptionError::Bad {
                                option: "--mode",
                                value: v.clone(),
                                reason: "expected position or rate",
                            });
                        }
                    };
                }
                "--point" => {
                    let v = value(&mut it, "--point")?;
                    cfg.control_point = match v.as_str() {
                        "wrist" => PointName::Wrist,
                        "tip" => PointName::Tip,
                        _ => {
                            return Err(OptionError::Bad {
                                option: "--point",
                                value: v.clone(),
                                reason: "expected wrist or tip",
                            });
                        }
                    };
                }
                "--passivity" => {
                    let v = value(&mut it, "--passivity")?;
                    cfg.passivity.enabled = match v.as_str() {
                        "on" => true,
                        "off" => false,
                        _ => {
                            return Err(OptionError::Bad {
                                option: "--passivity",
                                value: v.clone(),
                                reason: "expected on or off",
                            });
                        }
                    };
                }
                "--swing-rate" => cfg.swing_rate = true,
                "--feedforward" => cfg.force_feedforward = true,
                "--summary-out" => summary_out = Some(value(&mut it, "--summary-out")?.clone()),
                "--js" => js = Some(std::path::PathBuf::from(value(&mut it, "--js")?)),
                other => return Err(OptionError::Unknown(other.to_string())),
            }
        }
        let device = match device.as_deref() {
            Some("scripted") => {
                let path = path.ok_or(OptionError::Missing("--device scripted: --path"))?;
                let cycles = cycles.unwrap_or(1);
                DeviceChoice::Scripted(ScriptedChoice { path, lead_in_s: lead_in, cycles, pacing })
            }
            Some("operator") => {
                let mut o = match &cfg.device {
                    DeviceConfig::Operator(o) => o.clone(),
                    _ => OperatorConfig::default(),
                };
                if let Some(s) = seed {
                    o.seed = s;
                }
                if let Some(s) = skill {
                    o.skill = s;
                }
                if let Some(a) = aggr {
                    o.aggressiveness = a;
                }
                if let Some(c) = cycles {
                    o.task.cycles = c;
                }
                o.validate().map_err(|e| OptionError::Config(e.to_string()))?;
                DeviceChoice::Operator(o)
            }
            Some("udp") => {
                let (t, l, b0, p0) = match &cfg.device {
                    DeviceConfig::Udp { timeout_s, max_latency_s, bind, peer } => {
                        (*timeout_s, *max_latency_s, Some(*bind), Some(*peer))
                    }
                    _ => (0.05, 0.02, None, None),
                };
                let bind = bind.or(b0).ok_or(OptionError::Missing("--device udp: --bind"))?;
                let peer = peer.or(p0).ok_or(OptionError::Missing("--device udp: --peer"))?;
                DeviceChoice::Udp { bind, peer, timeout_s: t, max_latency_s: l }
            }
            Some("gamepad") => {
                // a gamepad is a rate device: position mode would make the stick's centre the bucket
                if mode_given && cfg.mode != ModeName::Rate {
                    return Err(OptionError::Bad {
                        option: "--mode",
                        value: "position".into(),
                        reason: "a gamepad drives in rate mode only",
                    });
                }
                cfg.mode = ModeName::Rate;
                DeviceChoice::Gamepad { path: js.unwrap_or_else(|| "/dev/input/js0".into()) }
            }
            Some(other) => return Err(OptionError::Unavailable(other.to_string())),
            None => match &cfg.device {
                DeviceConfig::None => return Err(OptionError::NoDevice),
                DeviceConfig::Operator(o) => DeviceChoice::Operator(o.clone()),
                DeviceConfig::Udp { bind, peer, timeout_s, max_latency_s } => {
                    DeviceChoice::Udp { bind: *bind, peer: *peer, timeout_s: *timeout_s, max_latency_s: *max_latency_s }
                }
            },
        };
        cfg.validate().map_err(|e| OptionError::Config(e.to_string()))?;
        Ok(Self { config: cfg, device, summary_out })
    }
}

/// What the simulated operator sees on the simulator's display (§6.3) from the plant's ground
/// truth: the bucket pose of the control point (forward kinematics of the true joints) and the
/// scene (bucket fill = volume / the machine file's bucket capacity, the ground under the tip
/// when the plant has one).
/// `None` if the truth is not finite.
pub fn seen_from_truth(
    machine: &henre_machine::Machine,
    truth: &henre_shared_types::PlantTruth,
    distal: bool,
) -> Option<([f64; 4], crate::operator::Scene)> {
    if !truth.joint_position.iter().all(|v| v.is_finite()) {
        return None;
    }
    let point = if distal { henre_machine::ControlPoint::Distal } else { henre_machine::ControlPoint::Proximal };
    let p = machine.forward(&truth.joint_position, point);
    let fill = truth.bucket_volume_m3 / machine.bucket.capacity_m3;
    let ground_z_m = if truth.ground_known == 1 && truth.ground_z_under_tip_m.is_finite() {
        truth.ground_z_under_tip_m
    } else {
        f64::NAN
    };
    let scene = crate::operator::Scene { bucket_fill: if fill.is_finite() { fill } else { f64::NAN }, ground_z_m };
    Some(([p.theta, p.r, p.z, p.phi], scene))
}

/// An open device backend (an enum, so the 1 kHz loop has no dynamic dispatch and the summary
/// can reach each backend's counters).
pub enum Backend {
    Scripted(ScriptedDevice, Box<ScriptedPath>),
    Operator(Box<SimulatedOperator>),
    Udp(Box<UdpDevice>),
    Gamepad(Box<crate::gamepad::GamepadDevice>),
}

impl Backend {
    /// The simulated operator, if that is the backend.
    pub fn operator_mut(&mut self) -> Option<&mut SimulatedOperator> {
        match self {
            Backend::Operator(o) => Some(o),
            _ => None,
        }
    }

    /// Open the chosen backend (binds the UDP socket).
    pub fn open(choice: &DeviceChoice, config: &HapticConfig) -> Result<Self, OptionError> {
        Ok(match choice {
            DeviceChoice::Scripted(s) => {
                let path = ScriptedPath::named(s.path, s.lead_in_s, s.cycles);
                Backend::Scripted(ScriptedDevice::from_path(path).with_pacing(s.pacing), Box::new(path))
            }
            DeviceChoice::Operator(o) => Backend::Operator(Box::new(
                SimulatedOperator::new(o, &config.mapping).map_err(|e| OptionError::Config(e.to_string()))?,
            )),
            DeviceChoice::Udp { bind, peer, timeout_s, max_latency_s } => {
                let cfg = UdpDeviceConfig {
                    bind: *bind,
                    bridge: BridgeConfig { peer: *peer, timeout_s: *timeout_s, max_latency_s: *max_latency_s },
                    max_reads_per_cycle: 16,
                };
                Backend::Udp(Box::new(
                    UdpDevice::new(&cfg).map_err(|e| OptionError::Config(format!("cannot bind UDP {bind}: {e}")))?,
                ))
            }
            DeviceChoice::Gamepad { path } => Backend::Gamepad(Box::new(
                crate::gamepad::GamepadDevice::open(path, crate::gamepad::GamepadLayout::default())
                    .map_err(|e| OptionError::Config(format!("cannot open the gamepad {}: {e}", path.display())))?,
            )),
        })
    }

    /// Whether the backend has nothing more to do (a finished operator, a scripted path played
    /// to its end — by its own clock τ when paced).
    pub fn finished(&self) -> bool {
        match self {
            Backend::Operator(o) => o.phase() == crate::operator::DigPhase::Done,
            Backend::Scripted(d, p) => d.path_time_s() >= p.duration_s(),
            _ => false,
        }
    }

    /// A JSON summary of the backend's counters.
    pub fn summary(&self) -> serde_json::Value {
        match self {
            Backend::Scripted(d, p) => serde_json::json!({
                "backend": "scripted",
                "path": p.name().as_str(),
                "duration_s": p.duration_s(),
                "path_time_s": d.path_time_s(),
                "max_force_n": d.max_force_n,
            }),
            Backend::Operator(o) => {
                let s = o.stats();
                serde_json::json!({
                    "backend": "operator",
                    "seed": o.config().seed,
                    "skill": o.config().skill,
                    "aggressiveness": o.config().aggressiveness,
                    "phase": format!("{:?}", o.phase()),
                    "cycles_completed": s.cycles_completed,
                    "force_peaks": s.force_peaks,
                    "hard_cues": s.hard_cues,
                    "believed_cues": s.believed_cues,
                    "first_cue_s": s.first_cue_s,
                    "detected": s.detection.is_some(),
                    "detection_s": s.detection.map(|d| d.time_s),
                    "max_felt_force_n": s.max_felt_force_n,
                    "transitions": o.transitions().iter().map(|(t, p)| serde_json::json!([t, format!("{p:?}")])).collect::<Vec<_>>(),
                })
            }
            Backend::Gamepad(g) => serde_json::json!({
                "backend": "gamepad",
                "ignored_events": g.state().ignored,
                "read_errors": g.read_errors,
            }),
            Backend::Udp(u) => {
                let c = u.counters();
                serde_json::json!({
                    "backend": "udp",
                    "accepted": c.accepted,
                    "malformed": c.malformed,
                    "oversized": c.oversized,
                    "checksum": c.checksum,
                    "foreign_peer": c.foreign_peer,
                    "out_of_order": c.out_of_order,
                    "stale": c.stale,
                    "timeouts": c.timeouts,
                    "send_errors": u.send_errors,
                    "receive_errors": u.receive_errors,
                })
            }
        }
    }
}

impl HapticDevice for Backend {
    #[inline]
    fn read(&mut self, t_s: f64) -> DeviceSample {
        match self {
            Backend::Scripted(d, _) => d.read(t_s),
            Backend::Operator(d) => d.read(t_s),
            Backend::Udp(d) => d.read(t_s),
            Backend::Gamepad(d) => d.read(t_s),
        }
    }
    #[inline]
    fn display(&mut self, display: &DeviceDisplay, t_s: f64) {
        match self {
            Backend::Scripted(d, _) => d.display(display, t_s),
            Backend::Operator(d) => d.display(display, t_s),
            Backend::Udp(d) => d.display(display, t_s),
            Backend::Gamepad(d) => d.display(display, t_s),
        }
    }
    fn name(&self) -> &'static str {
        match self {
            Backend::Scripted(d, _) => d.name(),
            Backend::Operator(d) => d.name(),
            Backend::Udp(d) => d.name(),
            Backend::Gamepad(d) => d.name(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(s: &str) -> Vec<String> {
        s.split_whitespace().map(String::from).collect()
    }

    #[test]
    fn options_select_backends_and_settings() {
        let base = HapticConfig::default();
        let o = ServiceOptions::parse(&args("--device scripted --path elbow --controller half"), &base).unwrap();
        assert!(matches!(o.device, DeviceChoice::Scripted(ScriptedChoice { path: PathName::Elbow, .. })));
        assert_eq!(o.config.controller, ControllerName::Half);
        let o =
            ServiceOptions::parse(&args("--device operator --seed 7 --skill 0.9 --aggressiveness 0.1"), &base).unwrap();
        match o.device {
            DeviceChoice::Operator(op) => assert_eq!((op.seed, op.skill, op.aggressiveness), (7, 0.9, 0.1)),
            other => panic!("{other:?}"),
        }
        let o =
            ServiceOptions::parse(&args("--device udp --bind 127.0.0.1:0 --peer 127.0.0.1:47111 --mode rate"), &base)
                .unwrap();
        assert!(matches!(o.device, DeviceChoice::Udp { .. }));
        assert_eq!(o.config.mode, ModeName::Rate);
    }

    #[test]
    fn bad_options_are_clear_errors() {
        let base = HapticConfig::default();
        let e = |s: &str| ServiceOptions::parse(&args(s), &base).unwrap_err().to_string();
        assert!(e("").contains("no device"));
        assert!(e("--device phantom").contains("not available"));
        assert!(e("--device gamepad --mode position").contains("rate mode only"));
        assert!(ServiceOptions::parse(&args("--device gamepad --js /nonexistent/js9"), &base).is_ok());
        let o = ServiceOptions::parse(&args("--device gamepad --js /nonexistent/js9"), &base).unwrap();
        assert_eq!(o.config.mode, ModeName::Rate);
        let err = Backend::open(&o.device, &o.config).err().unwrap().to_string();
        assert!(err.contains("/nonexistent/js9"), "{err}");
        assert!(e("--device scripted").contains("--path"));
        assert!(e("--device scripted --path circle").contains("elbow, arc or dig"));
        assert!(e("--device operator --skill 1.5").contains("--skill"));
        assert!(e("--device operator --skill nan").contains("--skill"));
        assert!(e("--device udp --bind nowhere --peer 1.2.3.4:5").contains("--bind"));
        assert!(e("--device udp --bind 127.0.0.1:1").contains("--peer"));
        assert!(e("--device scripted --path arc --bogus").contains("--bogus"));
        assert!(e("--device scripted --path arc --lead-in").contains("needs a value"));
        assert!(e("--device scripted --path arc --cycles 0").contains("--cycles"));
    }

    #[test]
    fn the_operator_sees_the_true_bucket() {
        let m = henre_machine::Machine::jd47();
        let q = m
            .constrained_inverse(
                &henre_machine::TaskPose::new(0.1, 2.0, 0.2, 1.2),
                henre_machine::ControlPoint::Proximal,
            )
            .unwrap()
            .joints;
        let truth = henre_shared_types::PlantTruth { joint_position: q, bucket_volume_m3: 0.035, ..Default::default() };
        let (pose, scene) = seen_from_truth(&m, &truth, false).unwrap();
        assert!(
            (pose[0] - 0.1).abs() < 1e-9
                && (pose[1] - 2.0).abs() < 1e-9
                && (pose[2] - 0.2).abs() < 1e-9
                && (pose[3] - 1.2).abs() < 1e-9,
            "{pose:?}"
        );
        assert!((scene.bucket_fill - 0.5).abs() < 1e-12);
        assert!(scene.ground_z_m.is_nan(), "no ground in the truth: none seen");
        let grounded = henre_shared_types::PlantTruth { ground_known: 1, ground_z_under_tip_m: -0.3, ..truth };
        assert_eq!(seen_from_truth(&m, &grounded, false).unwrap().1.ground_z_m, -0.3);
        let (tip, _) = seen_from_truth(&m, &truth, true).unwrap();
        assert!((tip[1] - pose[1]).abs() > 0.1, "the tip is not the wrist");
        let bad = henre_shared_types::PlantTruth { joint_position: [f64::NAN; 4], ..Default::default() };
        assert!(seen_from_truth(&m, &bad, false).is_none());
    }

    #[test]
    fn a_scripted_backend_plays_its_path() {
        let o =
            ServiceOptions::parse(&args("--device scripted --path arc --lead-in 1"), &HapticConfig::default()).unwrap();
        let mut b = Backend::open(&o.device, &o.config).unwrap();
        let s = b.read(3.5);
        assert!(s.valid && s.task_space);
        assert_eq!(s.pose, ScriptedPath::arc(1.0).at(3.5).0);
        assert!(!b.finished());
        let _ = b.read(6.0);
        assert!(b.finished(), "the 1 s lead-in and the 5 s arc are played at 6 s by the clock");
        // --pace: follow or clock, nothing else
        let f = ServiceOptions::parse(&args("--device scripted --path elbow --pace follow"), &HapticConfig::default())
            .unwrap();
        assert!(matches!(
            f.device,
            DeviceChoice::Scripted(ScriptedChoice { pacing: crate::device::Pacing::Follow { .. }, .. })
        ));
        let e = ServiceOptions::parse(&args("--device scripted --path elbow --pace lazy"), &HapticConfig::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("--pace") && e.contains("lazy"), "{e}");
    }
}
