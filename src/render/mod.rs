//! Rendering faces (Wang et al. 2022, eqs. 1–2): a mesh with UVs (`mesh`), a head pose per
//! frame (`pose`), a camera that projects the posed mesh (orthographic as DECA, or
//! perspective), a z-buffer rasteriser (`raster`), and a shading pass that interpolates UV and
//! normal per sample, asks the caller for the albedo at that UV (linear RGB: the pulse lives
//! there, before shading) and multiplies it by 9-coefficient SH shading (`sh`).
//!
//! Imports only the plumbing and `physics` (the sRGB curve); `scene` holds its `[render]`
//! table and `video::synthesize` drives it.

pub mod mesh;
pub mod pose;
pub mod raster;
pub mod sh;
pub mod spec;

use serde::Serialize;

use crate::render::mesh::{Mesh, normalize};
use crate::render::pose::Pose;
use crate::render::raster::{Fragments, NONE, Projected, rasterize};
use crate::render::sh::Coefficients;

/// How the posed mesh (centimetres) is projected; the origin lands at the frame's centre.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum Camera {
    /// Parallel projection (DECA's): `px_per_cm` pixels per centimetre.
    Orthographic { px_per_cm: f64 },
    /// A pinhole on the +z axis `distance_cm` from the origin looking toward −z, with a focal
    /// length of `focal_px` pixels.
    Perspective { distance_cm: f64, focal_px: f64 },
}

impl Camera {
    /// Project camera-space points (after the pose) into a `side`-pixel sample grid.
    pub fn project(&self, p: [f64; 3], side: usize) -> Projected {
        let c = side as f64 / 2.0;
        match *self {
            Camera::Orthographic { px_per_cm } => Projected {
                x: c + px_per_cm * p[0],
                y: c - px_per_cm * p[1],
                // A nominal camera 1 m away: only the order matters.
                depth: 100.0 - p[2],
            },
            Camera::Perspective {
                distance_cm,
                focal_px: f,
            } => {
                let d = distance_cm - p[2];
                Projected {
                    x: c + f * p[0] / d,
                    y: c - f * p[1] / d,
                    depth: d,
                }
            }
        }
    }

    /// The same camera for a sample grid `s` times finer (pixel units scale).
    pub fn scaled(&self, s: f64) -> Camera {
        match *self {
            Camera::Orthographic { px_per_cm } => Camera::Orthographic {
                px_per_cm: px_per_cm * s,
            },
            Camera::Perspective {
                distance_cm,
                focal_px,
            } => Camera::Perspective {
                distance_cm,
                focal_px: focal_px * s,
            },
        }
    }

    fn perspective(&self) -> bool {
        matches!(self, Camera::Perspective { .. })
    }
}

/// One rendered frame, `side`² pixels: linear RGB [side²·3] and the skin mask (pixels whose
/// samples all landed on skin, facing the camera).
pub struct Frame {
    pub rgb: Vec<f64>,
    pub skin: Vec<bool>,
}

/// Everything fixed across the frames of one render.
pub struct Renderer<'a> {
    pub mesh: &'a Mesh,
    pub camera: Camera,
    /// Output frame side in pixels and samples per pixel side.
    pub side: usize,
    pub supersample: usize,
    pub background: [f64; 3],
    /// A background image instead, linear RGB [side²·3] at the frame's size.
    pub background_image: Option<&'a [f64]>,
    /// The shading of pixels the mesh covers where the albedo has no skin (eyes, mouth).
    pub non_skin: [f64; 3],
}

impl Renderer<'_> {
    /// The posed mesh rasterised on the supersampled grid, and the posed normals.
    pub fn fragments(&self, pose: &Pose) -> (Fragments, Vec<[f64; 3]>) {
        let s = self.supersample.max(1);
        let grid = self.side * s;
        let camera = self.camera.scaled(s as f64);
        let r = pose.rotation();
        let projected: Vec<Projected> = self
            .mesh
            .positions
            .iter()
            .map(|&p| camera.project(pose.apply(&r, p), grid))
            .collect();
        let normals = self
            .mesh
            .normals
            .iter()
            .map(|&n| normalize(pose::rotate(&r, n)))
            .collect();
        (
            rasterize(&projected, &self.mesh.tris, grid, camera.perspective()),
            normals,
        )
    }

    /// Shade `fragments`: per sample, UV and normal from the barycentrics, `albedo(u, v)` (None
    /// where the UV map has no skin), times `sh`'s shading of the normal; the samples of each
    /// pixel averaged. Background where nothing is hit.
    pub fn shade<A: Fn(f64, f64) -> Option<[f64; 3]> + ?Sized>(
        &self,
        (frag, normals): &(Fragments, Vec<[f64; 3]>),
        sh: &Coefficients,
        albedo: &A,
    ) -> Frame {
        let k = sh::deca_constants();
        let s = self.supersample.max(1);
        let n = self.side;
        let mut rgb = vec![0.0; n * n * 3];
        let mut skin = vec![true; n * n];
        let weight = 1.0 / (s * s) as f64;
        for py in 0..n {
            for px in 0..n {
                let mut acc = [0.0; 3];
                for sy in 0..s {
                    for sx in 0..s {
                        let q = (py * s + sy) * frag.side + px * s + sx;
                        let bg = match self.background_image {
                            Some(img) => {
                                let i = (py * n + px) * 3;
                                [img[i], img[i + 1], img[i + 2]]
                            }
                            None => self.background,
                        };
                        let (c, on_skin) = self.sample(frag, normals, q, sh, &k, albedo, bg);
                        skin[py * n + px] &= on_skin;
                        for ch in 0..3 {
                            acc[ch] += c[ch] * weight;
                        }
                    }
                }
                rgb[(py * n + px) * 3..(py * n + px) * 3 + 3].copy_from_slice(&acc);
            }
        }
        Frame { rgb, skin }
    }

    /// One sample's colour and whether it is skin that faces the camera.
    #[allow(clippy::too_many_arguments)] // the shading pass's inputs, each used once
    #[inline]
    fn sample<A: Fn(f64, f64) -> Option<[f64; 3]> + ?Sized>(
        &self,
        frag: &Fragments,
        normals: &[[f64; 3]],
        q: usize,
        sh: &Coefficients,
        k: &[f64; 9],
        albedo: &A,
        background: [f64; 3],
    ) -> ([f64; 3], bool) {
        let t = frag.tri[q];
        if t == NONE {
            return (background, false);
        }
        let b = frag.bary[q];
        let (pt, ut) = (self.mesh.tris[t as usize], self.mesh.uv_tris[t as usize]);
        let mut uv = [0.0; 2];
        let mut nrm = [0.0; 3];
        for i in 0..3 {
            let (tex, nv) = (self.mesh.uvs[ut[i]], normals[pt[i]]);
            uv[0] += b[i] * tex[0];
            uv[1] += b[i] * tex[1];
            for c in 0..3 {
                nrm[c] += b[i] * nv[c];
            }
        }
        let nrm = normalize(nrm);
        let shading = sh::shade(sh, nrm, k);
        match albedo(uv[0], uv[1]) {
            Some(a) => (
                [a[0] * shading[0], a[1] * shading[1], a[2] * shading[2]],
                nrm[2] > 0.05,
            ),
            None => (
                [
                    self.non_skin[0] * shading[0],
                    self.non_skin[1] * shading[1],
                    self.non_skin[2] * shading[2],
                ],
                false,
            ),
        }
    }
}
