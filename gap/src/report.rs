//! The report a person reads: `report.md` with the location statement, the verdict, the
//! cumulative shrink table, every candidate's fit, and plots — the residual map (time ×
//! channel), before/after overlays of the held-out data (like Fig. 6.5–6.6), the shrink per
//! effect, and the closed-loop replay view when the log carries references.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use henre_machine::Machine;
use henre_plot::{Panel, Series, heatmap_png, panels_png, xy_png};

use crate::GapError;
use crate::closed::ClosedView;
use crate::data::{CHANNEL_NAMES, N_CHANNELS, Trace};
use crate::diagnose::{Data, DiagnoseOptions, Diagnosis, Maps, final_effects};
use crate::replay::{Replayer, windows};

fn plot_err(e: henre_plot::PlotError) -> GapError {
    GapError::Plot(e.to_string())
}

/// Simulated channel values of every row of `trace` (multiple shooting), NaN where not simulated.
pub fn shooting_series(
    trace: &Trace,
    opts: &DiagnoseOptions,
    effects: &henre_sim_plant::Effects,
    machine: &Machine,
    offset_s: f64,
) -> Result<Vec<[f64; N_CHANNELS]>, GapError> {
    let mut rep = Replayer::new(&opts.sim, effects, machine)?;
    rep.offset_ticks = (offset_s / henre_sim_plant::TICK_S).round() as i64;
    rep.capture = Some(vec![[f64::NAN; N_CHANNELS]; trace.len()]);
    let ws = windows(trace, opts.window_s, 0, trace.len());
    for w in ws {
        rep.run_window(trace, w, &mut |_, _| {});
    }
    Ok(rep.capture.take().unwrap_or_default())
}

/// Channels shown in the overlay: the located one and the three largest others of its kind.
fn overlay_channels(d: &Diagnosis) -> Vec<usize> {
    let mut v: Vec<usize> = Vec::new();
    if let Some(c) = CHANNEL_NAMES.iter().position(|n| *n == d.location.channel) {
        v.push(c);
    }
    let mut rest: Vec<(usize, f64)> = d
        .details
        .channel_nrmse_before
        .iter()
        .filter_map(|(n, x)| CHANNEL_NAMES.iter().position(|m| m == n).map(|c| (c, *x)))
        .filter(|(c, _)| !v.contains(c))
        .collect();
    rest.sort_by(|a, b| b.1.total_cmp(&a.1));
    v.extend(rest.into_iter().take(3).map(|r| r.0));
    v
}

