//! A photo unwrapped into the mesh's UV layout, its lighting removed. Per texel of the UV map:
//! its mesh triangle and barycentrics (the UV triangles rasterised), its place in the photo
//! (the same barycentrics over the triangle's landmarks), its normal (the mesh normal turned by
//! the fitted pose). A texel is kept where it faces the camera, is not hidden by nearer parts of
//! the face (a z-buffer of the landmark mesh at the photo's resolution) and is skin (the
//! canonical mesh's eyes and mouth opening excluded). Its colour is the photo's, bilinear, in
//! linear RGB.
//!
//! The lighting: 9 SH coefficients fitted by least squares against the normals' SH basis
//! (DECA's photometric term, `render::sh`'s constants), with Huber weights so that moles, lips
//! and brows weigh less, to a brightness the skin's own structure moves least (`LightFit`: by
//! default the log-RGB combination this face's colour variation moves least), on the texels
//! averaged to 64²; the shading is divided out per texel. Light
//! colour and mean skin colour cannot be told apart without an albedo prior, so the light is
//! taken as white (one SH for all three channels, as every preset here is), and its scale is set
//! so that the mean shading over the kept texels is 1: the albedo keeps the photo's brightness,
//! up to that one gain.

use nalgebra::{SMatrix, SVector};
use serde::Serialize;

use crate::error::{Error, Result};
use crate::photo::fit::{Fit, fit};
use crate::photo::landmarks::Landmarks;
use crate::photo::pigment::{brightness, constrained_minimum, pigment_matrix};
use crate::render::mesh::{Mesh, in_canonical_opening, normalize};
use crate::render::pose::{Mat3, rotate};
use crate::render::raster::{Fragments, NONE, rasterize, rasterize_uv};
use crate::render::sh::{Coefficients, basis, deca_constants};

/// A photo in linear RGB, row-major, [height·width·3].
pub struct Photo {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<f64>,
}

impl Photo {
    /// Decode `path` (PNG or JPEG, sRGB) into linear RGB.
    pub fn load(path: &std::path::Path) -> Result<Self> {
        let img = image::ImageReader::open(path)
            .map_err(|e| Error::io(path, e))?
            .with_guessed_format()
            .map_err(|e| Error::io(path, e))?
            .decode()
            .map_err(|e| Error::input(path, format!("a PNG or JPEG photo ({e})")))?;
        let (w, h) = (img.width() as usize, img.height() as usize);
        if w < 32 || h < 32 || w * h > 64_000_000 {
            return Err(Error::input(
                path,
                format!("a photo of 32×32 to 64 megapixels, got {w}×{h}"),
            ));
        }
        let rgb = img
            .to_rgb32f()
            .into_raw()
            .into_iter()
            .map(|v| crate::physics::image::srgb_to_linear(v.clamp(0.0, 1.0) as f64))
            .collect();
        Ok(Self {
            width: w,
            height: h,
            rgb,
        })
    }

    /// Bilinear colour at photo coordinates (x, y) (pixel i spans [i, i + 1)).
    pub fn bilinear(&self, x: f64, y: f64) -> [f64; 3] {
        let (w, h) = (self.width, self.height);
        let x = (x - 0.5).clamp(0.0, (w - 1) as f64);
        let y = (y - 0.5).clamp(0.0, (h - 1) as f64);
        let (x0, y0) = ((x as usize).min(w - 2), (y as usize).min(h - 2));
        let (tx, ty) = (x - x0 as f64, y - y0 as f64);
        let at = |xx: usize, yy: usize, c: usize| self.rgb[(yy * w + xx) * 3 + c];
        std::array::from_fn(|c| {
            (1.0 - ty) * ((1.0 - tx) * at(x0, y0, c) + tx * at(x0 + 1, y0, c))
                + ty * ((1.0 - tx) * at(x0, y0 + 1, c) + tx * at(x0 + 1, y0 + 1, c))
        })
    }
}

/// What `unwrap` is asked for.
#[derive(Debug, Clone, Serialize)]
pub struct UnwrapOptions {
    /// The UV map's side in texels.
    pub size: usize,
    /// Keep texels whose posed normal has at least this z (toward the camera).
    pub min_facing: f64,
    /// What the SH light is fitted to.
    pub fit: LightFit,
    /// Whose normals shade the texels.
    pub normals: Normals,
    /// Drop texels whose albedo luminance is below this share of the kept texels' median
    /// (hair over the forehead, brows, deep shadow); 0: keep all.
    pub min_luminance: f64,
    /// Drop texels whose photo position is within this many photo pixels (in UV texels at the
    /// face's median texel spacing) of a texel not kept: the photo's pixels there mix the skin
    /// with the eyes, mouth, brows, hair or background beside it. 0: keep them.
    pub edge_px: f64,
}

