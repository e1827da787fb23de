//! `henre kin`.

#[derive(clap::Args)]
pub struct KinArgs {}

pub fn run(_args: KinArgs) -> anyhow::Result<()> {
    anyhow::bail!("`henre kin` is not available yet")
}
