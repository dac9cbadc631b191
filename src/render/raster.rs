//! A z-buffer rasteriser, deferred as PyTorch3D and nvdiffrast are built: per sample it keeps
//! the nearest triangle, its perspective-correct barycentrics and its depth; shading comes
//! after, from those buffers alone.
//!
//! Screen space: x to the right and y downward in pixels, the sample of pixel (i, j) at
//! (i + 0.5, j + 0.5) (with supersampling s, at (i + (a + 0.5)/s, j + (b + 0.5)/s)). A sample
//! exactly on an edge shared by two triangles belongs to one of them (a top-left rule), so a
//! closed surface renders without cracks or double cover.

/// A projected vertex: screen position (pixels) and view depth (distance along the view axis,
/// smaller is nearer; > 0 for a perspective camera).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Projected {
    pub x: f64,
    pub y: f64,
    pub depth: f64,
}

/// The rasteriser's buffers, `side`² samples, row-major.
#[derive(Debug, Clone)]
pub struct Fragments {
    pub side: usize,
    /// Triangle index per sample; `NONE` where no triangle covers it.
    pub tri: Vec<u32>,
    /// Perspective-correct barycentrics of the triangle's three corners.
    pub bary: Vec<[f64; 3]>,
    pub depth: Vec<f64>,
}

pub const NONE: u32 = u32::MAX;

/// Edge function: twice the signed area of (a, b, p).
fn edge(a: (f64, f64), b: (f64, f64), p: (f64, f64)) -> f64 {
    (b.0 - a.0) * (p.1 - a.1) - (b.1 - a.1) * (p.0 - a.0)
}

/// Whether an edge a → b of a triangle oriented so that inside is positive owns samples lying
/// exactly on it: a top-left rule (top: horizontal with the inside below; left: going up).
fn owns_boundary(a: (f64, f64), b: (f64, f64)) -> bool {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    dy < 0.0 || (dy == 0.0 && dx > 0.0)
}

/// Rasterise `tris` of `verts` at `side`² samples (`side` = frame size × supersampling; the
/// vertices in that sample grid's pixel units). `perspective`: barycentrics corrected by the
/// corner depths (else affine, as for an orthographic camera). Triangles of zero area, with a
/// non-finite corner, or (perspective) with a corner at or behind the camera are skipped.
pub fn rasterize(
    verts: &[Projected],
    tris: &[[usize; 3]],
    side: usize,
    perspective: bool,
) -> Fragments {
    let mut f = Fragments {
        side,
        tri: vec![NONE; side * side],
        bary: vec![[0.0; 3]; side * side],
        depth: vec![f64::INFINITY; side * side],
    };
    for (t, ix) in tris.iter().enumerate() {
        let v = [verts[ix[0]], verts[ix[1]], verts[ix[2]]];
        if v.iter()
            .any(|p| !(p.x.is_finite() && p.y.is_finite() && p.depth.is_finite()))
            || (perspective && v.iter().any(|p| p.depth <= 1e-9))
        {
            continue;
        }
        let mut p = [(v[0].x, v[0].y), (v[1].x, v[1].y), (v[2].x, v[2].y)];
        let mut d = [v[0].depth, v[1].depth, v[2].depth];
        let mut order = [0usize, 1, 2];
        let area = edge(p[0], p[1], p[2]);
        if area.is_nan() || area.abs() <= 1e-12 {
            continue;
        }
        if area < 0.0 {
            // Orient so that inside is positive; remember which corner is which.
            p.swap(1, 2);
            d.swap(1, 2);
            order.swap(1, 2);
        }
        let area = area.abs();
        let lo_x = p.iter().map(|q| q.0).fold(f64::INFINITY, f64::min);
        let hi_x = p.iter().map(|q| q.0).fold(f64::NEG_INFINITY, f64::max);
        let lo_y = p.iter().map(|q| q.1).fold(f64::INFINITY, f64::min);
        let hi_y = p.iter().map(|q| q.1).fold(f64::NEG_INFINITY, f64::max);
        let clamp = |v: f64| v.clamp(0.0, side as f64) as usize;
        let (x0, x1) = (clamp((lo_x - 0.5).floor()), clamp((hi_x + 0.5).ceil()));
        let (y0, y1) = (clamp((lo_y - 0.5).floor()), clamp((hi_y + 0.5).ceil()));
        // Edge i is opposite corner i.
        let edges = [(p[1], p[2]), (p[2], p[0]), (p[0], p[1])];
        let owns = edges.map(|(a, b)| owns_boundary(a, b));
        // `edge` split into its row term and its column term, the same operations in the same
        // order: the row term once per row.
        let dy = edges.map(|(a, b)| b.1 - a.1);
        for yi in y0..y1 {
            let sy = yi as f64 + 0.5;
            let row = edges.map(|(a, b)| (b.0 - a.0) * (sy - a.1));
            for xi in x0..x1 {
                let sx = xi as f64 + 0.5;
                let w = [0, 1, 2].map(|i| row[i] - dy[i] * (sx - edges[i].0.0));
                if (0..3).any(|i| w[i] < 0.0 || (w[i] == 0.0 && !owns[i])) {
                    continue;
                }
                let l = w.map(|e| e / area);
                let (b, depth) = if perspective {
                    let q = [l[0] / d[0], l[1] / d[1], l[2] / d[2]];
                    let sum = q[0] + q[1] + q[2];
                    (q.map(|x| x / sum), 1.0 / sum)
                } else {
                    (l, l[0] * d[0] + l[1] * d[1] + l[2] * d[2])
                };
                let k = yi * side + xi;
                if depth < f.depth[k] {
                    f.depth[k] = depth;
                    f.tri[k] = t as u32;
                    let mut out = [0.0; 3];
                    for i in 0..3 {
                        out[order[i]] = b[i];
                    }
                    f.bary[k] = out;
                }
            }
        }
    }
    f
}

