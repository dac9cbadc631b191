//! The encoder's hot operations on burn-flex through our own kernels: the 3×3 convolution
//! (`conv`, `direct`) and training-mode BatchNorm + ReLU (`norm`). burn-flex's `conv2d` and
//! burn's generic backward passes are 2–5× slower than PyTorch's on this model's shapes (README
//! "Where the time goes"). A burn backend extension (`KernelBackend`) runs each forward on flex
//! and registers a hand-written backward with autodiff; every other device, and any layer the
//! kernels do not cover (not 3×3 / stride 1 / padding 1, not f32), goes through burn's own
//! module. The modules' parameters are burn's own, so checkpoints and exports do not change.

pub mod conv;
#[cfg(target_arch = "x86_64")]
pub mod conv3d;
#[cfg(target_arch = "x86_64")]
mod direct;
pub mod frames;
pub mod norm;
pub mod pointwise;
pub mod pool;
pub mod upsample;

/// Deterministic test inputs in [-0.5, 0.5) and an f64 dot product, for the kernels' tests.
#[cfg(test)]
pub(crate) mod test_values {
    pub fn values(n: usize, seed: u32) -> Vec<f32> {
        (0..n)
            .map(|i| ((i as u32).wrapping_mul(2654435761).wrapping_add(seed) >> 8) as f32)
            .map(|v| v / (1u32 << 24) as f32 - 0.5)
            .collect()
    }

    pub fn dot(a: &[f32], b: &[f32]) -> f64 {
        a.iter().zip(b).map(|(x, y)| *x as f64 * *y as f64).sum()
    }
}

use burn::backend::AutodiffBackend;
use burn::backend::autodiff::Autodiff;
use burn::backend::autodiff::checkpoint::{base::Checkpointer, strategy::CheckpointStrategy};
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::ops::FloatTensorOps;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Backend, Flex, TensorMetadata, backend_extension};
use burn::nn::conv::Conv2d;
use burn::nn::{BatchNorm, PaddingConfig2d};
use burn::tensor::{DType, Device, Tensor, TensorData};

use std::sync::atomic::{AtomicU8, Ordering};

use conv::Dims;

/// The extension's operations.
#[backend_extension(Flex, Autodiff)]
pub trait KernelBackend: Backend {
    /// `y = conv(x, weight) + bias`, stride 1, one group: a 3×3 kernel with zero padding 1 or
    /// a 1×1 kernel (the weight's shape says which).
    fn conv(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
    ) -> FloatTensor<Self>;

    /// Training-mode BatchNorm then ReLU: (output, batch mean, biased batch variance).
    fn bn_relu(
        x: FloatTensor<Self>,
        gamma: FloatTensor<Self>,
        beta: FloatTensor<Self>,
        eps: f64,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>);

    /// Bilinear upsampling to exactly twice the height and width (half-pixel centres).
    fn upsample2x(x: FloatTensor<Self>) -> FloatTensor<Self>;

    /// `y = conv3d(x, weight) + bias`, stride 1, one group: a 3×3×3 kernel with zero padding 1
    /// (`conv3d`; x86-64 CPUs with AVX-512 or AVX2 + FMA only) or a 1×k×k one, k odd, with
    /// padding (0, k/2, k/2) (`frames`; any CPU). The weight's shape says which.
    fn conv3d(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
    ) -> FloatTensor<Self>;

    /// Max pooling of `[B, C, T, H, W]` over `kt × 2 × 2` windows, stride the window (`pool`).
    fn max_pool(x: FloatTensor<Self>, kt: usize) -> FloatTensor<Self>;
}

fn pool_shape(x: &FloatTensor<Flex>, kt: usize) -> pool::Pool {
    let [b, c, t, h, w] = x.shape().dims::<5>();
    pool::Pool {
        planes: b * c,
        t,
        h,
        w,
        kt,
    }
}

fn flex_max_pool(x: &FloatTensor<Flex>, kt: usize) -> (FloatTensor<Flex>, Vec<u8>) {
    let p = pool_shape(x, kt);
    let [b, c, ..] = x.shape().dims::<5>();
    let [t, h, w] = p.out();
    let xc = x.to_contiguous();
    let (y, idx) = pool::forward(&p, xc.storage());
    (flex_tensor(y, vec![b, c, t, h, w]), idx)
}

