//! `biofacenet dataset`: many videos drawn from the distributions a config names — identities
//! (simulated faces and/or photos), Fitzpatrick types (each identity re-toned by its melanin
//! map), PPG (recordings from random offsets and/or synthetic), light, camera, exposure, noise,
//! head motion and optional lossy encoding — written in rPPG-Toolbox's UBFC-rPPG layout
//! and/or `synthesize`'s own, with a `dataset.csv` of every video and its split.
//!
//! The stages, one file each: `config` (the distributions, checked), `plan` (identities, splits
//! and each video's draws, deterministic per index), `layout` (the files of each layout;
//! its lossless `vid.avi` through `video::avi`), `balance` (each albedo's CIELAB against measured skin).
//!
//! Shards: video `index` belongs to shard `index % N`; every shard computes the whole plan and
//! writes the same `dataset.csv`, so N processes into one folder (or N folders merged) give
//! exactly one run's dataset. Each video is built in a staging folder and renamed into place;
//! a video whose folders all exist is skipped, so a killed run resumes where it stopped.
//!
//! May import: everything up to `video`. Nothing in `bench`.

pub mod balance;
pub mod config;
pub mod layout;
pub mod plan;

use std::path::{Path, PathBuf};

use serde::Serialize;
use serde_json::json;

use crate::dataset::config::DatasetConfig;
use crate::dataset::plan::{IdentitySource, Plan, VideoDraw, ppg_at_rate};
use crate::error::{Error, Result};
use crate::physics::skin::Preset;
use crate::video::synthesize::sources::Source;

/// What `dataset` is asked to do.
pub struct Options {
    pub config: PathBuf,
    pub out: PathBuf,
    /// (I, N): this process makes the videos with index % N == I.
    pub shard: (usize, usize),
    pub force: bool,
    /// A trained run, to decompose photo identities.
    pub checkpoint: Option<PathBuf>,
    pub backend: crate::backend::Backend,
    pub progress: bool,
}

/// What one `dataset` run reports.
#[derive(Debug, Serialize)]
pub struct Summary {
    pub out: PathBuf,
    pub videos: usize,
    pub shard: String,
    pub made: usize,
    pub skipped: usize,
    pub seconds_taken: f64,
    pub videos_per_s: f64,
    pub frames_per_s: f64,
    /// Over this shard's videos: per type, count and the albedos' mean Lab; per measured group.
    pub types: Vec<balance::TypeBalance>,
    pub groups: Vec<balance::GroupBalance>,
}

/// An identity's face before re-toning: its source (maps, light and camera as drawn or
/// decomposed) and, for a photo, its pose and SH light.
struct Face {
    identity: usize,
    source: Source,
    photo: Option<(crate::render::pose::Pose, crate::render::sh::Coefficients)>,
}

/// The skin model a photo identity's maps are in: its checkpoint's.
fn photo_preset(c: &DatasetConfig, checkpoint: Option<&Path>) -> Result<Option<Preset>> {
    let Some(dir) = &c.identities.photos else {
        return Ok(None);
    };
    plan::photos(dir)?;
    let run = checkpoint.ok_or_else(|| {
        Error::invalid(
            "--checkpoint",
            "a trained run to decompose the photos of `identities.photos`",
        )
    })?;
    let paths = crate::learn::checkpoint::RunPaths {
        root: run.to_path_buf(),
    };
    Ok(Some(
        crate::learn::config::TrainConfig::load(&paths.config())?
            .scene
            .spectral
            .preset,
    ))
}

/// `encode` needs ffmpeg with libx264.
fn check_encoder(c: &DatasetConfig) -> Result<()> {
    if c.encode.is_none() {
        return Ok(());
    }
    let out = std::process::Command::new("ffmpeg")
        .args(["-hide_banner", "-encoders"])
        .output();
    match out {
        Ok(o) if String::from_utf8_lossy(&o.stdout).contains("libx264") => Ok(()),
        _ => Err(Error::invalid(
            "encode",
            "ffmpeg with libx264 on PATH for lossy H.264 (e.g. `apt-get install ffmpeg`), or no [encode] table",
        )),
    }
}

/// Whether `out` holds anything a dataset run (this one or a concurrent shard) would not write.
fn foreign_entries(out: &Path) -> Result<bool> {
    for e in std::fs::read_dir(out).map_err(|e| Error::io(out, e))? {
        let name = e.map_err(|e| Error::io(out, e))?.file_name();
        let name = name.to_string_lossy();
        let ours = matches!(
            name.as_ref(),
            "dataset.json" | "dataset.csv" | "ubfc" | "videos"
        ) || name == layout::STAGING
            || name.starts_with(".dataset.json.tmp-")
            || name.starts_with(".dataset.csv.tmp-");
        if !ours {
            return Ok(true);
        }
    }
    Ok(false)
}

