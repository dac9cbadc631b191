//! The direct 3×3 convolution for x86-64 CPUs with AVX-512 or AVX2 + FMA: no im2col matrix
//! and no GEMM packing. Each input plane is copied once into a zero-bordered plane `(h+2)·(w+2)` wide, so
//! an output at flat position `p = y·(w+2) + x` reads tap (ky, kx) at `p + ky·(w+2) + kx`: the
//! two border columns of each output row are computed and thrown away. A block of 8 output
//! channels × 32 positions stays in 16 vector registers while the input channels and taps
//! stream past; the weight gradient keeps 8 channels × 3 taps of one kernel row in registers.
//! With AVX2 (16 registers of 8 lanes) the same blocks run as two halves of 4 channels × 16
//! positions, and the weight gradient as two halves of 4 channels × 3 taps. Each output of the
//! forward pass and of the input gradient is the same chain of fused multiply-adds on either
//! instruction set, so the two agree to the bit; the weight gradient's lane sums differ in
//! order. Every output is summed in a fixed order, so results do not depend on the thread count.

use std::arch::x86_64::*;
use std::ops::Range;

use rayon::prelude::*;

use super::conv::Dims;

/// Output channels per register block.
pub(super) const OB: usize = 8;
/// Positions per tile: two 16-lane vectors.
pub(super) const T: usize = 32;

/// Whether this CPU runs the direct kernels.
pub fn available() -> bool {
    avx512() || avx2()
}

fn avx512() -> bool {
    std::arch::is_x86_feature_detected!("avx512f")
}

fn avx2() -> bool {
    std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
}

/// `block` on whichever instruction set this CPU has, for the output positions `tiles` (a
/// range of whole tiles: multiples of `T`, the end at most `g.len`).
///
/// # Safety
/// `available()`; sizes as `block` needs.
pub(super) unsafe fn block_any(
    xpad: &[f32],
    c_in: usize,
    g: &Geo,
    w: &[f32],
    out: &mut [f32],
    tiles: Range<usize>,
) {
    debug_assert!(tiles.start.is_multiple_of(T) && tiles.end.is_multiple_of(T));
    debug_assert!(tiles.end <= g.len);
    if avx512() {
        unsafe { block(xpad, c_in, g, w, out, tiles) }
    } else {
        unsafe { block_avx2(xpad, c_in, g, w, out, tiles) }
    }
}

/// `weight_block` on whichever instruction set this CPU has.
///
/// # Safety
/// `available()`; sizes as `weight_block` needs.
pub(super) unsafe fn weight_block_any(
    dyp: &[f32],
    xpad: &[f32],
    c_in: usize,
    g: &Geo,
    dw: &mut [f32],
) {
    if avx512() {
        unsafe { weight_block(dyp, xpad, c_in, g, dw) }
    } else {
        unsafe { weight_block_avx2(dyp, xpad, c_in, g, dw) }
    }
}

