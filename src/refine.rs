//! Per-pixel map refinement against the input (analysis by synthesis): the encoder's maps are
//! a starting point; a few Levenberg–Marquardt steps on each pixel's (u_mel, u_blood) make the
//! decoded colour match the albedo under the light and camera the encoder predicted. The light,
//! camera (and shading / specular) stay as predicted.
//!
//! Per pixel, with J = ∂rgb/∂(u_mel, u_blood) (3 × 2, forward differences, stepping into the
//! table) and r the colour residual: Δu = (JᵀJ + λ·tr(JᵀJ)/2·I)⁻¹ Jᵀr. A step is kept where it
//! lowers that pixel's squared error (then λ ← λ/3), else it is refused (λ ← 10λ).

use burn::tensor::Tensor;

use crate::decoder::{Decoder, DecoderInput, DecoderOutput, to_vec};
use crate::error::Result;
use crate::physics::skin::U_MIN;

/// Forward-difference step in table coordinates.
const H: f64 = 1e-3;

/// `input` with both maps replaced and every other part detached.
fn with_maps(input: &DecoderInput, u_mel: Tensor<3>, u_blood: Tensor<3>) -> DecoderInput {
    DecoderInput {
        u_mel,
        u_blood,
        light_logits: input.light_logits.clone().map(|t| t.detach()),
        camera_logits: input.camera_logits.clone().map(|t| t.detach()),
        shading: input.shading.clone().map(|t| t.detach()),
        specular: input.specular.clone().map(|t| t.detach()),
    }
}

/// The decoder's per-pixel Jacobian w.r.t. (u_mel, u_blood) at `input`, whose decoded colour
/// is `base`: forward differences stepping into the table (down in its upper half, up in its
/// lower half). Each [N, 3, H, W]; nothing is differentiated.
fn map_jacobian(
    decoder: &Decoder,
    input: &DecoderInput,
    base: Tensor<4>,
) -> Result<(Tensor<4>, Tensor<4>)> {
    let (um, ub) = (input.u_mel.clone().detach(), input.u_blood.clone().detach());
    let [n, h, w] = um.dims();
    let dir = |u: &Tensor<3>| {
        u.clone()
            .lower_elem(0.5)
            .float()
            .mul_scalar(2.0)
            .sub_scalar(1.0)
            .mul_scalar(H)
    };
    let (sm, sb) = (dir(&um), dir(&ub));
    let shifted = |u_mel: Tensor<3>, u_blood: Tensor<3>| -> Result<Tensor<4>> {
        Ok(decoder
            .forward(with_maps(input, u_mel, u_blood))?
            .linear_srgb
            .detach())
    };
    let per_px = |t: Tensor<3>| t.reshape([n, 1, h, w]);
    let jm = (shifted(um.clone() + sm.clone(), ub.clone())? - base.clone()) / per_px(sm);
    let jb = (shifted(um, ub + sb.clone())? - base) / per_px(sb);
    Ok((jm, jb))
}

/// The per-pixel damped Gauss–Newton step (Δu_mel, Δu_blood), each [N, H, W], at `input`,
/// whose decoded colour is `base`: u − Δu moves towards `target`. `damping` [N, 1, H, W] is λ
/// relative to tr(JᵀJ)/2. Nothing here is differentiated.
pub fn gauss_newton_step(
    decoder: &Decoder,
    input: &DecoderInput,
    base: Tensor<4>,
    target: Tensor<4>,
    mask: Tensor<4>,
    damping: Tensor<4>,
) -> Result<(Tensor<3>, Tensor<3>)> {
    let [n, h, w] = input.u_mel.dims();
    let base = base.detach();
    let (jm, jb) = map_jacobian(decoder, input, base.clone())?;
    let r = (base - target) * mask;
    let a = jm.clone().powi_scalar(2).sum_dim(1);
    let b = (jm.clone() * jb.clone()).sum_dim(1);
    let d = jb.clone().powi_scalar(2).sum_dim(1);
    let lambda = (a.clone() + d.clone()).mul_scalar(0.5) * damping + 1e-20;
    let (a, d) = (a + lambda.clone(), d + lambda);
    let gm = (jm * r.clone()).sum_dim(1);
    let gb = (jb * r).sum_dim(1);
    let det = (a.clone() * d.clone() - b.clone().powi_scalar(2)).clamp_min(1e-30);
    let dm = (d * gm.clone() - b.clone() * gb.clone()) / det.clone();
    let db = (a * gb - b * gm) / det;
    Ok((dm.reshape([n, h, w]), db.reshape([n, h, w])))
}