/// The dataset folder's record of what made it; an existing one must match unless `force`.
fn claim_out(c: &DatasetConfig, opts: &Options, videos: usize) -> Result<()> {
    crate::io::create_output_dir(&opts.out, &opts.out)?;
    let record = json!({
        "command": "dataset",
        "config": c,
        "seed": c.seed,
        "videos": videos,
        "versions": crate::io::versions(),
    });
    let path = opts.out.join("dataset.json");
    if let Ok(text) = std::fs::read_to_string(&path) {
        let old: serde_json::Value = serde_json::from_str(&text).unwrap_or_default();
        if old != record && !opts.force {
            return Err(Error::invalid(
                "--out",
                format!(
                    "a new folder or one this config made: {} holds a dataset made with another config or version (use --force to replace its videos)",
                    opts.out.display()
                ),
            ));
        }
    } else if !opts.force && foreign_entries(&opts.out)? {
        return Err(Error::invalid(
            "--out",
            format!(
                "a new or empty folder, or a dataset's: {} holds other files (use --force)",
                opts.out.display()
            ),
        ));
    }
    crate::io::write_json(&path, &record)
}

/// The simulator of a dataset's simulated identities: built once, in the mesh layout.
struct Faces {
    sim: crate::simulate::Simulator,
    scene: crate::scene::Scene,
}

impl Faces {
    fn new(c: &DatasetConfig) -> Result<Self> {
        let scene = crate::scene::Scene {
            spectral: crate::scene::Spectral {
                preset: c.preset,
                ..Default::default()
            },
            ..Default::default()
        };
        let sim = crate::simulate::Simulator::new(c.size, &scene)?
            .with_layout(crate::simulate::Layout::Mesh)?;
        Ok(Self { sim, scene })
    }
}

/// The face of identity `k`: simulated in the mesh layout, or a photo unwrapped and decomposed.
fn face(plan: &Plan, k: usize, faces: &Faces, opts: &Options) -> Result<Face> {
    match &plan.identities[k].source {
        IdentitySource::Simulated { seed, index } => {
            let sample = faces.sim.sample(*seed, *index)?;
            Ok(Face {
                identity: k,
                source: Source::from_sample(&sample, faces.sim.size, &faces.scene)?,
                photo: None,
            })
        }
        IdentitySource::Photo { image, landmarks } => {
            let run = opts
                .checkpoint
                .as_deref()
                .ok_or_else(|| Error::invalid("--checkpoint", "a trained run for the photos"))?;
            let rounds = crate::video::synthesize::photo::DEFAULT_EXPOSURE_ROUNDS;
            let (source, start) = crate::video::synthesize::photo::from_photo(
                image,
                landmarks,
                run,
                (rounds, Default::default(), Default::default()),
                opts.backend,
            )?;
            Ok(Face {
                identity: k,
                source,
                photo: Some((start.pose, start.sh)),
            })
        }
    }
}

/// Which of a video's final folders exist, per layout.
fn finals(out: &Path, c: &DatasetConfig, v: &VideoDraw) -> Vec<PathBuf> {
    c.layouts
        .iter()
        .map(|l| layout::final_dir(out, *l, &v.subject))
        .collect()
}

/// Remove this shard's leftovers of an interrupted run: staging folders, and videos with
/// only some of their layouts in place.
fn clean_partial(
    out: &Path,
    c: &DatasetConfig,
    plan: &Plan,
    mine: &[usize],
    force: bool,
) -> Result<()> {
    let stage_root = out.join(layout::STAGING);
    for &i in mine {
        let v = &plan.videos[i];
        let stage = stage_root.join(&v.subject);
        if stage.exists() {
            std::fs::remove_dir_all(&stage).map_err(|e| Error::io(&stage, e))?;
        }
        let f = finals(out, c, v);
        let present = f.iter().filter(|p| p.exists()).count();
        if force || (present > 0 && present < f.len()) {
            for p in f.iter().filter(|p| p.exists()) {
                std::fs::remove_dir_all(p).map_err(|e| Error::io(p, e))?;
            }
        }
    }
    Ok(())
}

