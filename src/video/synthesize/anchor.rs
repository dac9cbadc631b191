//! Photo-anchored video (`synthesize --photo`, `--photo-video anchored`, the default): every
//! frame is the photo's own pixels — hair, eyes, teeth, beard, clothes, room — moved by the head
//! motion through the fitted mesh, and only the skin's colour changed, by the ratio of the skin
//! rendered at frame t to the skin rendered at rest under the photo's light:
//!
//!   out(p) = photo(x₀(p)) · [c(fmel, fblood · s_t) · S(n_t)] / [c(fmel, fblood) · S(n₀)]
//!
//! on skin, `photo(x₀(p))` elsewhere. A re-toned face (`--skin-type`) also moves by
//! c(the type's maps) / c(the photo's maps) at rest over the whole face but the eye and mouth
//! openings, the skin's ratio carried onto the brows, nostrils and the mask's holes (so they
//! keep no halo of the photo's tone); only the skin pulses. x₀(p) is where the point of the mesh seen at p lay in the
//! photo (the barycentrics of p's triangle at frame t applied to that triangle's corners at
//! rest: a warp of the mesh's triangles); c the skin colour of the maps (the decoder), S the SH
//! shading of the photo's light at the point's normal now and at rest. Off the mesh, each pixel
//! follows the face's motion by a displacement interpolated from the vertices' (inverse squared
//! distance, on a 17 × 17 grid) that falls off with the distance from the face (a Gaussian of
//! half the face's height, and under the chin of a fifth of it): hair moves with the head, the
//! neck partly, the shoulders, clothes and the far room stay still.
//! Skin is where the decomposition's mask is skin, off the eye and mouth openings and the brows
//! (`render::features`: the mesh's landmarks place them), facing the camera; its edge is
//! feathered over one texel of the maps. At rest and at
//! s = 1 every ratio is 1 and a frame is the photo itself. The photo must be square (the frames
//! are); it is box-filtered to the frame's side.

use crate::error::{Error, Result};
use crate::photo::unwrap::Photo;
use crate::render::mesh::{Mesh, in_canonical_opening, normalize};
use crate::render::pose::{Pose, rotate, walk};
use crate::render::raster::NONE;
use crate::render::sh::{Coefficients, basis, deca_constants};
use crate::render::spec::RenderSpec;
use crate::render::{Camera, Frame, Renderer};
use crate::video::synthesize::colour::Colour;
use crate::video::synthesize::maps::sample_maps;
use crate::video::synthesize::offmesh::{GRID, OVAL, grid_at, lower_outline, reach};
use crate::video::synthesize::skin_colour::SkinColour;
use crate::video::synthesize::sources::Source;

/// Above this v (the brows' top, MediaPipe 105 and 66 at 0.256) the mesh's texels off the skin
/// mask are not re-toned: a fringe of hair over the forehead keeps its own colour.
const FOREHEAD_HAIR_V: f64 = 0.25;

/// How far under the chin the head's motion reaches the picture (a Gaussian's spread, in face
/// heights): the neck turns with the head, the torso does not.
const NECK: f64 = 0.2;

/// How much of a re-tone a mesh texel at (u, v) takes: none off the skin above the brows (a
/// fringe of hair the forehead takes in), `likeness` (how like the photo's skin its colour
/// is) in the eye and mouth openings, all of it elsewhere, skin or not (the mask's holes,
/// brows and nostrils darken with the face).
fn retone_share(is_skin: bool, u: f64, v: f64, likeness: impl FnOnce() -> f64) -> f64 {
    if !is_skin && v < FOREHEAD_HAIR_V {
        0.0
    } else if in_canonical_opening(u, v) {
        likeness()
    } else {
        1.0
    }
}

