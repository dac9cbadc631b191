//! A real video driven by our PPG (`synthesize --video FILE --landmarks DIR --checkpoint RUN`):
//! the video's own frames are the base — its motion, expressions, light and room — its own
//! pulse is taken out of the skin and ours put in, so any face video becomes rPPG data with a
//! known PPG.
//!
//! Per frame, the canonical mesh is laid on the frame's 468 landmarks (one CSV a frame, as
//! `scripts/landmarks.py --video` writes them) and rasterised: each pixel it covers has a UV.
//! Skin is where the decomposition's mask is skin (frame 0, unwrapped and decomposed as
//! `--photo` is), off the eye and mouth openings and the brows, facing the camera (the mesh's
//! normals turned by the frame's fitted rotation), its edge feathered over one texel.
//!
//! The video's own pulse: the skin's mean linear RGB per frame, m(t); its HR from POS (the
//! periodogram's peak, 0.7–4 Hz); each channel band-stopped around that HR and its 2nd harmonic
//! (zero-phase, in the Fourier domain, after removing the linear trend), m̂(t). Ours: the ratio
//! of the skin's colour at frame t's blood scale to its colour at rest, under frame 0's fitted
//! light and camera, as the photo-anchored video has it (no shading term: the video's own
//! shading stays). On skin,
//!
//!   out(p, t) = in(p, t) · [m̂(t) / m(t)] · c(fmel, fblood · s_t) / c(fmel, fblood)
//!
//! and elsewhere the input's own bytes. The frames are 8-bit sRGB PNGs at the video's size; the
//! skin's new values are dithered (uniform, one level) before rounding, since the input is
//! already 8-bit and a change of under half a level would otherwise round back to the same byte.

use std::path::Path;

use serde_json::json;

use crate::error::{Error, Result};
use crate::io::{StagedDir, write_atomic, write_json};
use crate::photo::landmarks::Landmarks;
use crate::physics::image::{linear_to_srgb, srgb_to_linear};
use crate::render::mesh::{Mesh, in_canonical_opening, normalize};
use crate::render::pose::rotate;
use crate::render::raster::{Fragments, NONE, rasterize_into};
use crate::video::synthesize::colour::{Colour, RgbTable, Spectral, map_ranges};
use crate::video::synthesize::output::{Report, and_masks, mask_png, write_ppg_csv};
use crate::video::synthesize::plan::{Job, blood_scale};
use crate::video::synthesize::sources::Source;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

mod input;
mod removal;

pub use input::{Input, VideoFrames, landmark_files, read_input};
pub use removal::{CELLS, Removal, STOP_HALF_WIDTH_HZ, SkinMeans, band_stop, removal};
use removal::{STOP_SHOULDER_HZ, cell_of};

/// The linear value of an 8-bit sRGB sample, through a table.
struct Linear([f64; 256]);

impl Linear {
    fn new() -> Self {
        Self(std::array::from_fn(|k| srgb_to_linear(k as f64 / 255.0)))
    }

    #[inline]
    fn at(&self, v: u8) -> f64 {
        self.0[v as usize]
    }
}

/// One frame's skin: pixel index, UV and the feathered weight, where the weight is > 0.
struct Skin {
    pixels: Vec<usize>,
    uv: Vec<[f64; 2]>,
    weight: Vec<f64>,
}

/// Frame-wide geometry fixed across the video.
struct Geometry<'a> {
    mesh: &'a Mesh,
    source: &'a Source,
    width: usize,
    height: usize,
}

impl Geometry<'_> {
    /// The skin of the frame whose landmarks are `lm`, read from `origin` (rasterised into
    /// `frag`).
    fn skin(&self, (lm, origin): (&Landmarks, &Path), frag: &mut Fragments) -> Result<Skin> {
        let (w, h) = (self.width, self.height);
        let side = w.max(h);
        rasterize_into(frag, &lm.projected(), &self.mesh.tris, side, false);
        let fit = crate::photo::fit::fit(&self.mesh.positions, &lm.points, w as f64, h as f64)
            .map_err(|e| match e {
                Error::Invalid { expected, .. } => Error::input(origin, expected),
                e => e,
            })?;
        let r = fit.pose.rotation();
        let normals: Vec<[f64; 3]> = self
            .mesh
            .normals
            .iter()
            .map(|&n| normalize(rotate(&r, n)))
            .collect();
        let mut skin = Skin {
            pixels: Vec::new(),
            uv: Vec::new(),
            weight: Vec::new(),
        };
        for y in 0..h {
            for x in 0..w {
                let q = y * side + x;
                let t = frag.tri[q];
                if t == NONE {
                    continue;
                }
                let (tri, ut, b) = (
                    self.mesh.tris[t as usize],
                    self.mesh.uv_tris[t as usize],
                    frag.bary[q],
                );
                let uv: [f64; 2] =
                    std::array::from_fn(|c| (0..3).map(|i| b[i] * self.mesh.uvs[ut[i]][c]).sum());
                let nz: f64 = (0..3).map(|i| b[i] * normals[tri[i]][2]).sum();
                if nz <= 0.0
                    || in_canonical_opening(uv[0], uv[1])
                    || crate::render::features::in_brow(uv[0], uv[1])
                {
                    continue;
                }
                let wgt = crate::video::synthesize::anchor::coverage(self.source, uv[0], uv[1]);
                if wgt > 0.0 {
                    skin.pixels.push(y * w + x);
                    skin.uv.push(uv);
                    skin.weight.push(wgt);
                }
            }
        }
        Ok(skin)
    }
}

