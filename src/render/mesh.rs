//! A triangle mesh with UVs: the embedded MediaPipe canonical face model (`data/mesh/`,
//! Apache-2.0) or a user's Wavefront OBJ, read with `tobj` keeping the position and UV index
//! streams apart (so meshes with UV seams, e.g. FLAME's `head_template.obj`, load as they are).

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// The shipped mesh: 468 vertices, 468 UVs, 898 triangles; centimetres, y up, z toward the
/// viewer, counter-clockwise from +z; v grows downward (`data/mesh/README.md`).
const CANONICAL_OBJ: &str = include_str!("../../data/mesh/canonical_face_model.obj");

/// Which way an OBJ's v coordinate grows. The OBJ convention is up (v = 0 at the bottom of the
/// texture); the MediaPipe canonical model's v grows downward.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum VAxis {
    #[default]
    Up,
    Down,
}

/// A mesh ready to render: positions (any unit; the renderer's camera frames them), UVs with
/// v grown downward (row = v·H of the UV map), per-triangle position and UV indices, and
/// area-weighted vertex normals.
#[derive(Debug, Clone)]
pub struct Mesh {
    pub positions: Vec<[f64; 3]>,
    pub uvs: Vec<[f64; 2]>,
    pub tris: Vec<[usize; 3]>,
    pub uv_tris: Vec<[usize; 3]>,
    pub normals: Vec<[f64; 3]>,
}

/// The 1-based line numbers of the OBJ statements starting with `keyword` (e.g. "v", "vt", "f").
fn statement_lines(text: &str, keyword: &str) -> Vec<usize> {
    text.lines()
        .enumerate()
        .filter(|(_, l)| l.split_whitespace().next() == Some(keyword))
        .map(|(i, _)| i + 1)
        .collect()
}

