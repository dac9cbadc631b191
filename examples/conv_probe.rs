//! The minimal reproduction of burn flex's 3×3 convolution cost (README: "Where the time
//! goes"): forward and backward of one `Conv2d` (same padding, batch 16) at shapes of the
//! default and paper-size U-Net, as GFLOP/s, beside the same convolution written as nine
//! shifted slices and one matmul (burn tensor ops only), checked equal to burn's; then the
//! default model's two up blocks' upsampling as it is (bilinear ×2, concatenate, 3×3 conv)
//! against a 2×2 stride-2 transposed convolution to the skip's channels (the original U-Net's).
//!
//! Last, our own kernels (`learn::kernels::conv`) on plain slices at the model's shapes: the
//! direct path (AVX-512 or AVX2 + FMA) against im2col + GEMM, and the weight gradient as one
//! GEMM over the batch (which the kernels use at 8² and below).
//!
//!     cargo run --release --example conv_probe        # RAYON_NUM_THREADS=1 for one core

use std::time::Instant;

use biofacenet::learn::kernels;
use biofacenet::learn::kernels::conv::{self, Dims, Path};

use burn::nn::PaddingConfig2d;
use burn::nn::conv::{Conv2dConfig, ConvTranspose2dConfig};
use burn::tensor::module::interpolate;
use burn::tensor::ops::{InterpolateMode, InterpolateOptions, PadMode};
use burn::tensor::{Device, Distribution, Tensor};

/// 3×3 convolution (no bias, zero padding 1) as nine shifted slices stacked and one matmul.
fn shifted_matmul(x: Tensor<4>, w: Tensor<4>) -> Tensor<4> {
    let [b, c, h, wd] = x.dims();
    let o = w.dims()[0];
    let xp = x.pad((1, 1, 1, 1), PadMode::Constant(0.0));
    let cols: Vec<Tensor<4>> = (0..9)
        .map(|k| {
            let (dy, dx) = (k / 3, k % 3);
            xp.clone().slice([0..b, 0..c, dy..dy + h, dx..dx + wd])
        })
        .collect();
    let col = Tensor::stack::<5>(cols, 1).reshape([b, 9 * c, h * wd]);
    let wm = w.permute([0, 2, 3, 1]).reshape([1, o, 9 * c]);
    wm.matmul(col).reshape([b, o, h, wd])
}

/// Median (forward, backward) ms of `f` over 4 runs after a warm-up.
fn time(f: impl Fn() -> Tensor<1>) -> (f64, f64) {
    let mut runs: Vec<(f64, f64)> = (0..5)
        .map(|_| {
            let t = Instant::now();
            let y = f();
            let _: f32 = y.clone().into_scalar();
            let fwd = t.elapsed().as_secs_f64() * 1e3;
            let t = Instant::now();
            drop(y.backward());
            (fwd, t.elapsed().as_secs_f64() * 1e3)
        })
        .skip(1)
        .collect();
    runs.sort_by(|a, b| (a.0 + a.1).total_cmp(&(b.0 + b.1)));
    runs[runs.len() / 2]
}

