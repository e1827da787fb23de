//! `henre identify`.

#[derive(clap::Args)]
pub struct IdentifyArgs {}

pub fn run(_args: IdentifyArgs) -> anyhow::Result<()> {
    anyhow::bail!("`henre identify` is not available yet")
}