fn png(w: usize, h: usize, rgb: Vec<u8>) -> Result<Vec<u8>> {
    let img = image::RgbImage::from_raw(w as u32, h as u32, rgb)
        .ok_or_else(|| Error::Internal("frame buffer".into()))?;
    crate::io::png_bytes(img.into())
}

/// The skin's weighted mean linear RGB in every frame, whole and per UV cell.
fn skin_means(geo: &Geometry, input: &Input, lin: &Linear) -> Result<SkinMeans> {
    let mut frag = Fragments::empty();
    let t = input.landmarks.len();
    let mut means = SkinMeans {
        whole: Vec::with_capacity(t),
        cells: Vec::with_capacity(t),
    };
    for (k, lm) in input.landmarks.iter().enumerate() {
        let skin = geo.skin((lm, &input.landmark_files[k]), &mut frag)?;
        let (mut acc, mut wsum) = ([0.0; 3], 0.0);
        let mut cells = vec![([0.0; 3], 0.0); CELLS * CELLS];
        let f = input.frame(k)?;
        for ((&p, &w), &uv) in skin.pixels.iter().zip(&skin.weight).zip(&skin.uv) {
            let cell = &mut cells[cell_of(uv)];
            for c in 0..3 {
                let v = w * lin.at(f[p * 3 + c]);
                acc[c] += v;
                cell.0[c] += v;
            }
            wsum += w;
            cell.1 += w;
        }
        if wsum <= 0.0 {
            return Err(Error::input(
                &input.landmark_files[k],
                "landmarks that put skin in the frame (none of the decomposition's skin is in view)",
            ));
        }
        means.whole.push(acc.map(|a| a / wsum));
        means.cells.push(
            cells
                .iter()
                .map(|(a, w)| (*w > 0.0).then(|| a.map(|v| v / w)))
                .collect(),
        );
    }
    Ok(means)
}

/// Frame `k` driven: its 8-bit RGB and skin mask (weight > ½).
fn driven_frame<L: Colour + ?Sized>(
    (geo, input, lin): (&Geometry, &Input, &Linear),
    k: usize,
    (gain, scale, seed): (&[[f64; 3]], f64, u64),
    lookup: &L,
    frag: &mut Fragments,
) -> Result<(Vec<u8>, Vec<bool>)> {
    let skin = geo.skin((&input.landmarks[k], &input.landmark_files[k]), frag)?;
    let (mut fmel, mut fblood, mut on) = (Vec::new(), Vec::new(), Vec::new());
    crate::video::synthesize::maps::sample_maps(
        geo.source,
        &skin.uv,
        &mut fmel,
        &mut fblood,
        &mut on,
    );
    let (mut now, mut rest) = (Vec::new(), Vec::new());
    lookup.rgb_scaled(&fmel, &fblood, scale, &mut now);
    lookup.rgb_scaled(&fmel, &fblood, 1.0, &mut rest);
    let f = input.frame(k)?;
    let mut rgb = f.clone();
    let mut mask = vec![false; geo.width * geo.height];
    // The input is already 8-bit: a change under half a level would round back to the same
    // byte every time. Uniform dither of one level makes the expected byte the exact value.
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ (k as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15));
    for (j, (&p, &w)) in skin.pixels.iter().zip(&skin.weight).enumerate() {
        if !on[j] {
            continue;
        }
        let gain = gain[cell_of(skin.uv[j])];
        for c in 0..3 {
            let ratio = if rest[j][c] > 1e-12 && now[j][c].is_finite() {
                (now[j][c] / rest[j][c]).clamp(0.01, 10.0)
            } else {
                1.0
            };
            let v = lin.at(f[p * 3 + c]) * (1.0 + w * (gain[c] * ratio - 1.0));
            let d: f64 = rng.random::<f64>() - 0.5;
            rgb[p * 3 + c] = (linear_to_srgb(v.clamp(0.0, 1.0)) * 255.0 + d)
                .round()
                .clamp(0.0, 255.0) as u8;
        }
        mask[p] = w > 0.5;
    }
    Ok((rgb, mask))
}