/// What stays fixed across an anchored video.
pub struct Anchor {
    pub side: usize,
    /// The photo at the frame's side, linear RGB [side²·3].
    pub photo: Photo,
    pub mesh: Mesh,
    pub camera: Camera,
    pub sh: Coefficients,
    /// Each frame's pose (the photo's, moved by `[render.motion]`).
    pub poses: Vec<Pose>,
    /// The vertices at rest: projected (frame pixels) and their normals.
    rest_xy: Vec<[f64; 2]>,
    rest_normals: Vec<[f64; 3]>,
    /// The face's height at rest, pixels (the displacement's fall-off).
    face_px: f64,
    /// The mesh's box at rest, frame pixels: x and y least, then most.
    rest_box: [f64; 4],
    /// The mesh's lower outline at rest, per pixel column (`lower_outline`).
    rest_jaw: Vec<f64>,
    /// The maps the photo shows, where the video's are re-toned (`--skin-type`): the rest
    /// colour is theirs, so the skin moves from the photo's tone to the type's.
    photo_maps: Option<Source>,
    /// With `photo_maps`: the re-tone's colour ratio per texel of the maps, carried from the
    /// skin into the texels around it (brows, nostrils, the mask's holes), made at the first
    /// frame, with its mean over the skin (for the skin off the mesh).
    retone: std::sync::OnceLock<(Vec<[f64; 3]>, [f64; 3])>,
    /// With `photo_maps`: the photo's skin colour (made at the first frame), which says what in
    /// the openings is skin.
    skin_colour: std::sync::OnceLock<Option<SkinColour>>,
}

/// `field`'s mean over `source`'s skin texels (1 where there are none).
fn mean_on_skin(field: &[[f64; 3]], source: &Source) -> [f64; 3] {
    let (mut acc, mut n) = ([0.0; 3], 0.0);
    for (v, _) in field.iter().zip(&source.mask).filter(|(_, m)| **m) {
        for c in 0..3 {
            acc[c] += v[c];
        }
        n += 1.0;
    }
    if n > 0.0 {
        acc.map(|a| a / n)
    } else {
        [1.0; 3]
    }
}

/// The re-tone's ratio c(video's maps) / c(photo's maps) per texel where both are skin, then
/// spread outward: each pass gives every texel without a value the mean of its 4-neighbours'
/// that have one, until none is left (1 where no texel is skin).
fn retone_field<L: Colour + ?Sized>(video: &Source, photo: &Source, lookup: &L) -> Vec<[f64; 3]> {
    let n = video.size;
    let mut field: Vec<Option<[f64; 3]>> = (0..n * n)
        .map(|k| {
            (video.mask[k] && photo.mask.get(k).copied().unwrap_or(false)).then(|| {
                let (a, b) = (
                    lookup.rgb(video.fmel[k], video.fblood[k]),
                    lookup.rgb(photo.fmel[k], photo.fblood[k]),
                );
                std::array::from_fn(|c| {
                    if b[c] > 1e-12 && a[c].is_finite() {
                        (a[c] / b[c]).clamp(0.01, 10.0)
                    } else {
                        1.0
                    }
                })
            })
        })
        .collect();
    if field.iter().all(Option::is_none) {
        return vec![[1.0; 3]; n * n];
    }
    loop {
        let mut next = field.clone();
        let mut filled = 0;
        for y in 0..n {
            for x in 0..n {
                if field[y * n + x].is_some() {
                    continue;
                }
                let (mut acc, mut cnt) = ([0.0; 3], 0.0);
                let near = [
                    (x > 0).then(|| y * n + x - 1),
                    (x + 1 < n).then(|| y * n + x + 1),
                    (y > 0).then(|| (y - 1) * n + x),
                    (y + 1 < n).then(|| (y + 1) * n + x),
                ];
                for q in near.into_iter().flatten() {
                    if let Some(v) = field[q] {
                        for c in 0..3 {
                            acc[c] += v[c];
                        }
                        cnt += 1.0;
                    }
                }
                if cnt > 0.0 {
                    next[y * n + x] = Some(acc.map(|a| a / cnt));
                    filled += 1;
                }
            }
        }
        field = next;
        if filled == 0 {
            break;
        }
    }
    field.into_iter().map(|v| v.unwrap_or([1.0; 3])).collect()
}

/// `field` (n² texels, centres at (i + 0.5) / n) at (u, v), bilinearly.
fn field_at(field: &[[f64; 3]], n: usize, u: f64, v: f64) -> [f64; 3] {
    bilinear_uv(n, u, v, |k| field[k])
}

