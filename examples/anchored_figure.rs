//! The README's picture of a photo-anchored video: the photo, three frames of its video (the
//! frames whose yaw is least, frame 0, and the frames whose yaw is most), then frame 0 of the
//! same photo re-toned to other Fitzpatrick types (`synthesize --photo --skin-type`).
//!
//!     cargo run --release --example anchored_figure -- OUT.png VIDEO_DIR [TYPE_DIR...]
//!
//! VIDEO_DIR is a `synthesize --photo` output (its meta.json names the photo; poses.csv the
//! yaw of each frame); each TYPE_DIR another, made with `--skin-type`. Every tile is the same
//! square around the face (the landmarks' box, 1.9× its larger side: hair, collar and room).

use std::path::Path;

use anyhow::{Context, Result, bail};
use image::imageops::{FilterType, overlay, resize};
use image::{Rgb, RgbImage};

const SIDE: u32 = 192;
const GAP: u32 = 4;

fn open(p: &Path) -> Result<image::DynamicImage> {
    image::open(p).with_context(|| format!("{}", p.display()))
}

/// The square `crop` (x, y, side as shares of the image's width) of the image at `p`.
fn tile(p: &Path, crop: [f64; 3]) -> Result<RgbImage> {
    let img = open(p)?;
    let w = img.width() as f64;
    let side = (crop[2] * w).round() as u32;
    let (x, y) = ((crop[0] * w).round() as u32, (crop[1] * w).round() as u32);
    let cut = img.crop_imm(x, y, side, side);
    Ok(resize(&cut.to_rgb8(), SIDE, SIDE, FilterType::Triangle))
}

fn frame(dir: &Path, k: usize) -> std::path::PathBuf {
    dir.join("frames").join(format!("frame_{k:05}.png"))
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 2 {
        bail!("usage: anchored_figure OUT.png VIDEO_DIR [TYPE_DIR...]");
    }
    let dir = Path::new(&args[1]);
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("meta.json"))?)?;
    let photo = meta["source"]["photo"]
        .as_str()
        .context("meta.json: source.photo")?;
    let photo_img = open(Path::new(photo))?;
    let (pw, ph) = (photo_img.width() as f64, photo_img.height() as f64);
    let csv = std::fs::read_to_string(
        meta["source"]["landmarks"]
            .as_str()
            .context("meta.json: source.landmarks")?,
    )?;
    let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
    for line in csv.lines().skip(1) {
        let f: Vec<f64> = line.split(',').filter_map(|v| v.parse().ok()).collect();
        for c in 0..2 {
            lo[c] = lo[c].min(f[c + 1]);
            hi[c] = hi[c].max(f[c + 1]);
        }
    }
    let side = ((hi[0] - lo[0]).max(hi[1] - lo[1]) * 1.9).min(pw.min(ph));
    let (cx, cy) = ((lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0);
    let x0 = (cx - side / 2.0).clamp(0.0, pw - side);
    let y0 = (cy - side / 2.0).clamp(0.0, ph - side);
    let crop = [x0 / pw, y0 / pw, side / pw];
    let poses = std::fs::read_to_string(dir.join("poses.csv"))?;
    let yaw: Vec<f64> = poses
        .lines()
        .skip(1)
        .map(|l| {
            l.split(',')
                .nth(2)
                .and_then(|v| v.parse().ok())
                .unwrap_or(0.0)
        })
        .collect();
    let by_yaw = |most: bool| {
        (0..yaw.len())
            .max_by(|&a, &b| {
                let (x, y) = if most {
                    (yaw[a], yaw[b])
                } else {
                    (yaw[b], yaw[a])
                };
                x.total_cmp(&y)
            })
            .unwrap_or(0)
    };
    let picks = [by_yaw(false), 0, by_yaw(true)];
    let mut tiles = vec![tile(Path::new(photo), crop)?];
    for &k in &picks {
        tiles.push(tile(&frame(dir, k), crop)?);
    }
    for t in &args[2..] {
        tiles.push(tile(&frame(Path::new(t), 0), crop)?);
    }
    let n = tiles.len() as u32;
    let mut out = RgbImage::from_pixel(n * SIDE + (n - 1) * GAP, SIDE, Rgb([255, 255, 255]));
    for (i, t) in tiles.iter().enumerate() {
        overlay(&mut out, t, (i as u32 * (SIDE + GAP)) as i64, 0);
    }
    out.save(&args[0])?;
    println!(
        "wrote {} (frames {:?}, yaw {:.1}°, {:.1}°, {:.1}°)",
        args[0], picks, yaw[picks[0]], yaw[picks[1]], yaw[picks[2]]
    );
    Ok(())
}