/// `block` with 8-lane vectors: per 16-position tile, output channels 0–3 then 4–7, each
/// half's 8 accumulators in registers.
///
/// # Safety
/// AVX2 and FMA must be available; sizes as `block` needs.
#[target_feature(enable = "avx2,fma")]
unsafe fn block_avx2(
    xpad: &[f32],
    c_in: usize,
    g: &Geo,
    w: &[f32],
    out: &mut [f32],
    tiles: Range<usize>,
) {
    const H: usize = OB / 2;
    debug_assert!(xpad.len() >= c_in * g.stride && w.len() >= c_in * 9 * OB);
    debug_assert!(out.len() >= OB * g.len);
    let (xp, wp, op) = (xpad.as_ptr(), w.as_ptr(), out.as_mut_ptr());
    let mut t = tiles.start;
    while t < tiles.end {
        for half in 0..2 {
            let mut acc = [_mm256_setzero_ps(); 2 * H];
            for c in 0..c_in {
                // SAFETY (all loads below): p + off ≤ len - 1 + 2·wp + 2 < stride, per plane.
                let xc = unsafe { xp.add(c * g.stride + t) };
                let wc = unsafe { wp.add(c * 9 * OB + half * H) };
                for tap in 0..9 {
                    let (x0, x1) = unsafe {
                        (
                            _mm256_loadu_ps(xc.add(g.off[tap])),
                            _mm256_loadu_ps(xc.add(g.off[tap] + 8)),
                        )
                    };
                    for o in 0..H {
                        let wv = _mm256_set1_ps(unsafe { *wc.add(tap * OB + o) });
                        acc[2 * o] = _mm256_fmadd_ps(wv, x0, acc[2 * o]);
                        acc[2 * o + 1] = _mm256_fmadd_ps(wv, x1, acc[2 * o + 1]);
                    }
                }
            }
            for o in 0..H {
                let at = (half * H + o) * g.len + t;
                unsafe {
                    _mm256_storeu_ps(op.add(at), acc[2 * o]);
                    _mm256_storeu_ps(op.add(at + 8), acc[2 * o + 1]);
                }
            }
        }
        t += 16;
    }
}

/// The padded geometry of one image.
#[derive(Clone, Copy)]
pub(super) struct Geo {
    pub(super) h: usize,
    pub(super) w: usize,
    /// Padded row width, w + 2.
    pub(super) wp: usize,
    /// Output positions computed per plane: h·wp rounded up to whole tiles.
    pub(super) len: usize,
    /// Length of one padded input plane: every tap of every tile reads inside it.
    pub(super) stride: usize,
    /// Flat offset of each tap (ky, kx).
    off: [usize; 9],
}

impl Geo {
    pub(super) fn new(h: usize, w: usize) -> Self {
        let wp = w + 2;
        let len = (h * wp).div_ceil(T) * T;
        let off = std::array::from_fn(|tap| (tap / 3) * wp + tap % 3);
        Geo {
            h,
            w,
            wp,
            len,
            stride: len + 2 * wp + 2,
            off,
        }
    }
}

/// `planes` (c × h·w) into `out` (c × stride), each framed by zeros.
pub(super) fn pad(planes: &[f32], c: usize, g: &Geo, out: &mut [f32]) {
    out.fill(0.0);
    for ch in 0..c {
        let src = &planes[ch * g.h * g.w..(ch + 1) * g.h * g.w];
        let dst = &mut out[ch * g.stride..(ch + 1) * g.stride];
        for y in 0..g.h {
            let at = (y + 1) * g.wp + 1;
            dst[at..at + g.w].copy_from_slice(&src[y * g.w..(y + 1) * g.w]);
        }
    }
}

/// Weights as `[block][c_in][tap][OB]`, zero for output channels past `n_out`.
pub(super) fn pack(
    n_out: usize,
    n_in: usize,
    get: impl Fn(usize, usize, usize) -> f32,
) -> Vec<f32> {
    let blocks = n_out.div_ceil(OB);
    let mut packed = vec![0.0f32; blocks * n_in * 9 * OB];
    for o in 0..n_out {
        for c in 0..n_in {
            for tap in 0..9 {
                packed[((o / OB * n_in + c) * 9 + tap) * OB + o % OB] = get(o, c, tap);
            }
        }
    }
    packed
}

