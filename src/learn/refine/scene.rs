//! Joint refinement of the maps with each image's light and camera logits (Levenberg–Marquardt
//! with the per-pixel blocks eliminated by the Schur complement), and `search_scene`, the
//! coarse search over starting lights and cameras that precedes it.

use burn::tensor::Tensor;

use crate::decoder::{Decoder, DecoderInput, to_vec};
use crate::error::Result;
use crate::learn::refine::maps::{Fit, map_jacobian, refine, with_maps};
use crate::physics::skin::{U_MIN, fblood_from_u};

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

/// A camera weight from its logit, b = 6·sigmoid(z) − 3 (as the decoder maps it), and db/dz.
fn camera_weight(z: f32) -> (f64, f64) {
    let s = 1.0 / (1.0 + (-(z as f64)).exp());
    (6.0 * s - 3.0, 6.0 * s * (1.0 - s))
}

/// Each image's camera prior, `prior[i]` · ‖b‖² (b from the camera logits, `camera_weight`);
/// None without one or where the scene fixes the camera.
fn camera_penalty(input: &DecoderInput, prior: &[f64]) -> Option<Vec<f32>> {
    if prior.iter().all(|&w| w <= 0.0) {
        return None;
    }
    let z = input.camera_logits.as_ref()?;
    let width = z.dims()[1];
    let z = to_vec(z.clone().detach());
    Some(
        prior
            .iter()
            .enumerate()
            .map(|(i, &w)| {
                let norm2: f64 = z[i * width..(i + 1) * width]
                    .iter()
                    .map(|&zi| camera_weight(zi).0.powi(2))
                    .sum();
                (w * norm2) as f32
            })
            .collect(),
    )
}

/// Each image's fit error: its squared colour error over the mask, plus its camera prior
/// (`prior`, per image; empty: none).
fn image_error(
    rgb: Tensor<4>,
    (input, target, mask): (&DecoderInput, &Tensor<4>, &Tensor<4>),
    prior: &[f64],
) -> Vec<f32> {
    let mut e = to_vec(
        ((rgb - target.clone()) * mask.clone())
            .powi_scalar(2)
            .sum_dims(&[1, 2, 3]),
    );
    if let Some(pen) = camera_penalty(input, prior) {
        for (e, p) in e.iter_mut().zip(pen) {
            *e += p;
        }
    }
    e
}

/// Finite-difference step of the light and camera logits.
const H_GLOBAL: f64 = 3e-3;

/// The decoded linear sRGB of `inp`, outside the autodiff graph.
fn decode_detached(decoder: &Decoder, inp: &DecoderInput) -> Result<Tensor<4>> {
    Ok(decoder.forward(inp.clone())?.linear_srgb.detach())
}

/// ∂rgb/∂logits by forward differences, masked: [N, K, 3P], K the logits of `g` (widths).
fn logit_jacobian(
    decoder: &Decoder,
    input: &DecoderInput,
    g: &[Tensor<2>],
    rgb: &Tensor<4>,
    mask: &Tensor<4>,
) -> Result<Tensor<3>> {
    let [n, _, h, w] = rgb.dims();
    let device = rgb.device();
    let mut cols = Vec::new();
    for (gi, t) in g.iter().enumerate() {
        let width = t.dims()[1];
        for k in 0..width {
            let mut shifted = g.to_vec();
            let mut e = vec![0f32; width];
            e[k] = H_GLOBAL as f32;
            let e = Tensor::<2>::from_data(burn::tensor::TensorData::new(e, [1, width]), &device);
            shifted[gi] = shifted[gi].clone() + e.expand([n, width]);
            let col = (decode_detached(decoder, &with_globals(input, &shifted))? - rgb.clone())
                .div_scalar(H_GLOBAL)
                * mask.clone();
            cols.push(col.reshape([n, 1, 3 * h * w]));
        }
    }
    Ok(Tensor::cat(cols, 1))
}

/// The joint step's normal equations per image, flattened (N images, P pixels, K logits):
/// the maps' per-pixel 2 × 2 blocks JᵀJ = [a b; b d] and Jᵀr = (gm, gb), the coupling
/// Gᵀ J of the logits with each map (bm, bb: [N, K, P]), GᵀG (c: [N, K, K]) and Gᵀr (gg).
struct JointSystem {
    p: usize,
    k: usize,
    a: Vec<f32>,
    b: Vec<f32>,
    d: Vec<f32>,
    gm: Vec<f32>,
    gb: Vec<f32>,
    bm: Vec<f32>,
    bb: Vec<f32>,
    c: Vec<f32>,
    gg: Vec<f32>,
}