#[cfg(target_arch = "x86_64")]
fn dims3(x: &FloatTensor<Flex>, weight: &FloatTensor<Flex>) -> conv3d::Dims3 {
    let (xs, ws) = (x.shape(), weight.shape());
    conv3d::Dims3 {
        batch: xs[0],
        c_in: xs[1],
        c_out: ws[0],
        t: xs[2],
        h: xs[3],
        w: xs[4],
    }
}

/// The shapes of a 1×k×k convolution, or `None` for a 3×3×3 one.
fn dims_frames(x: &FloatTensor<Flex>, weight: &FloatTensor<Flex>) -> Option<frames::Dims1> {
    let ([batch, c_in, t, h, w], ws) = (x.shape().dims::<5>(), weight.shape());
    (ws[2] == 1).then(|| frames::Dims1 {
        batch,
        c_in,
        c_out: ws[0],
        t,
        h,
        w,
        k: ws[3],
    })
}

fn flex_conv3d(
    x: &FloatTensor<Flex>,
    weight: &FloatTensor<Flex>,
    bias: &FloatTensor<Flex>,
) -> FloatTensor<Flex> {
    let [batch, _, t, h, w] = x.shape().dims::<5>();
    let c_out = weight.shape()[0];
    let (x, weight, bias) = (
        x.to_contiguous(),
        weight.to_contiguous(),
        bias.to_contiguous(),
    );
    let (xs, ws, b) = (x.storage(), weight.storage(), Some(bias.storage()));
    let y = match dims_frames(&x, &weight) {
        Some(d) => frames::forward(&d, xs, ws, b),
        #[cfg(target_arch = "x86_64")]
        None => conv3d::forward(&dims3(&x, &weight), xs, ws, b),
        #[cfg(not(target_arch = "x86_64"))]
        None => unreachable!("conv3d: the caller checks `conv3d_available()`"),
    };
    flex_tensor(y, vec![batch, c_out, t, h, w])
}

/// Whether this CPU runs the fused 3×3×3 convolution (`KernelBackend::conv3d`).
pub fn conv3d_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    return conv3d::available();
    #[cfg(not(target_arch = "x86_64"))]
    false
}

fn dims(x: &FloatTensor<Flex>, weight: &FloatTensor<Flex>) -> Dims {
    let (xs, ws) = (x.shape(), weight.shape());
    Dims {
        batch: xs[0],
        c_in: xs[1],
        c_out: ws[0],
        h: xs[2],
        w: xs[3],
    }
}

fn flex_tensor(data: Vec<f32>, shape: Vec<usize>) -> FloatTensor<Flex> {
    Flex::float_from_data(TensorData::new(data, shape), &Default::default())
}

/// Whether `weight` is a 1×1 kernel.
fn pointwise(weight: &FloatTensor<Flex>) -> bool {
    let s = weight.shape();
    s[2] == 1 && s[3] == 1
}

fn flex_forward(
    x: &FloatTensor<Flex>,
    weight: &FloatTensor<Flex>,
    bias: &FloatTensor<Flex>,
) -> FloatTensor<Flex> {
    let d = dims(x, weight);
    let (x, w, b) = (
        x.to_contiguous(),
        weight.to_contiguous(),
        bias.to_contiguous(),
    );
    let y = if pointwise(&w) {
        pointwise::forward(&d, x.storage(), w.storage(), Some(b.storage()))
    } else {
        conv::forward(&d, x.storage(), w.storage(), Some(b.storage()))
    };
    flex_tensor(y, vec![d.batch, d.c_out, d.h, d.w])
}

fn norm_shape(x: &FloatTensor<Flex>) -> norm::Shape {
    let s = x.shape();
    norm::Shape {
        batch: s[0],
        channels: s[1],
        hw: s[2] * s[3],
    }
}

type Triple = (FloatTensor<Flex>, FloatTensor<Flex>, FloatTensor<Flex>);

