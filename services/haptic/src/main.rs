//! `henre-haptic`: the haptic interface process.
//!
//! Each cycle: read the device backend (scripted path, simulated operator or UDP bridge), step
//! the [`HapticInterface`] with the planner's latest [`HapticFeedback`] (the previous tick's in
//! lockstep, lag 1) and publish the [`HapticCommand`] of the tick; then show the device its
//! force. In lockstep the sensor frame of the tick is the clock (the haptic command of tick k is
//! then ready for the planner's tick k); in real time it runs on the period boundary.
//!
//! Options (after `--deployment FILE [--prefix P] [--clock C]`), over the `[haptic]` section:
//! `--device scripted --path elbow|arc|dig [--lead-in S] [--cycles N] [--pace clock|follow]`,
//! `--device operator [--seed N] [--skill X] [--aggressiveness X] [--cycles N]`,
//! `--device udp --bind ADDR --peer ADDR`, `--device gamepad [--js PATH]` (rate mode), `--controller off|half|full`, `--mode position|rate`,
//! `--point wrist|tip`, `--swing-rate`, `--feedforward`, `--passivity on|off`,
//! With the simulated operator in a deployment that runs the sim-plant, the operator sees the
//! true bucket (`PlantTruth`, lag 1) as on the simulator's display, and its fill.
//! `--summary-out FILE` (JSON counters at exit), `--exit-when-done` (stop once a scripted path
//! or the simulated operator has finished). See docs/haptic.md.

use anyhow::Context;
use henre_haptic::service::seen_from_truth;
use henre_haptic::service::{Backend, ServiceOptions};
use henre_haptic::{HapticConfig, HapticDevice, HapticInterface};
use henre_machine::Machine;
use henre_runtime::{Runtime, config_error};
use henre_shared_types::{HapticCommand, HapticFeedback, PlantTruth, SensorFrame, ServiceId, ServiceState, topic};

/// Exit code for "cannot start: configuration" (sysexits EX_CONFIG).
const EXIT_CONFIG: i32 = 78;

fn config_exit(e: &dyn std::fmt::Display) -> ! {
    tracing::error!("{e}");
    eprintln!("{e}");
    std::process::exit(EXIT_CONFIG);
}

fn main() -> std::process::ExitCode {
    // a configuration error exits 78 (EX_CONFIG): the launcher and systemd do not restart it
    henre_runtime::exit_status(run())
}

fn run() -> anyhow::Result<()> {
    let rt = Runtime::start(ServiceId::Haptic)?;
    let mut args = rt.args.clone();
    let exit_when_done = if let Some(i) = args.iter().position(|a| a == "--exit-when-done") {
        args.remove(i);
        true
    } else {
        false
    };
    let cfg: HapticConfig = rt.file.section_as(ServiceId::Haptic)?;
    cfg.validate().map_err(|e| rt.file.section_error(ServiceId::Haptic, e))?;
    // a bad option or an unavailable backend is a configuration error: exit 78 (EX_CONFIG), so
    // the launcher and systemd do not restart the process in a loop
    let opts = ServiceOptions::parse(&args, &cfg).unwrap_or_else(|e| config_exit(&e));
    let mut backend = Backend::open(&opts.device, &opts.config).unwrap_or_else(|e| config_exit(&e));
    let mut iface = HapticInterface::new(&opts.config).map_err(|e| config_error("[haptic]", e))?;
    let ls = rt.is_lockstep();
    let ipc = &rt.ipc;
    let mut clock = ipc.input::<SensorFrame>(topic::SENSOR_FRAME, 0)?.trigger_if(ls);
    let mut feedback = ipc.input::<HapticFeedback>(topic::HAPTIC_FEEDBACK, 1)?.awaited_if(ls);
    let mut out = ipc.output::<HapticCommand>(topic::HAPTIC_COMMAND, ServiceId::Haptic)?;
    // the simulated operator watches the simulator's display: the true bucket from the plant
    // (lag 1, awaited in lockstep) when the deployment runs the sim-plant
    let sim = rt.file.services().contains(&ServiceId::SimPlant);
    let watch_truth = sim && backend.operator_mut().is_some();
    let mut truth = ipc.input::<PlantTruth>(topic::PLANT_TRUTH, 1)?.awaited_if(ls && watch_truth);
    let machine =
        Machine::from_file_or_jd47(rt.file.machine_path().as_deref()).map_err(|e| config_error("machine file", e))?;
    let distal = opts.config.control_point == henre_haptic::PointName::Tip;
    let invalid = rt.telemetry.counter("invalid_samples");
    let invalid_fb = rt.telemetry.counter("invalid_feedback");
    let saturated = rt.telemetry.counter("saturated_cycles");
    let damped = rt.telemetry.counter("damped_cycles");
    let period_s = rt.file.period_ns() as f64 * 1e-9;
    tracing::info!(backend = backend.name(), ?opts.device, controller = ?opts.config.controller, mode = ?opts.config.mode, "haptic");

    let mut cycle = rt.cycle()?;
    cycle.set_state(ServiceState::Syncing);
    rt.ready();
    let mut k0 = None;
    let mut last_feedback = (0u64, u32::MAX);
    while let Some(tick) = cycle.next(&mut [&mut clock, &mut feedback, &mut truth])? {
        let k_first = *k0.get_or_insert(tick.k);
        let t_s = (tick.k - k_first) as f64 * period_s;
        // offer each feedback sample once: a planner that stopped publishing must look stale
        if let Some(fb) = feedback.get(&tick)
            && (fb.header.seq, fb.header.source) != last_feedback
        {
            last_feedback = (fb.header.seq, fb.header.source);
            iface.offer_feedback(fb, t_s);
        }
        let sample = backend.read(t_s);
        let o = iface.step(&sample, t_s);
        let mut cmd = o.command;
        let origin = clock.get(&tick).map_or(0, |s| s.header.stamp_ns);
        out.publish(&mut cmd, &tick, origin)?;
        let mut display = o.display;
        if watch_truth
            && let Some(tr) = truth.get(&tick)
            && let Some((pose, scene)) = seen_from_truth(&machine, tr, distal)
        {
            display.bucket_pose = pose;
            if let Some(op) = backend.operator_mut() {
                op.set_scene(&scene);
            }
        }
        backend.display(&display, t_s);
        let s = iface.stats();
        invalid.set(s.invalid_samples);
        invalid_fb.set(s.invalid_feedback);
        saturated.set(s.saturated_cycles);
        damped.set(s.damped_cycles);
        cycle.set_input_faults(s.invalid_samples + s.invalid_feedback);
        cycle.set_state(if iface.is_engaged() { ServiceState::Healthy } else { ServiceState::Syncing });
        if exit_when_done && backend.finished() {
            tracing::info!(t_s, "device finished: stopping");
            rt.stop.set();
        }
    }
    let s = *iface.stats();
    tracing::info!(?s, min_energy_j = iface.observer().min_energy_j(), "haptic stopped");
    if let Some(path) = &opts.summary_out {
        let summary = serde_json::json!({
            "device": backend.summary(),
            "cycles": s.cycles,
            "engagements": s.engagements,
            "invalid_samples": s.invalid_samples,
            "invalid_feedback": s.invalid_feedback,
            "saturated_cycles": s.saturated_cycles,
            "damped_cycles": s.damped_cycles,
            "detections": s.detections,
            "first_detection_s": iface.first_detection_s(),
            "passivity_min_energy_j": iface.observer().min_energy_j(),
        });
        std::fs::write(path, serde_json::to_string_pretty(&summary)? + "\n")
            .with_context(|| format!("writing {path}"))?;
    }
    Ok(())
}
