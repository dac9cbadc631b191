//! The 3×3×3 convolution (stride 1, zero padding 1, one group) of clips `[B, C, T, H, W]` on
//! the direct kernels (`direct`), forward and both gradients. Output frame `t` reads input
//! frames `t − 1, t, t + 1`; with the clip copied once as zero-bordered frames `[B][T + 2][C]`
//! (a zero frame at each end), those three frames are `3·C` consecutive planes, so each output
//! frame is one 2D 3×3 correlation with `3·C` input channels: one pass over the output instead
//! of three 2D convolutions summed, and no copies between frames-first and channels-first
//! layouts. The input gradient is the same correlation of the output gradient's padded frames
//! with the kernel flipped in all three axes, and the weight gradient sums the 2D kernel's
//! per-frame products over frames in fixed chunks, then in chunk order, so results do not
//! depend on the thread count.

use rayon::prelude::*;

use super::direct::{self, Geo, OB, T as TILE};

/// The shapes of one convolution: `x` `[batch, c_in, t, h, w]`, weight `[c_out, c_in, 3, 3, 3]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Dims3 {
    pub batch: usize,
    pub c_in: usize,
    pub c_out: usize,
    pub t: usize,
    pub h: usize,
    pub w: usize,
}

impl Dims3 {
    fn hw(&self) -> usize {
        self.h * self.w
    }
    pub fn x_len(&self) -> usize {
        self.batch * self.c_in * self.t * self.hw()
    }
    pub fn y_len(&self) -> usize {
        self.batch * self.c_out * self.t * self.hw()
    }
    pub fn w_len(&self) -> usize {
        self.c_out * self.c_in * 27
    }
}

/// Whether this CPU runs these kernels (AVX-512, or AVX2 + FMA).
pub fn available() -> bool {
    direct::available()
}

/// Output positions per band: every block of output channels runs over one band before the
/// next, so the band's input planes stay in cache.
const BAND: usize = 8 * TILE;

/// Frames summed into one partial weight gradient.
const FRAMES: usize = 8;

/// `x` `[batch][c][t][h·w]` as zero-bordered frames `[batch][t + 2][c][stride]`, a zero frame
/// at each end of every clip.
fn frames(x: &[f32], batch: usize, c: usize, t: usize, g: &Geo) -> Vec<f32> {
    let plane = g.h * g.w;
    let mut out = vec![0.0f32; batch * (t + 2) * c * g.stride];
    out.par_chunks_mut(c * g.stride)
        .enumerate()
        .for_each(|(i, dst)| {
            let (b, s) = (i / (t + 2), i % (t + 2));
            if s == 0 || s == t + 1 {
                return;
            }
            for (ch, d) in dst.chunks_mut(g.stride).enumerate() {
                let src = &x[((b * c + ch) * t + s - 1) * plane..][..plane];
                for y in 0..g.h {
                    let at = (y + 1) * g.wp + 1;
                    d[at..at + g.w].copy_from_slice(&src[y * g.w..(y + 1) * g.w]);
                }
            }
        });
    out
}

/// A pointer to the output that parallel tasks share, each writing only its own frames.
#[derive(Clone, Copy)]
struct Out(*mut f32);
// SAFETY: tasks write disjoint ranges (see `correlate3`), and the vector outlives them.
unsafe impl Send for Out {}
unsafe impl Sync for Out {}

impl Out {
    /// # Safety
    /// `at + len` within the vector, and no other task touches that range.
    unsafe fn slice<'a>(self, at: usize, len: usize) -> &'a mut [f32] {
        unsafe { std::slice::from_raw_parts_mut(self.0.add(at), len) }
    }
}