fn flex_bn_relu(
    x: &FloatTensor<Flex>,
    gamma: &FloatTensor<Flex>,
    beta: &FloatTensor<Flex>,
    eps: f64,
) -> Triple {
    let s = norm_shape(x);
    let (xc, g, b) = (
        x.to_contiguous(),
        gamma.to_contiguous(),
        beta.to_contiguous(),
    );
    let (y, mean, var) = norm::forward(&s, xc.storage(), g.storage(), b.storage(), eps);
    (
        flex_tensor(y, x.shape().dims::<4>().to_vec()),
        flex_tensor(mean, vec![s.channels]),
        flex_tensor(var, vec![s.channels]),
    )
}

fn flex_upsample(x: &FloatTensor<Flex>) -> FloatTensor<Flex> {
    let [b, c, h, w] = x.shape().dims::<4>();
    let xc = x.to_contiguous();
    flex_tensor(
        upsample::forward(b * c, h, w, xc.storage()),
        vec![b, c, 2 * h, 2 * w],
    )
}

#[derive(Debug)]
struct UpsampleGrad;

impl Backward<Flex, 1> for UpsampleGrad {
    /// The input's shape.
    type State = [usize; 4];

    fn backward(self, ops: Ops<Self::State, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        let [node] = ops.parents;
        let dy = grads.consume::<Flex>(&ops.node).to_contiguous();
        let [b, c, h, w] = ops.state;
        if let Some(node) = node {
            let dx = upsample::backward(b * c, h, w, dy.storage());
            grads.register::<Flex>(node.id, flex_tensor(dx, vec![b, c, h, w]));
        }
    }
}

impl KernelBackend for Flex {
    fn conv(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
    ) -> FloatTensor<Self> {
        flex_forward(&x, &weight, &bias)
    }

    fn bn_relu(
        x: FloatTensor<Self>,
        gamma: FloatTensor<Self>,
        beta: FloatTensor<Self>,
        eps: f64,
    ) -> Triple {
        flex_bn_relu(&x, &gamma, &beta, eps)
    }

    fn upsample2x(x: FloatTensor<Self>) -> FloatTensor<Self> {
        flex_upsample(&x)
    }

    fn conv3d(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
    ) -> FloatTensor<Self> {
        flex_conv3d(&x, &weight, &bias)
    }

    fn max_pool(x: FloatTensor<Self>, kt: usize) -> FloatTensor<Self> {
        flex_max_pool(&x, kt).0
    }
}

#[derive(Debug)]
struct PoolGrad;

impl Backward<Flex, 1> for PoolGrad {
    /// The pool's shape, the input's shape and each window's winner.
    type State = (pool::Pool, Vec<usize>, Vec<u8>);

    fn backward(self, ops: Ops<Self::State, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        let [node] = ops.parents;
        let dy = grads.consume::<Flex>(&ops.node).to_contiguous();
        let (p, shape, idx) = ops.state;
        if let Some(node) = node {
            let dx = pool::backward(&p, &idx, dy.storage());
            grads.register::<Flex>(node.id, flex_tensor(dx, shape));
        }
    }
}

#[derive(Debug)]
struct BnReluGrad {
    eps: f64,
}

impl Backward<Flex, 3> for BnReluGrad {
    /// (x, y, γ, mean, var).
    type State = (
        FloatTensor<Flex>,
        FloatTensor<Flex>,
        FloatTensor<Flex>,
        FloatTensor<Flex>,
        FloatTensor<Flex>,
    );

    fn backward(self, ops: Ops<Self::State, 3>, grads: &mut Gradients, _: &mut Checkpointer) {
        let [node_x, node_g, node_b] = ops.parents;
        let dy = grads.consume::<Flex>(&ops.node).to_contiguous();
        let (x, y, g, mean, var) = ops.state;
        let s = norm_shape(&x);
        let shape = x.shape().dims::<4>().to_vec();
        let [x, y, g, mean, var] = [x, y, g, mean, var].map(|t| t.to_contiguous());
        let (dx, dg, db) = norm::backward(
            &s,
            x.storage(),
            y.storage(),
            g.storage(),
            mean.storage(),
            var.storage(),
            self.eps,
            dy.storage(),
        );
        if let Some(node) = node_x {
            grads.register::<Flex>(node.id, flex_tensor(dx, shape));
        }
        if let Some(node) = node_g {
            grads.register::<Flex>(node.id, flex_tensor(dg, vec![s.channels]));
        }
        if let Some(node) = node_b {
            grads.register::<Flex>(node.id, flex_tensor(db, vec![s.channels]));
        }
    }
}

