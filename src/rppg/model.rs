//! PhysNet (Yu et al., BMVC 2019) as rPPG-Toolbox builds it, `PhysNet_padding_Encoder_Decoder_MAX`:
//! a 3D CNN from DiffNormalized RGB clips [B, 3, T, H, W] to one rPPG value per frame [B, T].
//! Nine Conv3d + BatchNorm3d + ReLU blocks with spatial and spatio-temporal max pools (T/4 at
//! the bottleneck), two ConvTranspose3d + BatchNorm3d + ELU blocks that restore T, a spatial
//! mean and a 1×1×1 convolution. 768,577 parameters whatever the clip size. Module names
//! follow the toolbox's (`ConvBlockN.0` → `conv_block{n}.conv`, `.1` → `.bn`, `upsample.0` →
//! `upsample.conv`), so its state dicts map onto this model by a key rename.

use burn::module::Module;
use burn::nn::conv::{Conv3d, Conv3dConfig, ConvTranspose3d, ConvTranspose3dConfig};
use burn::nn::pool::{MaxPool2d, MaxPool2dConfig};
use burn::nn::{BatchNorm, BatchNormConfig, PaddingConfig3d};
use burn::tensor::activation::elu;
use burn::tensor::{DType, Device, Tensor};

use crate::error::{Error, Result};

/// Conv3d → BatchNorm3d → ReLU.
#[derive(Module, Debug)]
pub struct ConvBn {
    pub conv: Conv3d,
    pub bn: BatchNorm,
}

impl ConvBn {
    pub fn new(device: &Device, c: [usize; 2], k: [usize; 3], pad: (usize, usize, usize)) -> Self {
        Self {
            conv: Conv3dConfig::new(c, k)
                .with_padding(PaddingConfig3d::Explicit(pad.0, pad.1, pad.2))
                .init(device),
            bn: BatchNormConfig::new(c[1]).init(device),
        }
    }

    pub fn forward(&self, x: Tensor<5>) -> Tensor<5> {
        bn_relu_3d(&self.bn, conv3d(&self.conv, x))
    }
}

/// A Conv3d, through our kernels (`learn::kernels`) on flex where it has stride 1, no dilation
/// and one group: a 3×3×3 kernel with padding 1 on the fused 3D kernel on CPUs that have it
/// (x86-64 with AVX-512 or AVX2 + FMA), else as three 2D convolutions (`conv3d_taps`); a
/// 1×k×k kernel (k odd) with padding (0, k/2, k/2), PhysNet's first layer, frame by frame
/// (`kernels::frames`). All are faster here than burn's 3D convolution, which every other
/// convolution takes.
pub fn conv3d(conv: &Conv3d, x: Tensor<5>) -> Tensor<5> {
    let plain = conv.stride == [1, 1, 1] && conv.dilation == [1, 1, 1] && conv.groups == 1;
    let [kt, kh, kw] = conv.kernel_size;
    let k333 =
        conv.kernel_size == [3, 3, 3] && matches!(conv.padding, PaddingConfig3d::Explicit(1, 1, 1));
    let r = kh / 2;
    let k1kk = kt == 1
        && kh == kw
        && kh % 2 == 1
        && matches!(conv.padding, PaddingConfig3d::Explicit(0, a, b) if a == r && b == r);
    if !(plain
        && (k333 || k1kk)
        && x.dtype() == DType::F32
        && crate::learn::kernels::on_flex(&x.device()))
    {
        return conv.forward(x);
    }
    if k333 && !crate::learn::kernels::conv3d_available() {
        return conv3d_taps(conv, x);
    }
    let weight = conv.weight.val();
    let bias = match &conv.bias {
        Some(bias) => bias.val(),
        None => Tensor::zeros([weight.dims()[0]], &x.device()),
    };
    crate::learn::kernels::conv3d_on_kernels(x, weight, bias)
}