/// How a driven video's frames are made.
pub struct DriveOptions {
    pub preset: crate::physics::skin::Preset,
    pub modulation: crate::video::synthesize::plan::Modulation,
    pub table_size: usize,
    pub fps: f64,
    pub seed: u64,
}

/// The driven frames of `input` with the maps `source` into `root` (frames/, masks/, mask.png,
/// ppg.csv, removed.csv): the removal and the colour table used.
pub fn drive_frames(
    root: &Path,
    input: &Input,
    source: &Source,
    opts: &DriveOptions,
    bar: &indicatif::ProgressBar,
) -> Result<(Removal, RgbTable)> {
    let (w, h) = (input.width, input.height);
    let mesh = Mesh::canonical()?;
    let geo = Geometry {
        mesh: &mesh,
        source,
        width: w,
        height: h,
    };
    let lin = Linear::new();
    let means = skin_means(&geo, input, &lin)?;
    let removed = removal(&means, opts.fps)?;
    let scale = blood_scale(&input.ppg, opts.fps, opts.modulation)?;
    let spectral = Spectral::new(source, opts.preset)?;
    let (m, b) = map_ranges(source, &scale);
    let table = RgbTable::build(&spectral, opts.table_size, m, b)?;
    let (frames_dir, masks_dir) = (root.join("frames"), root.join("masks"));
    for d in [&frames_dir, &masks_dir] {
        std::fs::create_dir_all(d).map_err(|e| Error::io(d, e))?;
    }
    let every = write_driven(
        (&geo, input, &lin),
        (&removed, &scale, opts.seed),
        &table,
        (&frames_dir, &masks_dir),
        bar,
    )?;
    write_atomic(&root.join("mask.png"), &mask_png(&every, w, h)?)?;
    write_ppg_csv(root, opts.fps, &input.ppg, &scale)?;
    let mut own = String::from("frame,time_s,gain_r,gain_g,gain_b,skin_r,skin_g,skin_b\n");
    for (k, (g, m)) in removed.gain.iter().zip(&means.whole).enumerate() {
        own.push_str(&format!(
            "{k},{:.6},{:.8},{:.8},{:.8},{:.8},{:.8},{:.8}\n",
            k as f64 / opts.fps,
            g[0],
            g[1],
            g[2],
            m[0],
            m[1],
            m[2]
        ));
    }
    write_atomic(&root.join("removed.csv"), own.as_bytes())?;
    Ok((removed, table))
}