/// `y[b][o][s] = bias[o] + Σ_{c < 3·n_in} Σ_tap w · padded[b][s..s + 3][c]` shifted by the
/// tap, into `[batch][n_out][t][h·w]`; `w` packed by `direct::pack` for `3·n_in` channels.
#[allow(clippy::too_many_arguments)]
fn correlate3(
    padded: &[f32],
    n_in: usize,
    n_out: usize,
    batch: usize,
    t: usize,
    g: &Geo,
    w: &[f32],
    bias: Option<&[f32]>,
) -> Vec<f32> {
    let (hw, c3) = (g.h * g.w, 3 * n_in);
    let blocks = n_out.div_ceil(OB);
    let per_block = c3 * 9 * OB;
    let mut y = vec![0.0f32; batch * n_out * t * hw];
    let out = Out(y.as_mut_ptr());
    (0..batch * t).into_par_iter().for_each_init(
        || vec![0.0f32; blocks * OB * g.len],
        |buf, i| {
            let (b, s) = (i / t, i % t);
            let xb = &padded[(b * (t + 2) + s) * n_in * g.stride..][..c3 * g.stride];
            let mut t0 = 0;
            while t0 < g.len {
                let t1 = (t0 + BAND).min(g.len);
                for (ob, ys) in buf.chunks_mut(OB * g.len).enumerate() {
                    let wb = &w[ob * per_block..(ob + 1) * per_block];
                    // SAFETY: `available()` was checked by the caller; `xb` holds 3·n_in
                    // planes, `wb` one packed block, `ys` OB rows of `len`; the band is
                    // whole tiles inside `len`.
                    unsafe { direct::block_any(xb, c3, g, wb, ys, t0..t1) };
                }
                t0 = t1;
            }
            for o in 0..n_out {
                let bo = bias.map_or(0.0, |b| b[o]);
                let src = &buf[o * g.len..];
                // SAFETY: frame s of channel o of clip b: task (b, s) alone writes it.
                let dst = unsafe { out.slice(((b * n_out + o) * t + s) * hw, hw) };
                for y in 0..g.h {
                    let row = &src[y * g.wp..y * g.wp + g.w];
                    for (d, v) in dst[y * g.w..(y + 1) * g.w].iter_mut().zip(row) {
                        *d = v + bo;
                    }
                }
            }
        },
    );
    y
}

fn check(d: &Dims3, x: &[f32], weight: &[f32]) {
    assert!(
        available(),
        "conv3d: this CPU has neither AVX-512F nor AVX2 + FMA"
    );
    assert_eq!(x.len(), d.x_len(), "conv3d: input length");
    assert_eq!(weight.len(), d.w_len(), "conv3d: weight length");
}

/// `y = conv3d(x, weight) + bias`, `[batch, c_out, t, h, w]`. The caller checks `available()`.
pub fn forward(d: &Dims3, x: &[f32], weight: &[f32], bias: Option<&[f32]>) -> Vec<f32> {
    check(d, x, weight);
    if d.y_len() == 0 {
        return vec![0.0; d.y_len()];
    }
    let g = Geo::new(d.h, d.w);
    let c = d.c_in;
    let padded = frames(x, d.batch, c, d.t, &g);
    // Channel dt·C + c of the three frames is weight tap dt of input channel c.
    let w = direct::pack(d.c_out, 3 * c, |o, ci, tap| {
        weight[((o * c + ci % c) * 3 + ci / c) * 9 + tap]
    });
    correlate3(&padded, c, d.c_out, d.batch, d.t, &g, &w, bias)
}

/// The input gradient: the output gradient's frames correlated with the kernel flipped in
/// time and space and transposed. Padded frame `s + j` is output frame `s + j − 1`, which read
/// input frame `s` through temporal tap `2 − j`.
fn input_grad(d: &Dims3, weight: &[f32], dy: &[f32]) -> Vec<f32> {
    let g = Geo::new(d.h, d.w);
    let (c, o_n) = (d.c_in, d.c_out);
    let padded = frames(dy, d.batch, o_n, d.t, &g);
    let w = direct::pack(c, 3 * o_n, |ci, oj, tap| {
        let (j, o) = (oj / o_n, oj % o_n);
        weight[((o * c + ci) * 3 + 2 - j) * 9 + 8 - tap]
    });
    correlate3(&padded, o_n, c, d.batch, d.t, &g, &w, None)
}