/// A 3×3×3 Conv3d (stride 1, padding 1) as three 3×3 convolutions of frames, one per temporal
/// tap, summed: `out[t] = b + Σ_dt W[·, ·, dt] ⋆ x[t + dt − 1]` (zero frames outside the clip),
/// on the encoder's 2D kernel.
pub fn conv3d_taps(conv: &Conv3d, x: Tensor<5>) -> Tensor<5> {
    let [b, c, t, h, w] = x.dims();
    let weight = conv.weight.val();
    let o = weight.dims()[0];
    let device = x.device();
    let zero = Tensor::<5>::zeros([b, 1, c, h, w], &device);
    // [B, T + 2, C, H, W]: frames first, a zero frame at each end.
    let frames = Tensor::cat(vec![zero.clone(), x.permute([0, 2, 1, 3, 4]), zero], 1);
    let mut out: Option<Tensor<4>> = None;
    for dt in 0..3 {
        let xs = frames
            .clone()
            .slice([0..b, dt..dt + t])
            .reshape([b * t, c, h, w]);
        let ws = weight
            .clone()
            .slice([0..o, 0..c, dt..dt + 1])
            .reshape([o, c, 3, 3]);
        let bias = match (&conv.bias, dt) {
            (Some(bias), 0) => bias.val(),
            _ => Tensor::zeros([o], &device),
        };
        let y = crate::learn::kernels::conv2d_3x3(xs, ws, bias);
        out = Some(match out {
            Some(acc) => acc + y,
            None => y,
        });
    }
    out.expect("three taps")
        .reshape([b, t, o, h, w])
        .permute([0, 2, 1, 3, 4])
}

/// BatchNorm3d + ReLU. It is BatchNorm2d + ReLU over (B, C, T·H, W), the same statistics per
/// channel, so the encoder's fused kernel (`learn::kernels::bn_relu`) serves it where it applies
/// (training on flex) and burn's operations elsewhere.
pub fn bn_relu_3d(bn: &BatchNorm, y: Tensor<5>) -> Tensor<5> {
    let [b, c, t, h, w] = y.dims();
    crate::learn::kernels::bn_relu(bn, y.reshape([b, c, t * h, w])).reshape([b, c, t, h, w])
}

/// MaxPool3d((1, 2, 2)): our kernel on flex (`learn::kernels::max_pool3d`), elsewhere a 2×2
/// `pool` over each frame's 2×2 blocks.
pub fn pool_frames(pool: &MaxPool2d, x: Tensor<5>) -> Tensor<5> {
    if x.dtype() == DType::F32 && crate::learn::kernels::on_flex(&x.device()) {
        return crate::learn::kernels::max_pool3d(x, 1);
    }
    let [b, c, t, h, w] = x.dims();
    pool.forward(x.reshape([b, c * t, h, w]))
        .reshape([b, c, t, h / 2, w / 2])
}

/// ConvTranspose3d (kernel [4, 1, 1], stride [2, 1, 1], padding [1, 0, 0]: T doubles) →
/// BatchNorm3d → ELU.
#[derive(Module, Debug)]
pub struct UpBlock {
    pub conv: ConvTranspose3d,
    pub bn: BatchNorm,
}

impl UpBlock {
    pub fn new(device: &Device) -> Self {
        Self {
            conv: ConvTranspose3dConfig::new([64, 64], [4, 1, 1])
                .with_stride([2, 1, 1])
                .with_padding([1, 0, 0])
                .init(device),
            bn: BatchNormConfig::new(64).init(device),
        }
    }

    pub fn forward(&self, x: Tensor<5>) -> Tensor<5> {
        elu(self.bn.forward(self.conv.forward(x)), 1.0)
    }
}

#[derive(Module, Debug)]
pub struct PhysNet {
    pub conv_block1: ConvBn,
    pub conv_block2: ConvBn,
    pub conv_block3: ConvBn,
    pub conv_block4: ConvBn,
    pub conv_block5: ConvBn,
    pub conv_block6: ConvBn,
    pub conv_block7: ConvBn,
    pub conv_block8: ConvBn,
    pub conv_block9: ConvBn,
    pub upsample: UpBlock,
    pub upsample2: UpBlock,
    pub conv_block10: Conv3d,
    pool: MaxPool2d,
}

/// The toolbox's parameter count (its README and `RPPG.md`).
pub const PHYSNET_PARAMS: usize = 768_577;
/// The BatchNorm channels (16 + 32 + 7·64 + 2·64): burn's `num_params` also counts each
/// channel's running mean and variance, which PyTorch keeps as buffers.
pub const PHYSNET_BN_CHANNELS: usize = 624;

