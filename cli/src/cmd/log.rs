//! `henre log`: run logs. `henre log export LOG.mcap --csv OUT.csv` joins the recorded topics by
//! tick into the documented CSV run log (docs/runlog.md, the columns the batch runner writes);
//! `henre log info LOG.mcap` counts the messages per topic.

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::Context;
use henre_runlog::mcap::{export_csv, read_file};
use henre_runtime::shared_types::topic;

#[derive(clap::Args, Debug)]
pub struct LogArgs {
    #[command(subcommand)]
    pub command: LogCommand,
}

#[derive(clap::Subcommand, Debug)]
pub enum LogCommand {
    /// MCAP recording → CSV run log (one row per tick).
    Export {
        /// The recording (henre-recorder's MCAP).
        log: PathBuf,
        /// CSV file to write.
        #[arg(long)]
        csv: PathBuf,
        /// Control period of the recording (s).
        #[arg(long, default_value_t = 0.001)]
        period_s: f64,
        /// Print one JSON object with the counts.
        #[arg(long)]
        json: bool,
    },
    /// Messages per topic of a recording.
    Info {
        log: PathBuf,
        #[arg(long)]
        json: bool,
    },
}

pub fn run(args: LogArgs) -> anyhow::Result<()> {
    match args.command {
        LogCommand::Export { log, csv, period_s, json } => {
            if !(period_s.is_finite() && period_s > 0.0) {
                anyhow::bail!("--period-s must be a positive number of seconds");
            }
            let recs = read_file(&log).with_context(|| format!("reading {}", log.display()))?;
            let s = export_csv(&recs, &csv, period_s).with_context(|| format!("writing {}", csv.display()))?;
            if json {
                println!(
                    "{}",
                    serde_json::json!({
                        "messages": recs.len(), "rows": s.rows, "first_tick": s.first_tick,
                        "last_tick": s.last_tick, "missing_ticks": s.missing_ticks, "csv": csv.display().to_string(),
                    })
                );
            } else {
                println!(
                    "{} messages → {} rows (ticks {}..={}, {} missing) in {}",
                    recs.len(),
                    s.rows,
                    s.first_tick,
                    s.last_tick,
                    s.missing_ticks,
                    csv.display()
                );
            }
        }
        LogCommand::Info { log, json } => {
            let recs = read_file(&log).with_context(|| format!("reading {}", log.display()))?;
            let mut counts: BTreeMap<&str, u64> = BTreeMap::new();
            for r in &recs {
                *counts.entry(topic::ALL[r.topic_index()].0).or_default() += 1;
            }
            let ticks = recs.iter().map(|r| r.header().tick);
            let (lo, hi) = (ticks.clone().min().unwrap_or(0), ticks.max().unwrap_or(0));
            if json {
                println!("{}", serde_json::json!({ "messages": recs.len(), "first_tick": lo, "last_tick": hi, "topics": counts }));
            } else {
                println!("{}: {} messages, ticks {lo}..={hi}", log.display(), recs.len());
                for (t, n) in counts {
                    println!("  {t:<34} {n}");
                }
            }
        }
    }
    Ok(())
}
