//! The README's picture of `synthesize --photo`: one row of the photo (cropped to its
//! landmarks), the unwrapped UV albedo, the melanin and blood maps, and two frames of the video.
//!
//!     cargo run --release --example photo_figure -- VIDEO_DIR OUT.png [FRAME_A FRAME_B]
//!
//! VIDEO_DIR is a `synthesize --photo` output (its meta.json names the photo and landmarks).

use std::path::Path;

use anyhow::{Context, Result, bail};
use image::imageops::{FilterType, overlay, resize};
use image::{Rgb, RgbImage};

const SIDE: u32 = 192;
const GAP: u32 = 4;

fn tile(img: &image::DynamicImage, filter: FilterType) -> RgbImage {
    resize(&img.to_rgb8(), SIDE, SIDE, filter)
}

fn open(p: &Path) -> Result<image::DynamicImage> {
    image::open(p).with_context(|| format!("{}", p.display()))
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 2 {
        bail!("usage: photo_figure VIDEO_DIR OUT.png [FRAME_A FRAME_B]");
    }
    let dir = Path::new(&args[0]);
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("meta.json"))?)?;
    let src = &meta["source"];
    let photo = open(Path::new(
        src["photo"].as_str().context("meta.json: source.photo")?,
    ))?;
    let csv = std::fs::read_to_string(src["landmarks"].as_str().context("source.landmarks")?)?;
    let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
    for line in csv.lines().skip(1) {
        let f: Vec<f64> = line.split(',').filter_map(|v| v.parse().ok()).collect();
        for c in 0..2 {
            lo[c] = lo[c].min(f[c + 1]);
            hi[c] = hi[c].max(f[c + 1]);
        }
    }
    // A square around the landmarks, 15 % margin, inside the photo.
    let side =
        ((hi[0] - lo[0]).max(hi[1] - lo[1]) * 1.3).min(photo.width().min(photo.height()) as f64);
    let (cx, cy) = ((lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0);
    let x0 = (cx - side / 2.0).clamp(0.0, photo.width() as f64 - side) as u32;
    let y0 = (cy - side / 2.0).clamp(0.0, photo.height() as f64 - side) as u32;
    let crop = photo.crop_imm(x0, y0, side as u32, side as u32);
    let id = Path::new(src["photo"].as_str().unwrap_or_default())
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_default();
    let p = dir.join("photo");
    let frames = meta["frames"].as_u64().unwrap_or(1);
    let pick = |i: usize, default: u64| -> u64 {
        args.get(i).and_then(|v| v.parse().ok()).unwrap_or(default)
    };
    let (fa, fb) = (pick(2, 0), pick(3, frames - 1));
    let frame = |k: u64| dir.join("frames").join(format!("frame_{k:05}.png"));
    let tiles = [
        tile(&crop, FilterType::Triangle),
        tile(&open(&p.join("albedo.png"))?, FilterType::Triangle),
        tile(
            &open(&p.join(format!("{id}_fmel.png")))?,
            FilterType::Nearest,
        ),
        tile(
            &open(&p.join(format!("{id}_fblood.png")))?,
            FilterType::Nearest,
        ),
        tile(&open(&frame(fa))?, FilterType::Triangle),
        tile(&open(&frame(fb))?, FilterType::Triangle),
    ];
    let n = tiles.len() as u32;
    let mut out = RgbImage::from_pixel(n * SIDE + (n - 1) * GAP, SIDE, Rgb([255, 255, 255]));
    for (i, t) in tiles.iter().enumerate() {
        overlay(&mut out, t, (i as u32 * (SIDE + GAP)) as i64, 0);
    }
    out.save(&args[1])?;
    println!("wrote {} (frames {fa} and {fb})", args[1]);
    Ok(())
}