/// `out[o·len + p] = Σ_c Σ_tap w[(c·9 + tap)·OB + o] · xpad[c·stride + p + off[tap]]` for
/// o < OB and p < len.
///
/// # Safety
/// AVX-512F must be available; `xpad` holds `c_in · stride` values, `w` `c_in · 9 · OB`, `out`
/// `OB · len`.
#[target_feature(enable = "avx512f")]
unsafe fn block(
    xpad: &[f32],
    c_in: usize,
    g: &Geo,
    w: &[f32],
    out: &mut [f32],
    tiles: Range<usize>,
) {
    debug_assert!(xpad.len() >= c_in * g.stride && w.len() >= c_in * 9 * OB);
    debug_assert!(out.len() >= OB * g.len);
    let (xp, wp, op) = (xpad.as_ptr(), w.as_ptr(), out.as_mut_ptr());
    let mut t = tiles.start;
    while t < tiles.end {
        let mut acc = [_mm512_setzero_ps(); 2 * OB];
        for c in 0..c_in {
            // SAFETY (all loads below): p + off ≤ len - 1 + 2·wp + 2 < stride, per plane.
            let xc = unsafe { xp.add(c * g.stride + t) };
            let wc = unsafe { wp.add(c * 9 * OB) };
            for tap in 0..9 {
                let (x0, x1) = unsafe {
                    (
                        _mm512_loadu_ps(xc.add(g.off[tap])),
                        _mm512_loadu_ps(xc.add(g.off[tap] + 16)),
                    )
                };
                for o in 0..OB {
                    let wv = _mm512_set1_ps(unsafe { *wc.add(tap * OB + o) });
                    acc[2 * o] = _mm512_fmadd_ps(wv, x0, acc[2 * o]);
                    acc[2 * o + 1] = _mm512_fmadd_ps(wv, x1, acc[2 * o + 1]);
                }
            }
        }
        for o in 0..OB {
            unsafe {
                _mm512_storeu_ps(op.add(o * g.len + t), acc[2 * o]);
                _mm512_storeu_ps(op.add(o * g.len + t + 16), acc[2 * o + 1]);
            }
        }
        t += T;
    }
}

/// The correlation of `input` (batch × n_in × h·w) with packed weights (`pack`) into
/// batch × n_out × h·w, plus `bias` per output channel.
fn correlate(
    input: &[f32],
    n_in: usize,
    n_out: usize,
    d: &Dims,
    w: &[f32],
    bias: Option<&[f32]>,
) -> Vec<f32> {
    let (g, hw) = (Geo::new(d.h, d.w), d.h * d.w);
    let mut padded = vec![0.0f32; d.batch * n_in * g.stride];
    padded
        .par_chunks_mut(n_in * g.stride)
        .zip(input.par_chunks(n_in * hw))
        .for_each(|(dst, src)| pad(src, n_in, &g, dst));
    let mut y = vec![0.0f32; d.batch * n_out * hw];
    y.par_chunks_mut(n_out * hw)
        .zip(padded.par_chunks(n_in * g.stride))
        .for_each(|(yb, xb)| {
            yb.par_chunks_mut(OB * hw)
                .enumerate()
                .for_each(|(ob, yblock)| {
                    let mut out = vec![0.0f32; OB * g.len];
                    let wb = &w[ob * n_in * 9 * OB..(ob + 1) * n_in * 9 * OB];
                    // SAFETY: `available()` was checked by the caller; sizes as `block` needs.
                    unsafe { block_any(xb, n_in, &g, wb, &mut out, 0..g.len) };
                    for (o, plane) in yblock.chunks_mut(hw).enumerate() {
                        let b = bias.map_or(0.0, |b| b[ob * OB + o]);
                        let src = &out[o * g.len..];
                        for y in 0..g.h {
                            let row = &src[y * g.wp..y * g.wp + g.w];
                            for (dst, v) in plane[y * g.w..(y + 1) * g.w].iter_mut().zip(row) {
                                *dst = v + b;
                            }
                        }
                    }
                });
        });
    y
}

/// `y = conv(x, weight) + bias`. The caller checks `available()`.
pub fn forward(d: &Dims, x: &[f32], weight: &[f32], bias: Option<&[f32]>) -> Vec<f32> {
    let k = d.c_in * 9;
    let w = pack(d.c_out, d.c_in, |o, c, tap| weight[o * k + c * 9 + tap]);
    correlate(x, d.c_in, d.c_out, d, &w, bias)
}