const IDENTITY: Mat3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

/// Which surface's normals shade the texels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Normals {
    /// The canonical mesh's, posed by the fit.
    Canonical,
    /// The landmarks' own surface (x, y and MediaPipe's relative z): the face's shape.
    Landmarks,
}

/// The texel brightness the SH light is fitted to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum LightFit {
    /// The red channel (melanin and blood change it least of the three).
    Red,
    /// The log-RGB combination this face's own colour variation moves least: w · (1, 1, 1) = 1
    /// minimising wᵀ R w, with R the covariance of the texels' log RGB left over by each
    /// channel's SH fit (its moles, freckles, lips and cheeks, and its noise, as this photo's
    /// camera and light show them). A grey shading the fit misses adds to R only along
    /// (1, 1, 1), which the constraint makes no difference to.
    Pigment,
    /// The combination the skin model's melanin and blood directions (at the face's median
    /// colour, under D65 and the mean camera) do not move, with 8-bit noise weighed in
    /// (`photo::pigment`; the default before `pigment`).
    Model,
}

impl Default for UnwrapOptions {
    fn default() -> Self {
        Self {
            size: 256,
            min_facing: 0.3,
            fit: LightFit::Pigment,
            normals: Normals::Canonical,
            min_luminance: 0.5,
            edge_px: 0.0,
        }
    }
}

/// How the unwrap went.
#[derive(Debug, Clone, Serialize)]
pub struct Stats {
    /// Texels the mesh's UV triangles cover, and those kept (visible skin).
    pub covered_texels: usize,
    pub kept_texels: usize,
    /// RMS of the SH fit's residual over the mean (kept texels, the fitted brightness).
    pub sh_relative_rms: f64,
    /// The log-RGB weights the light was fitted to (`pigment`); None: the red channel.
    pub light_weights: Option<[f64; 3]>,
    /// Kept texels whose albedo reached 1 in some channel (clipped there).
    pub clipped_texels: usize,
    /// Texels dropped as too dark for skin (hair, brows, deep shadow: `min_luminance`).
    pub dark_texels: usize,
    /// Texels dropped beside a texel not kept (`edge_px`).
    pub edge_texels: usize,
}

/// An unwrapped photo.
pub struct Unwrapped {
    pub size: usize,
    /// Linear RGB albedo [size²·3], 0 outside the mask.
    pub albedo: Vec<f64>,
    pub mask: Vec<bool>,
    /// The shading divided out `[size²]`, 0 outside the mask.
    pub shading: Vec<f64>,
    /// The SH light (white: the same for each channel), mean shading 1 over the mask.
    pub sh: Coefficients,
    pub fit: Fit,
    pub stats: Stats,
}

/// Unmask the kept texels within `edge_px` photo pixels of a texel not kept (off the mesh, in
/// an opening, hidden, turned away or dropped as dark): a square of r texels, r the distance
/// over the median photo spacing of horizontally adjacent kept texels, rounded up. How many.
fn drop_edges(texels: &[Texel], mask: &mut [bool], n: usize, edge_px: f64) -> usize {
    if edge_px <= 0.0 {
        return 0;
    }
    let mut at = vec![None; n * n];
    for t in texels {
        at[t.k] = Some(t.p);
    }
    let mut spacing: Vec<f64> = (0..n * n)
        .filter(|&k| k % n + 1 < n && mask[k] && mask[k + 1])
        .filter_map(|k| Some((at[k]?, at[k + 1]?)))
        .map(|(a, b)| (a[0] - b[0]).hypot(a[1] - b[1]))
        .filter(|d| d.is_finite() && *d > 0.0)
        .collect();
    if spacing.is_empty() {
        return 0;
    }
    spacing.sort_by(f64::total_cmp);
    let r = (edge_px / spacing[spacing.len() / 2]).ceil().min(n as f64) as usize;
    let before = mask.to_vec();
    let mut dropped = 0;
    for k in (0..n * n).filter(|&k| before[k]) {
        let (x, y) = (k % n, k / n);
        let beside = x < r
            || y < r
            || x + r >= n
            || y + r >= n
            || (y - r..=y + r).any(|yy| (x - r..=x + r).any(|xx| !before[yy * n + xx]));
        if beside {
            mask[k] = false;
            dropped += 1;
        }
    }
    dropped
}

