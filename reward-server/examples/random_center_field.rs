//! Writes a centre-field checkpoint with **random** weights (the `small` preset by default),
//! for timing the geometric path before a trained checkpoint exists. Its verdicts mean
//! nothing; its cost per forward is the trained network's.
//!
//! `cargo run --release -p reward-server --example random_center_field -- OUT.safetensors [small|full] [SEED]`

use std::path::PathBuf;

use foundobj_models::center_field::{CenterField, CenterFieldConfig};

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let out = PathBuf::from(args.next().ok_or_else(|| {
        anyhow::anyhow!("usage: random_center_field OUT.safetensors [small|full] [SEED]")
    })?);
    let preset = args.next().unwrap_or_else(|| "small".into());
    let seed: u64 = args.next().map_or(Ok(0), |s| s.parse())?;
    let config = CenterFieldConfig::preset(&preset)?;
    CenterField::new(config, seed, tch::Device::Cpu)?.save(&out)?;
    println!(
        "wrote a random-weight {preset} centre field to {}",
        out.display()
    );
    Ok(())
}
