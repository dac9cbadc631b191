//! The photo fit's knobs on an unwrapped photo albedo: for each `luminance_weight` α (and
//! camera prior), the decomposition `synthesize --photo` would make (the run, the exposure
//! search's rounds, `DEFAULT_EXPOSURE_ROUNDS`), and what a face-appearance user checks on it: the blood and melanin means
//! on the forehead, cheeks and lips (`photo::regions`), the camera b, the exposure gain, and the
//! reconstruction's PSNR (the decoded albedo alone, and with the per-pixel shading the fit
//! allows); then, per region, the input's and the decoded albedo's R/G, B/G and G (linear).
//!
//!     cargo run --release --example photo_fit_sweep -- RUN ALBEDO_PNG [α[,PRIOR] ...]
//!
//! e.g. `runs/default data/bench/unwrap_astronaut/albedo.png 1 0.3 0.1 0.03 0.01 0 0.01,0.01`.

use std::path::Path;

use anyhow::{Result, bail};
use biofacenet::backend::Backend;
use biofacenet::learn::decompose::Decomposer;
use biofacenet::photo::regions::region_means;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 3 {
        bail!("usage: photo_fit_sweep RUN ALBEDO_PNG α[,PRIOR] ...");
    }
    let file = Path::new(&args[1]);
    println!(
        "| α | camera prior | blood: forehead / cheeks / lips | melanin: forehead / cheeks / lips | camera b | gain | PSNR dB: albedo / with its shading | s |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    let mut colours = String::from(
        "\n| α | region | input R/G, B/G, G | decoded R/G, B/G, G |\n|---|---|---|---|\n",
    );
    for knob in &args[2..] {
        let (a, p) = knob.split_once(',').unwrap_or((knob, "0"));
        let (alpha, prior): (f64, f64) = (a.parse()?, p.parse()?);
        let mut dec = Decomposer::open(Path::new(&args[0]), Backend::Flex)?;
        dec.exposure_rounds = biofacenet::video::synthesize::photo::DEFAULT_EXPOSURE_ROUNDS;
        dec.refine.fit.luminance_weight = alpha;
        dec.refine.fit.camera_prior = prior;
        let t0 = std::time::Instant::now();
        let d = dec.image(file, None)?;
        let secs = t0.elapsed().as_secs_f64();
        let skin: Vec<bool> = d.mask.iter().map(|&m| m > 0.5).collect();
        let r = region_means(&[&d.fblood, &d.fmel], &skin, d.size)?;
        // The input as `decompose` reads it (planar linear RGB at the run's size), and the
        // reconstruction (interleaved, in the input's scale).
        let (rgb, _) = biofacenet::learn::data::load_albedo_and_mask(
            file,
            None,
            dec.cfg.data.size,
            dec.cfg.data.transfer,
        )?;
        let p = d.size * d.size;
        let input: [Vec<f32>; 3] = std::array::from_fn(|c| rgb[c * p..(c + 1) * p].to_vec());
        let decoded: [Vec<f32>; 3] =
            std::array::from_fn(|c| (0..p).map(|k| d.recon_hwc[k * 3 + c] as f32).collect());
        let channels: Vec<&[f32]> = input.iter().chain(&decoded).map(Vec::as_slice).collect();
        let c = region_means(&channels, &skin, d.size)?;
        for (name, pick) in [("forehead", 0), ("cheeks", 1), ("lips", 2)] {
            let at = |i: usize| {
                let m = &c[i];
                [m.forehead, m.cheeks, m.lips][pick].unwrap_or(f64::NAN)
            };
            let ratios = |o: usize| {
                format!(
                    "{:.3}, {:.3}, {:.3}",
                    at(o) / at(o + 1),
                    at(o + 2) / at(o + 1),
                    at(o + 1)
                )
            };
            colours += &format!("| {alpha} | {name} | {} | {} |\n", ratios(0), ratios(3));
        }
        let three = |m: &biofacenet::photo::regions::RegionMeans| {
            [m.forehead, m.cheeks, m.lips]
                .map(|v| v.map_or("—".into(), |v| format!("{v:.4}")))
                .join(" / ")
        };
        let b = &d.params["camera"]["b"];
        let rec = &d.params["reconstruction"];
        let db = |k: &str| rec[k].as_f64().map_or("—".into(), |v| format!("{v:.1}"));
        println!(
            "| {alpha} | {prior} | {} | {} | ({:.2}, {:.2}) | {:.2} | {} / {} | {secs:.1} |",
            three(&r[0]),
            three(&r[1]),
            b[0].as_f64().unwrap_or(f64::NAN),
            b[1].as_f64().unwrap_or(f64::NAN),
            d.exposure_gain,
            db("psnr_db_linear"),
            db("psnr_db_linear_with_shading"),
        );
    }
    print!("{colours}");
    Ok(())
}