/// Unmask texels whose albedo luminance is below `share` of the masked median; how many.
fn drop_dark(albedo: &[f64], mask: &mut [bool], share: f64) -> usize {
    let lum =
        |k: usize| 0.2126 * albedo[k * 3] + 0.7152 * albedo[k * 3 + 1] + 0.0722 * albedo[k * 3 + 2];
    let mut v: Vec<f64> = (0..mask.len()).filter(|&k| mask[k]).map(lum).collect();
    if share <= 0.0 || v.is_empty() {
        return 0;
    }
    v.sort_by(f64::total_cmp);
    let floor = share * v[v.len() / 2];
    let mut dropped = 0;
    for (k, m) in mask.iter_mut().enumerate() {
        if *m && lum(k) < floor {
            *m = false;
            dropped += 1;
        }
    }
    dropped
}

/// The skin model's weights at the texels' median colour (`LightFit::Model`).
fn model_weights(texels: &[Texel]) -> Result<Option<[f64; 3]>> {
    Ok(constrained_minimum(&pigment_matrix(median_rgb(texels))?))
}

/// The kept texels' per-channel median linear RGB.
fn median_rgb(texels: &[Texel]) -> [f64; 3] {
    std::array::from_fn(|c| {
        let mut v: Vec<f64> = texels.iter().map(|t| t.rgb[c]).collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    })
}

/// A kept texel: its index, colour and posed normal.
struct Texel {
    k: usize,
    /// Where it is in the photo (pixels; NaN for a block of texels).
    p: [f64; 2],
    rgb: [f64; 3],
    normal: [f64; 3],
}

/// Unwrap `photo` through `mesh` (the canonical mesh: vertex i is landmark i).
pub fn unwrap(
    photo: &Photo,
    landmarks: &Landmarks,
    mesh: &Mesh,
    opts: &UnwrapOptions,
) -> Result<Unwrapped> {
    if !(16..=2048).contains(&opts.size) {
        return Err(Error::invalid(
            "--size",
            format!("16..=2048 texels, got {}", opts.size),
        ));
    }
    let (w, h) = (photo.width as f64, photo.height as f64);
    let fit = fit(&mesh.positions, &landmarks.points, w, h)?;
    let (covered, texels) = visible_texels(photo, landmarks, mesh, &fit, opts);
    if texels.len() < MIN_FIT_TEXELS {
        return Err(Error::invalid(
            "landmarks",
            format!(
                "a face that covers the photo's skin: only {} texels are visible skin",
                texels.len()
            ),
        ));
    }
    // The light is fitted to the face as a run sees it (64², each pixel the mean of its
    // texels): their photo noise averages out before the log, as it will in the decomposition.
    // A face whose kept texels are too scattered to fill that many blocks is fitted texel by
    // texel.
    let blocked = block_texels(&texels, opts.size, (opts.size / FIT_SIDE).max(1));
    let blocks: &[Texel] = if blocked.len() >= MIN_FIT_TEXELS {
        &blocked
    } else {
        &texels
    };
    let weights = match opts.fit {
        LightFit::Red => None,
        LightFit::Model => model_weights(blocks)?,
        LightFit::Pigment => {
            match residual_log_covariance(blocks).and_then(|r| constrained_minimum(&r)) {
                Some(w) => Some(w),
                None => model_weights(blocks)?,
            }
        }
    };
    let (sh_grey, rel_rms) = match &weights {
        Some(w) => fit_white_sh(blocks, &|c| brightness(c, w), PIGMENT_BAND2_RIDGE),
        None => fit_white_sh(blocks, &|c| c[0], RED_BAND2_RIDGE),
    };
    let k9 = deca_constants();
    let n = opts.size;
    let (mut albedo, mut mask, mut shading) =
        (vec![0.0; n * n * 3], vec![false; n * n], vec![0.0; n * n]);
    let mut clipped = 0;
    for t in &texels {
        let s: f64 = basis(t.normal, &k9)
            .iter()
            .zip(&sh_grey)
            .map(|(b, l)| b * l)
            .sum();
        if s < 0.2 {
            continue;
        }
        let a = t.rgb.map(|c| c / s);
        if a.iter().any(|&v| v >= 1.0) {
            clipped += 1;
        }
        albedo[t.k * 3..t.k * 3 + 3].copy_from_slice(&a.map(|v| v.min(1.0)));
        mask[t.k] = true;
        shading[t.k] = s;
    }
    let dark = drop_dark(&albedo, &mut mask, opts.min_luminance);
    let edge = drop_edges(&texels, &mut mask, n, opts.edge_px);
    let kept = mask.iter().filter(|m| **m).count();
    Ok(Unwrapped {
        size: n,
        albedo,
        mask,
        shading,
        sh: std::array::from_fn(|j| [sh_grey[j]; 3]),
        fit,
        stats: Stats {
            covered_texels: covered,
            kept_texels: kept,
            sh_relative_rms: rel_rms,
            light_weights: weights,
            clipped_texels: clipped,
            dark_texels: dark,
            edge_texels: edge,
        },
    })
}