impl JointSystem {
    /// From the masked map Jacobians, the logit Jacobian G [N, K, 3P] and the masked
    /// residual r [N, 3P, 1].
    fn build(jm: Tensor<4>, jb: Tensor<4>, gmat: Tensor<3>, r: Tensor<3>) -> Self {
        let [n, _, h, w] = jm.dims();
        let (p, k) = (h * w, gmat.dims()[1]);
        let a = jm.clone().powi_scalar(2).sum_dim(1).reshape([n, p]);
        let b = (jm.clone() * jb.clone()).sum_dim(1).reshape([n, p]);
        let d = jb.clone().powi_scalar(2).sum_dim(1).reshape([n, p]);
        let rr = r.clone().reshape([n, 3, h, w]);
        let gm = (jm.clone() * rr.clone()).sum_dim(1).reshape([n, p]);
        let gb = (jb.clone() * rr).sum_dim(1).reshape([n, p]);
        // B_p = Jᵀ G: [N, K, P] for each map.
        let g4 = gmat.clone().reshape([n, k, 3, p]);
        let jm3 = jm.reshape([n, 1, 3, p]);
        let jb3 = jb.reshape([n, 1, 3, p]);
        let bm = (g4.clone() * jm3).sum_dim(2).reshape([n, k, p]);
        let bb = (g4 * jb3).sum_dim(2).reshape([n, k, p]);
        let c = gmat.clone().matmul(gmat.clone().swap_dims(1, 2)); // [N, K, K]
        let gg = gmat.matmul(r).reshape([n, k]); // [N, K]
        Self {
            p,
            k,
            a: to_vec(a),
            b: to_vec(b),
            d: to_vec(d),
            gm: to_vec(gm),
            gb: to_vec(gb),
            bm: to_vec(bm),
            bb: to_vec(bb),
            c: to_vec(c),
            gg: to_vec(gg),
        }
    }

    /// The camera prior (`camera_penalty`) in the normal equations: its residual √w_i · b and
    /// Jacobian √w_i · db/dz on the camera logits, the last `width` of the K (w_i = `prior[i]`).
    fn add_camera_prior(&mut self, z: &[f32], width: usize, prior: &[f64]) {
        let k_total = self.k;
        for (i, &w) in prior.iter().enumerate() {
            for j in 0..width {
                let (b, db) = camera_weight(z[i * width + j]);
                let k = k_total - width + j;
                self.c[(i * k_total + k) * k_total + k] += (w * db * db) as f32;
                self.gg[i * k_total + k] += (w * db * b) as f32;
            }
        }
    }