/// The weight gradient, `[c_out, c_in, 3, 3, 3]`.
fn weight_grad(d: &Dims3, x: &[f32], dy: &[f32]) -> Vec<f32> {
    let g = Geo::new(d.h, d.w);
    let (c, o_n, t, hw) = (d.c_in, d.c_out, d.t, d.hw());
    let padded = frames(x, d.batch, c, t, &g);
    let blocks = o_n.div_ceil(OB);
    let per_block = OB * 3 * c * 9;
    let n_frames = d.batch * t;
    let partials: Vec<Vec<f32>> = (0..n_frames.div_ceil(FRAMES))
        .into_par_iter()
        .map(|k| {
            let mut dw = vec![0.0f32; blocks * per_block];
            // Zero at the thrown-away border positions, which no frame overwrites.
            let mut dyp = vec![0.0f32; blocks * OB * g.len];
            for i in k * FRAMES..((k + 1) * FRAMES).min(n_frames) {
                let (b, s) = (i / t, i % t);
                for (o, row) in dyp.chunks_mut(g.len).take(o_n).enumerate() {
                    let plane = &dy[((b * o_n + o) * t + s) * hw..][..hw];
                    for y in 0..g.h {
                        row[y * g.wp..y * g.wp + g.w]
                            .copy_from_slice(&plane[y * g.w..(y + 1) * g.w]);
                    }
                }
                let xb = &padded[(b * (t + 2) + s) * c * g.stride..][..3 * c * g.stride];
                for (ob, dwb) in dw.chunks_mut(per_block).enumerate() {
                    let rows = &dyp[ob * OB * g.len..(ob + 1) * OB * g.len];
                    // SAFETY: `available()` was checked by the caller; `rows` holds OB rows of
                    // `len`, `xb` 3·c planes, `dwb` OB · 3·c · 9 values.
                    unsafe { direct::weight_block_any(rows, xb, 3 * c, &g, dwb) };
                }
            }
            dw
        })
        .collect();
    let mut parts = partials.into_iter();
    let mut sum = parts
        .next()
        .unwrap_or_else(|| vec![0.0; blocks * per_block]);
    for p in parts {
        sum.iter_mut().zip(&p).for_each(|(a, b)| *a += b);
    }
    // From [o][dt·C + c][tap] to [o][c][dt][tap].
    let mut dw = vec![0.0f32; d.w_len()];
    for o in 0..o_n {
        for dt in 0..3 {
            for cc in 0..c {
                let src = &sum[((o * 3 + dt) * c + cc) * 9..][..9];
                dw[((o * c + cc) * 3 + dt) * 9..][..9].copy_from_slice(src);
            }
        }
    }
    dw
}