fn main() {
    let device = Device::flex().autodiff();
    println!(
        "| in → out @ size | GFLOP fwd | burn Conv2d fwd / bwd ms | GFLOP/s fwd | shifted slices + matmul fwd / bwd ms | max diff | biofacenet kernel fwd / bwd ms | GFLOP/s fwd |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for (i, o, s) in [
        (16, 16, 64),
        (48, 16, 64),
        (96, 32, 32),
        (64, 64, 16),
        (128, 128, 16),
        (512, 512, 4),
    ] {
        let conv = Conv2dConfig::new([i, o], [3, 3])
            .with_padding(PaddingConfig2d::Same)
            .with_bias(false)
            .init(&device);
        let x = Tensor::<4>::random([16, i, s, s], Distribution::Uniform(-1.0, 1.0), &device)
            .require_grad();
        let w = conv.weight.val();
        let diff: f32 = (conv.forward(x.clone()) - shifted_matmul(x.clone(), w.clone()))
            .abs()
            .max()
            .into_scalar();
        let gflop = 2.0 * 16.0 * (s * s * i * o * 9) as f64 / 1e9;
        let (cf, cb) = time(|| conv.forward(x.clone()).sum());
        let (sf, sb) = time(|| shifted_matmul(x.clone(), w.clone()).sum());
        let (kf, kb) = time(|| kernels::conv2d(&conv, x.clone()).sum());
        println!(
            "| {i} → {o} @ {s}² | {gflop:.3} | {cf:.1} / {cb:.1} | {:.1} | {sf:.1} / {sb:.1} | {diff:.1e} | {kf:.1} / {kb:.1} | {:.1} |",
            gflop / cf * 1e3,
            gflop / kf * 1e3
        );
    }
    println!();
    println!(
        "| up block (default model) | bilinear + cat + conv fwd / bwd ms | transposed conv + cat + conv fwd / bwd ms |"
    );
    println!("|---|---|---|");
    for (hi, lo, s) in [(64, 32, 16), (32, 16, 32)] {
        let x = Tensor::<4>::random([16, hi, s, s], Distribution::Uniform(-1.0, 1.0), &device)
            .require_grad();
        let skip = Tensor::<4>::random(
            [16, lo, 2 * s, 2 * s],
            Distribution::Uniform(-1.0, 1.0),
            &device,
        )
        .require_grad();
        let conv = |i: usize| {
            Conv2dConfig::new([i, lo], [3, 3])
                .with_padding(PaddingConfig2d::Same)
                .init(&device)
        };
        let (conv_a, conv_b) = (conv(hi + lo), conv(2 * lo));
        let up_t = ConvTranspose2dConfig::new([hi, lo], [2, 2])
            .with_stride([2, 2])
            .init(&device);
        let (af, ab) = time(|| {
            let up = interpolate(
                x.clone(),
                InterpolateOptions::new(InterpolateMode::Bilinear)
                    .with_align_corners(false)
                    .with_output_size([2 * s, 2 * s]),
            );
            conv_a.forward(Tensor::cat(vec![up, skip.clone()], 1)).sum()
        });
        let (bf, bb) = time(|| {
            let up = up_t.forward(x.clone());
            conv_b.forward(Tensor::cat(vec![up, skip.clone()], 1)).sum()
        });
        println!(
            "| {hi} @ {s}² → {lo} @ {}² | {af:.1} / {ab:.1} | {bf:.1} / {bb:.1} |",
            2 * s
        );
    }
    kernel_paths();
}

/// Best of 4 runs of `f`, in ms.
fn best_ms(mut f: impl FnMut()) -> f64 {
    (0..4)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64() * 1e3
        })
        .fold(f64::INFINITY, f64::min)
}

/// Our kernels' paths, forward and backward, at the default and paper models' shapes.
fn kernel_paths() {
    println!();
    println!(
        "| in → out @ size | direct fwd / bwd / weight-only bwd ms | im2col + GEMM fwd / bwd ms | weight grad, one GEMM over the batch ms |"
    );
    println!("|---|---|---|---|");
    let shapes = [
        (16, 16, 64),
        (48, 16, 64),
        (96, 32, 32),
        (64, 64, 32),
        (128, 128, 16),
        (256, 256, 8),
        (768, 256, 8),
        (512, 512, 4),
    ];
    for (i, o, s) in shapes {
        let d = Dims {
            batch: 16,
            c_in: i,
            c_out: o,
            h: s,
            w: s,
        };
        let fill = |n: usize, m: usize| {
            (0..n)
                .map(|v| (v % m) as f32 * 0.01 - 0.4)
                .collect::<Vec<f32>>()
        };
        let (x, w, dy) = (
            fill(d.x_len(), 97),
            fill(d.w_len(), 89),
            fill(d.y_len(), 83),
        );
        let mut cells = Vec::new();
        for path in [Path::best(), Path::Gemm] {
            let f = best_ms(|| drop(conv::forward_on(path, &d, &x, &w, None)));
            let b = best_ms(|| drop(conv::backward_on(path, &d, &x, &w, &dy, true)));
            let bw = best_ms(|| drop(conv::backward_on(path, &d, &x, &w, &dy, false)));
            cells.push(if path == Path::Gemm {
                format!("{f:.1} / {b:.1}")
            } else {
                format!("{f:.1} / {b:.1} / {bw:.1} ({path:?})")
            });
        }
        let wb = best_ms(|| drop(conv::weight_grad_batched(&d, &x, &dy)));
        println!(
            "| {i} → {o} @ {s}² | {} | {} | {wb:.1} |",
            cells[0], cells[1]
        );
    }
}