#[derive(Debug)]
struct ConvGrad;

impl Backward<Flex, 3> for ConvGrad {
    type State = (FloatTensor<Flex>, FloatTensor<Flex>);

    fn backward(self, ops: Ops<Self::State, 3>, grads: &mut Gradients, _: &mut Checkpointer) {
        let [node_x, node_w, node_b] = ops.parents;
        let dy = grads.consume::<Flex>(&ops.node).to_contiguous();
        let (x, w) = ops.state;
        let d = dims(&x, &w);
        let (x, w) = (x.to_contiguous(), w.to_contiguous());
        let k = if pointwise(&w) { 1 } else { 3 };
        let backward = if k == 1 {
            pointwise::backward
        } else {
            conv::backward
        };
        let (dx, dw, db) = backward(&d, x.storage(), w.storage(), dy.storage(), node_x.is_some());
        if let Some(node) = node_x {
            grads.register::<Flex>(node.id, flex_tensor(dx, vec![d.batch, d.c_in, d.h, d.w]));
        }
        if let Some(node) = node_w {
            grads.register::<Flex>(node.id, flex_tensor(dw, vec![d.c_out, d.c_in, k, k]));
        }
        if let Some(node) = node_b {
            grads.register::<Flex>(node.id, flex_tensor(db, vec![d.c_out]));
        }
    }
}

#[derive(Debug)]
struct Conv3Grad;

impl Backward<Flex, 3> for Conv3Grad {
    type State = (FloatTensor<Flex>, FloatTensor<Flex>);

    fn backward(self, ops: Ops<Self::State, 3>, grads: &mut Gradients, _: &mut Checkpointer) {
        let [node_x, node_w, node_b] = ops.parents;
        let dy = grads.consume::<Flex>(&ops.node).to_contiguous();
        let (x, w) = (ops.state.0.to_contiguous(), ops.state.1.to_contiguous());
        let (xs, ws, dys, want_dx) = (x.storage(), w.storage(), dy.storage(), node_x.is_some());
        let (dx, dw, db) = match dims_frames(&x, &w) {
            Some(d) => frames::backward(&d, xs, ws, dys, want_dx),
            #[cfg(target_arch = "x86_64")]
            None => conv3d::backward(&dims3(&x, &w), xs, ws, dys, want_dx),
            #[cfg(not(target_arch = "x86_64"))]
            None => unreachable!("conv3d: the caller checks `conv3d_available()`"),
        };
        let (x_shape, w_shape) = (
            x.shape().dims::<5>().to_vec(),
            w.shape().dims::<5>().to_vec(),
        );
        let b_shape = vec![w_shape[0]];
        for ((node, g), shape) in [node_x, node_w, node_b]
            .into_iter()
            .zip([dx, dw, db])
            .zip([x_shape, w_shape, b_shape])
        {
            if let Some(node) = node {
                grads.register::<Flex>(node.id, flex_tensor(g, shape));
            }
        }
    }
}

impl<C: CheckpointStrategy> KernelBackend for Autodiff<Flex, C> {
    fn conv(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
    ) -> FloatTensor<Self> {
        let parents = [x.node(), weight.node(), bias.node()];
        let y = flex_forward(x.primitive(), weight.primitive(), bias.primitive());
        match ConvGrad.prepare::<C>(parents).compute_bound().stateful() {
            OpsKind::Tracked(prep) => prep.finish((x.into_primitive(), weight.into_primitive()), y),
            OpsKind::UnTracked(prep) => prep.finish(y),
        }
    }