/// `steps` Levenberg–Marquardt steps of every pixel's maps; returns the refined input and its
/// decoded output (the input itself, decoded, for `steps` = 0).
pub fn refine(
    decoder: &Decoder,
    input: DecoderInput,
    target: Tensor<4>,
    mask: Tensor<4>,
    steps: usize,
) -> Result<(DecoderInput, DecoderOutput)> {
    let mut input = with_maps(
        &input,
        input.u_mel.clone().detach(),
        input.u_blood.clone().detach(),
    );
    let mut out = decoder.forward(input.clone())?;
    if steps == 0 {
        return Ok((input, out));
    }
    let target = target.detach();
    let err = |rgb: Tensor<4>| (rgb - target.clone()).powi_scalar(2).sum_dim(1);
    let mut rgb = out.linear_srgb.clone();
    let mut current = err(rgb.clone());
    let mut damping = current.zeros_like().add_scalar(1e-3);
    for _ in 0..steps {
        let (dm, db) = gauss_newton_step(
            decoder,
            &input,
            rgb.clone(),
            target.clone(),
            mask.clone(),
            damping.clone(),
        )?;
        let cm = (input.u_mel.clone() - dm).clamp(U_MIN, 1.0);
        let cb = (input.u_blood.clone() - db).clamp(U_MIN, 1.0);
        let cand = decoder.forward(with_maps(&input, cm.clone(), cb.clone()))?;
        let cand_err = err(cand.linear_srgb.clone());
        // 1 where the step lowered the pixel's error.
        let keep = cand_err.clone().lower(current.clone()).float();
        let [n, _, h, w] = keep.dims();
        let keep3 = keep.clone().reshape([n, h, w]);
        let blend = |new: Tensor<3>, old: Tensor<3>| old.clone() + (new - old) * keep3.clone();
        let u_mel = blend(cm, input.u_mel.clone());
        let u_blood = blend(cb, input.u_blood.clone());
        current = current.clone() + (cand_err - current) * keep.clone();
        rgb = rgb.clone() + (cand.linear_srgb - rgb) * keep.clone();
        // λ/3 where kept, 10λ where refused.
        damping = (damping.clone() * (keep.clone().mul_scalar(1.0 / 3.0 - 10.0).add_scalar(10.0)))
            .clamp(1e-9, 1e9);
        input = with_maps(&input, u_mel, u_blood);
    }
    out = decoder.forward(input.clone())?;
    Ok((input, out))
}

/// One image's light and camera logits as one vector: light (15) then camera (2), as the
/// scene predicts them.
fn globals(input: &DecoderInput) -> Vec<Tensor<2>> {
    input
        .light_logits
        .iter()
        .chain(input.camera_logits.iter())
        .map(|t| t.clone().detach())
        .collect()
}

fn with_globals(input: &DecoderInput, g: &[Tensor<2>]) -> DecoderInput {
    let mut it = g.iter().cloned();
    let light_logits = input.light_logits.as_ref().and_then(|_| it.next());
    let camera_logits = input.camera_logits.as_ref().and_then(|_| it.next());
    DecoderInput {
        u_mel: input.u_mel.clone(),
        u_blood: input.u_blood.clone(),
        light_logits,
        camera_logits,
        shading: input.shading.clone().map(|t| t.detach()),
        specular: input.specular.clone().map(|t| t.detach()),
    }
}

