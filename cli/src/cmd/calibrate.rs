//! `henre calibrate`.

#[derive(clap::Args)]
pub struct CalibrateArgs {}

pub fn run(_args: CalibrateArgs) -> anyhow::Result<()> {
    anyhow::bail!("`henre calibrate` is not available yet")
}