    fn bn_relu(
        x: FloatTensor<Self>,
        gamma: FloatTensor<Self>,
        beta: FloatTensor<Self>,
        eps: f64,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
        let parents = [x.node(), gamma.node(), beta.node()];
        let (y, mean, var) = flex_bn_relu(x.primitive(), gamma.primitive(), beta.primitive(), eps);
        let stats = (
            Self::from_inner(mean.clone()),
            Self::from_inner(var.clone()),
        );
        let y = match (BnReluGrad { eps })
            .prepare::<C>(parents)
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => {
                let state = (
                    x.into_primitive(),
                    y.clone(),
                    gamma.into_primitive(),
                    mean,
                    var,
                );
                prep.finish(state, y)
            }
            OpsKind::UnTracked(prep) => prep.finish(y),
        };
        (y, stats.0, stats.1)
    }

    fn upsample2x(x: FloatTensor<Self>) -> FloatTensor<Self> {
        let y = flex_upsample(x.primitive());
        let shape = x.primitive().shape().dims::<4>();
        match UpsampleGrad
            .prepare::<C>([x.node()])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => prep.finish(shape, y),
            OpsKind::UnTracked(prep) => prep.finish(y),
        }
    }

    fn conv3d(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
    ) -> FloatTensor<Self> {
        let parents = [x.node(), weight.node(), bias.node()];
        let y = flex_conv3d(x.primitive(), weight.primitive(), bias.primitive());
        match Conv3Grad.prepare::<C>(parents).compute_bound().stateful() {
            OpsKind::Tracked(prep) => prep.finish((x.into_primitive(), weight.into_primitive()), y),
            OpsKind::UnTracked(prep) => prep.finish(y),
        }
    }

    fn max_pool(x: FloatTensor<Self>, kt: usize) -> FloatTensor<Self> {
        let (y, idx) = flex_max_pool(x.primitive(), kt);
        let p = pool_shape(x.primitive(), kt);
        let shape = x.primitive().shape().dims::<5>().to_vec();
        match PoolGrad.prepare::<C>([x.node()]).compute_bound().stateful() {
            OpsKind::Tracked(prep) => prep.finish((p, shape, idx), y),
            OpsKind::UnTracked(prep) => prep.finish(y),
        }
    }
}

/// Set `BIOFACENET_KERNELS=burn` to run burn's own operations instead (to compare).
pub const ENV: &str = "BIOFACENET_KERNELS";

/// 0: not read yet; 1: on; 2: off.
static STATE: AtomicU8 = AtomicU8::new(0);

/// Whether our kernels are on: unless `BIOFACENET_KERNELS=burn` or `set_enabled(false)`.
pub fn enabled() -> bool {
    match STATE.load(Ordering::Relaxed) {
        0 => {
            let on = std::env::var(ENV).map_or(true, |v| v != "burn");
            set_enabled(on);
            on
        }
        s => s == 1,
    }
}

/// Turns our kernels on or off for the whole process (the benchmarks compare both).
pub fn set_enabled(on: bool) {
    STATE.store(if on { 1 } else { 2 }, Ordering::Relaxed);
}

/// Whether tensors on `device` take our kernels.
pub fn on_flex(device: &Device) -> bool {
    enabled() && device.clone().inner() == Device::flex()
}

/// Whether `conv` on `x` can take the fast path.
fn fast(conv: &Conv2d, x: &Tensor<4>) -> bool {
    let pad = match conv.padding {
        PaddingConfig2d::Same => conv.kernel_size[0] / 2,
        PaddingConfig2d::Valid => 0,
        PaddingConfig2d::Explicit(a, b, c, d) if a == b && b == c && c == d => a,
        PaddingConfig2d::Explicit(..) => usize::MAX,
    };
    let shape_ok = matches!((conv.kernel_size, pad), ([3, 3], 1) | ([1, 1], 0));
    shape_ok
        && conv.stride == [1, 1]
        && conv.dilation == [1, 1]
        && conv.groups == 1
        && x.dtype() == DType::F32
        && on_flex(&x.device())
}

/// `conv.forward(x)`, through the kernel where it applies.
pub fn conv2d(conv: &Conv2d, x: Tensor<4>) -> Tensor<4> {
    if !fast(conv, &x) {
        return conv.forward(x);
    }
    let weight = conv.weight.val();
    let bias = match &conv.bias {
        Some(b) => b.val(),
        None => Tensor::zeros([weight.dims()[0]], &x.device()),
    };
    Tensor::from_dispatch(<burn::backend::Dispatch as KernelBackend>::conv(
        x.into_dispatch(),
        weight.into_dispatch(),
        bias.into_dispatch(),
    ))
}