/// Writes `report.md`, `diagnosis.json` and the figures into `dir`; returns the files written.
pub fn write(
    dir: &Path,
    d: &Diagnosis,
    maps: &Maps,
    data: &Data,
    opts: &DiagnoseOptions,
    machine: &Machine,
    closed: Option<&ClosedView>,
) -> Result<Vec<PathBuf>, GapError> {
    std::fs::create_dir_all(dir).map_err(|e| GapError::Io(format!("{}: {e}", dir.display())))?;
    let mut files = Vec::new();
    // residual map
    let map_path = dir.join("residual_map.png");
    let labels: Vec<&str> = CHANNEL_NAMES.to_vec();
    let rows: Vec<Vec<f64>> = maps.time_map.clone();
    if !rows.is_empty() {
        heatmap_png(
            &map_path,
            "Normalised residual (simulator as given), training then held-out data",
            "time (s)",
            (0.0, maps.duration_s.max(maps.time_bins_s)),
            &labels,
            &rows,
            (1100, 520),
        )
        .map_err(plot_err)?;
        files.push(map_path);
    }
    // overlays on the held-out data
    let hold = &data.hold;
    let before = shooting_series(hold, opts, &opts.sim_effects, machine, d.details.time_offset_s)?;
    let after = shooting_series(hold, opts, &final_effects(opts, d), machine, d.details.time_offset_s)?;
    let chans = overlay_channels(d);
    let meas: Vec<Vec<f64>> = chans.iter().map(|&c| (0..hold.len()).map(|k| hold.value(k, c)).collect()).collect();
    let sb: Vec<Vec<f64>> = chans.iter().map(|&c| before.iter().map(|r| r[c]).collect()).collect();
    let sa: Vec<Vec<f64>> = chans.iter().map(|&c| after.iter().map(|r| r[c]).collect()).collect();
    let titles: Vec<String> = chans.iter().map(|&c| CHANNEL_NAMES[c].replace('_', " ")).collect();
    let units: Vec<&str> = chans
        .iter()
        .map(|&c| match c {
            0 => "rad",
            1..=3 => "m",
            4 => "rad/s",
            5..=7 => "m/s",
            8..=16 => "Pa",
            17 => "m³/s",
            _ => "m",
        })
        .collect();
    let panels: Vec<Panel> = (0..chans.len())
        .map(|i| {
            Panel::new(
                &titles[i],
                units[i],
                vec![
                    Series::line("measured", &hold.t, &meas[i]),
                    Series::dashed("sim as given", &hold.t, &sb[i]),
                    Series::line("sim + chosen effects", &hold.t, &sa[i]),
                ],
            )
        })
        .collect();
    let ov = dir.join("overlay_heldout.png");
    if !panels.is_empty() {
        panels_png(
            &ov,
            &format!("Held-out data ({}) — multiple shooting, {} s windows", data.hold_name, opts.window_s),
            "time (s)",
            &panels,
            1100,
            230,
        )
        .map_err(plot_err)?;
        files.push(ov);
    }
    // shrink per effect
    let xs: Vec<f64> = (0..d.details.cumulative.len()).map(|i| i as f64).collect();
    let ys: Vec<f64> = d.details.cumulative.iter().map(|c| 100.0 * c.2).collect();
    let ns: Vec<f64> = d.details.cumulative.iter().map(|c| c.1).collect();
    let sh = dir.join("shrink.png");
    panels_png(
        &sh,
        "Cumulative held-out shrink per added effect (step 0 = simulator as given)",
        "selection step",
        &[
            Panel::new("cumulative shrink", "%", vec![Series::line("shrink", &xs, &ys), Series::points("", &xs, &ys)]),
            Panel::new("held-out NRMSE", "1", vec![Series::line("NRMSE", &xs, &ns), Series::points("", &xs, &ns)]),
        ],
        800,
        260,
    )
    .map_err(plot_err)?;
    files.push(sh.clone());
    // candidates of round 1: held-out shrink each alone
    let r1: Vec<&crate::diagnose::CandidateRow> = d.details.candidates.iter().filter(|r| r.round == 1).collect();
    if !r1.is_empty() {
        let cx: Vec<f64> = (0..r1.len()).map(|i| i as f64).collect();
        let cy: Vec<f64> = r1.iter().map(|r| 100.0 * r.heldout_shrink.max(-1.0)).collect();
        let cp = dir.join("candidates.png");
        xy_png(
            &cp,
            "Held-out shrink of each candidate alone (round 1, registry order)",
            "candidate #",
            "%",
            &[Series::points("shrink", &cx, &cy)],
            (800, 400),
            false,
        )
        .map_err(plot_err)?;
        files.push(cp);
    }
    if let Some(cv) = closed {
        if let Some(p) = crate::closed::plot(cv, dir)? {
            files.push(p);
        }
    }
    // markdown
    let mut md = String::new();
    let _ = writeln!(md, "# Sim-to-real gap diagnosis\n");
    let _ = writeln!(md, "- simulator: `{}`; shooting window {} s", d.details.sim, d.details.window_s);
    let _ = writeln!(
        md,
        "- training: {} ({} windows); held out: {} ({} windows)",
        d.details.train, d.details.train_windows, d.details.heldout, d.details.heldout_windows
    );
    let _ = writeln!(md, "- measured channels: {}", d.details.measured_channels.join(", "));
    if let Some(o) = d.details.time_offset_estimated_s {
        let _ = writeln!(
            md,
            "- command → measurement offset: best shift {:.0} ms, applied {:.0} ms",
            1e3 * o,
            1e3 * d.details.time_offset_s
        );
    }
    for n in &d.details.notes {
        let _ = writeln!(md, "- note: {n}");
    }
    let _ = writeln!(md, "\n## Where\n\n**{}**.\n", d.location.statement);
    let _ = writeln!(
        md,
        "Support: {} is the channel with the most residual of its kind in {:.0} % of {} bootstrap \
         resamples of the 0.5 s time bins; {}\n",
        d.location.channel,
        100.0 * d.location.support,
        crate::diagnose::LOCATION_BOOTSTRAP,
        match d.location.alternatives.first() {
            Some(a) => format!(
                "{} is first in {:.0} % (≥ {:.0} %): a near-tie, both are named.",
                a.channel,
                100.0 * a.support,
                100.0 * crate::diagnose::LOCATION_TIE_SUPPORT
            ),
            None => format!(
                "no other channel is first in ≥ {:.0} % of them.",
                100.0 * crate::diagnose::LOCATION_TIE_SUPPORT
            ),
        }
    );
    let _ = writeln!(md, "| channel | regime | share of the {} residual |\n|---|---|---|", d.location.kind);
    for (c, g, s) in &d.details.ranking {
        let _ = writeln!(md, "| {c} | {g} | {:.1} % |", 100.0 * s);
    }
    let _ = writeln!(
        md,
        "\nNRMSE per channel kind (simulator as given): {}",
        d.details.kind_nrmse.iter().map(|(k, v)| format!("{k} {v:.3}")).collect::<Vec<_>>().join(", ")
    );
    let _ = writeln!(md, "\n![residual map](residual_map.png)\n");
    let _ = writeln!(md, "## Which, and how far\n");
    let _ = writeln!(
        md,
        "Verdict: **{}** — held-out NRMSE {:.4} → {:.4} ({:.0} % shrink).\n",
        match d.verdict {
            crate::Verdict::Explained => "explained",
            crate::Verdict::Unexplained => "unexplained",
        },
        d.heldout_nrmse_before,
        d.heldout_nrmse_after,
        100.0 * (1.0 - d.heldout_nrmse_after / d.heldout_nrmse_before)
    );
    let _ = writeln!(md, "Criterion: {}.\n", d.details.criterion);
    let _ = writeln!(md, "| step | held-out NRMSE | cumulative shrink |\n|---|---|---|");
    for (n, v, s) in &d.details.cumulative {
        let _ = writeln!(md, "| {n} | {v:.4} | {:.1} % |", 100.0 * s);
    }
    let _ = writeln!(md, "\n| effect | fitted parameters | share of the gap |\n|---|---|---|");
    for e in &d.effects {
        let p: Vec<String> = e.params.iter().map(|(k, v)| format!("{k} = {v:.4e}")).collect();
        let _ = writeln!(md, "| `{}` | {} | {:.1} % |", e.name, p.join(", "), 100.0 * e.heldout_shrink);
    }
    let _ = writeln!(md, "\n![shrink](shrink.png)\n\n![overlay](overlay_heldout.png)\n");
    let _ = writeln!(
        md,
        "### Every candidate\n\n| round | candidate | fitted | train NRMSE | held-out NRMSE | shrink | gain | t | significant |\n|---|---|---|---|---|---|---|---|---|"
    );
    for r in &d.details.candidates {
        let p: Vec<String> = r.params.iter().map(|(k, v)| format!("{k}={v:.3e}")).collect();
        let _ = writeln!(
            md,
            "| {} | `{}` | {} | {:.4} | {:.4} | {:+.1} % | {:+.3} | {:.1} | {} |",
            r.round,
            r.name,
            p.join(" "),
            r.train_nrmse,
            r.heldout_nrmse,
            100.0 * r.heldout_shrink,
            r.gain,
            r.t_stat,
            if r.significant { "yes" } else { "no" }
        );
    }
    let _ = writeln!(md, "\n![candidates](candidates.png)\n");
    let _ = writeln!(md, "### Per channel (held out)\n\n| channel | NRMSE before | after |\n|---|---|---|");
    for (b, a) in d.details.channel_nrmse_before.iter().zip(&d.details.channel_nrmse_after) {
        let _ = writeln!(md, "| {} | {:.4} | {:.4} |", b.0, b.1, a.1);
    }
    if let Some(cv) = closed {
        let _ = writeln!(md, "\n## Closed-loop replay\n\n{}\n\n![closed loop](closed_loop.png)\n", cv.summary);
    }
    let mp = dir.join("report.md");
    std::fs::write(&mp, md).map_err(|e| GapError::Io(format!("{}: {e}", mp.display())))?;
    files.push(mp);
    Ok(files)
}
