//! `henre dig`.

#[derive(clap::Args)]
pub struct DigArgs {}

pub fn run(_args: DigArgs) -> anyhow::Result<()> {
    anyhow::bail!("`henre dig` is not available yet")
}
