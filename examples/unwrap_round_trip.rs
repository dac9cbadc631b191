//! Does the decomposition survive `unwrap`? One simulated mesh-layout albedo per Fitzpatrick
//! type (256², seed 2027 or SEED) rendered as a 512 px 8-bit photo (`photo::synthetic`, `side` light,
//! yaw ±10°, pitch −5°, roll 3°), exposed as a camera would (the light scaled so the albedo's
//! mean linear luminance is 0.18 before shading), unwrapped, brought back to the albedo's scale
//! (the one least-squares gain against the true albedo over the kept texels: what `unwrap`
//! cannot know, and the exposure search's job), and decomposed by a trained run; the same albedo
//! decomposed directly. Within-image Pearson r of fmel and fblood against the true maps over the
//! visible pixels (the run's size; a pixel is visible when every texel under it was kept). The
//! last column decomposes the true albedo as an 8-bit camera at the photo's exposure records it,
//! unlit and not unwrapped: what 8 bits alone keep of the blood; the one after it, the true albedo
//! on the unwrap's kept texels only: what the smaller mask alone costs. A second table says
//! what the blood stands out against (`two_channel`): how much of the face has a blue channel
//! the photo can record, the unwrap's colour error, and the blood's share of the one log-colour
//! combination melanin leaves alone against the unwrap's error in it.
//!
//!     cargo run --release --example unwrap_round_trip -- RUN [EXPOSURE_ROUNDS] [SH_PRESET] [FIT] [SEED] [EDGE_PX]
//!
//! SH_PRESET (default `side`): the photo's light, e.g. `ambient` for shading that is the same
//! everywhere (what is lost to the lighting estimate, against what is lost to the unwrap itself).
//! FIT (default `colour`): `paper` decomposes both albedos as `synthesize --photo` does by
//! default (`Decomposer::paper_photo_fit`), `shading` as its `--photo-fit shading` does
//! (`Decomposer::photo_fit`); `WEIGHT[,PRIOR]` sets `Fit::luminance_weight` (and
//! `Fit::camera_prior`). SEED (default 2027): the albedos' simulation seed. EDGE_PX (default 0):
//! `unwrap --edge-px`, the texels beside a texel not kept dropped.

use std::path::Path;

use anyhow::{Result, bail};
use biofacenet::backend::Backend;
use biofacenet::learn::decompose::Decomposer;
use biofacenet::learn::evaluate::Agreement;
use biofacenet::photo::albedo_png;
use biofacenet::photo::synthetic::{UvAlbedo, render_photo};
use biofacenet::photo::unwrap::{UnwrapOptions, Unwrapped, unwrap};
use biofacenet::physics::image::{linear_to_srgb, srgb_to_linear};
use biofacenet::render::mesh::Mesh;
use biofacenet::render::pose::Pose;
use biofacenet::render::sh::ShSpec;
use biofacenet::scene::Scene;
use biofacenet::simulate::{Layout, Simulator};

const N: usize = 256;

/// Box-average of an N² map to s² (N a multiple of s).
fn down(map: &[f32], s: usize) -> Vec<f32> {
    let f = N / s;
    (0..s * s)
        .map(|k| {
            let (x, y) = (k % s, k / s);
            let mut acc = 0.0;
            for dy in 0..f {
                for dx in 0..f {
                    acc += map[(y * f + dy) * N + x * f + dx];
                }
            }
            acc / (f * f) as f32
        })
        .collect()
}

/// Within-image agreement of `pred` with `truth` over `inside`.
fn within(a: &mut Agreement, pred: &[f32], truth: &[f32], inside: &[usize]) {
    let n = inside.len().max(1) as f64;
    let mp = inside.iter().map(|&k| pred[k] as f64).sum::<f64>() / n;
    let mt = inside.iter().map(|&k| truth[k] as f64).sum::<f64>() / n;
    for &k in inside {
        a.add(pred[k] as f64 - mp, truth[k] as f64 - mt);
    }
}