/// The input gradient: `dy` correlated with the flipped, transposed kernel.
pub fn input_grad(d: &Dims, weight: &[f32], dy: &[f32]) -> Vec<f32> {
    let k = d.c_in * 9;
    let w = pack(d.c_in, d.c_out, |c, o, tap| weight[o * k + c * 9 + 8 - tap]);
    correlate(dy, d.c_out, d.c_in, d, &w, None)
}

/// `dw[(o·c_in + c)·9 + ky·3 + kx] += Σ_p dyp[o·len + p] · xpad[c·stride + p + off]` for
/// o < OB (rows of `dyp`, zero at thrown-away positions).
///
/// # Safety
/// AVX-512F must be available; `dyp` holds `OB · len` values, `xpad` `c_in · stride`, `dw`
/// `OB · c_in · 9`.
#[target_feature(enable = "avx512f")]
unsafe fn weight_block(dyp: &[f32], xpad: &[f32], c_in: usize, g: &Geo, dw: &mut [f32]) {
    debug_assert!(dyp.len() >= OB * g.len && xpad.len() >= c_in * g.stride);
    debug_assert!(dw.len() >= OB * c_in * 9);
    let (dp, xp) = (dyp.as_ptr(), xpad.as_ptr());
    for c in 0..c_in {
        for ky in 0..3 {
            let mut acc = [_mm512_setzero_ps(); 3 * OB];
            let mut t = 0;
            while t < g.len {
                // SAFETY: t + 15 < len for dyp's rows; t + 15 + 2·wp + 2 < stride for xpad.
                let xs: [__m512; 3] = std::array::from_fn(|kx| unsafe {
                    _mm512_loadu_ps(xp.add(c * g.stride + t + ky * g.wp + kx))
                });
                for o in 0..OB {
                    let dv = unsafe { _mm512_loadu_ps(dp.add(o * g.len + t)) };
                    for kx in 0..3 {
                        acc[3 * o + kx] = _mm512_fmadd_ps(dv, xs[kx], acc[3 * o + kx]);
                    }
                }
                t += 16;
            }
            for o in 0..OB {
                for kx in 0..3 {
                    dw[(o * c_in + c) * 9 + ky * 3 + kx] += _mm512_reduce_add_ps(acc[3 * o + kx]);
                }
            }
        }
    }
}

/// `weight_block` with 8-lane vectors: output channels 0–3 then 4–7, 12 accumulators each.
///
/// # Safety
/// AVX2 and FMA must be available; sizes as `weight_block` needs.
#[target_feature(enable = "avx2,fma")]
unsafe fn weight_block_avx2(dyp: &[f32], xpad: &[f32], c_in: usize, g: &Geo, dw: &mut [f32]) {
    const H: usize = OB / 2;
    debug_assert!(dyp.len() >= OB * g.len && xpad.len() >= c_in * g.stride);
    debug_assert!(dw.len() >= OB * c_in * 9);
    let (dp, xp) = (dyp.as_ptr(), xpad.as_ptr());
    for c in 0..c_in {
        for ky in 0..3 {
            for half in 0..2 {
                let mut acc = [_mm256_setzero_ps(); 3 * H];
                let mut t = 0;
                while t < g.len {
                    // SAFETY: t + 7 < len for dyp's rows; t + 7 + 2·wp + 2 < stride for xpad.
                    let xs: [__m256; 3] = std::array::from_fn(|kx| unsafe {
                        _mm256_loadu_ps(xp.add(c * g.stride + t + ky * g.wp + kx))
                    });
                    for o in 0..H {
                        let dv = unsafe { _mm256_loadu_ps(dp.add((half * H + o) * g.len + t)) };
                        for kx in 0..3 {
                            acc[3 * o + kx] = _mm256_fmadd_ps(dv, xs[kx], acc[3 * o + kx]);
                        }
                    }
                    t += 8;
                }
                for o in 0..H {
                    for kx in 0..3 {
                        let mut lanes = [0.0f32; 8];
                        // SAFETY: `lanes` holds 8 values.
                        unsafe { _mm256_storeu_ps(lanes.as_mut_ptr(), acc[3 * o + kx]) };
                        dw[((half * H + o) * c_in + c) * 9 + ky * 3 + kx] +=
                            lanes.iter().sum::<f32>();
                    }
                }
            }
        }
    }
}

