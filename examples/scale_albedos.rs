//! A copy of a simulated set whose albedos are scaled in linear RGB by a gain, for the
//! exposure check (`scripts/exposure_check.sh`). 16-bit sRGB PNGs in and out (as `simulate`
//! writes them), clipped at 1 as a camera would; masks and truth copied.
//!
//!     cargo run --release --example scale_albedos -- SRC DST (GAIN | random) [FIRST_N]
//!
//! `random`: one gain per image, log-uniform in [0.5, 2] (ChaCha8, seed 5), written to
//! DST/gains.json. FIRST_N: only the first N images.

use std::path::Path;

use anyhow::{Context, Result, bail};
use biofacenet::physics::image::{linear_to_srgb, srgb_to_linear};
use rand::{Rng, SeedableRng};

fn copy_matching(src: &Path, dst: &Path, ids: &[String]) -> Result<()> {
    std::fs::create_dir_all(dst)?;
    for e in std::fs::read_dir(src)? {
        let name = e?.file_name().to_string_lossy().to_string();
        if ids.iter().any(|i| {
            name == format!("{i}.png")
                || name.starts_with(&format!("{i}_"))
                || name.starts_with(&format!("{i}."))
        }) {
            std::fs::copy(src.join(&name), dst.join(&name))?;
        }
    }
    Ok(())
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 3 {
        bail!("usage: scale_albedos SRC DST (GAIN | random) [FIRST_N]");
    }
    let (src, dst, mode) = (Path::new(&args[0]), Path::new(&args[1]), args[2].as_str());
    let first: usize = args
        .get(3)
        .map(|v| v.parse())
        .transpose()?
        .unwrap_or(usize::MAX);
    if dst.exists() {
        std::fs::remove_dir_all(dst)?;
    }
    let mut ids: Vec<String> = std::fs::read_dir(src.join("albedo"))?
        .map(|e| {
            Ok(e?
                .path()
                .file_stem()
                .unwrap_or_default()
                .to_string_lossy()
                .to_string())
        })
        .collect::<Result<_>>()?;
    ids.sort();
    ids.truncate(first);
    for sub in ["mask", "truth"] {
        copy_matching(&src.join(sub), &dst.join(sub), &ids)?;
    }
    std::fs::copy(src.join("manifest.json"), dst.join("manifest.json"))?;
    std::fs::create_dir_all(dst.join("albedo"))?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let mut gains = serde_json::Map::new();
    for id in &ids {
        let path = src.join("albedo").join(format!("{id}.png"));
        let img = image::open(&path)
            .with_context(|| path.display().to_string())?
            .to_rgb16();
        let g = match mode {
            "random" => rng.random_range(0.5f64.ln()..2f64.ln()).exp(),
            v => v.parse::<f64>()?,
        };
        gains.insert(id.clone(), g.into());
        let mut out = img.clone();
        for (o, v) in out.iter_mut().zip(img.iter()) {
            let lin = srgb_to_linear(*v as f64 / 65535.0) * g;
            *o = (linear_to_srgb(lin.min(1.0)) * 65535.0).round() as u16;
        }
        out.save(dst.join("albedo").join(format!("{id}.png")))?;
    }
    std::fs::write(
        dst.join("gains.json"),
        serde_json::to_string_pretty(&gains)?,
    )?;
    println!("{}: {} albedos", dst.display(), ids.len());
    Ok(())
}