/// Box-average of channel `c` of an N² linear RGB map (interleaved) to s².
fn down_rgb(rgb: &[f64], c: usize, s: usize) -> Vec<f32> {
    let one: Vec<f32> = (0..N * N).map(|k| rgb[k * 3 + c] as f32).collect();
    down(&one, s)
}

/// What the blood has to stand out against on `inside` (run-size pixels), with the true and
/// the unwrapped albedo box-averaged there: the share of pixels whose true blue a photo at
/// `exposure` records below half an 8-bit code (where the colour has two usable channels, R
/// and G); the unwrap's RMS log-colour error in R and G; and, in the one combination of log R
/// and log G that melanin does not move (c = log G − (a_G / a_R) log R, a the slopes of a
/// least-squares fit of the true log colour on the true fmel and fblood), the std of the blood's
/// own term (b_G − (a_G / a_R) b_R) · fblood against the std of the unwrap's error in c.
fn two_channel(
    (t, u): (&[f64], &[f64]),
    (fm, fb): (&[f32], &[f32]),
    inside: &[usize],
    s: usize,
    exposure: f64,
) -> [f64; 5] {
    let (t, u): (Vec<Vec<f32>>, Vec<Vec<f32>>) = (
        (0..3).map(|c| down_rgb(t, c, s)).collect(),
        (0..3).map(|c| down_rgb(u, c, s)).collect(),
    );
    let half_code = srgb_to_linear(0.5 / 255.0) / exposure;
    let n = inside.len().max(1) as f64;
    let blue = inside
        .iter()
        .filter(|&&k| (t[2][k] as f64) < half_code)
        .count() as f64
        / n;
    let ln = |v: f32| (v as f64).max(1e-9).ln();
    let std = |v: &[f64]| {
        let m = v.iter().sum::<f64>() / v.len().max(1) as f64;
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len().max(1) as f64).sqrt()
    };
    let rms = |c: usize| {
        let e: Vec<f64> = inside.iter().map(|&k| ln(u[c][k]) - ln(t[c][k])).collect();
        std(&e)
    };
    // Slopes of log R and log G on (1, fmel, fblood).
    let mut ata = nalgebra::Matrix3::<f64>::zeros();
    let mut aty = nalgebra::Matrix3x2::<f64>::zeros();
    for &k in inside {
        let x = nalgebra::Vector3::new(1.0, fm[k] as f64, fb[k] as f64);
        ata += x * x.transpose();
        for (c, ch) in t.iter().take(2).enumerate() {
            aty.column_mut(c).axpy(ln(ch[k]), &x, 1.0);
        }
    }
    let Some(coef) = ata.try_inverse().map(|i| i * aty) else {
        return [blue, rms(0), rms(1), f64::NAN, f64::NAN];
    };
    let k = coef[(1, 1)] / coef[(1, 0)];
    let blood = coef[(2, 1)] - k * coef[(2, 0)];
    let fbs: Vec<f64> = inside.iter().map(|&q| blood * fb[q] as f64).collect();
    let err: Vec<f64> = inside
        .iter()
        .map(|&q| (ln(u[1][q]) - k * ln(u[0][q])) - (ln(t[1][q]) - k * ln(t[0][q])))
        .collect();
    [blue, rms(0), rms(1), std(&fbs), std(&err)]
}

/// FIT: how both albedos are decomposed (`colour`, `paper`, `shading` or `WEIGHT[,PRIOR]`).
fn set_fit(dec: &mut Decomposer, fit: Option<&str>) -> Result<()> {
    match fit {
        None | Some("colour") => {}
        Some("shading") => dec.photo_fit(),
        Some("paper") => dec.paper_photo_fit(),
        Some(other) => {
            let (a, p) = other.split_once(',').unwrap_or((other, "0"));
            match (a.parse::<f64>(), p.parse::<f64>()) {
                (Ok(a), Ok(p)) if (0.0..=1.0).contains(&a) && p >= 0.0 => {
                    dec.refine.fit.luminance_weight = a;
                    dec.refine.fit.camera_prior = p;
                }
                _ => bail!(
                    "FIT: `colour`, `paper`, `shading`, WEIGHT or WEIGHT,PRIOR, got `{other}`"
                ),
            }
        }
    }
    Ok(())
}