/// Each image's squared colour error over its masked pixels.
fn image_sse(rgb: Tensor<4>, target: &Tensor<4>, mask: &Tensor<4>) -> Vec<f32> {
    to_vec(
        ((rgb - target.clone()) * mask.clone())
            .powi_scalar(2)
            .sum_dims(&[1, 2, 3]),
    )
}

/// Finite-difference step of the light and camera logits.
const H_GLOBAL: f64 = 3e-3;

/// Joint Levenberg–Marquardt steps on every pixel's maps *and* each image's light and camera
/// logits (the scene's predicted ones), against the colour L2 alone (no camera prior: the
/// logits are bounded by their sigmoids). The per-pixel blocks are eliminated (Schur
/// complement), leaving a 17 × 17 system per image; one damping per image, a step kept only
/// where it lowers that image's error. Each step costs 3 + (number of logits) decodes.
/// Returns the refined input and each image's masked squared colour error there.
pub fn refine_scene(
    decoder: &Decoder,
    input: DecoderInput,
    target: Tensor<4>,
    mask: Tensor<4>,
    steps: usize,
) -> Result<(DecoderInput, Vec<f32>)> {
    let mut input = with_maps(
        &input,
        input.u_mel.clone().detach(),
        input.u_blood.clone().detach(),
    );
    let mut g = globals(&input);
    let widths: Vec<usize> = g.iter().map(|t| t.dims()[1]).collect();
    let k_total: usize = widths.iter().sum();
    let target = target.detach();
    let [n, _, h, w] = target.dims();
    let p = h * w;
    let device = target.device();
    let decode = |inp: &DecoderInput| -> Result<Tensor<4>> {
        Ok(decoder.forward(inp.clone())?.linear_srgb.detach())
    };
    let sse = |rgb: Tensor<4>| image_sse(rgb, &target, &mask);
    let mut rgb = decode(&input)?;
    let mut current = sse(rgb.clone());
    if k_total == 0 {
        return Ok((input, current));
    }
    let mut mu = vec![1e-3f64; n];
    for _ in 0..steps {
        // Jacobians: maps per pixel, logits per image (both by forward differences).
        let (jm, jb) = map_jacobian(decoder, &input, rgb.clone())?;
        let (jm, jb) = (jm * mask.clone(), jb * mask.clone());
        let mut cols = Vec::with_capacity(k_total);
        for (gi, &width) in widths.iter().enumerate() {
            for k in 0..width {
                let mut shifted = g.clone();
                let mut e = vec![0f32; width];
                e[k] = H_GLOBAL as f32;
                let e =
                    Tensor::<2>::from_data(burn::tensor::TensorData::new(e, [1, width]), &device);
                shifted[gi] = shifted[gi].clone() + e.expand([n, width]);
                let col = (decode(&with_globals(&input, &shifted))? - rgb.clone())
                    .div_scalar(H_GLOBAL)
                    * mask.clone();
                cols.push(col.reshape([n, 1, 3 * p]));
            }
        }
        let gmat = Tensor::cat(cols, 1); // [N, K, 3P]
        let r = ((rgb.clone() - target.clone()) * mask.clone()).reshape([n, 3 * p, 1]);
        let a = jm.clone().powi_scalar(2).sum_dim(1).reshape([n, p]);
        let b = (jm.clone() * jb.clone()).sum_dim(1).reshape([n, p]);
        let d = jb.clone().powi_scalar(2).sum_dim(1).reshape([n, p]);
        let rr = r.clone().reshape([n, 3, h, w]);
        let gm = (jm.clone() * rr.clone()).sum_dim(1).reshape([n, p]);
        let gb = (jb.clone() * rr).sum_dim(1).reshape([n, p]);
        // B_p = Jᵀ G: [N, K, P] for each map.
        let g4 = gmat.clone().reshape([n, k_total, 3, p]);
        let jm3 = jm.reshape([n, 1, 3, p]);
        let jb3 = jb.reshape([n, 1, 3, p]);
        let bm = (g4.clone() * jm3).sum_dim(2).reshape([n, k_total, p]);
        let bb = (g4 * jb3).sum_dim(2).reshape([n, k_total, p]);
        let c = gmat.clone().matmul(gmat.clone().swap_dims(1, 2)); // [N, K, K]
        let gg = gmat.matmul(r).reshape([n, k_total]); // [N, K]
        let (bm_v, bb_v, c_v, gg_v) = (
            to_vec(bm.clone()),
            to_vec(bb.clone()),
            to_vec(c),
            to_vec(gg),
        );
        let (a_v, b_v, d_v, gm_v, gb_v) = (to_vec(a), to_vec(b), to_vec(d), to_vec(gm), to_vec(gb));
        let mut dmaps = (vec![0f32; n * p], vec![0f32; n * p]);
        let mut dglob = vec![0f32; n * k_total];
        for i in 0..n {
            let lam = mu[i];
            // Damped per-pixel inverses.
            let mut inv = vec![[0f64; 3]; p];
            for q in 0..p {
                let (aa, ab, ad) = (
                    a_v[i * p + q] as f64,
                    b_v[i * p + q] as f64,
                    d_v[i * p + q] as f64,
                );
                let damp = lam * 0.5 * (aa + ad) + 1e-14;
                let (aa, ad) = (aa + damp, ad + damp);
                let det = (aa * ad - ab * ab).max(1e-30);
                inv[q] = [ad / det, -ab / det, aa / det];
            }
            let mut s = nalgebra::DMatrix::<f64>::zeros(k_total, k_total);
            let mut rhs = nalgebra::DVector::<f64>::zeros(k_total);
            for k in 0..k_total {
                rhs[k] = gg_v[i * k_total + k] as f64;
                for l in 0..k_total {
                    s[(k, l)] = c_v[(i * k_total + k) * k_total + l] as f64;
                }
            }
            for q in 0..p {
                let [i11, i12, i22] = inv[q];
                let (gmq, gbq) = (gm_v[i * p + q] as f64, gb_v[i * p + q] as f64);
                let (sm_q, sb_q) = (i11 * gmq + i12 * gbq, i12 * gmq + i22 * gbq);
                for k in 0..k_total {
                    let (bmk, bbk) = (
                        bm_v[(i * k_total + k) * p + q] as f64,
                        bb_v[(i * k_total + k) * p + q] as f64,
                    );
                    rhs[k] -= bmk * sm_q + bbk * sb_q;
                    let (qm, qb) = (i11 * bmk + i12 * bbk, i12 * bmk + i22 * bbk);
                    for l in 0..k_total {
                        let (bml, bbl) = (
                            bm_v[(i * k_total + l) * p + q] as f64,
                            bb_v[(i * k_total + l) * p + q] as f64,
                        );
                        s[(k, l)] -= qm * bml + qb * bbl;
                    }
                }
            }
            for k in 0..k_total {
                let diag = s[(k, k)].max(0.0);
                s[(k, k)] += lam * diag + 1e-12;
            }
            let dg = s
                .clone()
                .lu()
                .solve(&rhs)
                .unwrap_or_else(|| nalgebra::DVector::zeros(k_total));
            for k in 0..k_total {
                dglob[i * k_total + k] = dg[k] as f32;
            }
            for q in 0..p {
                let [i11, i12, i22] = inv[q];
                let mut em = gm_v[i * p + q] as f64;
                let mut eb = gb_v[i * p + q] as f64;
                for k in 0..k_total {
                    em -= bm_v[(i * k_total + k) * p + q] as f64 * dg[k];
                    eb -= bb_v[(i * k_total + k) * p + q] as f64 * dg[k];
                }
                dmaps.0[i * p + q] = (i11 * em + i12 * eb) as f32;
                dmaps.1[i * p + q] = (i12 * em + i22 * eb) as f32;
            }
        }
        let t3 = |v: Vec<f32>| {
            Tensor::<3>::from_data(burn::tensor::TensorData::new(v, [n, h, w]), &device)
        };
        let cm = (input.u_mel.clone() - t3(dmaps.0)).clamp(U_MIN, 1.0);
        let cb = (input.u_blood.clone() - t3(dmaps.1)).clamp(U_MIN, 1.0);
        let dg_t =
            Tensor::<2>::from_data(burn::tensor::TensorData::new(dglob, [n, k_total]), &device);
        let mut off = 0;
        let cg: Vec<Tensor<2>> = g
            .iter()
            .zip(&widths)
            .map(|(t, &width)| {
                let stepped = t.clone() - dg_t.clone().narrow(1, off, width);
                off += width;
                stepped.clamp(-30.0, 30.0)
            })
            .collect();
        let cand_input = with_globals(&with_maps(&input, cm, cb), &cg);
        let cand_rgb = decode(&cand_input)?;
        let cand = sse(cand_rgb.clone());
        let keep: Vec<f32> = (0..n)
            .map(|i| {
                if cand[i].is_finite() && cand[i] < current[i] {
                    1.0
                } else {
                    0.0
                }
            })
            .collect();
        for i in 0..n {
            if keep[i] > 0.0 {
                current[i] = cand[i];
                mu[i] = (mu[i] / 3.0).max(1e-9);
            } else {
                mu[i] = (mu[i] * 10.0).min(1e9);
            }
        }
        let k1 = Tensor::<1>::from_data(burn::tensor::TensorData::new(keep, [n]), &device);
        let k3 = k1.clone().reshape([n, 1, 1]);
        let k2 = k1.clone().reshape([n, 1]);
        let k4 = k1.reshape([n, 1, 1, 1]);
        let mix3 = |new: Tensor<3>, old: Tensor<3>| old.clone() + (new - old) * k3.clone();
        let u_mel = mix3(cand_input.u_mel.clone(), input.u_mel.clone());
        let u_blood = mix3(cand_input.u_blood.clone(), input.u_blood.clone());
        g = g
            .iter()
            .zip(globals(&cand_input))
            .map(|(old, new)| old.clone() + (new - old.clone()) * k2.clone())
            .collect();
        rgb = rgb.clone() + (cand_rgb - rgb) * k4;
        input = with_globals(&with_maps(&input, u_mel, u_blood), &g);
    }
    Ok((input, current))
}