/// A UV map's texels, `n`² (texel (x, y) is UV ((x + ½)/n, (y + ½)/n)): which of `uv_tris`
/// covers each, with its barycentrics (the UV triangles rasterised, affine).
pub fn rasterize_uv(uvs: &[[f64; 2]], uv_tris: &[[usize; 3]], n: usize) -> Fragments {
    let verts: Vec<Projected> = uvs
        .iter()
        .map(|t| Projected {
            x: t[0] * n as f64,
            y: t[1] * n as f64,
            depth: 1.0,
        })
        .collect();
    rasterize(&verts, uv_tris, n, false)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pv(x: f64, y: f64, depth: f64) -> Projected {
        Projected { x, y, depth }
    }

    #[test]
    fn a_triangle_covers_its_area_and_a_shared_edge_is_covered_once() {
        // Two triangles splitting a 20 × 20 square along its diagonal, at integer corners
        // (so many samples lie exactly on the diagonal).
        let v = [
            pv(4.0, 4.0, 1.0),
            pv(24.0, 4.0, 1.0),
            pv(24.0, 24.0, 1.0),
            pv(4.0, 24.0, 1.0),
        ];
        let f = rasterize(&v, &[[0, 1, 2], [0, 2, 3]], 32, false);
        let covered = f.tri.iter().filter(|&&t| t != NONE).count();
        assert_eq!(covered, 400, "the square's area, each sample once");
        let first = f.tri.iter().filter(|&&t| t == 0).count();
        assert!((first as f64 - 200.0).abs() <= 20.0, "{first}");
    }

    #[test]
    fn nearer_triangles_win_whatever_the_order() {
        let v = [
            pv(0.0, 0.0, 5.0),
            pv(16.0, 0.0, 5.0),
            pv(0.0, 16.0, 5.0),
            pv(0.0, 0.0, 2.0),
            pv(16.0, 0.0, 2.0),
            pv(0.0, 16.0, 2.0),
        ];
        for tris in [[[0, 1, 2], [3, 4, 5]], [[3, 4, 5], [0, 1, 2]]] {
            let f = rasterize(&v, &tris, 16, false);
            let near = tris.iter().position(|t| t[0] == 3).unwrap() as u32;
            assert_eq!(f.tri[16 + 1], near);
            assert!((f.depth[16 + 1] - 2.0).abs() < 1e-12);
        }
    }

    #[test]
    fn degenerate_and_non_finite_triangles_are_skipped() {
        let v = [
            pv(1.0, 1.0, 1.0),
            pv(5.0, 5.0, 1.0),
            pv(9.0, 9.0, 1.0),
            pv(f64::NAN, 0.0, 1.0),
        ];
        let f = rasterize(&v, &[[0, 1, 2], [0, 1, 3]], 12, true);
        assert!(f.tri.iter().all(|&t| t == NONE));
    }
}
