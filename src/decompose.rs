//! `biofacenet decompose`: albedo image(s) → melanin and blood maps, light and camera, with
//! previews and a reconstruction.

use std::path::{Path, PathBuf};

use burn::module::Module;
use serde_json::json;

use crate::backend::Backend;
use crate::data::{dataset_images, load_albedo_and_mask};
use crate::decoder::{Decoder, to_vec};
use crate::error::{Error, Result};
use crate::io::{StagedDir, write_atomic, write_json};
use crate::physics::skin::{FBLOOD_MAX, FMEL_MAX};
use crate::simulate::{ILLUMINANT_NAMES, encode_npy, encode_png16};
use crate::train::{RunPaths, TrainConfig, load_model};

/// A false-colour preview of a map over [0, max] (viridis), 8-bit RGB PNG; masked pixels black.
pub fn preview_png(map: &[f32], mask: &[f32], size: usize, max: f64) -> Result<Vec<u8>> {
    let mut img = image::RgbImage::new(size as u32, size as u32);
    for (k, p) in img.pixels_mut().enumerate() {
        if mask[k] > 0.5 {
            let c = colorous::VIRIDIS.eval_continuous((map[k] as f64 / max).clamp(0.0, 1.0));
            *p = image::Rgb([c.r, c.g, c.b]);
        }
    }
    crate::io::png_bytes(img.into())
}

/// Decompose one file or every image of a folder into `out`.
pub fn decompose(
    run: &Path,
    input: &Path,
    out: &Path,
    force: bool,
    backend: Backend,
    progress: bool,
) -> Result<usize> {
    let paths = RunPaths {
        root: run.to_path_buf(),
    };
    let cfg = TrainConfig::load(&paths.config())?;
    let device = backend.device()?;
    let model = load_model(&cfg, &paths.best_model(), &device)?.valid();
    let decoder = Decoder::new(&cfg.scene, &device)?;
    let (files, mask_dir): (Vec<PathBuf>, Option<PathBuf>) = if input.is_dir() {
        (dataset_images(input)?, Some(input.join("mask")))
    } else if input.is_file() {
        (vec![input.to_path_buf()], None)
    } else {
        return Err(Error::input(
            input,
            "an albedo image file or a folder of them",
        ));
    };
    let staged = StagedDir::new(out, force)?;
    let root = staged.path().to_path_buf();
    let size = cfg.data.size;
    let n = size * size;
    let bar = crate::progress::bar(files.len() as u64, "decompose", progress);
    for f in &files {
        let id = f
            .file_stem()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_default();
        let (rgb, mask) = load_albedo_and_mask(f, mask_dir.as_deref(), size, cfg.data.transfer)?;
        let item = crate::data::Item {
            id: id.clone(),
            rgb,
            mask: mask.clone(),
            truth: None,
        };
        let data = crate::data::Dataset {
            size,
            items: vec![item],
        };
        let (x, _) = data.batch(&[0], &device);
        let enc = model.forward(x);
        let input = enc.decoder_input();
        let light_logits = input.light_logits.clone();
        let camera_logits = input.camera_logits.clone();
        let dec = decoder.forward(input)?;
        let masked = |v: Vec<f32>| {
            v.iter()
                .zip(&mask)
                .map(|(a, m)| a * m)
                .collect::<Vec<f32>>()
        };
        let fmel = masked(to_vec(dec.fmel));
        let fblood = masked(to_vec(dec.fblood));
        if fmel.iter().chain(&fblood).any(|v| !v.is_finite()) {
            return Err(Error::Internal(format!("{}: non-finite maps", f.display())));
        }
        let recon = to_vec(dec.linear_srgb);
        let recon_hwc: Vec<f64> = (0..n)
            .flat_map(|k| (0..3).map(move |c| (k, c)))
            .map(|(k, c)| (recon[c * n + k] * mask[k]) as f64)
            .collect();
        write_atomic(
            &root.join(format!("{id}_fmel.npy")),
            &encode_npy(&fmel, size)?,
        )?;
        write_atomic(
            &root.join(format!("{id}_fblood.npy")),
            &encode_npy(&fblood, size)?,
        )?;
        write_atomic(
            &root.join(format!("{id}_fmel.png")),
            &preview_png(&fmel, &mask, size, FMEL_MAX)?,
        )?;
        write_atomic(
            &root.join(format!("{id}_fblood.png")),
            &preview_png(&fblood, &mask, size, FBLOOD_MAX)?,
        )?;
        write_atomic(
            &root.join(format!("{id}_recon.png")),
            &encode_png16(&recon_hwc, size)?,
        )?;
        // The light and camera the decoder used for this image.
        let e = to_vec(dec.light);
        let (s, _, _) = decoder.camera(1, camera_logits)?;
        let s = to_vec(s);
        let bands = decoder.grid.len();
        let params = json!({
            "source": f.display().to_string(),
            "light": {
                "weights": dec.light_weights.map(to_vec).map(|w| ILLUMINANT_NAMES.iter().zip(w).map(|(k, v)| (k.to_string(), json!(v))).collect::<serde_json::Map<_, _>>()),
                "cct_k": dec.cct.map(to_vec).map(|c| c[0]),
                "fixed": light_logits.is_none().then(|| cfg.scene.light.illuminant.clone()),
                "wavelength_nm": decoder.grid.wavelengths(),
                "spectrum_unit_sum": e,
            },
            "camera": {
                "b": dec.b.map(to_vec),
                "fixed": camera_logits_fixed(&cfg),
                "sensitivities": { "r": &s[0..bands], "g": &s[bands..2 * bands], "b": &s[2 * bands..] },
            },
            "maps": { "fmel": "physical melanin volume fraction, float32 [H, W], 0 outside the mask",
                      "fblood": "physical blood volume fraction, float32 [H, W], 0 outside the mask",
                      "size": size },
            "run": run.display().to_string(),
            "seed": cfg.seed,
            "versions": crate::io::versions(),
        });
        write_json(&root.join(format!("{id}_params.json")), &params)?;
        bar.inc(1);
    }
    bar.finish_and_clear();
    write_json(
        &root.join("manifest.json"),
        &json!({ "command": "decompose", "run": run.display().to_string(), "input": input.display().to_string(),
        "images": files.len(), "config": cfg, "versions": crate::io::versions() }),
    )?;
    staged.finish()?;
    Ok(files.len())
}

fn camera_logits_fixed(cfg: &TrainConfig) -> serde_json::Value {
    match (&cfg.scene.camera.name, cfg.scene.camera.b) {
        (Some(n), _) => json!({ "name": n }),
        (None, Some(b)) => json!({ "b": b }),
        _ => serde_json::Value::Null,
    }
}