/// How many refinement steps of each kind (see `ModelConfig::refine_steps`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Steps {
    pub scene: usize,
    pub maps: usize,
}

/// Maps-only steps per candidate in `search_scene`.
const SEARCH_MAP_STEPS: usize = 8;

/// A starting point: light logits and camera logits (each `None` where the scene fixes it).
type Candidate = (Option<Vec<f32>>, Option<Vec<f32>>);

/// The starting points `search_scene` tries: each illuminant dominant (logit 3, as `simulate`
/// draws them; daylight at 5000, 6500, 10 000 and 18 000 K) × camera b at the PCA mean and
/// (±1.2, ±1.2). Only the predicted parts vary.
fn scene_candidates(light: bool, camera: bool) -> Vec<Candidate> {
    use crate::decoder::logit;
    use crate::physics::light::{CCT_MIN_K, CCT_SPAN_K, N_ILLUMINANTS, N_LIGHT_PARAMS};
    let mut lights = Vec::new();
    let mut add = |dominant: usize, cct: f64| {
        let mut z = vec![0f32; N_LIGHT_PARAMS];
        z[dominant] = 3.0;
        z[N_ILLUMINANTS] = logit((cct - CCT_MIN_K) / CCT_SPAN_K);
        lights.push(Some(z));
    };
    if light {
        add(0, 6500.0);
        for cct in [5000.0, 6500.0, 10000.0, 18000.0] {
            add(1, cct);
        }
        for f in 2..N_ILLUMINANTS {
            add(f, 6500.0);
        }
    } else {
        lights.push(None);
    }
    let cameras: Vec<Option<Vec<f32>>> = if camera {
        [
            (0.0, 0.0),
            (1.2, 1.2),
            (1.2, -1.2),
            (-1.2, 1.2),
            (-1.2, -1.2),
        ]
        .iter()
        .map(|&(b0, b1): &(f64, f64)| Some(vec![logit((b0 + 3.0) / 6.0), logit((b1 + 3.0) / 6.0)]))
        .collect()
    } else {
        vec![None]
    };
    lights
        .iter()
        .flat_map(|l| cameras.iter().map(move |c| (l.clone(), c.clone())))
        .collect()
}