/// The gradients of `sum(dy · conv3d(x, weight))` to the weight and the bias, and to `x` when
/// `input_grad` (else empty). The caller checks `available()`.
pub fn backward(
    d: &Dims3,
    x: &[f32],
    weight: &[f32],
    dy: &[f32],
    input_grad: bool,
) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    check(d, x, weight);
    assert_eq!(dy.len(), d.y_len(), "conv3d: output gradient length");
    if d.y_len() == 0 || d.c_in == 0 {
        let dx = if input_grad {
            vec![0.0; d.x_len()]
        } else {
            Vec::new()
        };
        return (dx, vec![0.0; d.w_len()], vec![0.0; d.c_out]);
    }
    let dx = if input_grad {
        self::input_grad(d, weight, dy)
    } else {
        Vec::new()
    };
    let dw = weight_grad(d, x, dy);
    let mut db = vec![0.0f32; d.c_out];
    for clip in dy.chunks(d.c_out * d.t * d.hw()) {
        super::conv::add_bias_grad(&mut db, clip, d.t * d.hw());
    }
    (dx, dw, db)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The definition, one output at a time, in f64.
    fn naive(d: &Dims3, x: &[f32], wt: &[f32], bias: &[f32]) -> Vec<f32> {
        let (t, h, w) = (d.t as isize, d.h as isize, d.w as isize);
        let at = |b: usize, c: usize, n: usize, z: isize, y: isize, xx: isize| {
            (((b * n + c) as isize * t + z) * h + y) * w + xx
        };
        let mut out = vec![0.0f32; d.y_len()];
        for b in 0..d.batch {
            for o in 0..d.c_out {
                for z in 0..t {
                    for y in 0..h {
                        for xx in 0..w {
                            let mut s = bias[o] as f64;
                            for c in 0..d.c_in {
                                for k in 0..27 {
                                    let (iz, iy, ix) =
                                        (z + k / 9 - 1, y + k / 3 % 3 - 1, xx + k % 3 - 1);
                                    if iz < 0 || iy < 0 || ix < 0 || iz >= t || iy >= h || ix >= w {
                                        continue;
                                    }
                                    let wi = (o * d.c_in + c) * 27 + k as usize;
                                    s += x[at(b, c, d.c_in, iz, iy, ix) as usize] as f64
                                        * wt[wi] as f64;
                                }
                            }
                            out[at(b, o, d.c_out, z, y, xx) as usize] = s as f32;
                        }
                    }
                }
            }
        }
        out
    }

    use crate::learn::kernels::test_values::{dot, values};

    /// Forward against the definition; each gradient as the adjoint of its linear map
    /// (⟨dy, J·v⟩ = ⟨Jᵀ·dy, v⟩), on shapes with partial channel blocks, one frame, one pixel
    /// and more frames than a weight-gradient chunk.
    #[test]
    fn forward_matches_the_definition_and_backward_is_its_adjoint() {
        if !available() {
            return;
        }
        for d in [
            Dims3 {
                batch: 2,
                c_in: 3,
                c_out: 5,
                t: 4,
                h: 5,
                w: 6,
            },
            Dims3 {
                batch: 1,
                c_in: 1,
                c_out: 1,
                t: 1,
                h: 1,
                w: 1,
            },
            Dims3 {
                batch: 2,
                c_in: 9,
                c_out: 17,
                t: 11,
                h: 7,
                w: 3,
            },
            Dims3 {
                batch: 1,
                c_in: 2,
                c_out: 8,
                t: 3,
                h: 19,
                w: 21,
            },
        ] {
            let (x, wt, bias) = (
                values(d.x_len(), 1),
                values(d.w_len(), 2),
                values(d.c_out, 3),
            );
            let y = forward(&d, &x, &wt, Some(&bias));
            let want = naive(&d, &x, &wt, &bias);
            let err = y
                .iter()
                .zip(&want)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f32::max);
            assert!(err < 1e-5, "{d:?}: forward off by {err}");
            let dy = values(d.y_len(), 4);
            let (gx, gw, gb) = backward(&d, &x, &wt, &dy, true);
            let zeros = vec![0.0; d.c_out];
            let vx = values(d.x_len(), 5);
            let lhs = dot(&dy, &naive(&d, &vx, &wt, &zeros));
            assert!(
                (lhs - dot(&gx, &vx)).abs() < 1e-4 * (1.0 + lhs.abs()),
                "{d:?}: dx"
            );
            let vw = values(d.w_len(), 6);
            let lhs = dot(&dy, &naive(&d, &x, &vw, &zeros));
            assert!(
                (lhs - dot(&gw, &vw)).abs() < 1e-4 * (1.0 + lhs.abs()),
                "{d:?}: dw"
            );
            let vb = values(d.c_out, 7);
            let lhs = dot(
                &dy,
                &naive(&d, &vec![0.0; d.x_len()], &vec![0.0; d.w_len()], &vb),
            );
            assert!(
                (lhs - dot(&gb, &vb)).abs() < 1e-4 * (1.0 + lhs.abs()),
                "{d:?}: db"
            );
            let (no_dx, ..) = backward(&d, &x, &wt, &dy, false);
            assert!(no_dx.is_empty());
        }
    }
}
