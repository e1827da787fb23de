//! `henre analyze`.

#[derive(clap::Args)]
pub struct AnalyzeArgs {}

pub fn run(_args: AnalyzeArgs) -> anyhow::Result<()> {
    anyhow::bail!("`henre analyze` is not available yet")
}
