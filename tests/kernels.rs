//! Our kernels (`learn::kernels`) against burn's own modules on flex: the 3×3 and 1×1
//! convolutions, fused BatchNorm + ReLU and ×2 upsampling give the same outputs, gradients and
//! running statistics.

use biofacenet::learn::kernels;
use burn::nn::conv::Conv2dConfig;
use burn::nn::{BatchNormConfig, PaddingConfig2d};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Distribution, Tensor};

fn max_diff(a: Tensor<4>, b: Tensor<4>) -> f32 {
    (a - b).abs().max().into_scalar::<f32>()
}

#[test]
fn convolutions_match_burns_conv2d_forward_and_backward() {
    let device = Device::flex().autodiff();
    let shapes = [
        (3, 5, 7, 9, 6, 3),
        (1, 16, 8, 4, 4, 3),
        (2, 3, 1, 1, 5, 3),
        (3, 5, 7, 9, 6, 1),
        (5, 2, 3, 4, 4, 1),
    ];
    for (b, i, o, h, w, k) in shapes {
        let layer = Conv2dConfig::new([i, o], [k, k])
            .with_padding(PaddingConfig2d::Same)
            .init(&device);
        let x = Tensor::<4>::random([b, i, h, w], Distribution::Normal(0.0, 1.0), &device)
            .require_grad();
        let dy = Tensor::<4>::random([b, o, h, w], Distribution::Normal(0.0, 1.0), &device);
        let ours = kernels::conv2d(&layer, x.clone());
        let theirs = layer.forward(x.clone());
        let fwd = max_diff(ours.clone(), theirs.clone());
        assert!(
            fwd < 1e-4,
            "{b}×{i}→{o} @ {h}×{w}: forward differs by {fwd}"
        );

        let g1 = (ours * dy.clone()).sum().backward();
        let g2 = (theirs * dy).sum().backward();
        let gx = max_diff(x.grad(&g1).unwrap(), x.grad(&g2).unwrap());
        let weight = layer.weight.val();
        let gw = max_diff(weight.grad(&g1).unwrap(), weight.grad(&g2).unwrap());
        let bias = layer.bias.as_ref().unwrap().val();
        let gb: f32 = (bias.grad(&g1).unwrap() - bias.grad(&g2).unwrap())
            .abs()
            .max()
            .into_scalar();
        assert!(
            gx < 1e-3 && gw < 1e-3 && gb < 1e-3,
            "{b}×{i}→{o} @ {h}×{w}: grads {gx} {gw} {gb}"
        );
    }
}

#[test]
fn inference_device_and_other_layers_take_burns_path() {
    let device = Device::flex();
    let layer = Conv2dConfig::new([2, 3], [3, 3])
        .with_padding(PaddingConfig2d::Same)
        .init(&device);
    let x = Tensor::<4>::random([2, 2, 5, 5], Distribution::Normal(0.0, 1.0), &device);
    assert!(max_diff(kernels::conv2d(&layer, x.clone()), layer.forward(x.clone())) < 1e-5);
    let stride2 = Conv2dConfig::new([2, 3], [3, 3])
        .with_stride([2, 2])
        .init(&device);
    assert!(max_diff(kernels::conv2d(&stride2, x.clone()), stride2.forward(x)) == 0.0);
}

#[test]
fn fused_batch_norm_relu_matches_burns_in_training() {
    let device = Device::flex().autodiff();
    for (b, c, h, w) in [(4, 3, 5, 7), (16, 8, 8, 8), (1, 2, 1, 1)] {
        let ours = BatchNormConfig::new(c).init(&device);
        let theirs = BatchNormConfig::new(c).init(&device);
        let x = (Tensor::<4>::random([b, c, h, w], Distribution::Normal(0.0, 1.0), &device) * 3.0
            + 0.5)
            .detach()
            .require_grad();
        let dy = Tensor::<4>::random([b, c, h, w], Distribution::Normal(0.0, 1.0), &device);
        let y1 = kernels::bn_relu(&ours, x.clone());
        let y2 = relu(theirs.forward(x.clone()));
        let fwd = max_diff(y1.clone(), y2.clone());
        assert!(fwd < 1e-4, "{b}×{c} @ {h}×{w}: forward differs by {fwd}");
        let g1 = (y1 * dy.clone()).sum().backward();
        let g2 = (y2 * dy).sum().backward();
        let gx = max_diff(x.grad(&g1).unwrap(), x.grad(&g2).unwrap());
        assert!(
            gx < 1e-3,
            "{b}×{c} @ {h}×{w}: input gradient differs by {gx}"
        );
        for (p, q) in [(&ours.gamma, &theirs.gamma), (&ours.beta, &theirs.beta)] {
            let d: f32 = (p.val().grad(&g1).unwrap() - q.val().grad(&g2).unwrap())
                .abs()
                .max()
                .into_scalar();
            assert!(
                d < 1e-3,
                "{b}×{c} @ {h}×{w}: parameter gradient differs by {d}"
            );
        }
        for (p, q) in [
            (&ours.running_mean, &theirs.running_mean),
            (&ours.running_var, &theirs.running_var),
        ] {
            let d: f32 = (p.value() - q.value()).abs().max().into_scalar();
            assert!(
                d < 1e-4,
                "{b}×{c} @ {h}×{w}: running statistics differ by {d}"
            );
        }
    }
}

#[test]
fn upsampling_matches_burns_bilinear_and_falls_back_off_twice_the_size() {
    use burn::tensor::module::interpolate;
    use burn::tensor::ops::{InterpolateMode, InterpolateOptions};
    let device = Device::flex().autodiff();
    let burn_up = |x: Tensor<4>, size: [usize; 2]| {
        interpolate(
            x,
            InterpolateOptions::new(InterpolateMode::Bilinear)
                .with_align_corners(false)
                .with_output_size(size),
        )
    };
    for (b, c, h, w) in [(2, 3, 4, 5), (1, 1, 1, 1), (3, 2, 7, 2)] {
        let x = Tensor::<4>::random([b, c, h, w], Distribution::Normal(0.0, 1.0), &device)
            .require_grad();
        let dy = Tensor::<4>::random(
            [b, c, 2 * h, 2 * w],
            Distribution::Normal(0.0, 1.0),
            &device,
        );
        let ours = kernels::upsample(x.clone(), [2 * h, 2 * w]);
        let theirs = burn_up(x.clone(), [2 * h, 2 * w]);
        let fwd = max_diff(ours.clone(), theirs.clone());
        assert!(fwd < 1e-5, "{b}×{c} @ {h}×{w}: forward differs by {fwd}");
        let g1 = (ours * dy.clone()).sum().backward();
        let g2 = (theirs * dy).sum().backward();
        let gx = max_diff(x.grad(&g1).unwrap(), x.grad(&g2).unwrap());
        assert!(gx < 1e-4, "{b}×{c} @ {h}×{w}: gradient differs by {gx}");
    }
    let x = Tensor::<4>::random([1, 2, 5, 5], Distribution::Normal(0.0, 1.0), &device);
    let d = max_diff(kernels::upsample(x.clone(), [9, 11]), burn_up(x, [9, 11]));
    assert!(d == 0.0, "a size other than ×2 goes through burn");
}
