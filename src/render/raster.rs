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
#[derive(Debug, Clone, Default)]
pub struct Fragments {
    pub side: usize,
    /// Triangle index per sample; `NONE` where no triangle covers it.
    pub tri: Vec<u32>,
    /// Perspective-correct barycentrics of the triangle's three corners, where `tri` is not
    /// `NONE` (elsewhere zero from [`rasterize`], whatever was there from [`rasterize_into`]).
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
    let mut f = Fragments::empty();
    rasterize_into(&mut f, verts, tris, side, perspective);
    f
}

impl Fragments {
    /// No samples yet: buffers for [`rasterize_into`] to fill.
    pub fn empty() -> Self {
        Fragments {
            side: 0,
            tri: Vec::new(),
            bary: Vec::new(),
            depth: Vec::new(),
        }
    }

    /// Every sample uncovered, at `side`² samples, reusing the buffers.
    fn clear(&mut self, side: usize) {
        let n = side * side;
        self.side = side;
        self.tri.clear();
        self.tri.resize(n, NONE);
        // Read only where a triangle covers the sample: kept, not cleared.
        self.bary.resize(n, [0.0; 3]);
        self.depth.clear();
        self.depth.resize(n, f64::INFINITY);
    }
}

/// [`rasterize`] into `f`'s buffers (a video renders every frame into the same ones).
pub fn rasterize_into(
    f: &mut Fragments,
    verts: &[Projected],
    tris: &[[usize; 3]],
    side: usize,
    perspective: bool,
) {
    f.clear(side);
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked above).
        unsafe { rasterize_avx2(f, verts, tris, perspective) };
        return;
    }
    triangles::<false>(f, verts, tris, perspective);
}

/// [`triangles`] compiled for AVX2: the inside test four samples at a time.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn rasterize_avx2(f: &mut Fragments, verts: &[Projected], tris: &[[usize; 3]], perspective: bool) {
    triangles::<true>(f, verts, tris, perspective);
}

/// One triangle's edge functions on one row of samples: edge i's function at sample x is
/// `row[i] − dy[i]·(x + ½ − ax[i])`, the barycentric `w[i] / area`.
struct RowSetup {
    row: [f64; 3],
    dy: [f64; 3],
    ax: [f64; 3],
    owns: [bool; 3],
    area: f64,
    /// The corners' depths, and whether barycentrics are perspective-corrected by them.
    d: [f64; 3],
    perspective: bool,
}

/// Samples x … x + 3 of a row: which pass the inside test (bits; a sample on an edge only
/// where the edge owns it) and, for those, the barycentrics and depth.
struct Chunk {
    bits: u32,
    b: [[f64; 4]; 3],
    depth: [f64; 4],
}

impl RowSetup {
    /// Sample `sx`'s edge functions, barycentrics and depth, or None outside.
    #[inline(always)]
    fn one(&self, sx: f64) -> Option<([f64; 3], f64)> {
        let w = [0, 1, 2].map(|i| self.row[i] - self.dy[i] * (sx - self.ax[i]));
        if (0..3).any(|i| w[i] < 0.0 || (w[i] == 0.0 && !self.owns[i])) {
            return None;
        }
        let (l, d) = (w.map(|e| e / self.area), self.d);
        Some(if self.perspective {
            let q = [l[0] / d[0], l[1] / d[1], l[2] / d[2]];
            let sum = q[0] + q[1] + q[2];
            (q.map(|x| x / sum), 1.0 / sum)
        } else {
            (l, l[0] * d[0] + l[1] * d[1] + l[2] * d[2])
        })
    }

    #[inline(always)]
    fn chunk<const SIMD: bool>(&self, x: usize) -> Chunk {
        #[cfg(target_arch = "x86_64")]
        if SIMD {
            // SAFETY: SIMD is true only inside `rasterize_avx2`, on a CPU with AVX2.
            return unsafe { self.chunk_avx2(x) };
        }
        let mut c = Chunk {
            bits: 0,
            b: [[0.0; 4]; 3],
            depth: [0.0; 4],
        };
        for lane in 0..4 {
            if let Some((b, depth)) = self.one((x + lane) as f64 + 0.5) {
                c.bits |= 1 << lane;
                for (cb, bi) in c.b.iter_mut().zip(b) {
                    cb[lane] = bi;
                }
                c.depth[lane] = depth;
            }
        }
        c
    }