/// The photo box-filtered to `side`² (each output pixel the mean of the photo pixels it
/// covers, fractional at the edges).
fn resample(photo: &Photo, side: usize) -> Photo {
    let k = photo.width as f64 / side as f64;
    let mut rgb = vec![0.0; side * side * 3];
    for oy in 0..side {
        let (y0, y1) = (oy as f64 * k, (oy + 1) as f64 * k);
        for ox in 0..side {
            let (x0, x1) = (ox as f64 * k, (ox + 1) as f64 * k);
            let (mut acc, mut w) = ([0.0; 3], 0.0);
            for py in y0.floor() as usize..(y1.ceil() as usize).min(photo.height) {
                let wy = (y1.min(py as f64 + 1.0) - y0.max(py as f64)).max(0.0);
                for px in x0.floor() as usize..(x1.ceil() as usize).min(photo.width) {
                    let wx = (x1.min(px as f64 + 1.0) - x0.max(px as f64)).max(0.0);
                    let q = (py * photo.width + px) * 3;
                    for (a, v) in acc.iter_mut().zip(&photo.rgb[q..q + 3]) {
                        *a += wx * wy * v;
                    }
                    w += wx * wy;
                }
            }
            let o = (oy * side + ox) * 3;
            for c in 0..3 {
                rgb[o + c] = acc[c] / w.max(1e-12);
            }
        }
    }
    Photo {
        width: side,
        height: side,
        rgb,
    }
}