/// Make (or resume) a dataset.
pub fn run(opts: &Options) -> Result<Summary> {
    let started = std::time::Instant::now();
    let (si, sn) = opts.shard;
    if sn == 0 || si >= sn {
        return Err(Error::invalid(
            "--shard",
            format!("I/N with 0 ≤ I < N, got {si}/{sn}"),
        ));
    }
    let c = DatasetConfig::load(&opts.config)?;
    check_encoder(&c)?;
    let photo_preset = photo_preset(&c, opts.checkpoint.as_deref())?;
    let plan = Plan::new(&c, photo_preset)?;
    claim_out(&c, opts, plan.videos.len())?;
    crate::io::write_atomic(&opts.out.join("dataset.csv"), plan.csv().as_bytes())?;
    let mine: Vec<usize> = (0..plan.videos.len()).filter(|i| i % sn == si).collect();
    clean_partial(&opts.out, &c, &plan, &mine, opts.force)?;

    let bar = crate::progress::bar(mine.len() as u64, "dataset", opts.progress);
    if opts.progress {
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{prefix} [{elapsed_precise}] {bar:30} {pos}/{len} videos {per_sec} ETA {eta}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
    }
    let meters: Vec<(Preset, balance::LabMeter)> = [Some(c.preset), photo_preset]
        .into_iter()
        .flatten()
        .map(|p| Ok((p, balance::LabMeter::new(p)?)))
        .collect::<Result<_>>()?;
    let (mut made, mut skipped, mut labs) = (0, 0, Vec::new());
    let mut cache: Option<Face> = None;
    let faces = Faces::new(&c)?;
    for &i in &mine {
        let v = &plan.videos[i];
        let meta_path = layout::final_dir(&opts.out, c.layouts[0], &v.subject).join("meta.json");
        if finals(&opts.out, &c, v).iter().all(|p| p.exists()) {
            if let Some(lab) = read_lab(&meta_path) {
                labs.push((v.skin_type, lab));
            }
            skipped += 1;
            bar.inc(1);
            continue;
        }
        if cache.as_ref().is_none_or(|f| f.identity != v.identity) {
            cache = Some(face(&plan, v.identity, &faces, opts)?);
        }
        let f = cache
            .as_ref()
            .ok_or_else(|| Error::Internal("face cache".into()))?;
        let lab = video(&c, &plan, v, f, &meters, &opts.out)?;
        labs.push((v.skin_type, lab));
        made += 1;
        bar.inc(1);
    }
    bar.finish_and_clear();
    // The staging folder goes once empty; another shard still at work keeps it (and its
    // `create_dir_all` makes it again if this removal came first).
    let _ = std::fs::remove_dir(opts.out.join(layout::STAGING));
    let secs = started.elapsed().as_secs_f64();
    let frames = (c.seconds * c.fps).round() as usize;
    let (types, groups) = balance::tally(&labs);
    Ok(Summary {
        out: opts.out.clone(),
        videos: plan.videos.len(),
        shard: format!("{si}/{sn}"),
        made,
        skipped,
        seconds_taken: secs,
        videos_per_s: made as f64 / secs,
        frames_per_s: (made * frames) as f64 / secs,
        types,
        groups,
    })
}

fn read_lab(meta: &Path) -> Option<[f64; 3]> {
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(meta).ok()?).ok()?;
    let l = v.get("dataset")?.get("albedo_lab_d65")?.as_array()?;
    Some([
        l.first()?.as_f64()?,
        l.get(1)?.as_f64()?,
        l.get(2)?.as_f64()?,
    ])
}

/// Render one video into the staging folder and move its layouts into place; returns the
/// re-toned albedo's mean Lab.
fn video(
    c: &DatasetConfig,
    plan: &Plan,
    v: &VideoDraw,
    f: &Face,
    meters: &[(Preset, balance::LabMeter)],
    out: &Path,
) -> Result<[f64; 3]> {
    let frames = (c.seconds * c.fps).round() as usize;
    let is_photo = f.photo.is_some();
    let preset = if is_photo {
        meters.last().map_or(c.preset, |m| m.0)
    } else {
        c.preset
    };
    let scene = layout::scene_of(c, v, preset, f.photo.as_ref().map(|p| &p.1))?;
    let mut source = Source {
        id: plan.identities[v.identity].name.clone(),
        size: f.source.size,
        fmel: f.source.fmel.clone(),
        fblood: f.source.fblood.clone(),
        mask: f.source.mask.clone(),
        grid: f.source.grid.clone(),
        light: f.source.light.clone(),
        camera: f.source.camera.clone(),
        camera_from: f.source.camera_from.clone(),
        describe: f.source.describe.clone(),
    };
    source.apply_scene(&scene)?;
    let retoned = crate::video::synthesize::retone::retone(
        &mut source.fmel,
        &source.mask,
        preset,
        v.skin_type,
        v.skin_level_at,
    )?;
    let meter = &meters
        .iter()
        .find(|m| m.0 == preset)
        .ok_or_else(|| Error::Internal("Lab meter".into()))?
        .1;
    let lab = meter.mean_lab(&source.fmel, &source.fblood, &source.mask, 4);
    let ppg = ppg_at_rate(&v.ppg, &plan.recordings, c.fps, frames)?;
    let job = layout::job_of(c, v, preset);
    let prep = crate::video::synthesize::Prepared {
        scene,
        source,
        photo_maps: None,
        start: None,
        start_pose: f.photo.as_ref().map(|p| p.0),
        ppg_describe: serde_json::to_value(&v.ppg).map_err(|e| Error::Internal(e.to_string()))?,
        ppg,
        frames,
        seed: v.seed,
        retoned: Some(retoned),
    };
    let extra = json!({
        "index": v.index, "subject": v.subject, "identity": plan.identities[v.identity],
        "draw": v, "albedo_lab_d65": lab, "config_seed": c.seed,
    });
    layout::write_video(c, v, &job, &prep, extra, out)?;
    Ok(lab)
}
