//! Where a PhysNet training step's time goes (`bench --only rppg-step`): the step (batch 4 ×
//! 128 frames, negative Pearson, Adam) split into forward, backward and optimiser, and each
//! kind of operation timed alone, forward and backward, at the shapes it has in the model.
//! The same step of PRN (`rppg::prn`) at the same size follows, its phases only.
//! `scripts/physnet_torch_ops.py` times the same operations at the same shapes in PyTorch and
//! prints both side by side.

use std::time::Instant;

use burn::module::Module;
use burn::nn::BatchNormConfig;
use burn::nn::conv::{Conv3dConfig, ConvTranspose3dConfig};
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::activation::elu;
use burn::tensor::{Device, Distribution, Tensor};

use super::decoder::median;
use super::ops::{OpRow, step_rows};
use crate::backend::Backend;
use crate::decoder::to_vec;
use crate::error::Result;
use crate::rppg::loss::neg_pearson;
use crate::rppg::model::PhysNet;
use crate::rppg::net::{ModelKind, RppgNet};

pub const BATCH: usize = 4;
pub const FRAMES: usize = 128;

/// One operation of PhysNet's forward pass at its input shape (channels, frames, side).
#[derive(Clone, Copy)]
enum Op {
    /// Conv3d (1, 5, 5), padding (0, 2, 2): in → out.
    Conv155(usize, usize, usize, usize),
    /// Conv3d (3, 3, 3), padding 1: in → out.
    Conv333(usize, usize, usize, usize),
    /// BatchNorm3d in training mode, then ReLU.
    BnRelu(usize, usize, usize),
    /// Max pool (1, 2, 2).
    PoolS(usize, usize, usize),
    /// Max pool (2, 2, 2).
    PoolST(usize, usize, usize),
    /// ConvTranspose3d (4, 1, 1), stride (2, 1, 1), padding (1, 0, 0): 64 → 64.
    UpConv(usize, usize, usize),
    /// BatchNorm3d in training mode, then ELU.
    BnElu(usize, usize, usize),
    /// The spatial mean and the 1×1×1 convolution to one channel.
    Head(usize, usize, usize),
}

impl Op {
    fn name(self) -> &'static str {
        match self {
            Op::Conv155(..) => "conv3d 1×5×5",
            Op::Conv333(..) => "conv3d 3×3×3",
            Op::BnRelu(..) => "BatchNorm3d (train) + ReLU",
            Op::PoolS(..) => "max pool 1×2×2",
            Op::PoolST(..) => "max pool 2×2×2",
            Op::UpConv(..) => "transposed conv3d 4×1×1 /2",
            Op::BnElu(..) => "BatchNorm3d (train) + ELU",
            Op::Head(..) => "spatial mean + conv3d 1×1×1",
        }
    }

    /// Its input shape [B, C, T, S, S].
    fn shape(self) -> [usize; 5] {
        let (c, t, s) = match self {
            Op::Conv155(c, _, t, s) | Op::Conv333(c, _, t, s) => (c, t, s),
            Op::BnRelu(c, t, s)
            | Op::PoolS(c, t, s)
            | Op::PoolST(c, t, s)
            | Op::UpConv(c, t, s)
            | Op::BnElu(c, t, s)
            | Op::Head(c, t, s) => (c, t, s),
        };
        [BATCH, c, t, s, s]
    }
}

/// PhysNet's operations in order (`rppg::model::PhysNet::forward`) for `size`² crops.
fn ops_of(size: usize) -> Vec<Op> {
    let (t, mut s) = (FRAMES, size);
    let mut ops = vec![
        Op::Conv155(3, 16, t, s),
        Op::BnRelu(16, t, s),
        Op::PoolS(16, t, s),
    ];
    s /= 2;
    let block = |ops: &mut Vec<Op>, i, o, t, s| {
        ops.push(Op::Conv333(i, o, t, s));
        ops.push(Op::BnRelu(o, t, s));
    };
    block(&mut ops, 16, 32, t, s);
    block(&mut ops, 32, 64, t, s);
    ops.push(Op::PoolST(64, t, s));
    let (mut t, mut s) = (t / 2, s / 2);
    block(&mut ops, 64, 64, t, s);
    block(&mut ops, 64, 64, t, s);
    ops.push(Op::PoolST(64, t, s));
    (t, s) = (t / 2, s / 2);
    block(&mut ops, 64, 64, t, s);
    block(&mut ops, 64, 64, t, s);
    ops.push(Op::PoolS(64, t, s));
    s /= 2;
    block(&mut ops, 64, 64, t, s);
    block(&mut ops, 64, 64, t, s);
    for _ in 0..2 {
        ops.push(Op::UpConv(64, t, s));
        t *= 2;
        ops.push(Op::BnElu(64, t, s));
    }
    ops.push(Op::Head(64, t, s));
    ops
}