/// The share of skin around (u, v): the maps' mask sampled bilinearly (texel centres at
/// (i + 0.5) / n), smoothed to 0 at half coverage and 1 at full.
pub(crate) fn coverage(source: &Source, u: f64, v: f64) -> f64 {
    let c = bilinear_uv(source.size, u, v, |k| {
        [if source.mask[k] { 1.0 } else { 0.0 }]
    })[0];
    let t = ((c - 0.5) * 2.0).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// A texel map of `n`² values (`at(index)`, texel centres at (i + 0.5) / n) at (u, v),
/// bilinearly, the edge texels held beyond the edge.
fn bilinear_uv<const K: usize>(
    n: usize,
    u: f64,
    v: f64,
    at: impl Fn(usize) -> [f64; K],
) -> [f64; K] {
    let (x, y) = (u * n as f64 - 0.5, v * n as f64 - 0.5);
    let (x0, y0) = (x.floor(), y.floor());
    let (tx, ty) = (x - x0, y - y0);
    let tap = |xi: f64, yi: f64| {
        let (xi, yi) = (
            xi.clamp(0.0, (n - 1) as f64) as usize,
            yi.clamp(0.0, (n - 1) as f64) as usize,
        );
        at(yi * n + xi)
    };
    let (a, b, c, d) = (
        tap(x0, y0),
        tap(x0 + 1.0, y0),
        tap(x0, y0 + 1.0),
        tap(x0 + 1.0, y0 + 1.0),
    );
    std::array::from_fn(|k| {
        (1.0 - ty) * ((1.0 - tx) * a[k] + tx * b[k]) + ty * ((1.0 - tx) * c[k] + tx * d[k])
    })
}

/// An anchored video's frames are the photo's, and square: a photo that is not is an error
/// naming it (`path`, where known) and the way out.
pub fn require_square(width: usize, height: usize, path: Option<&std::path::Path>) -> Result<()> {
    if width == height {
        return Ok(());
    }
    let file = path.map_or(String::new(), |p| format!(" in {}", p.display()));
    Err(Error::invalid(
        "--photo",
        format!(
            "a square photo for an anchored video (the frames are square), got {width}×{height}{file}; crop it, or use --photo-video render"
        ),
    ))
}

impl Anchor {
    /// `photo` (its fitted `pose` with the translation, `px_per_cm` in photo pixels), the
    /// photo's light `sh`, `spec`'s size and motion, `frames` frames seeded by `seed`.
    pub fn new(
        photo: &Photo,
        (pose, px_per_cm): (Pose, f64),
        sh: Coefficients,
        spec: &RenderSpec,
        frames: usize,
        seed: u64,
    ) -> Result<Self> {
        require_square(photo.width, photo.height, None)?;
        let side = spec.size;
        let mesh = Mesh::canonical()?;
        let camera = Camera::Orthographic {
            px_per_cm: px_per_cm * side as f64 / photo.width as f64,
        };
        let poses = walk(spec.motion.as_ref(), frames, seed)
            .into_iter()
            .map(|d| Pose {
                yaw_deg: pose.yaw_deg + d.yaw_deg,
                pitch_deg: pose.pitch_deg + d.pitch_deg,
                roll_deg: pose.roll_deg + d.roll_deg,
                t_cm: std::array::from_fn(|i| pose.t_cm[i] + d.t_cm[i]),
            })
            .collect();
        let r = pose.rotation();
        let rest_xy: Vec<[f64; 2]> = mesh
            .positions
            .iter()
            .map(|&p| {
                let q = camera.project(pose.apply(&r, p), side);
                [q.x, q.y]
            })
            .collect();
        let rest_normals = mesh
            .normals
            .iter()
            .map(|&n| normalize(rotate(&r, n)))
            .collect();
        let rest_box = rest_xy
            .iter()
            .fold([f64::MAX, f64::MAX, f64::MIN, f64::MIN], |b, p| {
                [
                    b[0].min(p[0]),
                    b[1].min(p[1]),
                    b[2].max(p[0]),
                    b[3].max(p[1]),
                ]
            });
        let (lo, hi) = (rest_box[1], rest_box[3]);
        let rest_jaw = lower_outline(&rest_xy, &mesh.tris, side);
        Ok(Self {
            side,
            photo: resample(photo, side),
            mesh,
            camera,
            sh,
            poses,
            rest_xy,
            rest_normals,
            face_px: (hi - lo).max(1.0),
            rest_box,
            rest_jaw,
            photo_maps: None,
            retone: std::sync::OnceLock::new(),
            skin_colour: std::sync::OnceLock::new(),
        })
    }

    /// The photo's own maps where the video's differ (a re-toned face).
    pub fn with_photo_maps(mut self, maps: Option<Source>) -> Self {
        self.photo_maps = maps;
        self
    }

    fn renderer(&self) -> Renderer<'_> {
        Renderer {
            mesh: &self.mesh,
            camera: self.camera,
            side: self.side,
            supersample: 1,
            background: [0.0; 3],
            background_image: None,
            non_skin: [0.0; 3],
            features: false,
            specular: None,
        }
    }

    /// Where grid sample `q` of `frags` lay in the photo at rest (frame pixels): its
    /// triangle's rest positions at its barycentrics.
    fn rest_point(&self, frags: &crate::render::raster::Fragments, q: usize) -> [f64; 2] {
        let (tri, b) = (self.mesh.tris[frags.tri[q] as usize], frags.bary[q]);
        std::array::from_fn(|c| (0..3).map(|i| b[i] * self.rest_xy[tri[i]][c]).sum())
    }

    /// The displacement (frame pixels) of the picture off the mesh at `pose`, on the grid: at
    /// each node the face oval's (the mesh's border's) vertex displacements averaged with
    /// weights 1/(d² + s²)², d the node's distance to the vertex now and s 2 % of the side, so
    /// that just outside the mesh the picture moves as the border next to it does (no seam
    /// where the two meet); times a Gaussian fall-off of half the face's height in the distance
    /// to the nearest of them, so the far room stays; and below the chin (where it is now)
    /// times a Gaussian of a fifth of the face's height in the depth under it: the neck carries
    /// the head's motion down a little way, and the shoulders and clothes stay where they are.
    fn displacement(&self, pose: &Pose) -> Vec<[f64; 2]> {
        let r = pose.rotation();
        // Only the border's vertices move the picture: (where each is now, where it was).
        let border: Vec<([f64; 2], [f64; 2])> = OVAL
            .iter()
            .map(|&i| {
                let q = self
                    .camera
                    .project(pose.apply(&r, self.mesh.positions[i]), self.side);
                ([q.x, q.y], self.rest_xy[i])
            })
            .collect();
        let step = self.side as f64 / (GRID - 1) as f64;
        let soft = (0.02 * self.side as f64).powi(2);
        let fall = 2.0 * (0.5 * self.face_px).powi(2);
        let chin = border.iter().map(|(a, _)| a[1]).fold(f64::MIN, f64::max);
        let neck = 2.0 * (NECK * self.face_px).powi(2);
        let mut grid = Vec::with_capacity(GRID * GRID);
        for gy in 0..GRID {
            for gx in 0..GRID {
                let g = [gx as f64 * step, gy as f64 * step];
                let (mut acc, mut wsum, mut dmin) = ([0.0; 2], 0.0, f64::MAX);
                for (a, b) in &border {
                    let d2 = (g[0] - a[0]).powi(2) + (g[1] - a[1]).powi(2);
                    dmin = dmin.min(d2);
                    let w = 1.0 / (d2 + soft).powi(2);
                    acc[0] += w * (a[0] - b[0]);
                    acc[1] += w * (a[1] - b[1]);
                    wsum += w;
                }
                let under = (g[1] - chin).max(0.0);
                let f = (-dmin / fall - under * under / neck).exp() / wsum.max(1e-300);
                grid.push([acc[0] * f, acc[1] * f]);
            }
        }
        grid
    }

    /// Frame `k` in linear RGB and its skin mask: the photo warped to the frame's pose, the
    /// skin's colour moved by the blood `scale`.
    pub fn frame<L: Colour + ?Sized>(
        &self,
        k: usize,
        source: &Source,
        scale: f64,
        lookup: &L,
    ) -> Frame {
        let n = self.side;
        let pose = self.poses[k.min(self.poses.len() - 1)];
        let r = self.renderer();
        let frags = r.fragments(&pose);
        let samples = r.samples(&frags, &self.sh);
        let (mut fmel, mut fblood, mut on_skin) = (Vec::new(), Vec::new(), Vec::new());
        sample_maps(source, &samples.uv, &mut fmel, &mut fblood, &mut on_skin);
        let (mut now, mut rest) = (Vec::new(), Vec::new());
        lookup.rgb_scaled(&fmel, &fblood, scale, &mut now);
        lookup.rgb_scaled(&fmel, &fblood, 1.0, &mut rest);
        // A re-toned face: the colour moves from the photo's maps to the video's over the whole
        // face but the eye and mouth openings (the field carries the skin's ratio onto brows,
        // nostrils and the mask's holes), and only the skin pulses.
        let retone = self.photo_maps.as_ref().map(|maps| {
            let (field, mean) = self.retone.get_or_init(|| {
                let field = retone_field(source, maps, lookup);
                let mean = mean_on_skin(&field, source);
                (field, mean)
            });
            (field.as_slice(), *mean)
        });
        // Skin the video changes: on the maps' skin, facing the camera, off the openings and
        // the brows.
        let is_skin = |j: usize| {
            let [u, v] = samples.uv[j];
            on_skin[j]
                && samples.facing[j]
                && !in_canonical_opening(u, v)
                && !crate::render::features::in_brow(u, v)
        };
        let skin_colour = retone.and_then(|_| {
            *self.skin_colour.get_or_init(|| {
                SkinColour::of(samples.order.iter().enumerate().filter_map(|(j, &q)| {
                    let [u, v] = samples.uv[j];
                    let skin = is_skin(j) && coverage(source, u, v) >= 1.0;
                    skin.then(|| {
                        let x0 = self.rest_point(&frags.0, q as usize);
                        self.photo.bilinear(x0[0], x0[1])
                    })
                }))
            })
        });
        let grid = self.displacement(&pose);
        let step = n as f64 / (GRID - 1) as f64;
        let k9 = deca_constants();
        let mut rgb = Vec::with_capacity(n * n * 3);
        let mut skin = vec![false; n * n];
        for (p, skin_p) in skin.iter_mut().enumerate() {
            let (px, py) = ((p % n) as f64 + 0.5, (p / n) as f64 + 0.5);
            let slot = samples.slot[p];
            if slot == NONE {
                // Off the mesh: the picture moved with the face, less so far from it.
                let d = grid_at(&grid, step, px, py);
                let (qx, qy) = (px - d[0], py - d[1]);
                let mut c = self.photo.bilinear(qx, qy);
                // A re-tone reaches the skin just off the mesh under the chin (the neck):
                // what has the skin's colour, at the skin's mean ratio, as far as `reach` says.
                if let (Some((_, m)), Some(sc)) = (retone, skin_colour) {
                    let share = reach(self.rest_box, &self.rest_jaw, self.face_px, qx, qy)
                        * sc.likeness_off_mesh(c);
                    if share > 0.0 {
                        for ch in 0..3 {
                            c[ch] *= 1.0 + share * (m[ch] - 1.0);
                        }
                    }
                }
                rgb.extend(c);
                continue;
            }
            let j = slot as usize;
            let tri = self.mesh.tris[frags.0.tri[p] as usize];
            let b = frags.0.bary[p];
            let x0 = self.rest_point(&frags.0, p);
            let mut c = self.photo.bilinear(x0[0], x0[1]);
            let [u, v] = samples.uv[j];
            let is_skin = is_skin(j);
            // The skin's edge is feathered over one texel of the maps: the mask's bilinear
            // coverage there scales the change, so a re-toned face has no hard outline.
            let w = if is_skin { coverage(source, u, v) } else { 0.0 };
            if let Some((field, _)) = retone {
                // In the eye and mouth openings only what has the skin's colour is re-toned
                // (the fitted mesh's openings take in some of the lids and lips): not the
                // sclera, iris, teeth or mouth's dark. Nor, off the skin above the brows, the
                // hair the mesh's forehead takes in (a fringe).
                let share =
                    retone_share(is_skin, u, v, || skin_colour.map_or(0.0, |s| s.likeness(c)));
                if share > 0.0 {
                    let r = field_at(field, source.size, u, v);
                    for ch in 0..3 {
                        c[ch] *= 1.0 + share * (r[ch] - 1.0);
                    }
                }
            }
            if is_skin && w > 0.0 {
                let n0 = normalize(std::array::from_fn(|c| {
                    (0..3).map(|i| b[i] * self.rest_normals[tri[i]][c]).sum()
                }));
                let basis0 = basis(n0, &k9);
                for ch in 0..3 {
                    let s0: f64 = (0..9).map(|q| basis0[q] * self.sh[q][ch]).sum();
                    let num = now[j][ch] * samples.shading[j][ch];
                    let den = rest[j][ch] * s0;
                    let ratio = if den > 1e-12 && num.is_finite() {
                        (num / den).clamp(0.01, 10.0)
                    } else {
                        1.0
                    };
                    c[ch] *= 1.0 + w * (ratio - 1.0);
                }
                *skin_p = true;
            }
            rgb.extend(c);
        }
        Frame { rgb, skin }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fringe_keeps_its_colour_and_the_openings_take_only_skin_coloured_pixels() {
        // Off the skin mask above the brows (hair over the forehead): no re-tone, whatever
        // its colour; on the skin there, all of it.
        for u in [0.3, 0.5, 0.7] {
            assert_eq!(retone_share(false, u, 0.1, || 1.0), 0.0);
            assert_eq!(retone_share(false, u, FOREHEAD_HAIR_V - 1e-3, || 1.0), 0.0);
            assert_eq!(retone_share(true, u, 0.1, || 0.0), 1.0);
        }
        // Below the brows, off the skin but outside the openings (the mask's holes, the
        // brows' polygon): all of it.
        assert_eq!(retone_share(false, 0.5, 0.75, || 0.0), 1.0);
        // In an eye or mouth opening, skin or not: the colour's likeness.
        use crate::render::mesh::{CANONICAL_EYES, CANONICAL_MOUTH_OPENING};
        for (u, v, _, _) in CANONICAL_EYES.into_iter().chain([CANONICAL_MOUTH_OPENING]) {
            assert!(in_canonical_opening(u, v));
            assert_eq!(retone_share(false, u, v, || 0.37), 0.37, "{u} {v}");
            assert_eq!(retone_share(true, u, v, || 0.37), 0.37, "{u} {v}");
        }
    }

    /// An anchor on a grey photo whose face is `scale` × the frame's side / 16 px per cm, the
    /// off-mesh displacement grid at 10° of yaw and −5° of pitch, the grid's step, and where
    /// each border vertex is at that pose.
    fn turned(scale: f64) -> (Anchor, Vec<[f64; 2]>, f64, Vec<[f64; 2]>) {
        let side = 128;
        let photo = Photo {
            width: side,
            height: side,
            rgb: vec![0.5; side * side * 3],
        };
        let spec = RenderSpec {
            size: side,
            ..RenderSpec::default()
        };
        let a = Anchor::new(
            &photo,
            (Pose::default(), scale * side as f64 / 16.0),
            crate::render::sh::white(1.0, 0.0, [0.0, 0.0, 1.0]),
            &spec,
            2,
            0,
        )
        .unwrap();
        let pose = Pose {
            yaw_deg: 10.0,
            pitch_deg: -5.0,
            ..Pose::default()
        };
        let grid = a.displacement(&pose);
        let r = pose.rotation();
        let now = OVAL
            .iter()
            .map(|&i| {
                let q = a.camera.project(pose.apply(&r, a.mesh.positions[i]), side);
                [q.x, q.y]
            })
            .collect();
        (a, grid, side as f64 / (GRID - 1) as f64, now)
    }

    #[test]
    fn the_picture_off_the_mesh_moves_as_the_border_beside_it() {
        let (a, grid, step, now) = turned(0.6);
        // At each border vertex (where it is now), the field's displacement against the
        // vertex's own: the seam a turned face shows is their difference.
        let (mut worst, mut moved) = (0.0f64, 0.0f64);
        for (q, &i) in now.iter().zip(&OVAL) {
            let own = [q[0] - a.rest_xy[i][0], q[1] - a.rest_xy[i][1]];
            let d = grid_at(&grid, step, q[0], q[1]);
            worst = worst.max(((d[0] - own[0]).powi(2) + (d[1] - own[1]).powi(2)).sqrt());
            moved = moved.max(own[0].hypot(own[1]));
        }
        assert!(moved > 3.0, "the border moved {moved} px");
        assert!(
            worst < 0.25 * moved,
            "off by {worst} px where the border moved {moved} px"
        );
    }

    #[test]
    fn the_clothes_under_the_neck_stay_while_the_hair_follows_the_head() {
        // A face a third of the frame high, so there is room above and below it.
        let (a, grid, step, now) = turned(0.3);
        let top = now.iter().map(|q| q[1]).fold(f64::MAX, f64::min);
        let chin = now.iter().map(|q| q[1]).fold(f64::MIN, f64::max);
        // Half the face's height under the chin and over the forehead.
        let h = 0.5 * a.face_px;
        assert!(chin + h < 128.0 && top - h > 0.0, "{top} {chin} {h}");
        let len = |d: [f64; 2]| d[0].hypot(d[1]);
        let below = len(grid_at(&grid, step, 64.0, chin + h));
        let above = len(grid_at(&grid, step, 64.0, top - h));
        assert!(
            below < 0.1 * above && above > 0.5,
            "below {below} above {above}"
        );
    }

    #[test]
    fn the_retone_field_is_the_ratio_on_skin_and_spreads_into_the_holes() {
        let scene = crate::scene::Scene::default();
        let sim = crate::simulate::Simulator::new(16, &scene)
            .unwrap()
            .with_layout(crate::simulate::Layout::Mesh)
            .unwrap();
        let photo = Source::from_sample(&sim.sample(3, 1).unwrap(), 16, &scene).unwrap();
        let mut video = photo.clone();
        for m in &mut video.fmel {
            *m *= 3.0;
        }
        // A hole in the skin (a brow, a nostril): not skin in either map.
        let hole = (0..photo.mask.len())
            .find(|&k| {
                let (x, y) = (k % 16, k / 16);
                (1..15).contains(&x)
                    && (1..15).contains(&y)
                    && [k - 1, k + 1, k - 16, k + 16]
                        .iter()
                        .all(|&q| photo.mask[q])
                    && photo.mask[k]
            })
            .expect("a skin texel with skin all round");
        video.mask[hole] = false;
        let colour = |m: f64, b: f64| [0.5 - m, 0.4 - m - b, 0.3 - 0.5 * m];
        let field = retone_field(&video, &photo, &colour);
        for k in 0..field.len() {
            assert!(field[k].iter().all(|v| v.is_finite() && *v > 0.0), "{k}");
            if video.mask[k] && photo.mask[k] {
                let (a, b) = (
                    colour(video.fmel[k], video.fblood[k]),
                    colour(photo.fmel[k], photo.fblood[k]),
                );
                for c in 0..3 {
                    assert!((field[k][c] - (a[c] / b[c]).clamp(0.01, 10.0)).abs() < 1e-12);
                }
            }
        }
        // The hole takes its four skin neighbours' mean, not 1 (the photo's own tone).
        for c in 0..3 {
            let mean = [hole - 1, hole + 1, hole - 16, hole + 16]
                .iter()
                .map(|&q| field[q][c])
                .sum::<f64>()
                / 4.0;
            assert!((field[hole][c] - mean).abs() < 1e-12);
            assert!((field[hole][c] - 1.0).abs() > 1e-3);
        }
        // Bilinear between texel centres.
        let n = 16;
        let at = field_at(&field, n, (3.5 + 0.25) / n as f64, 7.5 / n as f64);
        for c in 0..3 {
            let want = 0.75 * field[7 * n + 3][c] + 0.25 * field[7 * n + 4][c];
            assert!((at[c] - want).abs() < 1e-12);
        }
    }
}