/// Make one driven video (`job.video`), atomically into `job.out`.
pub fn synthesize(
    job: &Job,
    force: bool,
    backend: crate::backend::Backend,
    progress: bool,
) -> Result<Report> {
    let started = std::time::Instant::now();
    let video = job
        .video
        .as_deref()
        .ok_or_else(|| Error::invalid("--video", "a video"))?;
    let lm_dir = job.landmarks.as_deref().ok_or_else(|| {
        Error::invalid(
            "--landmarks",
            "with --video, a folder of per-frame landmark CSVs (scripts/landmarks.py --video)",
        )
    })?;
    let run = job.checkpoint.as_deref().ok_or_else(|| {
        Error::invalid(
            "--checkpoint",
            "with --video, a trained run to decompose frame 0",
        )
    })?;
    if job.truth.is_some() || job.albedo.is_some() || job.photo.is_some() || job.skin_type.is_some()
    {
        return Err(Error::invalid(
            "--video",
            "a driving video alone: not with --truth, --albedo, --photo or --skin-type",
        ));
    }
    if !(job.fps.is_finite() && (6.0..=1000.0).contains(&job.fps)) {
        return Err(Error::invalid(
            "--fps",
            format!("the video's frame rate in [6, 1000], got {}", job.fps),
        ));
    }
    let input = read_input(job, video, lm_dir)?;
    let (w, h, t) = (input.width, input.height, input.count);
    let preset = match job.preset {
        Some(p) => p,
        None => super::checkpoint_preset(run)?,
    };
    let staged = StagedDir::new(&job.out, force)?;
    let root = staged.path();
    // Frame 0 is the photo: unwrapped on its landmarks and decomposed.
    let photo_dir = root.join("photo");
    std::fs::create_dir_all(&photo_dir).map_err(|e| Error::io(&photo_dir, e))?;
    let frame0 = photo_dir.join("frame_00000.png");
    write_atomic(&frame0, &png(w, h, input.frame(0)?)?)?;
    let rounds = job
        .exposure
        .unwrap_or(super::photo::DEFAULT_EXPOSURE_ROUNDS);
    let (source, start) = super::photo::from_photo(
        &frame0,
        &input.landmark_files[0],
        run,
        (rounds, job.photo_fit, job.maps_at),
        backend,
    )?;
    super::photo::write(&photo_dir, &start, &frame0, &input.landmark_files[0])?;
    let bar = crate::progress::bar(t as u64, "drive", progress);
    let opts = DriveOptions {
        preset,
        modulation: job.modulation.resolve(preset),
        table_size: job.table_size,
        fps: job.fps,
        seed: job.seed.unwrap_or(0),
    };
    let (removed, table) = drive_frames(root, &input, &source, &opts, &bar)?;
    bar.finish_and_clear();
    let meta = json!({
        "command": "synthesize",
        "job": job,
        "seed": job.seed.unwrap_or(0),
        "driving": {
            "video": video.display().to_string(),
            "landmarks": lm_dir.display().to_string(),
            "width": w, "height": h,
            "own_hr_bpm": removed.hr_bpm,
            "stop_bands_hz": removed.hr_bpm.map(|hr| [hr / 60.0, 2.0 * hr / 60.0]),
            "stop_half_width_hz": STOP_HALF_WIDTH_HZ,
            "stop_shoulder_hz": STOP_SHOULDER_HZ,
            "uv_cells_per_side": CELLS,
        },
        "source": source.describe,
        "ppg": input.ppg_describe,
        "ppg_mean_hr_bpm": crate::video::synthesize::plan::ppg_mean_hr_bpm(&input.ppg, job.fps),
        "frames": t, "fps": job.fps, "width": w, "height": h,
        "modulation": opts.modulation, "preset": preset,
        "table_size": table.size,
        "outputs": {
            "frames": "frames/frame_NNNNN.png, 8-bit sRGB at the video's size: the input's pixels, the skin's pulse replaced",
            "masks": "masks/mask_NNNNN.png: each frame's skin (the landmark mesh, the decomposition's mask, eyes, mouth and brows out, facing the camera)",
            "mask.png": "pixels that are skin in every frame",
            "ppg.csv": "ground truth at the video rate: our PPG and the blood scale applied to frame k",
            "removed.csv": "per frame, the factor that took the video's own pulse out of the skin and the skin's mean linear RGB before",
            "photo": "photo/: frame 0, its unwrap and its decomposition",
        },
        "versions": crate::io::versions(),
    });
    write_json(&root.join("meta.json"), &meta)?;
    let out = staged.finish()?;
    Ok(Report {
        out,
        frames: t,
        size: w.max(h),
        seconds_taken: started.elapsed().as_secs_f64(),
        path: "table",
        table_max_abs_err: None,
    })
}

/// Drive every frame on up to 8 threads into `frames_dir` and `masks_dir`; the pixels that are
/// skin in every frame.
fn write_driven(
    ctx: (&Geometry, &Input, &Linear),
    (removed, scale, seed): (&Removal, &[f64], u64),
    table: &RgbTable,
    (frames_dir, masks_dir): (&Path, &Path),
    bar: &indicatif::ProgressBar,
) -> Result<Vec<bool>> {
    let (geo, input) = (ctx.0, ctx.1);
    let t = input.count;
    let threads = std::thread::available_parallelism()
        .map(|v| v.get())
        .unwrap_or(1)
        .clamp(1, 8);
    let parts: Vec<Result<Option<Vec<bool>>>> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|worker| {
                scope.spawn(move || -> Result<Option<Vec<bool>>> {
                    let mut frag = Fragments::empty();
                    let mut every: Option<Vec<bool>> = None;
                    for k in (worker..t).step_by(threads) {
                        let (rgb, mask) = driven_frame(
                            ctx,
                            k,
                            (&removed.cell_gain[k], scale[k], seed),
                            table,
                            &mut frag,
                        )?;
                        let path = frames_dir.join(format!("frame_{k:05}.png"));
                        std::fs::write(&path, png(geo.width, geo.height, rgb)?)
                            .map_err(|e| Error::io(&path, e))?;
                        let path = masks_dir.join(format!("mask_{k:05}.png"));
                        std::fs::write(&path, mask_png(&mask, geo.width, geo.height)?)
                            .map_err(|e| Error::io(&path, e))?;
                        every = Some(and_masks(every, mask));
                        bar.inc(1);
                    }
                    Ok(every)
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err(Error::Internal("a drive thread panicked".into())))
            })
            .collect()
    });
    let mut every: Option<Vec<bool>> = None;
    for p in parts {
        if let Some(m) = p? {
            every = Some(and_masks(every, m));
        }
    }
    Ok(every.unwrap_or_else(|| vec![false; geo.width * geo.height]))
}