/// The second table: `two_channel` per type.
fn print_channels(channels: Vec<(u8, [f64; 5])>) {
    println!(
        "\n| type | visible pixels whose blue the photo records below half a code | unwrap's log-colour error RMS, R / G | melanin-free log colour: std of the blood's term / of the unwrap's error |\n|---|---|---|---|"
    );
    for (t, [blue, er, eg, sig, err]) in channels {
        println!(
            "| {t} | {:.0} % | {:.2} % / {:.2} % | {:.2} % / {:.2} % |",
            blue * 100.0,
            er * 100.0,
            eg * 100.0,
            sig * 100.0,
            err * 100.0
        );
    }
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.is_empty() {
        bail!(
            "usage: unwrap_round_trip RUN [EXPOSURE_ROUNDS] [SH_PRESET] [colour|paper|shading|WEIGHT[,PRIOR]] [SEED] [EDGE_PX]"
        );
    }
    let mut dec = Decomposer::open(Path::new(&args[0]), Backend::Flex)?;
    dec.exposure_rounds = args.get(1).map(|v| v.parse()).transpose()?.unwrap_or(0);
    set_fit(&mut dec, args.get(3).map(String::as_str))?;
    let seed: u64 = args.get(4).map(|v| v.parse()).transpose()?.unwrap_or(2027);
    let edge_px: f64 = args.get(5).map(|v| v.parse()).transpose()?.unwrap_or(0.0);
    let s = dec.cfg.data.size;
    let sim = Simulator::new(N, &Scene::default())?.with_layout(Layout::Mesh)?;
    let mesh = Mesh::canonical()?;
    let preset = args.get(2).cloned().unwrap_or_else(|| "side".into());
    let sh = ShSpec::Preset(preset).coefficients()?;
    let dir = tempfile::tempdir()?;
    let mut scores = [
        [Agreement::default(), Agreement::default()],
        [Agreement::default(), Agreement::default()],
    ];
    let mut quantized = Agreement::default();
    let mut masked = Agreement::default();
    let mut channels = Vec::new();
    println!(
        "| type | photo exposure | visible pixels | fmel r, true albedo | fmel r, unwrapped | fblood r, true albedo | fblood r, unwrapped | exposure search gain (unwrapped) | fblood r, true albedo in 8 bits | fblood r, true albedo on the kept texels |\n|---|---|---|---|---|---|---|---|---|---|"
    );
    for i in 0..6 {
        let truth = sim.sample(seed, i)?;
        let pose = Pose {
            yaw_deg: if i % 2 == 0 { 10.0 } else { -10.0 },
            pitch_deg: -5.0,
            roll_deg: 3.0,
            t_cm: [0.0; 3],
        };
        let albedo = UvAlbedo {
            n: N,
            rgb: &truth.linear_rgb,
            mask: &truth.mask,
        };
        let lum = |c: &[f64]| 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2];
        let skin: Vec<usize> = (0..N * N).filter(|&k| truth.mask[k]).collect();
        let mean = skin
            .iter()
            .map(|&k| lum(&truth.linear_rgb[k * 3..k * 3 + 3]))
            .sum::<f64>()
            / skin.len() as f64;
        let exposure = 0.18 / mean.max(1e-6);
        let lit = sh.map(|c| c.map(|v| v * exposure));
        let (photo, landmarks) = render_photo(&albedo, &mesh, &pose, &lit, 512, 24.0);
        let uo = UnwrapOptions {
            edge_px,
            ..UnwrapOptions::default()
        };
        let mut u: Unwrapped = unwrap(&photo, &landmarks, &mesh, &uo)?;
        let (mut tu, mut uu) = (0.0, 0.0);
        for k in (0..N * N).filter(|&k| u.mask[k] && truth.mask[k]) {
            for c in 0..3 {
                tu += truth.linear_rgb[k * 3 + c] * u.albedo[k * 3 + c];
                uu += u.albedo[k * 3 + c].powi(2);
            }
        }
        let back = tu / uu.max(1e-300);
        u.albedo.iter_mut().for_each(|v| *v *= back);
        let (tp, up) = (
            dir.path().join(format!("true_{i}.png")),
            dir.path().join(format!("unwrapped_{i}.png")),
        );
        std::fs::write(&tp, albedo_png(N, &truth.linear_rgb, &truth.mask)?)?;
        std::fs::write(&up, albedo_png(N, &u.albedo, &u.mask)?)?;
        // The true albedo as an 8-bit camera at the photo's exposure would record it, unlit:
        // what 8 bits keep of the blood, without the unwrap.
        let q8: Vec<f64> = truth
            .linear_rgb
            .iter()
            .map(|&v| {
                let code = (linear_to_srgb((v * exposure).clamp(0.0, 1.0)) * 255.0).round();
                srgb_to_linear(code / 255.0) / exposure
            })
            .collect();
        let qp = dir.path().join(format!("quantized_{i}.png"));
        std::fs::write(&qp, albedo_png(N, &q8, &truth.mask)?)?;
        let dq = dec.image(&qp, None)?;
        // The true albedo on the unwrap's kept texels only: what the smaller mask alone costs.
        let km: Vec<bool> = (0..N * N).map(|k| u.mask[k] && truth.mask[k]).collect();
        let mp = dir.path().join(format!("masked_{i}.png"));
        std::fs::write(&mp, albedo_png(N, &truth.linear_rgb, &km)?)?;
        let dm = dec.image(&mp, None)?;
        let (dt, du) = (dec.image(&tp, None)?, dec.image(&up, None)?);
        let kept: Vec<f32> = (0..N * N)
            .map(|k| (u.mask[k] && truth.mask[k]) as u8 as f32)
            .collect();
        let visible = down(&kept, s);
        let inside: Vec<usize> = (0..s * s)
            .filter(|&k| visible[k] > 0.999 && dt.mask[k] > 0.5 && du.mask[k] > 0.5)
            .collect();
        let (fm, fb) = (down(&truth.fmel, s), down(&truth.fblood, s));
        let mut row = Vec::new();
        for (m, (pt, pu, t)) in [(&dt.fmel, &du.fmel, &fm), (&dt.fblood, &du.fblood, &fb)]
            .into_iter()
            .enumerate()
        {
            let (mut a, mut b) = (Agreement::default(), Agreement::default());
            within(&mut a, pt, t, &inside);
            within(&mut b, pu, t, &inside);
            within(&mut scores[m][0], pt, t, &inside);
            within(&mut scores[m][1], pu, t, &inside);
            row.push(format!("{:.3} | {:.3}", a.pearson(), b.pearson()));
        }
        channels.push((
            truth.truth.skin_type,
            two_channel(
                (&truth.linear_rgb, &u.albedo),
                (&fm, &fb),
                &inside,
                s,
                exposure,
            ),
        ));
        let mut q = Agreement::default();
        within(&mut q, &dq.fblood, &fb, &inside);
        let mut mk = Agreement::default();
        within(&mut mk, &dm.fblood, &fb, &inside);
        within(&mut masked, &dm.fblood, &fb, &inside);
        within(&mut quantized, &dq.fblood, &fb, &inside);
        println!(
            "| {} | ×{exposure:.1} | {} | {} | {} | {:.2} | {:.3} | {:.3} |",
            truth.truth.skin_type,
            inside.len(),
            row[0],
            row[1],
            du.exposure_gain,
            q.pearson(),
            mk.pearson()
        );
    }
    println!(
        "| all (pooled) | | | {:.3} | {:.3} | {:.3} | {:.3} | | {:.3} | {:.3} |",
        scores[0][0].pearson(),
        scores[0][1].pearson(),
        scores[1][0].pearson(),
        scores[1][1].pearson(),
        quantized.pearson(),
        masked.pearson()
    );
    print_channels(channels);
    Ok(())
}