/// Forward and backward (of the output's sum) time of one operation, in ms; its module and
/// input are built before the clock starts.
fn time_op(op: Op, net: &PhysNet, device: &Device) -> (f64, f64) {
    let x =
        Tensor::<5>::random(op.shape(), Distribution::Uniform(-1.0, 1.0), device).require_grad();
    let conv = |i, o, k: [usize; 3], p: (usize, usize, usize)| {
        Conv3dConfig::new([i, o], k)
            .with_padding(burn::nn::PaddingConfig3d::Explicit(p.0, p.1, p.2))
            .init(device)
    };
    let run: Box<dyn Fn() -> Tensor<1>> = match op {
        Op::Conv155(i, o, ..) => {
            let m = conv(i, o, [1, 5, 5], (0, 2, 2));
            Box::new(move || crate::rppg::model::conv3d(&m, x.clone()).sum())
        }
        Op::Conv333(i, o, ..) => {
            let m = conv(i, o, [3, 3, 3], (1, 1, 1));
            Box::new(move || crate::rppg::model::conv3d(&m, x.clone()).sum())
        }
        Op::BnRelu(c, ..) | Op::BnElu(c, ..) => {
            let m = BatchNormConfig::new(c).init(device);
            let elu_after = matches!(op, Op::BnElu(..));
            Box::new(move || {
                if elu_after {
                    elu(m.forward(x.clone()), 1.0).sum()
                } else {
                    crate::rppg::model::bn_relu_3d(&m, x.clone()).sum()
                }
            })
        }
        Op::PoolS(..) => {
            let net = net.clone();
            Box::new(move || net.pool_spatial(x.clone()).sum())
        }
        Op::PoolST(..) => {
            let net = net.clone();
            Box::new(move || net.pool_spatiotemporal(x.clone()).sum())
        }
        Op::UpConv(..) => {
            let m = ConvTranspose3dConfig::new([64, 64], [4, 1, 1])
                .with_stride([2, 1, 1])
                .with_padding([1, 0, 0])
                .init(device);
            Box::new(move || m.forward(x.clone()).sum())
        }
        Op::Head(c, ..) => {
            let m = Conv3dConfig::new([c, 1], [1, 1, 1]).init(device);
            Box::new(move || m.forward(x.clone().mean_dim(4).mean_dim(3)).sum())
        }
    };
    let t = Instant::now();
    let y = run();
    let _ = to_vec(y.clone());
    let forward = t.elapsed().as_secs_f64() * 1e3;
    let t = Instant::now();
    drop(y.backward());
    (forward, t.elapsed().as_secs_f64() * 1e3)
}

/// The whole step's phases (median ms): forward with the loss, backward, Adam.
fn step_phases(kind: ModelKind, size: usize, device: &Device, reps: usize) -> [f64; 3] {
    let mut model = RppgNet::new(kind, device);
    let x = Tensor::<5>::random(
        [BATCH, 3, FRAMES, size, size],
        Distribution::Normal(0.0, 1.0),
        device,
    );
    let y = Tensor::<2>::random([BATCH, FRAMES], Distribution::Normal(0.0, 1.0), device);
    let mut optim = AdamConfig::new().init();
    let mut times = [Vec::new(), Vec::new(), Vec::new()];
    for rep in 0..=reps {
        let t = Instant::now();
        let l = neg_pearson(model.forward(x.clone()), y.clone());
        let _ = to_vec(l.clone());
        let forward = t.elapsed().as_secs_f64() * 1e3;
        let t = Instant::now();
        let grads = GradientsParams::from_grads(l.backward(), &model);
        let backward = t.elapsed().as_secs_f64() * 1e3;
        let t = Instant::now();
        model = optim.step(1e-3, model, grads);
        let _ = model.num_params();
        let optimiser = t.elapsed().as_secs_f64() * 1e3;
        if rep > 0 {
            for (v, ms) in times.iter_mut().zip([forward, backward, optimiser]) {
                v.push(ms);
            }
        }
    }
    times.map(median)
}

/// The step's phases and its operations, summed per kind, at 36² (and 72², the toolbox's
/// size, unless `quick`); `model` names the size.
pub fn rppg_step(backend: Backend, quick: bool) -> Result<Vec<OpRow>> {
    let reps = if quick { 1 } else { 3 };
    let device = backend.autodiff_device()?;
    device.seed(1);
    let net = PhysNet::new(&device);
    let sizes: &[usize] = if quick { &[36] } else { &[36, 72] };
    let mut rows = Vec::new();
    for &size in sizes {
        let model = format!("PhysNet {BATCH}×{FRAMES}×{size}²");
        let phases = step_phases(ModelKind::Physnet, size, &device, reps);
        let time = |op: &Op| time_op(*op, &net, &device);
        rows.extend(step_rows(
            &model,
            phases,
            &ops_of(size),
            |op| op.name(),
            time,
            reps,
        ));
        // PRN (`rppg::prn`), the same step at the same size: its phases only.
        let model = format!("PRN {BATCH}×{FRAMES}×{size}²");
        let phases = step_phases(ModelKind::Prn, size, &device, reps);
        let none: &[Op] = &[];
        rows.extend(step_rows(&model, phases, none, |op| op.name(), time, reps));
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The op list walks the model's shapes: it ends at the clip's length and the model's
    /// last spatial size, and counts the model's layers.
    #[test]
    fn the_op_list_follows_physnet() {
        let ops = ops_of(72);
        let count = |name: &str| ops.iter().filter(|o| o.name() == name).count();
        assert_eq!(count("conv3d 3×3×3"), 8);
        assert_eq!(count("conv3d 1×5×5"), 1);
        assert_eq!(count("transposed conv3d 4×1×1 /2"), 2);
        assert_eq!(count("max pool 2×2×2"), 2);
        assert_eq!(count("max pool 1×2×2"), 2);
        assert_eq!(ops.last().unwrap().shape(), [BATCH, 64, FRAMES, 4, 4]);
        // The model's own forward ends at the same spatial size before its mean.
        let device = Device::flex();
        let net = PhysNet::new(&device);
        let x = Tensor::<5>::zeros([1, 3, 8, 72, 72], &device);
        assert_eq!(net.forward(x).dims(), [1, 8]);
    }
}