    /// [`RowSetup::chunk`] four lanes at a time: the same operations in the same order.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    fn chunk_avx2(&self, x: usize) -> Chunk {
        use std::arch::x86_64::*;
        let lanes = |v: __m256d| {
            let mut a = [0f64; 4];
            // SAFETY: four f64s.
            unsafe { _mm256_storeu_pd(a.as_mut_ptr(), v) };
            a
        };
        let x = x as f64;
        let sx = _mm256_set_pd(x + 3.0 + 0.5, x + 2.0 + 0.5, x + 1.0 + 0.5, x + 0.5);
        let zero = _mm256_setzero_pd();
        let mut outside = zero;
        let mut w = [zero; 3];
        for (i, wi) in w.iter_mut().enumerate() {
            *wi = _mm256_sub_pd(
                _mm256_set1_pd(self.row[i]),
                _mm256_mul_pd(
                    _mm256_set1_pd(self.dy[i]),
                    _mm256_sub_pd(sx, _mm256_set1_pd(self.ax[i])),
                ),
            );
            outside = _mm256_or_pd(outside, _mm256_cmp_pd::<_CMP_LT_OQ>(*wi, zero));
            if !self.owns[i] {
                outside = _mm256_or_pd(outside, _mm256_cmp_pd::<_CMP_EQ_OQ>(*wi, zero));
            }
        }
        let bits = !(_mm256_movemask_pd(outside) as u32) & 0xf;
        if bits == 0 {
            return Chunk {
                bits,
                b: [[0.0; 4]; 3],
                depth: [0.0; 4],
            };
        }
        // The barycentrics only for a chunk with a sample inside.
        let l = w.map(|wi| _mm256_div_pd(wi, _mm256_set1_pd(self.area)));
        let d = self.d.map(|v| _mm256_set1_pd(v));
        let (b, depth) = if self.perspective {
            let q = [0, 1, 2].map(|i| _mm256_div_pd(l[i], d[i]));
            let sum = _mm256_add_pd(_mm256_add_pd(q[0], q[1]), q[2]);
            (
                q.map(|v| _mm256_div_pd(v, sum)),
                _mm256_div_pd(_mm256_set1_pd(1.0), sum),
            )
        } else {
            let depth = _mm256_add_pd(
                _mm256_add_pd(_mm256_mul_pd(l[0], d[0]), _mm256_mul_pd(l[1], d[1])),
                _mm256_mul_pd(l[2], d[2]),
            );
            (l, depth)
        };
        Chunk {
            bits,
            b: b.map(lanes),
            depth: lanes(depth),
        }
    }
}

/// Rasterise every triangle into `f` (cleared to `side`²).
#[inline(always)]
fn triangles<const SIMD: bool>(
    f: &mut Fragments,
    verts: &[Projected],
    tris: &[[usize; 3]],
    perspective: bool,
) {
    let side = f.side;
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
        // The samples (i + 0.5) within the corners' extent: lo ≤ i + 0.5 ≤ hi.
        let clamp = |v: f64| v.clamp(0.0, side as f64) as usize;
        let (x0, x1) = (
            clamp((lo_x - 0.5).ceil()),
            clamp((hi_x - 0.5).floor() + 1.0),
        );
        let (y0, y1) = (
            clamp((lo_y - 0.5).ceil()),
            clamp((hi_y - 0.5).floor() + 1.0),
        );
        // Edge i is opposite corner i.
        let edges = [(p[1], p[2]), (p[2], p[0]), (p[0], p[1])];
        let owns = edges.map(|(a, b)| owns_boundary(a, b));
        // `edge` split into its row term and its column term, the same operations in the same
        // order: the row term once per row.
        let dy = edges.map(|(a, b)| b.1 - a.1);
        let ax = edges.map(|(a, _)| a.0);
        for yi in y0..y1 {
            let sy = yi as f64 + 0.5;
            let row = edges.map(|(a, b)| (b.0 - a.0) * (sy - a.1));
            let setup = RowSetup {
                row,
                dy,
                ax,
                owns,
                area,
                d,
                perspective,
            };
            for x4 in (x0..x1).step_by(4) {
                let mut c = setup.chunk::<SIMD>(x4);
                if x1 - x4 < 4 {
                    c.bits &= (1 << (x1 - x4)) - 1;
                }
                while c.bits != 0 {
                    let lane = c.bits.trailing_zeros() as usize;
                    c.bits &= c.bits - 1;
                    let k = yi * side + x4 + lane;
                    if c.depth[lane] < f.depth[k] {
                        f.depth[k] = c.depth[lane];
                        f.tri[k] = t as u32;
                        let mut out = [0.0; 3];
                        for i in 0..3 {
                            out[order[i]] = c.b[i][lane];
                        }
                        f.bary[k] = out;
                    }
                }
            }
        }
    }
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
    fn the_avx2_path_rasterises_as_the_scalar_one_bit_for_bit() {
        // A fan of thin, large, tiny and edge-sharing triangles at awkward positions.
        let mut v = Vec::new();
        let mut tris = Vec::new();
        for k in 0..60 {
            let (a, r) = (k as f64 * 0.7, 3.0 + (k % 7) as f64 * 4.3);
            let c = (32.0 + 10.0 * a.cos(), 32.0 + 10.0 * a.sin());
            v.push(pv(c.0, c.1, 1.0 + 0.01 * k as f64));
            v.push(pv(
                c.0 + r * (a + 2.0).cos(),
                c.1 + r * (a + 2.0).sin(),
                2.0,
            ));
            v.push(pv(
                c.0 + r * (a + 4.1).cos(),
                c.1 + 0.5 * (k % 3) as f64,
                1.5,
            ));
            tris.push([3 * k, 3 * k + 1, 3 * k + 2]);
        }
        v.push(pv(4.0, 4.0, 1.0));
        v.push(pv(24.0, 4.0, 1.0));
        v.push(pv(24.0, 24.0, 1.0));
        v.push(pv(4.0, 24.0, 1.0));
        let m = v.len();
        tris.push([m - 4, m - 3, m - 2]);
        tris.push([m - 4, m - 2, m - 1]);
        for perspective in [false, true] {
            let fast = rasterize(&v, &tris, 64, perspective);
            let mut slow = Fragments::empty();
            slow.clear(64);
            triangles::<false>(&mut slow, &v, &tris, perspective);
            assert_eq!(fast.tri, slow.tri);
            let bits = |f: &Fragments| {
                (f.bary.iter().flatten().chain(&f.depth))
                    .map(|x| x.to_bits())
                    .collect::<Vec<_>>()
            };
            assert_eq!(bits(&fast), bits(&slow));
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
