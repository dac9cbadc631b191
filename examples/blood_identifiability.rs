//! Does the colour error single out each image's true blood level once the light and camera are
//! unknown? For every image of a simulated set, the true maps with blood scaled by each factor
//! `s` (the per-image blood level the encoder has to get right for a pixelwise r across images)
//! start a joint Levenberg–Marquardt fit of maps, light and camera (`learn::refine::scene::refine_scene`,
//! the colour L2 alone), from one light / camera guess that knows only the dominant illuminant
//! (logit 3, CCT 6500 K, camera b = 0). Then, per image, the factor whose fit reproduces the
//! albedo best is picked. If the loss identified the blood level, the pick would be s = 1.
//!
//!     cargo run --release --example blood_identifiability -- DATA SCENE [STEPS] [COUNT] [SCALES]
//!
//! DATA: a `biofacenet simulate` folder; SCENE: the decoder's scene file; STEPS joint steps
//! (default 40); the first COUNT images (default all); SCALES comma-separated (default
//! 0.7,0.85,1,1.2,1.4). Prints one line per image and a summary (README, "Why blood falls short").

use std::path::Path;

use anyhow::{Context, Result, bail};
use biofacenet::decoder::{Decoder, DecoderInput, logit, to_vec};
use biofacenet::learn::data::{Dataset, Transfer};
use biofacenet::learn::evaluate::Agreement;
use biofacenet::learn::refine::scene::{refine_scene, search_scene};
use biofacenet::physics::light::{CCT_MIN_K, CCT_SPAN_K, N_ILLUMINANTS, N_LIGHT_PARAMS};
use biofacenet::scene::Scene;
use biofacenet::simulate::fitzpatrick_group;
use burn::tensor::{Device, Tensor, TensorData};

const BATCH: usize = 12;

/// One fit: each image's squared colour error and its fitted blood map.
struct Fit {
    sse: Vec<f32>,
    fblood: Vec<Vec<f32>>,
}

/// The command line.
struct Args {
    data: String,
    scene: String,
    steps: usize,
    count: Option<usize>,
    scales: Vec<f64>,
}

fn parse_args() -> Result<Args> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 2 {
        bail!("usage: blood_identifiability DATA SCENE [STEPS] [COUNT] [SCALES]");
    }
    Ok(Args {
        data: args[0].clone(),
        scene: args[1].clone(),
        steps: args.get(2).map_or(Ok(40), |s| s.parse()).context("STEPS")?,
        count: args
            .get(3)
            .map(|s| s.parse())
            .transpose()
            .context("COUNT")?,
        scales: args
            .get(4)
            .map_or("0.7,0.85,1,1.2,1.4", |s| s.as_str())
            .split(',')
            .map(|s| s.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .context("SCALES: comma-separated numbers")?,
    })
}

/// The fits of one set of images, one per blood scale, and the scale picked per image.
struct Study {
    data: Dataset,
    idx: Vec<usize>,
    scales: Vec<f64>,
    fits: Vec<Fit>,
    pick: Vec<usize>,
}

/// Per batch: the start (oracle or blind), then, for each scale, the start's blood scaled and
/// `steps` joint steps. Returns the fits and the seconds spent per scale.
fn run_fits(
    decoder: &Decoder,
    data: &Dataset,
    idx: &[usize],
    scales: &[f64],
    steps: usize,
    device: &Device,
) -> Result<(Vec<Fit>, Vec<f64>)> {
    let size = data.size;
    let pixels = size * size;
    let blind = std::env::var("START").is_ok_and(|v| v == "search");
    let mut fits: Vec<Fit> = scales
        .iter()
        .map(|_| Fit {
            sse: Vec::new(),
            fblood: Vec::new(),
        })
        .collect();
    let mut seconds = vec![0f64; scales.len()];
    for chunk in idx.chunks(BATCH) {
        let (target, mask) = data.batch(chunk, device);
        let start = if blind {
            blind_start(decoder, chunk.len(), &target, &mask, size)?
        } else {
            oracle_start(decoder, data, chunk, device)?
        };
        for (k, &s) in scales.iter().enumerate() {
            let t0 = std::time::Instant::now();
            // u = (f / f_max)^(1/3): scaling f by s scales u by s^(1/3).
            let input = DecoderInput {
                u_blood: start.u_blood.clone().mul_scalar(s.cbrt()).clamp(0.0, 1.0),
                ..start.clone()
            };
            let (fitted, sse) =
                refine_scene(decoder, input, target.clone(), mask.clone(), steps, &[])?;
            let fb = to_vec(decoder.forward(fitted)?.fblood);
            fits[k].sse.extend(sse);
            fits[k].fblood.extend(fb.chunks(pixels).map(|c| c.to_vec()));
            seconds[k] += t0.elapsed().as_secs_f64();
        }
    }
    Ok((fits, seconds))
}