/// Candidates per image that get joint steps in `search_scene`, and how many each.
const SEARCH_KEEP: usize = 4;
const SEARCH_JOINT_STEPS: usize = 8;

/// Row `i` of every part of `pick[i]`-th input, stacked: a batch whose image i comes from
/// candidate `pick[i]`.
fn gather(cands: &[DecoderInput], pick: &[usize]) -> DecoderInput {
    let rows3 = |f: &dyn Fn(&DecoderInput) -> Tensor<3>| {
        Tensor::cat(
            pick.iter()
                .enumerate()
                .map(|(i, &c)| f(&cands[c]).narrow(0, i, 1))
                .collect(),
            0,
        )
    };
    let rows2 = |f: &dyn Fn(&DecoderInput) -> Option<Tensor<2>>| {
        f(&cands[0]).map(|_| {
            Tensor::cat(
                pick.iter()
                    .enumerate()
                    .map(|(i, &c)| f(&cands[c]).expect("same parts").narrow(0, i, 1))
                    .collect(),
                0,
            )
        })
    };
    DecoderInput {
        u_mel: rows3(&|c| c.u_mel.clone()),
        u_blood: rows3(&|c| c.u_blood.clone()),
        light_logits: rows2(&|c| c.light_logits.clone()),
        camera_logits: rows2(&|c| c.camera_logits.clone()),
        shading: cands[0].shading.clone(),
        specular: cands[0].specular.clone(),
    }
}