/// The first face line with an index outside 1..=count (or its negative form) in the
/// `slot`-th part of its `v/vt/vn` corners (0: position, 1: UV), or with no such part.
fn bad_face_line(text: &str, slot: usize, count: usize) -> Option<(usize, String)> {
    for (i, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        if words.next() != Some("f") {
            continue;
        }
        for corner in words {
            let part = corner.split('/').nth(slot).unwrap_or("");
            let ok = match part.parse::<i64>() {
                Ok(k) if k > 0 => (k as usize) <= count,
                Ok(k) if k < 0 => k.unsigned_abs() as usize <= count,
                _ => false,
            };
            if !ok {
                return Some((i + 1, corner.to_string()));
            }
        }
    }
    None
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// The embedded canonical mesh's openings in UV (v downward; `data/mesh/README.md`'s landmark
/// table), as ellipses (centre u, v; half-width, half-height): each eye between its corners
/// (33 / 133, 362 / 263) and the mouth's opening between the lips (0 / 17, corners 61 / 291).
/// The mesh has triangles over them; they are not skin.
pub const CANONICAL_EYES: [(f64, f64, f64, f64); 2] =
    [(0.350, 0.382, 0.075, 0.028), (0.650, 0.382, 0.075, 0.028)];
pub const CANONICAL_MOUTH_OPENING: (f64, f64, f64, f64) = (0.5, 0.695, 0.095, 0.008);

/// Whether (u, v) lies in one of the canonical mesh's eyes or its mouth opening.
pub fn in_canonical_opening(u: f64, v: f64) -> bool {
    let inside = |(cx, cy, rx, ry): (f64, f64, f64, f64)| {
        ((u - cx) / rx).powi(2) + ((v - cy) / ry).powi(2) <= 1.0
    };
    CANONICAL_EYES.iter().any(|&e| inside(e)) || inside(CANONICAL_MOUTH_OPENING)
}

/// Unit length, or +z where the vector is zero (a vertex of degenerate triangles only).
#[inline]
pub fn normalize(v: [f64; 3]) -> [f64; 3] {
    let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    if l > 1e-300 && l.is_finite() {
        [v[0] / l, v[1] / l, v[2] / l]
    } else {
        [0.0, 0.0, 1.0]
    }
}

/// Area-weighted vertex normals: each triangle adds (b − a) × (c − a) to its corners.
pub fn vertex_normals(positions: &[[f64; 3]], tris: &[[usize; 3]]) -> Vec<[f64; 3]> {
    let mut acc = vec![[0.0; 3]; positions.len()];
    for t in tris {
        let (a, b, c) = (positions[t[0]], positions[t[1]], positions[t[2]]);
        let n = cross(sub(b, a), sub(c, a));
        for &i in t {
            for k in 0..3 {
                acc[i][k] += n[k];
            }
        }
    }
    acc.into_iter().map(normalize).collect()
}

/// Renumber the positions in the file's `v` order (tobj numbers them in the order faces use
/// them), so that vertex i is the file's i-th `v` line, as landmark tables count them (MediaPipe
/// landmark i is the canonical mesh's vertex i). Left in tobj's order where some `v` line is
/// unused or two lines hold the same position.
fn in_file_order(mesh: &mut Mesh, text: &str) {
    let key = |p: [f32; 3]| p.map(f32::to_bits);
    let file: Vec<[u32; 3]> = text
        .lines()
        .filter_map(|l| {
            let mut w = l.split_whitespace();
            (w.next() == Some("v")).then(|| {
                let mut c = [0f32; 3];
                for v in c.iter_mut() {
                    *v = w.next().and_then(|x| x.parse().ok()).unwrap_or(f32::NAN);
                }
                key(c)
            })
        })
        .collect();
    if file.len() != mesh.positions.len() {
        return;
    }
    let mut at = std::collections::HashMap::with_capacity(file.len());
    for (i, k) in file.iter().enumerate() {
        if at.insert(*k, i).is_some() {
            return;
        }
    }
    let mut new_index = Vec::with_capacity(file.len());
    let mut seen = vec![false; file.len()];
    for p in &mesh.positions {
        match at.get(&key(p.map(|v| v as f32))) {
            Some(&o) if !seen[o] => {
                seen[o] = true;
                new_index.push(o);
            }
            _ => return,
        }
    }
    let mut positions = vec![[0.0; 3]; file.len()];
    for (j, &o) in new_index.iter().enumerate() {
        positions[o] = mesh.positions[j];
    }
    mesh.positions = positions;
    for t in mesh.tris.iter_mut() {
        *t = t.map(|j| new_index[j]);
    }
}

impl Mesh {
    /// The embedded MediaPipe canonical face model.
    pub fn canonical() -> Result<Self> {
        Self::parse(
            CANONICAL_OBJ,
            Path::new("data/mesh/canonical_face_model.obj"),
            VAxis::Down,
        )
    }

    /// A user's OBJ file; `v_axis` says which way its v grows.
    pub fn load(path: &Path, v_axis: VAxis) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::parse(&text, path, v_axis)
    }

    /// Parse OBJ text (`origin` names it in errors): triangulated, every object concatenated.
    pub fn parse(text: &str, origin: &Path, v_axis: VAxis) -> Result<Self> {
        let at = |line: usize, what: String| Error::input(origin, format!("line {line}: {what}"));
        let opts = tobj::LoadOptions {
            single_index: false,
            triangulate: true,
            ignore_points: true,
            ignore_lines: true,
        };
        let n_v = statement_lines(text, "v").len();
        let n_vt = statement_lines(text, "vt").len();
        if n_vt == 0 {
            return Err(Error::input(
                origin,
                "a mesh with texture coordinates (`vt` lines and `f v/vt` corners); it has none",
            ));
        }
        // tobj reports what failed but not where; find the line for the messages it can give.
        for (slot, count, what) in [(0, n_v, "position"), (1, n_vt, "texture coordinate")] {
            if let Some((line, corner)) = bad_face_line(text, slot, count) {
                return Err(at(
                    line,
                    format!("a face corner whose {what} index is in 1..={count}, got `{corner}`"),
                ));
            }
        }
        let (models, _) = tobj::load_obj_buf(&mut std::io::Cursor::new(text), &opts, |_| {
            Err(tobj::LoadError::OpenFileFailed)
        })
        .map_err(|e| Error::input(origin, format!("a Wavefront OBJ mesh ({e})")))?;
        let mut mesh = Mesh {
            positions: Vec::new(),
            uvs: Vec::new(),
            tris: Vec::new(),
            uv_tris: Vec::new(),
            normals: Vec::new(),
        };
        for m in &models {
            let (p0, t0) = (mesh.positions.len(), mesh.uvs.len());
            let g = &m.mesh;
            mesh.positions.extend(
                g.positions
                    .chunks_exact(3)
                    .map(|c| [c[0] as f64, c[1] as f64, c[2] as f64]),
            );
            mesh.uvs.extend(g.texcoords.chunks_exact(2).map(|c| {
                let v = c[1] as f64;
                [c[0] as f64, if v_axis == VAxis::Up { 1.0 - v } else { v }]
            }));
            if g.texcoord_indices.len() != g.indices.len() {
                return Err(Error::input(
                    origin,
                    format!("a UV index on every face corner (object `{}`)", m.name),
                ));
            }
            let tri = |ix: &[u32], off: usize| -> Vec<[usize; 3]> {
                ix.chunks_exact(3)
                    .map(|c| {
                        [
                            c[0] as usize + off,
                            c[1] as usize + off,
                            c[2] as usize + off,
                        ]
                    })
                    .collect()
            };
            mesh.tris.extend(tri(&g.indices, p0));
            mesh.uv_tris.extend(tri(&g.texcoord_indices, t0));
        }
        // tobj renumbers vertices in the order faces use them: find bad numbers in the text.
        for (keyword, count, what) in [
            ("v", 3, "a position of three finite numbers"),
            ("vt", 2, "a texture coordinate of finite numbers"),
        ] {
            let bad = text.lines().enumerate().find(|(_, l)| {
                let mut w = l.split_whitespace();
                w.next() == Some(keyword)
                    && !w
                        .take(count)
                        .all(|x| x.parse::<f64>().is_ok_and(f64::is_finite))
            });
            if let Some((i, _)) = bad {
                return Err(at(i + 1, what.into()));
            }
        }
        if mesh.tris.is_empty() {
            return Err(Error::input(origin, "at least one face (`f` line)"));
        }
        let bad_index = mesh
            .tris
            .iter()
            .flatten()
            .any(|&i| i >= mesh.positions.len())
            || mesh.uv_tris.iter().flatten().any(|&i| i >= mesh.uvs.len());
        if bad_index {
            return Err(Error::input(origin, "face indices within the vertex lists"));
        }
        in_file_order(&mut mesh, text);
        mesh.normals = vertex_normals(&mesh.positions, &mesh.tris);
        Ok(mesh)
    }

    /// The axis-aligned bounds of the positions: (min, max).
    pub fn bounds(&self) -> ([f64; 3], [f64; 3]) {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for p in &self.positions {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        (lo, hi)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_canonical_mesh_loads_with_its_documented_sizes_and_landmarks() {
        let m = Mesh::canonical().unwrap();
        assert_eq!(m.positions.len(), 468);
        assert_eq!(m.uvs.len(), 468);
        assert_eq!(m.tris.len(), 898);
        // The nose tip (landmark 4: largest z) has UV (0.500, 0.527), v downward; each
        // position keeps its own UV (no seams).
        let uv_of = |p: usize| {
            let (t, c) = m
                .tris
                .iter()
                .enumerate()
                .find_map(|(t, tri)| tri.iter().position(|&q| q == p).map(|c| (t, c)))
                .unwrap();
            m.uvs[m.uv_tris[t][c]]
        };
        let by = |axis: usize, max: bool| {
            (0..468)
                .max_by(|&a, &b| {
                    let o = m.positions[a][axis].total_cmp(&m.positions[b][axis]);
                    if max { o } else { o.reverse() }
                })
                .unwrap()
        };
        let tip = uv_of(by(2, true));
        assert!(
            (tip[0] - 0.5).abs() < 1e-3 && (tip[1] - 0.527).abs() < 1e-3,
            "{tip:?}"
        );
        // The forehead top (largest y) has a smaller v than the chin (smallest y).
        let (top, chin) = (uv_of(by(1, true)), uv_of(by(1, false)));
        assert!(
            (top[1] - 0.107).abs() < 2e-3 && (chin[1] - 0.954).abs() < 2e-3,
            "{top:?} {chin:?}"
        );
        // Vertex i is the file's i-th `v` line (MediaPipe's landmark numbering): vertex 0 is
        // (0, −3.406404, 5.979507), 4 the nose tip, 33 / 263 the outer eye corners.
        let near = |i: usize, p: [f64; 3]| (0..3).all(|c| (m.positions[i][c] - p[c]).abs() < 1e-5);
        assert!(near(0, [0.0, -3.406404, 5.979507]), "{:?}", m.positions[0]);
        assert_eq!(by(2, true), 4);
        assert!(m.positions[33][0] < -4.4 && m.positions[263][0] > 4.4);
    }

    #[test]
    fn bad_meshes_name_the_line() {
        let p = Path::new("bad.obj");
        let err = |t: &str| Mesh::parse(t, p, VAxis::Up).unwrap_err().to_string();
        let e = err("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
        assert!(e.contains("texture coordinates"), "{e}");
        let e = err("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2/1 4/1\n");
        assert!(e.contains("line 5") && e.contains("4/1"), "{e}");
        let e = err("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2/1 3/2\n");
        assert!(
            e.contains("line 5") && e.contains("texture coordinate"),
            "{e}"
        );
        let e = err("v 0 0 0\nv nan 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2/1 3/1\n");
        assert!(e.contains("line 2") && e.contains("finite"), "{e}");
    }
}
