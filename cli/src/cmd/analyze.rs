//! `henre analyze`: control-loop analysis.
//!
//! `henre analyze loop [--json] [--png PATH] [--k-q K] [--k-flow K] [--config FILE]`: gain and
//! phase margins with their crossover frequencies of the velocity/flow loop broken at e_Q
//! (L = K_flow · G_CQ · G_spool · G_fy, Fig. 4.32; see `henre_supervisor::loop_analysis`), and
//! optionally a Bode plot. `--json` prints exactly
//! `{"gain_margin":…,"gain_margin_hz":…,"phase_margin_deg":…,"phase_margin_hz":…}`
//! (gain margin as a ratio, frequencies in Hz, phase in degrees).

use std::path::PathBuf;

use anyhow::Context;
use henre_plot::{Panel, Series, panels_png};
use henre_supervisor::config::SupervisorConfig;
use henre_supervisor::loop_analysis::LoopModel;

#[derive(clap::Args)]
pub struct AnalyzeArgs {
    #[command(subcommand)]
    pub what: AnalyzeWhat,
}

#[derive(clap::Subcommand)]
pub enum AnalyzeWhat {
    /// Margins and Bode plot of the velocity/flow loop (Fig. 4.30–4.32).
    Loop(LoopArgs),
}

#[derive(clap::Args)]
pub struct LoopArgs {
    /// Print one JSON object with the margins.
    #[arg(long)]
    pub json: bool,
    /// Write a Bode plot (magnitude and phase of L(jω)) to this PNG.
    #[arg(long, value_name = "PATH")]
    pub png: Option<PathBuf>,
    /// Override the compensator gain K_Q (1/s) of Table 4.1 (5).
    #[arg(long = "k-q", value_name = "K")]
    pub k_q: Option<f64>,
    /// Flow gain K_flow = actual/expected flow (Eq. 4.51), default 1.
    #[arg(long = "k-flow", value_name = "K", default_value_t = 1.0)]
    pub k_flow: f64,
    /// Supervisor config TOML to analyse instead of the defaults (Table 4.1).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
}

pub fn run(args: AnalyzeArgs) -> anyhow::Result<()> {
    match args.what {
        AnalyzeWhat::Loop(a) => run_loop(a),
    }
}

fn run_loop(args: LoopArgs) -> anyhow::Result<()> {
    let mut config = match &args.config {
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            SupervisorConfig::from_toml_str(&text).with_context(|| format!("in {}", p.display()))?
        }
        None => SupervisorConfig::default(),
    };
    if let Some(k) = args.k_q {
        config.compensator.k_q = k;
    }
    config.validate().context("--k-q")?;
    if !(args.k_flow.is_finite() && args.k_flow > 0.0 && args.k_flow <= 10.0) {
        anyhow::bail!("--k-flow = {} is outside (0, 10]", args.k_flow);
    }
    let model = LoopModel { k_flow: args.k_flow, ..LoopModel::from_config(&config) };
    let margins = model.margins()?;

    if let Some(path) = &args.png {
        const BODE_HZ: (f64, f64) = (0.01, 100.0);
        let bode = model.bode(BODE_HZ.0, BODE_HZ.1, 600);
        let hz: Vec<f64> = bode.iter().map(|b| b.hz).collect();
        let mag: Vec<f64> = bode.iter().map(|b| b.magnitude_db).collect();
        let phase: Vec<f64> = bode.iter().map(|b| b.phase_deg).collect();
        let edges = [hz[0], hz[hz.len() - 1]];
        let (zero_db, minus_180) = ([0.0, 0.0], [-180.0, -180.0]);
        let title = format!(
            "Velocity/flow loop L = G_CQ·G_sp·G_f (K_Q = {}, K_flow = {}): Gm = {:.2} @ {:.2} Hz, Pm = {:.1}° @ {:.2} Hz",
            config.compensator.k_q,
            args.k_flow,
            margins.gain_margin,
            margins.gain_margin_hz,
            margins.phase_margin_deg,
            margins.phase_margin_hz
        );
        // henre-plot pads a fitted log axis linearly (its lower end collapses to 1e-12), so the
        // x range is given.
        panels_png(
            path,
            &title,
            "frequency (Hz)",
            &[
                Panel::new(
                    "magnitude",
                    "|L| (dB)",
                    vec![Series::line("L(jω)", &hz, &mag), Series::dashed("0 dB", &edges, &zero_db)],
                )
                .log_x()
                .x_range(BODE_HZ.0, BODE_HZ.1),
                Panel::new(
                    "phase",
                    "∠L (deg)",
                    vec![Series::line("L(jω)", &hz, &phase), Series::dashed("−180°", &edges, &minus_180)],
                )
                .log_x()
                .x_range(BODE_HZ.0, BODE_HZ.1),
            ],
            1000,
            360,
        )
        .with_context(|| format!("writing {}", path.display()))?;
    }

    if args.json {
        println!("{}", serde_json::to_string(&margins)?);
    } else {
        println!(
            "velocity/flow loop broken at e_Q (Fig. 4.32), K_Q = {}, K_flow = {}",
            config.compensator.k_q, args.k_flow
        );
        println!(
            "  gain margin  {:.3} ({:.2} dB) at {:.3} Hz   (thesis: 8.78 @ 10.7 Hz)",
            margins.gain_margin,
            20.0 * margins.gain_margin.log10(),
            margins.gain_margin_hz
        );
        println!(
            "  phase margin {:.2}° at {:.3} Hz              (thesis: 85.6° @ 0.8 Hz)",
            margins.phase_margin_deg, margins.phase_margin_hz
        );
        if let Some(p) = &args.png {
            println!("  Bode plot: {}", p.display());
        }
    }
    Ok(())
}