impl PhysNet {
    pub fn new(device: &Device) -> Self {
        let b = |c0, c1| ConvBn::new(device, [c0, c1], [3, 3, 3], (1, 1, 1));
        Self {
            conv_block1: ConvBn::new(device, [3, 16], [1, 5, 5], (0, 2, 2)),
            conv_block2: b(16, 32),
            conv_block3: b(32, 64),
            conv_block4: b(64, 64),
            conv_block5: b(64, 64),
            conv_block6: b(64, 64),
            conv_block7: b(64, 64),
            conv_block8: b(64, 64),
            conv_block9: b(64, 64),
            upsample: UpBlock::new(device),
            upsample2: UpBlock::new(device),
            conv_block10: Conv3dConfig::new([64, 1], [1, 1, 1]).init(device),
            pool: MaxPool2dConfig::new([2, 2]).with_strides([2, 2]).init(),
        }
    }

    /// What a clip must be: 3 channels, T a multiple of 4 (two temporal halvings), H and W at
    /// least 16 (four spatial halvings, each rounding down as PyTorch's pools do: 72 → 4).
    pub fn check_input(dims: [usize; 5]) -> Result<()> {
        let [b, c, t, h, w] = dims;
        if b == 0 || c != 3 || t == 0 || !t.is_multiple_of(4) || h < 16 || w < 16 {
            return Err(Error::invalid(
                "clip",
                format!("[B, 3, T, H, W] with T a multiple of 4 and H, W ≥ 16, got {dims:?}"),
            ));
        }
        Ok(())
    }

    /// Max pool (1, 2, 2).
    pub fn pool_spatial(&self, x: Tensor<5>) -> Tensor<5> {
        pool_frames(&self.pool, x)
    }

    /// MaxPool3d((2, 2, 2), stride 2): our kernel on flex, elsewhere the spatial max, then the
    /// max of frame pairs.
    pub fn pool_spatiotemporal(&self, x: Tensor<5>) -> Tensor<5> {
        if x.dtype() == DType::F32 && crate::learn::kernels::on_flex(&x.device()) {
            return crate::learn::kernels::max_pool3d(x, 2);
        }
        let y = pool_frames(&self.pool, x);
        let [b, c, t, h, w] = y.dims();
        // Pairs of frames as a (2, 1) max pool over a (T, H·W) image: burn's pool keeps its
        // indices for the backward pass, where a max over a split axis is 10× slower.
        let time = MaxPool2dConfig::new([2, 1]).with_strides([2, 1]).init();
        time.forward(y.reshape([b, c, t, h * w]))
            .reshape([b, c, t / 2, h, w])
    }

