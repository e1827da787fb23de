//! `henre log`.

#[derive(clap::Args)]
pub struct LogArgs {}

pub fn run(_args: LogArgs) -> anyhow::Result<()> {
    anyhow::bail!("`henre log` is not available yet")
}