/// Per image: the factor with the lowest error.
fn pick_lowest(fits: &[Fit], count: usize) -> Vec<usize> {
    (0..count)
        .map(|i| {
            (0..fits.len())
                .min_by(|&a, &b| {
                    let key = |k: usize| {
                        let e = fits[k].sse[i];
                        if e.is_finite() { e } else { f32::INFINITY }
                    };
                    key(a).total_cmp(&key(b))
                })
                .unwrap_or(0)
        })
        .collect()
}

impl Study {
    fn meta(&self, i: usize) -> &biofacenet::simulate::Truth {
        &self.data.items[self.idx[i]]
            .truth
            .as_ref()
            .expect("truth checked on load")
            .meta
    }

    /// fblood r of the maps `choose` picks per image: overall, per camera kind and group.
    fn score(&self, choose: &dyn Fn(usize) -> usize) -> String {
        let (mut all, mut pca, mut named) = (
            Agreement::default(),
            Agreement::default(),
            Agreement::default(),
        );
        let mut groups: Vec<(&str, Agreement)> = ["I-II", "III-IV", "V-VI"]
            .iter()
            .map(|g| (*g, Agreement::default()))
            .collect();
        for (i, &item) in self.idx.iter().enumerate() {
            let it = &self.data.items[item];
            let truth = it.truth.as_ref().expect("truth checked on load");
            let fb = &self.fits[choose(i)].fblood[i];
            let group = fitzpatrick_group(truth.meta.skin_type);
            for ((&f, &m), &t) in fb.iter().zip(&it.mask).zip(&truth.fblood) {
                if m > 0.5 {
                    let (p, t) = (f64::from(f), f64::from(t));
                    all.add(p, t);
                    if truth.meta.camera_b.is_some() {
                        pca.add(p, t);
                    } else {
                        named.add(p, t);
                    }
                    for g in groups.iter_mut().filter(|g| g.0 == group) {
                        g.1.add(p, t);
                    }
                }
            }
        }
        format!(
            "fblood r {} (MAE {:.4}); PCA cameras {}, database cameras {}; I-II / III-IV / V-VI {}",
            r_or_dash(&all),
            all.mae(),
            r_or_dash(&pca),
            r_or_dash(&named),
            groups
                .iter()
                .map(|g| r_or_dash(&g.1))
                .collect::<Vec<_>>()
                .join(" / ")
        )
    }

    /// One line per image: its errors at every scale and the scale picked.
    fn print_images(&self) {
        println!(
            "image\tskin type\tcamera\t{}\tpicked s",
            self.scales
                .iter()
                .map(|s| format!("SSE at s={s}"))
                .collect::<Vec<_>>()
                .join("\t")
        );
        for i in 0..self.idx.len() {
            let meta = self.meta(i);
            println!(
                "{}\t{}\t{}\t{}\t{}",
                meta.id,
                meta.skin_type,
                meta.camera_name.as_deref().unwrap_or("PCA b"),
                (0..self.scales.len())
                    .map(|k| format!("{:.2e}", self.fits[k].sse[i]))
                    .collect::<Vec<_>>()
                    .join("\t"),
                self.scales[self.pick[i]]
            );
        }
    }

    /// How many images (of those `f` selects by "has a PCA camera") picked s = 1.
    fn picked_one(&self, f: &dyn Fn(bool) -> bool) -> String {
        let truth_at = self.scales.iter().position(|&s| (s - 1.0).abs() < 1e-12);
        let (mut n, mut hit) = (0, 0);
        for i in 0..self.idx.len() {
            if f(self.meta(i).camera_b.is_some()) {
                n += 1;
                hit += usize::from(Some(self.pick[i]) == truth_at);
            }
        }
        format!("{hit}/{n}")
    }
}

