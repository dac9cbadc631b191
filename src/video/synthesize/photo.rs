//! `synthesize --photo`: the paper's pipeline from a face photo (Wang et al. 2022, fig. 2) —
//! unwrap it onto the mesh and divide out its SH light (`crate::photo`), decompose the UV
//! albedo with a trained run and the exposure search (`crate::learn::decompose`), then render
//! the pulsing albedo from the photo's head pose under the photo's light.

use std::path::Path;

use serde_json::json;

use crate::error::Result;
use crate::learn::decompose::{Decomposed, Decomposer, write_decomposed};
use crate::photo::regions::{RegionMeans, region_means};
use crate::photo::unwrap::{UnwrapOptions, Unwrapped};
use crate::render::pose::Pose;
use crate::render::sh::Coefficients;
use crate::video::synthesize::plan::{MapsAt, PhotoFit};
use crate::video::synthesize::sources::Source;

/// Exposure search rounds `synthesize --photo` uses unless told (`decompose --exposure`).
pub const DEFAULT_EXPOSURE_ROUNDS: usize = 6;

/// What the photo fixes for the video besides the maps.
pub struct PhotoStart {
    pub options: UnwrapOptions,
    pub unwrapped: Unwrapped,
    pub decomposed: Decomposed,
    /// The photo's head rotation: the first frame's (the walk of `[render] motion` starts there).
    pub pose: Pose,
    /// The photo's SH light at the decoder's scale (the unwrap's estimate × the exposure gain):
    /// the decoded albedo under it has the photo's brightness.
    pub sh: Coefficients,
    /// The decoded maps' means on the forehead, cheeks and lips.
    pub fblood_regions: RegionMeans,
    pub fmel_regions: RegionMeans,
}

/// Unwrap `photo` with `landmarks`, decompose it with `run` (`exposure_rounds` of the exposure
/// search, `fit` as `synthesize --photo-fit` says, the maps at `maps_at`), and return the
/// video's source and what the photo fixes.
pub fn from_photo(
    photo: &Path,
    landmarks: &Path,
    run: &Path,
    (exposure_rounds, fit, maps_at): (usize, PhotoFit, MapsAt),
    backend: crate::backend::Backend,
) -> Result<(Source, PhotoStart)> {
    let options = UnwrapOptions::default();
    let u = crate::photo::unwrap_files(photo, landmarks, &options)?;
    let mut dec = Decomposer::open(run, backend)?;
    dec.exposure_rounds = exposure_rounds;
    match fit {
        PhotoFit::Paper => dec.paper_photo_fit(),
        PhotoFit::Shading => dec.photo_fit(),
        PhotoFit::Colour => {}
    }
    let n = u.size as u32;
    let mut img = image::Rgba32FImage::new(n, n);
    for (k, p) in img.pixels_mut().enumerate() {
        let a = if u.mask[k] { 1.0 } else { 0.0 };
        let c = &u.albedo[k * 3..k * 3 + 3];
        p.0 = [c[0] as f32 * a, c[1] as f32 * a, c[2] as f32 * a, a];
    }
    let (rgb, mask) = crate::learn::data::premultiplied_at(img, dec.cfg.data.size);
    let d = if exposure_rounds == 0 {
        dec.linear(photo, rgb, mask)?
    } else {
        dec.with_exposure(photo, &rgb, &mask)?
    };
    let g = d.exposure_gain;
    let sh = u.sh.map(|c| c.map(|v| v * g));
    let skin: Vec<bool> = d.mask.iter().map(|&m| m > 0.5).collect();
    let regions = region_means(&[&d.fblood, &d.fmel], &skin, d.size)?;
    let (fblood_regions, fmel_regions) = (regions[0], regions[1]);
    let pose = Pose {
        t_cm: [0.0; 3],
        ..u.fit.pose
    };
    let describe = json!({
        "photo": photo.display().to_string(),
        "landmarks": landmarks.display().to_string(),
        "checkpoint": run.display().to_string(),
        "fit": u.fit,
        "unwrap_stats": u.stats,
        "sh_unwrapped": u.sh,
        "sh_rendered": sh,
        "exposure_gain": g,
        "reconstruction": d.params["reconstruction"],
        "camera_b": d.params["camera"]["b"],
        "fblood_regions": fblood_regions,
        "fmel_regions": fmel_regions,
        "decomposition": d.params,
    });
    let mut source = Source::from_decomposed(&d, describe);
    if maps_at == MapsAt::Albedo && u.size > d.size {
        let (fine, stats) = crate::video::synthesize::fullres::refit(
            &source,
            (&u.albedo, &u.mask, u.size),
            g,
            dec.cfg.scene.spectral.preset,
        )?;
        source = fine;
        source.describe["maps_refit"] = serde_json::to_value(stats)
            .map_err(|e| crate::error::Error::Internal(format!("refit stats: {e}")))?;
    }
    Ok((
        source,
        PhotoStart {
            options,
            unwrapped: u,
            decomposed: d,
            pose,
            sh,
            fblood_regions,
            fmel_regions,
        },
    ))
}

/// The photo's stages into `dir` (`photo/` of the video): the unwrap's files and the
/// decomposition's maps, reconstruction and parameters.
pub fn write(dir: &Path, start: &PhotoStart, photo: &Path, landmarks: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| crate::error::Error::io(dir, e))?;
    crate::photo::write(dir, &start.unwrapped, photo, landmarks, &start.options)?;
    write_decomposed(dir, &start.decomposed)
}