/// A 3×3 convolution, stride 1, padding 1, of `x` with `weight` `[O, C, 3, 3]` and `bias` `[O]`
/// given as tensors (a slice of a larger kernel, say): through the kernel on flex, burn's
/// convolution elsewhere.
pub fn conv2d_3x3(x: Tensor<4>, weight: Tensor<4>, bias: Tensor<1>) -> Tensor<4> {
    if !(x.dtype() == DType::F32 && on_flex(&x.device())) {
        let opts = burn::tensor::ops::ConvOptions::new([1, 1], [1, 1], [1, 1], 1);
        return burn::tensor::module::conv2d(x, weight, Some(bias), opts);
    }
    Tensor::from_dispatch(<burn::backend::Dispatch as KernelBackend>::conv(
        x.into_dispatch(),
        weight.into_dispatch(),
        bias.into_dispatch(),
    ))
}

/// A 3D convolution, stride 1, of `x` `[B, C, T, H, W]` with `weight` `[O, C, 3, 3, 3]`
/// (padding 1, on the fused kernel `conv3d`) or `[O, C, 1, k, k]`, k odd (padding
/// (0, k/2, k/2), on `frames`), and `bias` `[O]`. The caller checks `on_flex`, and
/// `conv3d_available()` for a 3×3×3 kernel.
pub fn conv3d_on_kernels(x: Tensor<5>, weight: Tensor<5>, bias: Tensor<1>) -> Tensor<5> {
    Tensor::from_dispatch(<burn::backend::Dispatch as KernelBackend>::conv3d(
        x.into_dispatch(),
        weight.into_dispatch(),
        bias.into_dispatch(),
    ))
}

/// Max pooling of `x` `[B, C, T, H, W]` over `kt × 2 × 2` windows (`kt` 1 or 2), stride the
/// window, sizes rounded down, on our kernel (`pool`). The caller checks `on_flex`.
pub fn max_pool3d(x: Tensor<5>, kt: usize) -> Tensor<5> {
    Tensor::from_dispatch(<burn::backend::Dispatch as KernelBackend>::max_pool(
        x.into_dispatch(),
        kt,
    ))
}

/// `relu(norm.forward(x))`, through the fused kernel in training on flex.
pub fn bn_relu(norm: &BatchNorm, x: Tensor<4>) -> Tensor<4> {
    let device = x.device();
    let train = device.is_autodiff() && norm.training.is_enabled();
    if !(train && x.dtype() == DType::F32 && on_flex(&device)) {
        return burn::tensor::activation::relu(norm.forward(x));
    }
    let (y, mean, var) = <burn::backend::Dispatch as KernelBackend>::bn_relu(
        x.into_dispatch(),
        norm.gamma.val().into_dispatch(),
        norm.beta.val().into_dispatch(),
        norm.epsilon,
    );
    let (mean, var) = (
        Tensor::<1>::from_dispatch(mean),
        Tensor::<1>::from_dispatch(var),
    );
    // The running statistics, as burn's `BatchNorm::forward` keeps them.
    let m = norm.momentum;
    let running = |state: &burn::module::RunningState<Tensor<1>>, batch: Tensor<1>| {
        let old = state.value_sync().to_device(&device);
        state.update(
            old.mul_scalar(1.0 - m)
                .add(batch.detach().mul_scalar(m))
                .detach(),
        );
    };
    running(&norm.running_mean, mean);
    running(&norm.running_var, var);
    Tensor::from_dispatch(y)
}

/// Bilinear upsampling of `x` to `[h, w]` (half-pixel centres), through the kernel when that is
/// exactly twice its size on flex.
pub fn upsample(x: Tensor<4>, size: [usize; 2]) -> Tensor<4> {
    let [_, _, h, w] = x.dims();
    if !(size == [2 * h, 2 * w] && x.dtype() == DType::F32 && on_flex(&x.device())) {
        use burn::tensor::module::interpolate;
        use burn::tensor::ops::{InterpolateMode, InterpolateOptions};
        let options = InterpolateOptions::new(InterpolateMode::Bilinear)
            .with_align_corners(false)
            .with_output_size(size);
        return interpolate(x, options);
    }
    Tensor::from_dispatch(<burn::backend::Dispatch as KernelBackend>::upsample2x(
        x.into_dispatch(),
    ))
}