/// The side of the grid the light is fitted on (`block_texels`).
const FIT_SIDE: usize = 64;

/// The fewest texels (or blocks) the SH light is fitted to.
const MIN_FIT_TEXELS: usize = 50;

/// Texels averaged over `b`×`b` blocks of the `n`² UV grid (colour, and normal renormalised),
/// for the blocks at least half kept; a block's `k` is its index on the block grid.
fn block_texels(texels: &[Texel], n: usize, b: usize) -> Vec<Texel> {
    let nb = n.div_ceil(b);
    let mut acc = vec![([0.0; 3], [0.0; 3], 0usize); nb * nb];
    for t in texels {
        let q = (t.k / n / b) * nb + (t.k % n) / b;
        for c in 0..3 {
            acc[q].0[c] += t.rgb[c];
            acc[q].1[c] += t.normal[c];
        }
        acc[q].2 += 1;
    }
    acc.into_iter()
        .enumerate()
        .filter(|(_, a)| a.2 * 2 >= b * b)
        .map(|(q, (rgb, nrm, cnt))| Texel {
            k: q,
            p: [f64::NAN; 2],
            rgb: rgb.map(|v| v / cnt as f64),
            normal: normalize(nrm),
        })
        .collect()
}

/// The covariance of the texels' log RGB that each channel's least-squares fit by the SH
/// basis on their normals leaves (`LightFit::Pigment`); None where the normals do not
/// determine the fit.
fn residual_log_covariance(texels: &[Texel]) -> Option<nalgebra::Matrix3<f64>> {
    let k9 = deca_constants();
    let rows: Vec<SVector<f64, 9>> = texels
        .iter()
        .map(|t| SVector::<f64, 9>::from_column_slice(&basis(t.normal, &k9)))
        .collect();
    let logs: Vec<[f64; 3]> = texels
        .iter()
        .map(|t| t.rgb.map(|v| v.max(1e-4).ln()))
        .collect();
    let mut ata = SMatrix::<f64, 9, 9>::identity() * 1e-9;
    let mut aty = SMatrix::<f64, 9, 3>::zeros();
    for (b, l) in rows.iter().zip(&logs) {
        ata += b * b.transpose();
        for (c, v) in l.iter().enumerate() {
            aty.column_mut(c).axpy(*v, b, 1.0);
        }
    }
    let coef = ata.cholesky()?.solve(&aty);
    let es: Vec<nalgebra::Vector3<f64>> = rows
        .iter()
        .zip(&logs)
        .map(|(b, l)| {
            let fit = coef.transpose() * b;
            nalgebra::Vector3::new(l[0] - fit[0], l[1] - fit[1], l[2] - fit[2])
        })
        .collect();
    let mut r = nalgebra::Matrix3::<f64>::zeros();
    for e in &es {
        r += e * e.transpose();
    }
    Some(r / es.len() as f64)
}

