//! The 1×1 convolution (the per-pixel branch and the output layer) on plain `f32` slices in
//! NCHW: per image one GEMM, `y_b[o, p] = W[o, c] · x_b[c, p] + bias[o]`, and its gradients.
//! burn-flex takes a layout copy and a transposed convolution for the backward of each. Images
//! run on rayon in fixed chunks and the weight gradient is summed chunk by chunk in order, so
//! results do not depend on the thread count.

use rayon::prelude::*;

use super::conv::{CHUNK, Dims, View, add_bias_grad, matmul};

fn check(d: &Dims, x: &[f32], weight: &[f32]) {
    assert_eq!(x.len(), d.x_len(), "conv1x1: input length");
    assert_eq!(weight.len(), d.c_out * d.c_in, "conv1x1: weight length");
}

/// `y = W · x + bias`, `[batch, c_out, h, w]`.
pub fn forward(d: &Dims, x: &[f32], weight: &[f32], bias: Option<&[f32]>) -> Vec<f32> {
    check(d, x, weight);
    let (hw, ci, co) = (d.h * d.w, d.c_in, d.c_out);
    let mut y = vec![0.0f32; d.y_len()];
    if hw == 0 || co == 0 {
        return y;
    }
    let wv = View {
        data: weight,
        rs: ci,
        cs: 1,
    };
    y.par_chunks_mut(CHUNK * co * hw)
        .zip(x.par_chunks(CHUNK * ci * hw))
        .for_each(|(ys, xs)| {
            for (yb, xb) in ys.chunks_mut(co * hw).zip(xs.chunks(ci * hw)) {
                if let Some(bias) = bias {
                    for (plane, b) in yb.chunks_mut(hw).zip(bias) {
                        plane.fill(*b);
                    }
                }
                let xv = View {
                    data: xb,
                    rs: hw,
                    cs: 1,
                };
                matmul(yb, bias.is_some(), wv, xv, co, hw, ci);
            }
        });
    y
}

/// The gradients of `sum(dy · (W · x))` to the weight and the bias, and to `x` when
/// `input_grad` (else empty).
pub fn backward(
    d: &Dims,
    x: &[f32],
    weight: &[f32],
    dy: &[f32],
    input_grad: bool,
) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    check(d, x, weight);
    assert_eq!(dy.len(), d.y_len(), "conv1x1: output gradient length");
    let (hw, ci, co) = (d.h * d.w, d.c_in, d.c_out);
    let mut dx = vec![0.0f32; if input_grad { d.x_len() } else { 0 }];
    if hw == 0 || co == 0 || d.batch == 0 {
        return (dx, vec![0.0; co * ci], vec![0.0; co]);
    }
    // Wᵀ: element (i, j) = W[j, i].
    let wt = View {
        data: weight,
        rs: 1,
        cs: ci,
    };
    let image = |dxb: Option<&mut [f32]>, xb: &[f32], dyb: &[f32], dw: &mut [f32], first: bool| {
        let dyv = View {
            data: dyb,
            rs: hw,
            cs: 1,
        };
        // dW[co, ci] += dY[co, hw] · xᵀ[hw, ci]
        let xt = View {
            data: xb,
            rs: 1,
            cs: hw,
        };
        matmul(dw, !first, dyv, xt, co, ci, hw);
        if let Some(dxb) = dxb {
            matmul(dxb, false, wt, dyv, ci, hw, co);
        }
    };
    let chunk_sums = |xs: &[f32], dys: &[f32], mut dxs: Option<&mut [f32]>| {
        let mut dw = vec![0.0f32; co * ci];
        let mut db = vec![0.0f32; co];
        for (i, (xb, dyb)) in xs.chunks(ci * hw).zip(dys.chunks(co * hw)).enumerate() {
            add_bias_grad(&mut db, dyb, hw);
            let dxb = dxs
                .as_deref_mut()
                .map(|d| &mut d[i * ci * hw..(i + 1) * ci * hw]);
            image(dxb, xb, dyb, &mut dw, i == 0);
        }
        (dw, db)
    };
    let xs = x.par_chunks(CHUNK * ci * hw);
    let dys = dy.par_chunks(CHUNK * co * hw);
    let partials: Vec<(Vec<f32>, Vec<f32>)> = if input_grad {
        dx.par_chunks_mut(CHUNK * ci * hw)
            .zip(xs.zip(dys))
            .map(|(dxs, (xs, dys))| chunk_sums(xs, dys, Some(dxs)))
            .collect()
    } else {
        xs.zip(dys)
            .map(|(xs, dys)| chunk_sums(xs, dys, None))
            .collect()
    };
    let mut parts = partials.into_iter();
    let (mut dw, mut db) = parts.next().expect("at least one image");
    for (pw, pb) in parts {
        dw.iter_mut().zip(&pw).for_each(|(a, b)| *a += b);
        db.iter_mut().zip(&pb).for_each(|(a, b)| *a += b);
    }
    (dx, dw, db)
}