    /// Image `i`'s step with damping `lam`: the per-pixel blocks eliminated (Schur
    /// complement), the K × K system solved for the logits' step `dglob`, then the maps' steps
    /// `dm`, `db` by back-substitution.
    fn solve_image(&self, i: usize, lam: f64, dglob: &mut [f32], dm: &mut [f32], db: &mut [f32]) {
        let (p, k_total) = (self.p, self.k);
        let bm = |k: usize, q: usize| self.bm[(i * k_total + k) * p + q] as f64;
        let bb = |k: usize, q: usize| self.bb[(i * k_total + k) * p + q] as f64;
        // Damped per-pixel inverses.
        let inv: Vec<[f64; 3]> = (0..p)
            .map(|q| {
                let (aa, ab, ad) = (
                    self.a[i * p + q] as f64,
                    self.b[i * p + q] as f64,
                    self.d[i * p + q] as f64,
                );
                let damp = lam * 0.5 * (aa + ad) + 1e-14;
                let (aa, ad) = (aa + damp, ad + damp);
                let det = (aa * ad - ab * ab).max(1e-30);
                [ad / det, -ab / det, aa / det]
            })
            .collect();
        let mut s = nalgebra::DMatrix::<f64>::zeros(k_total, k_total);
        let mut rhs = nalgebra::DVector::<f64>::zeros(k_total);
        for k in 0..k_total {
            rhs[k] = self.gg[i * k_total + k] as f64;
            for l in 0..k_total {
                s[(k, l)] = self.c[(i * k_total + k) * k_total + l] as f64;
            }
        }
        for (q, &[i11, i12, i22]) in inv.iter().enumerate() {
            let (gmq, gbq) = (self.gm[i * p + q] as f64, self.gb[i * p + q] as f64);
            let (sm_q, sb_q) = (i11 * gmq + i12 * gbq, i12 * gmq + i22 * gbq);
            for k in 0..k_total {
                let (bmk, bbk) = (bm(k, q), bb(k, q));
                rhs[k] -= bmk * sm_q + bbk * sb_q;
                let (qm, qb) = (i11 * bmk + i12 * bbk, i12 * bmk + i22 * bbk);
                for l in 0..k_total {
                    s[(k, l)] -= qm * bm(l, q) + qb * bb(l, q);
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
            dglob[k] = dg[k] as f32;
        }
        for (q, &[i11, i12, i22]) in inv.iter().enumerate() {
            let mut em = self.gm[i * p + q] as f64;
            let mut eb = self.gb[i * p + q] as f64;
            for k in 0..k_total {
                em -= bm(k, q) * dg[k];
                eb -= bb(k, q) * dg[k];
            }
            dm[q] = (i11 * em + i12 * eb) as f32;
            db[q] = (i12 * em + i22 * eb) as f32;
        }
    }
}

/// `input` with the maps moved by −(dm, db) (clamped to the table) and the logits `g` by
/// −dglob (clamped to ±30).
fn stepped_input(
    input: &DecoderInput,
    g: &[Tensor<2>],
    (dm, db): (Vec<f32>, Vec<f32>),
    dglob: Vec<f32>,
) -> DecoderInput {
    let [n, h, w] = input.u_mel.dims();
    let device = input.u_mel.device();
    let k_total = dglob.len() / n;
    let t3 =
        |v: Vec<f32>| Tensor::<3>::from_data(burn::tensor::TensorData::new(v, [n, h, w]), &device);
    let cm = (input.u_mel.clone() - t3(dm)).clamp(U_MIN, 1.0);
    let cb = (input.u_blood.clone() - t3(db)).clamp(U_MIN, 1.0);
    let dg_t = Tensor::<2>::from_data(burn::tensor::TensorData::new(dglob, [n, k_total]), &device);
    let mut off = 0;
    let cg: Vec<Tensor<2>> = g
        .iter()
        .map(|t| {
            let width = t.dims()[1];
            let stepped = t.clone() - dg_t.clone().narrow(1, off, width);
            off += width;
            stepped.clamp(-30.0, 30.0)
        })
        .collect();
    with_globals(&with_maps(input, cm, cb), &cg)
}

/// Keep the candidate where it lowers an image's error (then μ ← μ/3, else μ ← 10μ);
/// returns the 0/1 choice per image.
fn accept(current: &mut [f32], cand: &[f32], mu: &mut [f64]) -> Vec<f32> {
    let keep: Vec<f32> = (0..current.len())
        .map(|i| {
            if cand[i].is_finite() && cand[i] < current[i] {
                1.0
            } else {
                0.0
            }
        })
        .collect();
    for i in 0..current.len() {
        if keep[i] > 0.0 {
            current[i] = cand[i];
            mu[i] = (mu[i] / 3.0).max(1e-9);
        } else {
            mu[i] = (mu[i] * 10.0).min(1e9);
        }
    }
    keep
}

/// Joint Levenberg–Marquardt steps on every pixel's maps *and* each image's light and camera
/// logits (the scene's predicted ones), against the colour L2 plus each image's camera prior
/// `prior[i]` · ‖b‖² (empty: the colour alone, the logits bounded by their sigmoids). The
/// per-pixel blocks are eliminated (Schur complement), leaving a 17 × 17 system per image; one damping per image, a step kept only
/// where it lowers that image's error. Each step costs 3 + (number of logits) decodes.
/// Returns the refined input and each image's masked squared colour error there.
pub fn refine_scene(
    decoder: &Decoder,
    input: DecoderInput,
    target: Tensor<4>,
    mask: Tensor<4>,
    steps: usize,
    prior: &[f64],
) -> Result<(DecoderInput, Vec<f32>)> {
    let mut input = with_maps(
        &input,
        input.u_mel.clone().detach(),
        input.u_blood.clone().detach(),
    );
    let mut g = globals(&input);
    let k_total: usize = g.iter().map(|t| t.dims()[1]).sum();
    let target = target.detach();
    let [n, _, h, w] = target.dims();
    let p = h * w;
    let device = target.device();
    let err = |rgb: Tensor<4>, inp: &DecoderInput| image_error(rgb, (inp, &target, &mask), prior);
    let mut rgb = decode_detached(decoder, &input)?;
    let mut current = err(rgb.clone(), &input);
    if k_total == 0 {
        return Ok((input, current));
    }
    let mut mu = vec![1e-3f64; n];
    for _ in 0..steps {
        // Jacobians: maps per pixel, logits per image (both by forward differences).
        let (jm, jb) = map_jacobian(decoder, &input, rgb.clone())?;
        let (jm, jb) = (jm * mask.clone(), jb * mask.clone());
        let gmat = logit_jacobian(decoder, &input, &g, &rgb, &mask)?;
        let r = ((rgb.clone() - target.clone()) * mask.clone()).reshape([n, 3 * p, 1]);
        let mut sys = JointSystem::build(jm, jb, gmat, r);
        if let (Some(z), false) = (&input.camera_logits, prior.is_empty()) {
            sys.add_camera_prior(&to_vec(z.clone()), z.dims()[1], prior);
        }
        let mut dmaps = (vec![0f32; n * p], vec![0f32; n * p]);
        let mut dglob = vec![0f32; n * k_total];
        for i in 0..n {
            sys.solve_image(
                i,
                mu[i],
                &mut dglob[i * k_total..(i + 1) * k_total],
                &mut dmaps.0[i * p..(i + 1) * p],
                &mut dmaps.1[i * p..(i + 1) * p],
            );
        }
        let cand_input = stepped_input(&input, &g, dmaps, dglob);
        let cand_rgb = decode_detached(decoder, &cand_input)?;
        let keep = accept(&mut current, &err(cand_rgb.clone(), &cand_input), &mut mu);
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

/// Per image, which fit to keep: the least squared error `errs[c][i]` (non-finite: never
/// better); of the fits within `tie` of it, or at most `exact[i]` (empty: none), the one whose
/// mean log blood `log_level[c][i]` is nearest `prior_ln`. Ties keep the earlier fit.
fn choose_fits(
    errs: &[&[f32]],
    log_level: &[Vec<f64>],
    (tie, exact): (f64, &[f64]),
    prior_ln: f64,
) -> Vec<usize> {
    let n = errs.first().map_or(0, |e| e.len());
    (0..n)
        .map(|i| {
            let e = |c: usize| {
                let v = errs[c][i];
                if v.is_finite() {
                    v as f64
                } else {
                    f64::INFINITY
                }
            };
            let least = (0..errs.len()).map(e).fold(f64::INFINITY, f64::min);
            let mut best = (0..errs.len()).find(|&c| e(c) == least).unwrap_or(0);
            let floor = exact.get(i).copied().unwrap_or(0.0);
            let tied = |c: usize| e(c) <= least * (1.0 + tie) || e(c) <= floor;
            if (tie > 0.0 || floor > 0.0) && least.is_finite() {
                let d = |c: usize| (log_level[c][i] - prior_ln).abs();
                for c in 0..errs.len() {
                    if tied(c) && d(c) < d(best) {
                        best = c;
                    }
                }
            }
            best
        })
        .collect()
}

/// The coarse light and camera search of `search_scene` (`[model.search]`): from the encoder's
/// prediction and from each start of `scene::scene_candidates`, the maps get `map_steps`
/// maps-only steps; each image's `keep` best starts then get `joint_steps` joint steps, and
/// `tie` picks among them. The README measures error and time per setting.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Search {
    pub map_steps: usize,
    pub keep: usize,
    pub joint_steps: usize,
    /// The light and camera are global, so the search and the joint steps fit them on every
    /// `stride`-th pixel in each direction (at least 16 pixels a side are kept); the maps are
    /// then fitted at full resolution under what was found. 1: every pixel.
    pub stride: usize,
    /// Of the kept starts' fits whose squared error is within this share of the least, each
    /// image keeps the one whose blood level (its masked mean log fblood) is nearest
    /// `blood_level`: where the colour does not single out the light and camera (dark skin
    /// fits every start alike), a prior on the level decides. 0: the least error alone.
    pub tie: f64,
    /// The prior's blood level (fraction): by default the geometric mean of `simulate`'s base
    /// range, √(0.01 · 0.03).
    pub blood_level: f64,
    /// Fits whose squared colour error is at most this share of the input's own (masked, Σ
    /// |rgb|²) are exact, and the blood-level prior decides among them even outside `tie`
    /// (their differences are rounding). 0: off (the default; the exposure search sets it).
    pub exact_fit: f64,
}

impl Default for Search {
    fn default() -> Self {
        Self {
            map_steps: 16,
            keep: 4,
            joint_steps: 8,
            stride: 4,
            tie: 0.2,
            blood_level: 0.0173,
            exact_fit: 0.0,
        }
    }
}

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
/// from every candidate of `scene_candidates`, the encoder's maps get `search.map_steps`
/// maps-only steps; each image's `search.keep` best candidates then get `search.joint_steps`
/// joint steps, and the image keeps the one with the lowest colour error.
pub fn search_scene(
    decoder: &Decoder,
    input: DecoderInput,
    target: Tensor<4>,
    mask: Tensor<4>,
    search: Search,
    prior: &[f64],
) -> Result<DecoderInput> {
    let n = target.dims()[0];
    let device = target.device();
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
            (target.clone(), mask.clone()),
            search.map_steps,
            Fit::default(),
        )?;
        errs.push(image_error(out.linear_srgb, (&got, &target, &mask), prior));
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
    let mut fits: Vec<(DecoderInput, Vec<f32>)> = Vec::new();
    for rank in 0..search.keep.clamp(1, cands.len()) {
        let pick: Vec<usize> = ranked.iter().map(|r| r[rank]).collect();
        fits.push(refine_scene(
            decoder,
            gather(&cands, &pick),
            target.clone(),
            mask.clone(),
            search.joint_steps,
            prior,
        )?);
    }
    let (tie, level) = (search.tie, search.blood_level.max(1e-6));
    let exact: Vec<f64> = if search.exact_fit > 0.0 {
        to_vec(
            (target.clone() * mask.clone())
                .powi_scalar(2)
                .sum_dims(&[1, 2, 3]),
        )
        .iter()
        .map(|&v| search.exact_fit * v as f64)
        .collect()
    } else {
        Vec::new()
    };
    let m = to_vec(mask.clone());
    let pm = m.len() / n;
    // Each fit's masked mean log blood fraction per image (read only where the prior decides).
    let log_level: Vec<Vec<f64>> = fits
        .iter()
        .filter(|_| tie > 0.0 || !exact.is_empty())
        .map(|f| {
            let u = to_vec(f.0.u_blood.clone());
            let pu = u.len() / n;
            (0..n)
                .map(|i| {
                    let (mut s, mut w) = (0.0, 0.0);
                    for q in 0..pu {
                        let wq = m[i * pm + q] as f64;
                        s += wq * fblood_from_u(u[i * pu + q] as f64).max(1e-6).ln();
                        w += wq;
                    }
                    if w > 0.0 { s / w } else { 0.0 }
                })
                .collect()
        })
        .collect();
    let errs: Vec<&[f32]> = fits.iter().map(|f| f.1.as_slice()).collect();
    let choice = choose_fits(&errs, &log_level, (tie, &exact), level.ln());
    let all: Vec<DecoderInput> = fits.into_iter().map(|f| f.0).collect();
    Ok(gather(&all, &choice))
}

#[cfg(test)]
mod tests {
    use super::choose_fits;

    /// The least error wins without a tie share; within it, the blood level nearest the prior;
    /// outside it never; non-finite errors never win, and an all-NaN image keeps the first fit.
    #[test]
    fn the_blood_level_prior_decides_only_among_fits_within_the_tie() {
        let errs: [&[f32]; 3] = [
            &[1.0, 1.0, f32::NAN],
            &[1.1, 2.0, f32::NAN],
            &[f32::NAN, 0.9, f32::NAN],
        ];
        let prior = 0.02f64.ln();
        let levels = vec![
            vec![0.06f64.ln(); 3],
            vec![0.021f64.ln(); 3],
            vec![0.02f64.ln(); 3],
        ];
        assert_eq!(
            choose_fits(&errs, &levels, (0.0, &[]), prior),
            vec![0, 2, 0]
        );
        // Image 0: fit 1 is within 20 % and nearer the prior; image 1: fit 1 is 2.2× the
        // least, outside the share, and fit 2 is the least anyway.
        assert_eq!(
            choose_fits(&errs, &levels, (0.2, &[]), prior),
            vec![1, 2, 0]
        );
        // A share too small for fit 1.
        assert_eq!(
            choose_fits(&errs, &levels, (0.05, &[]), prior),
            vec![0, 2, 0]
        );
        // Without a share, exact fits (here: errors up to 1.5 on image 0) tie: fit 1 is nearer
        // the prior; image 1's exact bound admits only fit 2.
        assert_eq!(
            choose_fits(&errs, &levels, (0.0, &[1.5, 0.95, 0.0]), prior),
            vec![1, 2, 0]
        );
    }
}