/// The texels the mesh covers (count) and those that are visible skin.
fn visible_texels(
    photo: &Photo,
    landmarks: &Landmarks,
    mesh: &Mesh,
    fit: &Fit,
    opts: &UnwrapOptions,
) -> (usize, Vec<Texel>) {
    let n = opts.size;
    let texel_frags = uv_fragments(mesh, n);
    let zbuffer = photo_zbuffer(photo, landmarks, mesh);
    // Normals: the canonical mesh's, posed; or the landmarks' own surface (the face's shape as
    // MediaPipe saw it), already in the camera's frame.
    let shaped;
    let (normal_mesh, rotation) = match opts.normals {
        Normals::Canonical => (mesh, fit.rotation),
        Normals::Landmarks => {
            let (w, h) = (photo.width as f64, photo.height as f64);
            let positions: Vec<[f64; 3]> = landmarks
                .points
                .iter()
                .map(|&p| {
                    let q = crate::photo::fit::camera_point(p, w, h);
                    [q[0], q[1], q[2]]
                })
                .collect();
            shaped = Mesh {
                normals: crate::render::mesh::vertex_normals(&positions, &mesh.tris),
                positions,
                ..mesh.clone()
            };
            (&shaped, IDENTITY)
        }
    };
    // Hidden: more than half a centimetre behind what the photo shows there.
    let tolerance = 0.5 * fit.px_per_cm;
    let lm = &landmarks.points;
    let mut covered = 0;
    let mut texels = Vec::new();
    for k in 0..n * n {
        let t = texel_frags.tri[k];
        if t == NONE {
            continue;
        }
        covered += 1;
        let (u, v) = ((k % n) as f64 + 0.5, (k / n) as f64 + 0.5);
        if in_canonical_opening(u / n as f64, v / n as f64) {
            continue;
        }
        let (b, tri) = (texel_frags.bary[k], mesh.tris[t as usize]);
        let mut p = [0.0; 3];
        for i in 0..3 {
            for c in 0..3 {
                p[c] += b[i] * lm[tri[i]][c];
            }
        }
        let normal = texel_normal(normal_mesh, &texel_frags, k, &rotation);
        if normal[2] < opts.min_facing || !shown(&zbuffer, p, t, tolerance) {
            continue;
        }
        texels.push(Texel {
            k,
            p: [p[0], p[1]],
            rgb: photo.bilinear(p[0], p[1]),
            normal,
        });
    }
    (covered, texels)
}

/// Per texel of an `n`² UV map: its mesh triangle (`NONE` off the mesh) and barycentrics (the
/// mesh's UV triangles rasterised; texel (x, y) is UV ((x + ½)/n, (y + ½)/n)).
pub fn uv_fragments(mesh: &Mesh, n: usize) -> Fragments {
    rasterize_uv(&mesh.uvs, &mesh.uv_tris, n)
}

/// The mesh normal at texel `k` of `frags` (`uv_fragments`; on the mesh), turned by `rotation`.
pub fn texel_normal(mesh: &Mesh, frags: &Fragments, k: usize, rotation: &Mat3) -> [f64; 3] {
    let (b, tri) = (frags.bary[k], mesh.tris[frags.tri[k] as usize]);
    let mut nrm = [0.0; 3];
    for (bi, &v) in b.iter().zip(&tri) {
        for (n, m) in nrm.iter_mut().zip(mesh.normals[v]) {
            *n += bi * m;
        }
    }
    normalize(rotate(rotation, normalize(nrm)))
}

/// The landmark mesh rasterised at the photo's resolution (depth: the landmarks' z).
fn photo_zbuffer(photo: &Photo, landmarks: &Landmarks, mesh: &Mesh) -> Fragments {
    let side = photo.width.max(photo.height);
    rasterize(&landmarks.projected(), &mesh.tris, side, false)
}

/// Whether the photo shows point `p` (x, y, depth) of triangle `t`: the photo's nearest surface
/// there is that triangle, or lies within `tolerance` of p's depth.
fn shown(z: &Fragments, p: [f64; 3], t: u32, tolerance: f64) -> bool {
    let (x, y) = (p[0].floor(), p[1].floor());
    if x < 0.0 || y < 0.0 || x >= z.side as f64 || y >= z.side as f64 {
        return false;
    }
    let q = y as usize * z.side + x as usize;
    z.tri[q] == t || (z.tri[q] != NONE && p[2] <= z.depth[q] + tolerance)
}

/// Ridge weight on the band-2 coefficients for the red fit, relative to the data's weight: the
/// kept normals span a cap facing the camera, where band 2 trades off against the albedo's own
/// structure in red (cheeks, lips). Measured on the round trip (`tests/unwrap.rs`, `side`):
/// shading error 5.8 % with none, 4.5 % at 0.1. The pigment fit does not see that structure
/// and needs none (0.12 % / 0.13 % with none, 0.05 % / 2.1 % at 0.1, without / with band 2).
const RED_BAND2_RIDGE: f64 = 0.1;
const PIGMENT_BAND2_RIDGE: f64 = 0.0;