/// A coarse global search of each image's light and camera. From the encoder's prediction and
/// from every candidate of `scene_candidates`, the encoder's maps get `SEARCH_MAP_STEPS`
/// maps-only steps; each image's `SEARCH_KEEP` best candidates then get `SEARCH_JOINT_STEPS`
/// joint steps, and the image keeps the one with the lowest colour error.
pub fn search_scene(
    decoder: &Decoder,
    input: DecoderInput,
    target: Tensor<4>,
    mask: Tensor<4>,
) -> Result<DecoderInput> {
    let n = target.dims()[0];
    let device = target.device();
    let sse = |rgb: Tensor<4>| image_sse(rgb, &target, &mask);
    let rows = |v: &[f32]| {
        let width = v.len();
        Tensor::<2>::from_data(
            burn::tensor::TensorData::new(v.to_vec(), [1, width]),
            &device,
        )
        .expand([n, width])
    };
    let mut starts = vec![input.clone()];
    for (light, camera) in
        scene_candidates(input.light_logits.is_some(), input.camera_logits.is_some())
    {
        starts.push(DecoderInput {
            light_logits: light.as_deref().map(rows).or(input.light_logits.clone()),
            camera_logits: camera.as_deref().map(rows).or(input.camera_logits.clone()),
            ..input.clone()
        });
    }
    let (mut cands, mut errs) = (Vec::new(), Vec::new());
    for start in starts {
        let (got, out) = refine(
            decoder,
            start,
            target.clone(),
            mask.clone(),
            SEARCH_MAP_STEPS,
        )?;
        errs.push(sse(out.linear_srgb));
        cands.push(got);
    }
    // Each image's candidates, best first (non-finite errors last).
    let ranked: Vec<Vec<usize>> = (0..n)
        .map(|i| {
            let mut idx: Vec<usize> = (0..cands.len()).collect();
            let key = |c: usize| {
                let e = errs[c][i];
                if e.is_finite() { e } else { f32::INFINITY }
            };
            idx.sort_by(|&a, &b| key(a).total_cmp(&key(b)));
            idx
        })
        .collect();
    let mut best: Option<(DecoderInput, Vec<f32>)> = None;
    for rank in 0..SEARCH_KEEP.min(cands.len()) {
        let pick: Vec<usize> = ranked.iter().map(|r| r[rank]).collect();
        let (fitted, err) = refine_scene(
            decoder,
            gather(&cands, &pick),
            target.clone(),
            mask.clone(),
            SEARCH_JOINT_STEPS,
        )?;
        best = Some(match best {
            None => (fitted, err),
            Some((old, old_err)) => {
                let better: Vec<usize> = (0..n)
                    .map(|i| usize::from(err[i].is_finite() && err[i] < old_err[i]))
                    .collect();
                let merged_err = (0..n)
                    .map(|i| if better[i] == 1 { err[i] } else { old_err[i] })
                    .collect();
                (gather(&[old, fitted], &better), merged_err)
            }
        });
    }
    Ok(best.map(|b| b.0).unwrap_or(input))
}