/// The weight gradient, summed over images in fixed chunks and then in chunk order.
pub fn weight_grad(d: &Dims, x: &[f32], dy: &[f32], chunk: usize) -> Vec<f32> {
    let (g, hw) = (Geo::new(d.h, d.w), d.h * d.w);
    let blocks = d.c_out.div_ceil(OB);
    let per_block = OB * d.c_in * 9;
    let partials: Vec<Vec<f32>> = x
        .par_chunks(chunk * d.c_in * hw)
        .zip(dy.par_chunks(chunk * d.c_out * hw))
        .map(|(xs, dys)| {
            let mut dw = vec![0.0f32; blocks * per_block];
            let mut xpad = vec![0.0f32; d.c_in * g.stride];
            let mut dyp = vec![0.0f32; blocks * OB * g.len];
            for (xb, dyb) in xs.chunks(d.c_in * hw).zip(dys.chunks(d.c_out * hw)) {
                pad(xb, d.c_in, &g, &mut xpad);
                for (o, plane) in dyb.chunks(hw).enumerate() {
                    let row = &mut dyp[o * g.len..(o + 1) * g.len];
                    for y in 0..g.h {
                        row[y * g.wp..y * g.wp + g.w]
                            .copy_from_slice(&plane[y * g.w..(y + 1) * g.w]);
                    }
                }
                for (b, dwb) in dw.chunks_mut(per_block).enumerate() {
                    let rows = &dyp[b * OB * g.len..(b + 1) * OB * g.len];
                    // SAFETY: `available()` was checked by the caller; sizes as required.
                    unsafe { weight_block_any(rows, &xpad, d.c_in, &g, dwb) };
                }
            }
            dw
        })
        .collect();
    let mut parts = partials.into_iter();
    let mut dw = parts
        .next()
        .unwrap_or_else(|| vec![0.0; blocks * per_block]);
    for p in parts {
        dw.iter_mut().zip(&p).for_each(|(a, b)| *a += b);
    }
    dw.truncate(d.c_out * d.c_in * 9);
    dw
}

#[cfg(test)]
mod tests {
    use super::*;

    /// On a CPU with both instruction sets, the AVX2 kernels against the AVX-512 ones (where
    /// it has one, `conv`'s tests check the best path against the definition).
    #[test]
    fn both_instruction_sets_agree() {
        if !(avx512() && avx2()) {
            return;
        }
        let (c_in, g) = (5, Geo::new(9, 11));
        let v = |n: usize, s: u32| -> Vec<f32> {
            (0..n)
                .map(|i| ((i as u32).wrapping_mul(2654435761) ^ s) as f32 / u32::MAX as f32 - 0.5)
                .collect()
        };
        let (xpad, w) = (v(c_in * g.stride, 1), v(c_in * 9 * OB, 2));
        let (mut a, mut b) = (vec![0.0; OB * g.len], vec![0.0; OB * g.len]);
        // SAFETY: both instruction sets checked above; sizes as the kernels need.
        unsafe {
            block(&xpad, c_in, &g, &w, &mut a, 0..g.len);
            block_avx2(&xpad, c_in, &g, &w, &mut b, 0..g.len);
        }
        assert_eq!(a, b, "forward blocks differ");
        let dyp = v(OB * g.len, 3);
        let (mut da, mut db) = (vec![0.0; OB * c_in * 9], vec![0.0; OB * c_in * 9]);
        // SAFETY: as above.
        unsafe {
            weight_block(&dyp, &xpad, c_in, &g, &mut da);
            weight_block_avx2(&dyp, &xpad, c_in, &g, &mut db);
        }
        for (x, y) in da.iter().zip(&db) {
            assert!((x - y).abs() <= 1e-4 * (1.0 + x.abs()), "{x} vs {y}");
        }
    }
}