/// One white SH light for the texels' brightness `fit` (Huber-weighted least squares, 6
/// rounds), scaled to mean shading 1; and the fit's relative RMS residual.
fn fit_white_sh(texels: &[Texel], fit: &dyn Fn([f64; 3]) -> f64, ridge: f64) -> ([f64; 9], f64) {
    let k9 = deca_constants();
    let rows: Vec<([f64; 9], f64)> = texels
        .iter()
        .map(|t| (basis(t.normal, &k9), fit(t.rgb)))
        .collect();
    let mut weights = vec![1.0; rows.len()];
    let mut l = SVector::<f64, 9>::zeros();
    for _ in 0..6 {
        let mut ata = SMatrix::<f64, 9, 9>::identity() * 1e-9;
        let wsum: f64 = weights.iter().sum();
        for j in 4..9 {
            ata[(j, j)] += ridge * wsum * k9[j] * k9[j];
        }
        let mut aty = SVector::<f64, 9>::zeros();
        for ((b, y), w) in rows.iter().zip(&weights) {
            let bv = SVector::<f64, 9>::from_column_slice(b);
            ata += bv * bv.transpose() * *w;
            aty += bv * (*w * y);
        }
        if let Some(sol) = ata.cholesky().map(|c| c.solve(&aty)) {
            l = sol;
        }
        let res: Vec<f64> = rows
            .iter()
            .map(|(b, y)| y - SVector::<f64, 9>::from_column_slice(b).dot(&l))
            .collect();
        let mut abs: Vec<f64> = res.iter().map(|r| r.abs()).collect();
        abs.sort_by(f64::total_cmp);
        let sigma = (1.4826 * abs[abs.len() / 2]).max(1e-12);
        for (w, r) in weights.iter_mut().zip(&res) {
            *w = (1.345 * sigma / r.abs().max(1e-300)).min(1.0);
        }
    }
    let shade = |b: &[f64; 9]| SVector::<f64, 9>::from_column_slice(b).dot(&l);
    let mean_y = rows.iter().map(|r| r.1).sum::<f64>() / rows.len() as f64;
    let rms = (rows
        .iter()
        .map(|(b, y)| (y - shade(b)).powi(2))
        .sum::<f64>()
        / rows.len() as f64)
        .sqrt();
    let mean_s = rows.iter().map(|(b, _)| shade(b)).sum::<f64>() / rows.len() as f64;
    let scale = if mean_s > 1e-12 { 1.0 / mean_s } else { 0.0 };
    (
        std::array::from_fn(|j| l[j] * scale),
        rms / mean_y.max(1e-12),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `edge_px` over the texels' photo spacing sets the margin: with 2 px between texels and
    /// 2 px asked, one texel around a hole and along the map's border goes; 0 keeps all.
    #[test]
    fn texels_beside_a_texel_not_kept_are_dropped() {
        let n = 8;
        let texels: Vec<Texel> = (0..n * n)
            .map(|k| Texel {
                k,
                p: [2.0 * (k % n) as f64, 2.0 * (k / n) as f64],
                rgb: [0.5; 3],
                normal: [0.0, 0.0, 1.0],
            })
            .collect();
        let hole = 4 * n + 4;
        let fresh = || {
            let mut m = vec![true; n * n];
            m[hole] = false;
            m
        };
        let mut mask = fresh();
        assert_eq!(drop_edges(&texels, &mut mask, n, 0.0), 0);
        assert_eq!(mask, fresh());
        let dropped = drop_edges(&texels, &mut mask, n, 2.0);
        // The border ring (64 − 36) and the hole's 8 neighbours.
        assert_eq!(dropped, 28 + 8);
        assert!(!mask[3 * n + 3] && !mask[5 * n + 5] && mask[2 * n + 2] && mask[6 * n + 2]);
        // Twice the margin: two texels.
        let mut wide = fresh();
        let dropped = drop_edges(&texels, &mut wide, n, 4.0);
        assert_eq!(dropped, 63 - wide.iter().filter(|m| **m).count());
        assert!(!wide[2 * n + 2] && wide.iter().all(|m| !m));
    }
}