/// With `steps.scene` > 0: `search_scene`, then `steps.scene` joint steps (`refine_scene`);
/// then `steps.maps` maps-only steps (`refine`). The refined input and its decoded output.
pub fn refine_all(
    decoder: &Decoder,
    input: DecoderInput,
    target: Tensor<4>,
    mask: Tensor<4>,
    steps: Steps,
) -> Result<(DecoderInput, DecoderOutput)> {
    let scene_predicted = input.light_logits.is_some() || input.camera_logits.is_some();
    let input = if steps.scene > 0 && scene_predicted {
        let found = search_scene(decoder, input, target.clone(), mask.clone())?;
        refine_scene(decoder, found, target.clone(), mask.clone(), steps.scene)?.0
    } else {
        input
    };
    refine(decoder, input, target, mask, steps.maps)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Scene;
    use burn::tensor::{Device, TensorData};
    use std::path::Path;

    fn t3(v: Vec<f32>, d: &Device) -> Tensor<3> {
        Tensor::from_data(TensorData::new(v, [1, 4, 4]), d)
    }

    /// Maps decoded under a known light and camera, refined from a flat start, come back.
    #[test]
    fn refinement_recovers_maps_under_a_known_light_and_camera() {
        let d = Device::flex();
        let scene = Scene::from_toml(
            "[light]\nmode = \"fixed\"\nilluminant = \"d65\"\n[camera]\nmode = \"fixed\"\nname = \"Canon 40D\"\n",
            Path::new("known.toml"),
        )
        .unwrap();
        let dec = Decoder::new(&scene, &d).unwrap();
        let um: Vec<f32> = (0..16).map(|k| 0.2 + 0.05 * k as f32).collect();
        let ub: Vec<f32> = (0..16).map(|k| 0.9 - 0.04 * k as f32).collect();
        let input = |m: Tensor<3>, b: Tensor<3>| DecoderInput {
            u_mel: m,
            u_blood: b,
            light_logits: None,
            camera_logits: None,
            shading: None,
            specular: None,
        };
        let target = dec
            .forward(input(t3(um.clone(), &d), t3(ub.clone(), &d)))
            .unwrap()
            .linear_srgb;
        let mask = Tensor::<4>::ones([1, 1, 4, 4], &d);
        let flat = || t3(vec![0.5; 16], &d);
        let start = dec.forward(input(flat(), flat())).unwrap().linear_srgb;
        let (got, out) = refine(
            &dec,
            input(flat(), flat()),
            target.clone(),
            mask.clone(),
            30,
        )
        .unwrap();
        let (gm, gb) = (to_vec(got.u_mel), to_vec(got.u_blood));
        for k in 0..16 {
            assert!(
                (gm[k] - um[k]).abs() < 1e-3,
                "u_mel {k}: {} vs {}",
                gm[k],
                um[k]
            );
            assert!(
                (gb[k] - ub[k]).abs() < 2e-3,
                "u_blood {k}: {} vs {}",
                gb[k],
                ub[k]
            );
        }
        let sse = |a: Tensor<4>| to_vec((a - target.clone()).powi_scalar(2).sum())[0];
        assert!(sse(out.linear_srgb) < 1e-3 * sse(start));
    }

    /// An albedo decoded under one light and camera, fitted from another guess: the search and
    /// joint steps bring the colour error down by orders of magnitude and never raise it.
    #[test]
    fn scene_refinement_fits_an_unknown_light_and_camera() {
        let d = Device::flex();
        let dec = Decoder::new(&Scene::default(), &d).unwrap();
        let maps = |base: f32, step: f32| t3((0..16).map(|k| base + step * k as f32).collect(), &d);
        let mut light = vec![0f32; 15];
        light[3] = 3.0; // F2-dominant
        let logits = |v: Vec<f32>, w: usize| Tensor::<2>::from_data(TensorData::new(v, [1, w]), &d);
        let truth = DecoderInput {
            u_mel: maps(0.2, 0.04),
            u_blood: maps(0.9, -0.03),
            light_logits: Some(logits(light, 15)),
            camera_logits: Some(logits(vec![0.7, -0.7], 2)),
            shading: None,
            specular: None,
        };
        let target = dec.forward(truth).unwrap().linear_srgb;
        let mask = Tensor::<4>::ones([1, 1, 4, 4], &d);
        let guess = || DecoderInput {
            u_mel: t3(vec![0.5; 16], &d),
            u_blood: t3(vec![0.5; 16], &d),
            light_logits: Some(Tensor::zeros([1, 15], &d)),
            camera_logits: Some(Tensor::zeros([1, 2], &d)),
            shading: None,
            specular: None,
        };
        let sse = |rgb: Tensor<4>| to_vec((rgb - target.clone()).powi_scalar(2).sum())[0];
        let (_, maps_only) = refine_all(
            &dec,
            guess(),
            target.clone(),
            mask.clone(),
            Steps { scene: 0, maps: 10 },
        )
        .unwrap();
        let (_, joint) = refine_all(
            &dec,
            guess(),
            target.clone(),
            mask,
            Steps {
                scene: 10,
                maps: 10,
            },
        )
        .unwrap();
        let (a, b) = (sse(maps_only.linear_srgb), sse(joint.linear_srgb));
        assert!(b.is_finite() && b < 1e-2 * a, "joint {b} vs maps only {a}");
    }

    /// No step is kept that raises a pixel's error, and zero steps change nothing.
    #[test]
    fn refinement_never_raises_a_pixels_error() {
        let d = Device::flex();
        let dec = Decoder::new(&Scene::default(), &d).unwrap();
        let input = || DecoderInput {
            u_mel: t3((0..16).map(|k| 0.1 + 0.05 * k as f32).collect(), &d),
            u_blood: t3(vec![0.6; 16], &d),
            light_logits: Some(Tensor::zeros([1, 15], &d)),
            camera_logits: Some(Tensor::zeros([1, 2], &d)),
            shading: None,
            specular: None,
        };
        // A target no maps can match exactly: saturated, black and grey pixels.
        let v: Vec<f32> = (0..48).map(|k| [1.0, 0.0, 0.3][k % 3]).collect();
        let target = Tensor::<4>::from_data(TensorData::new(v, [1, 3, 4, 4]), &d);
        let mask = Tensor::<4>::ones([1, 1, 4, 4], &d);
        let per_px = |rgb: Tensor<4>| to_vec((rgb - target.clone()).powi_scalar(2).sum_dim(1));
        let (_, before) = refine(&dec, input(), target.clone(), mask.clone(), 0).unwrap();
        let (_, after) = refine(&dec, input(), target.clone(), mask, 8).unwrap();
        let (b, a) = (per_px(before.linear_srgb), per_px(after.linear_srgb));
        for k in 0..16 {
            assert!(
                a[k].is_finite() && a[k] <= b[k] * (1.0 + 1e-5),
                "pixel {k}: {} > {}",
                a[k],
                b[k]
            );
        }
    }
}