    /// [B, 3, T, H, W] → the rPPG signal [B, T].
    pub fn forward(&self, x: Tensor<5>) -> Tensor<2> {
        let [b, _, t, _, _] = x.dims();
        let x = self.pool_spatial(self.conv_block1.forward(x));
        let x = self.conv_block3.forward(self.conv_block2.forward(x));
        let x = self.pool_spatiotemporal(x);
        let x = self.conv_block5.forward(self.conv_block4.forward(x));
        let x = self.pool_spatiotemporal(x);
        let x = self.conv_block7.forward(self.conv_block6.forward(x));
        let x = self.pool_spatial(x);
        let x = self.conv_block9.forward(self.conv_block8.forward(x));
        let x = self.upsample2.forward(self.upsample.forward(x));
        // AdaptiveAvgPool3d((T, 1, 1)): T is already the clip's, so a spatial mean.
        let x = x.mean_dim(4).mean_dim(3);
        self.conv_block10.forward(x).reshape([b, t])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::activation::relu;

    #[test]
    fn physnet_has_the_toolboxs_parameter_count_and_output_shape() {
        let device = Device::flex();
        let m = PhysNet::new(&device);
        assert_eq!(m.num_params(), PHYSNET_PARAMS + 2 * PHYSNET_BN_CHANNELS);
        let x = Tensor::<5>::zeros([2, 3, 8, 16, 16], &device);
        assert_eq!(m.forward(x).dims(), [2, 8]);
        assert!(PhysNet::check_input([1, 3, 8, 16, 16]).is_ok());
        assert!(PhysNet::check_input([1, 3, 128, 72, 72]).is_ok());
        for bad in [
            [1, 3, 6, 16, 16],
            [1, 1, 8, 16, 16],
            [1, 3, 8, 8, 16],
            [0, 3, 8, 16, 16],
        ] {
            assert!(PhysNet::check_input(bad).is_err(), "{bad:?}");
        }
    }

    /// The model's 3×3×3 convolution (the fused kernel, and three 2D taps), its 1×5×5 one
    /// (frame by frame), its BatchNorm3d + ReLU (the 2D kernel) and its temporal pool equal
    /// burn's own 3D operations, values and gradients (input, weight, bias, BatchNorm's γ and
    /// β), in training on flex.
    #[test]
    fn the_fast_paths_equal_burns_3d_operations_and_gradients() {
        use burn::tensor::{Distribution, Gradients};
        let device = Device::flex().autodiff();
        device.seed(4);
        let block = ConvBn::new(&device, [5, 6], [3, 3, 3], (1, 1, 1));
        let first = ConvBn::new(&device, [5, 6], [1, 5, 5], (0, 2, 2));
        let uniform = Distribution::Uniform(-1.0, 1.0);
        let x = Tensor::<5>::random([2, 5, 8, 9, 7], uniform, &device).require_grad();
        let target = Tensor::<5>::random([2, 6, 8, 9, 7], uniform, &device);
        let loss = |y: Tensor<5>| (y * target.clone()).sum();
        let close = |a: Vec<f32>, b: Vec<f32>, what: &str| {
            assert_eq!(a.len(), b.len(), "{what}");
            let scale = b.iter().fold(1e-6f32, |m, v| m.max(v.abs()));
            let worst = a
                .iter()
                .zip(&b)
                .fold(0.0f32, |m, (p, q)| m.max((p - q).abs()));
            assert!(
                worst <= 1e-4 * scale,
                "{what}: {worst} against a scale of {scale}"
            );
        };
        let v5 = |t: Tensor<5>| crate::decoder::to_vec(t);
        let g1d = |t: Tensor<1>, g: &Gradients| crate::decoder::to_vec(t.grad(g).unwrap());
        // The convolution alone (under BatchNorm its bias has no gradient to compare), on the
        // fused kernel and as three 2D taps, and the 1×5×5 one frame by frame.
        for (path, conv, ours) in [
            ("conv3d", &block.conv, conv3d(&block.conv, x.clone())),
            (
                "conv3d as taps",
                &block.conv,
                conv3d_taps(&block.conv, x.clone()),
            ),
            ("conv3d 1×5×5", &first.conv, conv3d(&first.conv, x.clone())),
        ] {
            let burns = conv.forward(x.clone());
            close(v5(ours.clone()), v5(burns.clone()), path);
            let (g1, g2) = (loss(ours).backward(), loss(burns).backward());
            let grad = |t: Tensor<5>| (v5(t.grad(&g1).unwrap()), v5(t.grad(&g2).unwrap()));
            let (a, b) = grad(x.clone());
            close(a, b, &format!("{path}: input gradient"));
            let (a, b) = grad(conv.weight.val());
            close(a, b, &format!("{path}: weight gradient"));
            let bias = conv.bias.as_ref().unwrap().val();
            let name = format!("{path}: bias gradient");
            close(g1d(bias.clone(), &g1), g1d(bias, &g2), &name);
        }
        // The block: convolution, BatchNorm3d in training, ReLU.
        let ours = loss(block.forward(x.clone()));
        let burns = loss(relu(block.bn.forward(block.conv.forward(x.clone()))));
        let v1 = |t: Tensor<1>| crate::decoder::to_vec(t);
        close(v1(ours.clone()), v1(burns.clone()), "block");
        let (g1, g2) = (ours.backward(), burns.backward());
        close(
            v5(x.grad(&g1).unwrap()),
            v5(x.grad(&g2).unwrap()),
            "block input gradient",
        );
        for (name, p) in [
            ("gamma", block.bn.gamma.val()),
            ("beta", block.bn.beta.val()),
        ] {
            close(g1d(p.clone(), &g1), g1d(p, &g2), name);
        }
        // The temporal pool: a (2, 1) max pool against a max over frame pairs.
        let net = PhysNet::new(&device);
        let p = Tensor::<5>::random([1, 3, 8, 6, 6], uniform, &device);
        let pooled = net.pool_spatiotemporal(p.clone());
        let reference = net
            .pool_spatial(p)
            .reshape([1, 3, 4, 2, 3, 3])
            .max_dim(3)
            .reshape([1, 3, 4, 3, 3]);
        close(v5(pooled), v5(reference), "temporal pool");
    }
}