fn main() -> Result<()> {
    let args = parse_args()?;
    let scene = Scene::load(Path::new(&args.scene))?;
    let size = 64;
    let data = Dataset::load(Path::new(&args.data), size, Transfer::Srgb)?;
    let count = args.count.unwrap_or(data.items.len()).min(data.items.len());
    if data.items[..count].iter().any(|i| i.truth.is_none()) {
        bail!(
            "{}: expected a simulated set with truth/ (made by `biofacenet simulate`)",
            args.data
        );
    }
    let device = Device::flex();
    let decoder = Decoder::new(&scene, &device)?;
    let idx: Vec<usize> = (0..count).collect();
    let (fits, seconds) = run_fits(&decoder, &data, &idx, &args.scales, args.steps, &device)?;
    for (s, t) in args.scales.iter().zip(&seconds) {
        eprintln!("s = {s}: {t:.0} s");
    }
    let pick = pick_lowest(&fits, count);
    let study = Study {
        data,
        idx,
        scales: args.scales,
        fits,
        pick,
    };
    study.print_images();
    println!(
        "\n{count} images, {} joint steps, scene {}",
        args.steps, args.scene
    );
    for (k, s) in study.scales.iter().enumerate() {
        println!("started at s = {s}: {}", study.score(&|_| k));
    }
    println!("lowest error picked: {}", study.score(&|i| study.pick[i]));
    println!(
        "s = 1 picked for {} images (PCA cameras {}, database cameras {})",
        study.picked_one(&|_| true),
        study.picked_one(&|pca| pca),
        study.picked_one(&|pca| !pca)
    );
    Ok(())
}

/// Pearson r to 3 decimals, or "—" where there are too few pixels for one.
fn r_or_dash(a: &Agreement) -> String {
    if a.count() > 1 {
        format!("{:.3}", a.pearson())
    } else {
        "—".into()
    }
}

/// The oracle start: the true maps, and a light / camera guess that knows only each image's
/// dominant illuminant (logit 3, CCT 6500 K) with the camera at the PCA mean (b = 0).
fn oracle_start(
    decoder: &Decoder,
    data: &Dataset,
    chunk: &[usize],
    device: &Device,
) -> Result<DecoderInput> {
    let (u_mel, u_blood) = data.truth_batch(chunk, device).context("truth maps")?;
    let (mut light, mut camera) = (Vec::new(), Vec::new());
    for &i in chunk {
        let meta = &data.items[i].truth.as_ref().context("truth")?.meta;
        let dominant = (0..N_ILLUMINANTS)
            .max_by(|&a, &b| meta.light_weights[a].total_cmp(&meta.light_weights[b]))
            .unwrap_or(0);
        let mut z = vec![0f32; N_LIGHT_PARAMS];
        z[dominant] = 3.0;
        z[N_ILLUMINANTS] = logit((6500.0 - CCT_MIN_K) / CCT_SPAN_K);
        light.extend(z);
        camera.extend([0f32, 0.0]); // b = 0: the PCA mean
    }
    let n = chunk.len();
    Ok(decoder.accept(DecoderInput {
        u_mel,
        u_blood,
        light_logits: Some(Tensor::from_data(
            TensorData::new(light, [n, N_LIGHT_PARAMS]),
            device,
        )),
        camera_logits: Some(Tensor::from_data(TensorData::new(camera, [n, 2]), device)),
        shading: None,
        specular: None,
    }))
}

/// The blind start (`START=search`): no truth at all. Flat maps and zero logits go through
/// `evaluate --refine-scene`'s coarse search (`refine::search_scene`) and 30 joint steps.
fn blind_start(
    decoder: &Decoder,
    n: usize,
    target: &Tensor<4>,
    mask: &Tensor<4>,
    size: usize,
) -> Result<DecoderInput> {
    let device = target.device();
    let flat = |u: f32| Tensor::<3>::full([n, size, size], u, &device);
    let input = decoder.accept(DecoderInput {
        u_mel: flat(0.5),
        u_blood: flat(0.7),
        light_logits: Some(Tensor::zeros([n, N_LIGHT_PARAMS], &device)),
        camera_logits: Some(Tensor::zeros([n, 2], &device)),
        shading: None,
        specular: None,
    });
    let found = search_scene(
        decoder,
        input,
        target.clone(),
        mask.clone(),
        // The search as the README's table measured it: every pixel, 8 map steps per start.
        biofacenet::learn::refine::Search {
            map_steps: 8,
            keep: 4,
            joint_steps: 8,
            stride: 1,
            tie: 0.0,
            ..Default::default()
        },
        &[],
    )?;
    Ok(refine_scene(decoder, found, target.clone(), mask.clone(), 30, &[])?.0)
}
