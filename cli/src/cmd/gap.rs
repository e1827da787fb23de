//! `henre gap`.

#[derive(clap::Args)]
pub struct GapArgs {}

pub fn run(_args: GapArgs) -> anyhow::Result<()> {
    anyhow::bail!("`henre gap` is not available yet")
}
