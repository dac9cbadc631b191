//! Max pooling of clips `[B, C, T, H, W]` over non-overlapping `kt × 2 × 2` windows (stride
//! equal to the window, `kt` 1 or 2; sizes rounded down as PyTorch's pools do), forward and
//! backward, on plain `f32` slices. The forward keeps each window's winner as one byte; the
//! backward writes the output gradient there. burn's max pool keeps `i64` indices and scatters
//! through them, and PhysNet's `2 × 2 × 2` pool took two of its pools (README "Where the step's
//! time goes"). A NaN in a window wins it, so it reaches the output as in PyTorch; ties go to
//! the first element in (t, y, x) order.

use rayon::prelude::*;

/// The pooled tensor: `planes` (B·C) clips of `t × h × w`, windows `kt × 2 × 2`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Pool {
    pub planes: usize,
    pub t: usize,
    pub h: usize,
    pub w: usize,
    pub kt: usize,
}

impl Pool {
    /// The output's (t, h, w).
    pub fn out(&self) -> [usize; 3] {
        [self.t / self.kt.max(1), self.h / 2, self.w / 2]
    }
    pub fn x_len(&self) -> usize {
        self.planes * self.t * self.h * self.w
    }
    pub fn y_len(&self) -> usize {
        let [t, h, w] = self.out();
        self.planes * t * h * w
    }
}

/// The maximum of each window and its position in the window, `dz·4 + dy·2 + dx`.
pub fn forward(p: &Pool, x: &[f32]) -> (Vec<f32>, Vec<u8>) {
    assert!(p.kt == 1 || p.kt == 2, "max pool: kt must be 1 or 2");
    assert_eq!(x.len(), p.x_len(), "max pool: input length");
    let [to, ho, wo] = p.out();
    let (frame, out_frame) = (p.h * p.w, ho * wo);
    let mut y = vec![0.0f32; p.y_len()];
    let mut idx = vec![0u8; p.y_len()];
    if out_frame == 0 {
        return (y, idx);
    }
    y.par_chunks_mut(out_frame)
        .zip(idx.par_chunks_mut(out_frame))
        .enumerate()
        .for_each(|(i, (ys, is))| {
            let (plane, z) = (i / to, i % to);
            let base = (plane * p.t + z * p.kt) * frame;
            for oy in 0..ho {
                for ox in 0..wo {
                    let (mut best, mut at) = (f32::NEG_INFINITY, 0u8);
                    for k in 0..4 * p.kt {
                        let (dz, dy, dx) = (k / 4, k / 2 % 2, k % 2);
                        let v = x[base + dz * frame + (2 * oy + dy) * p.w + 2 * ox + dx];
                        // The first NaN wins and stays: `v > NaN` is false.
                        if (v > best || v.is_nan()) && !best.is_nan() || k == 0 {
                            best = v;
                            at = k as u8;
                        }
                    }
                    ys[oy * wo + ox] = best;
                    is[oy * wo + ox] = at;
                }
            }
        });
    (y, idx)
}

/// The input gradient: each window's output gradient at its winner, zero elsewhere (and in
/// the rows, columns and frames the rounding down left out).
pub fn backward(p: &Pool, idx: &[u8], dy: &[f32]) -> Vec<f32> {
    assert!(
        idx.len() == p.y_len() && dy.len() == p.y_len(),
        "max pool: gradient length"
    );
    let [to, ho, wo] = p.out();
    let frame = p.h * p.w;
    let mut dx = vec![0.0f32; p.x_len()];
    if ho * wo == 0 || to == 0 {
        return dx;
    }
    // One task per input clip, each window writing its own kt frames.
    dx.par_chunks_mut(p.t * frame)
        .zip(
            dy.par_chunks(to * ho * wo)
                .zip(idx.par_chunks(to * ho * wo)),
        )
        .for_each(|(dxs, (dys, is))| {
            for z in 0..to {
                for oy in 0..ho {
                    for ox in 0..wo {
                        let o = (z * ho + oy) * wo + ox;
                        let k = is[o] as usize;
                        let (dz, yy, xx) = (k / 4, k / 2 % 2, k % 2);
                        dxs[(z * p.kt + dz) * frame + (2 * oy + yy) * p.w + 2 * ox + xx] = dys[o];
                    }
                }
            }
        });
    dx
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::learn::kernels::test_values::values;

    /// Each output against the maximum of its window taken directly, odd sizes rounding
    /// down; the gradient sums to the output gradient and sits on the winners; NaN wins.
    #[test]
    fn pools_match_the_window_maximum_and_route_the_gradient_to_it() {
        for p in [
            Pool {
                planes: 3,
                t: 5,
                h: 9,
                w: 7,
                kt: 2,
            },
            Pool {
                planes: 2,
                t: 4,
                h: 6,
                w: 8,
                kt: 1,
            },
            Pool {
                planes: 1,
                t: 1,
                h: 1,
                w: 3,
                kt: 1,
            },
        ] {
            let x = values(p.x_len(), 1);
            let (y, idx) = forward(&p, &x);
            let [to, ho, wo] = p.out();
            for plane in 0..p.planes {
                for z in 0..to {
                    for oy in 0..ho {
                        for ox in 0..wo {
                            let mut want = f32::NEG_INFINITY;
                            for dz in 0..p.kt {
                                for (yy, xx) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
                                    let at = ((plane * p.t + z * p.kt + dz) * p.h + 2 * oy + yy)
                                        * p.w
                                        + 2 * ox
                                        + xx;
                                    want = want.max(x[at]);
                                }
                            }
                            assert_eq!(y[((plane * to + z) * ho + oy) * wo + ox], want, "{p:?}");
                        }
                    }
                }
            }
            let dy = values(p.y_len(), 2);
            let dx = backward(&p, &idx, &dy);
            let (s1, s2): (f64, f64) = (
                dx.iter().map(|v| *v as f64).sum(),
                dy.iter().map(|v| *v as f64).sum(),
            );
            assert!((s1 - s2).abs() < 1e-9, "{p:?}: gradient sums");
            // Every nonzero gradient sits on a value that is its window's output.
            let nonzero = dx.iter().filter(|v| **v != 0.0).count();
            assert_eq!(nonzero, dy.iter().filter(|v| **v != 0.0).count(), "{p:?}");
            assert!(dx.iter().zip(&x).all(|(g, v)| *g == 0.0 || y.contains(v)));
        }
        let p = Pool {
            planes: 1,
            t: 2,
            h: 2,
            w: 2,
            kt: 2,
        };
        let mut x = vec![0.0, 1.0, 2.0, 3.0, 4.0, f32::NAN, 6.0, 7.0];
        assert!(forward(&p, &x).0[0].is_nan());
        x[5] = 5.0;
        assert_eq!(forward(&p, &x), (vec![7.0], vec![7]));
    }
}
