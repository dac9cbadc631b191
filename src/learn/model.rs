//! The encoder: a fully convolutional U-Net predicting per-pixel maps (fmel, fblood logits, and
//! shading / specular only in a photo scene) plus fully connected heads on the bottleneck for
//! the 15 light and 2 camera parameters (only for what the scene predicts). Its raw outputs
//! are mapped to physical quantities by the decoder (PHYSICS.md §2–4: u = 0.01 + 0.99·σ(z),
//! softmax light weights, T = 4000 + 21000·σ(z), b = 6·σ(z) - 3).

use burn::module::Module;
use burn::nn::conv::{Conv2d, Conv2dConfig, ConvTranspose2d, ConvTranspose2dConfig};
use burn::nn::pool::{MaxPool2d, MaxPool2dConfig};
use burn::nn::{BatchNorm, BatchNormConfig, Linear, LinearConfig, PaddingConfig2d};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor};
use serde::{Deserialize, Serialize};

use super::kernels;
use crate::decoder::DecoderInput;
use crate::error::{Error, Result};
use crate::physics::camera::N_CAMERA_PARAMS;
use crate::physics::light::N_LIGHT_PARAMS;
use crate::scene::{Mode, Scene, SceneKind};

/// Model size (user-facing TOML).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ModelConfig {
    /// Filters per U-Net level; the paper uses [32, 64, 128, 256, 512].
    pub filters: Vec<usize>,
    /// Hidden width of the light and camera heads.
    pub head_hidden: usize,
    /// What the encoder sees: `linear` (linear RGB, as the paper) or `log` (log of linear RGB,
    /// floored at 1e-4: absorbances add, as in Beer–Lambert; no measured gain in 10 epochs).
    pub input: EncoderInput,
    /// Per-pixel Levenberg–Marquardt steps that refine the encoder's maps against the input
    /// under the predicted light and camera (`src/refine.rs`), at `evaluate` and `decompose`
    /// (0: the encoder's maps as they are, as the paper). The per-epoch validation in
    /// `metrics.csv` scores the encoder alone.
    pub refine_steps: usize,
    /// Joint refinement steps of the maps *and* each image's light and camera logits, run
    /// before `refine_steps` (`learn::refine::scene::refine_scene`; 0: the light and camera as predicted).
    pub refine_scene_steps: usize,
    /// The coarse light and camera search before `refine_scene_steps` (`[model.search]`).
    pub search: crate::learn::refine::Search,
    /// Width of the per-pixel branch (0: none, the paper's U-Net alone): 1×1 convolutions on
    /// each pixel's optical density (−ln linear RGB), whose first layer is modulated (FiLM) by
    /// the light and camera logits when the scene predicts them. Its logits are added to the
    /// U-Net's fmel and fblood logits: the U-Net adds spatial context to a per-pixel inverse
    /// of the decoder (taught first on random pixels: `OptimConfig::pixel_steps`).
    pub pixel_hidden: usize,
    /// How each up block doubles the resolution: `bilinear` (the paper's; then concatenated
    /// with the skip) or `transposed` (a learned 2×2 stride-2 transposed convolution to the
    /// skip's channels, as the original U-Net; its 3×3 convolutions see fewer channels).
    pub upsample: Upsample,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Upsample {
    #[default]
    Bilinear,
    Transposed,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum EncoderInput {
    Log,
    #[default]
    Linear,
}

impl Default for ModelConfig {
    fn default() -> Self {
        Self {
            filters: vec![16, 32, 64],
            head_hidden: 64,
            input: EncoderInput::Linear,
            refine_steps: 0,
            refine_scene_steps: 0,
            search: Default::default(),
            pixel_hidden: 0,
            upsample: Upsample::Bilinear,
        }
    }
}

impl ModelConfig {
    pub fn paper() -> Self {
        Self {
            filters: vec![32, 64, 128, 256, 512],
            head_hidden: 256,
            input: EncoderInput::Linear,
            refine_steps: 0,
            refine_scene_steps: 0,
            search: Default::default(),
            pixel_hidden: 0,
            upsample: Upsample::Bilinear,
        }
    }

    pub fn validate(&self, image_size: usize) -> Result<()> {
        if self.filters.len() < 2 || self.filters.contains(&0) {
            return Err(Error::invalid(
                "model.filters",
                "at least two positive filter counts",
            ));
        }
        let div = 1usize << (self.filters.len() - 1);
        if !image_size.is_multiple_of(div) {
            return Err(Error::invalid(
                "data.size",
                format!(
                    "an image size divisible by 2^(levels-1) = {div} for {} U-Net levels, got {image_size}",
                    self.filters.len()
                ),
            ));
        }
        if self.head_hidden == 0 {
            return Err(Error::invalid("model.head_hidden", "a positive width"));
        }
        Ok(())
    }

    /// Build the encoder for a scene.
    pub fn init(&self, scene: &Scene, device: &Device) -> UNet {
        let maps = if scene.kind == SceneKind::Photo { 4 } else { 2 };
        let conv = |i: usize, o: usize| DoubleConv::new(i, o, device);
        let f = &self.filters;
        let down: Vec<DoubleConv> = (0..f.len())
            .map(|l| conv(if l == 0 { 3 } else { f[l - 1] }, f[l]))
            .collect();
        let transposed = self.upsample == Upsample::Transposed;
        let up: Vec<DoubleConv> = (0..f.len() - 1)
            .rev()
            .map(|l| {
                conv(
                    if transposed {
                        2 * f[l]
                    } else {
                        f[l + 1] + f[l]
                    },
                    f[l],
                )
            })
            .collect();
        let upsample: Vec<ConvTranspose2d> = if transposed {
            (0..f.len() - 1)
                .rev()
                .map(|l| {
                    ConvTranspose2dConfig::new([f[l + 1], f[l]], [2, 2])
                        .with_stride([2, 2])
                        .init(device)
                })
                .collect()
        } else {
            Vec::new()
        };
        let bottleneck = *f.last().expect("validated");
        let cond = usize::from(scene.light.mode == Mode::Predicted) * N_LIGHT_PARAMS
            + usize::from(scene.camera.mode == Mode::Predicted) * N_CAMERA_PARAMS;
        let pixel = (self.pixel_hidden > 0).then(|| {
            let p = self.pixel_hidden;
            let one = |i: usize, o: usize| Conv2dConfig::new([i, o], [1, 1]).init(device);
            PixelBranch {
                conv1: one(3, p),
                conv2: one(p, p),
                conv3: one(p, 2),
                film: (cond > 0).then(|| LinearConfig::new(cond, 2 * p).init(device)),
            }
        });
        let head = |out: usize| Head {
            fc1: LinearConfig::new(bottleneck, self.head_hidden).init(device),
            fc2: LinearConfig::new(self.head_hidden, out).init(device),
        };
        UNet {
            down,
            up,
            upsample,
            pool: MaxPool2dConfig::new([2, 2]).with_strides([2, 2]).init(),
            // With a per-pixel branch, the U-Net's logits start at zero: the sum starts at the
            // branch's inverse and the U-Net learns what context adds.
            out: if pixel.is_some() {
                Conv2dConfig::new([f[0], maps], [1, 1])
                    .with_initializer(burn::nn::Initializer::Zeros)
                    .init(device)
            } else {
                Conv2dConfig::new([f[0], maps], [1, 1]).init(device)
            },
            log_input: self.input == EncoderInput::Log,
            pixel,
            light: (scene.light.mode == Mode::Predicted).then(|| head(N_LIGHT_PARAMS)),
            camera: (scene.camera.mode == Mode::Predicted).then(|| head(N_CAMERA_PARAMS)),
        }
    }
}

/// (3×3 conv → BatchNorm → ReLU) × 2.
#[derive(Module, Debug)]
pub struct DoubleConv {
    conv1: Conv2d,
    norm1: BatchNorm,
    conv2: Conv2d,
    norm2: BatchNorm,
}

impl DoubleConv {
    fn new(input: usize, output: usize, device: &Device) -> Self {
        let conv = |i, o| {
            Conv2dConfig::new([i, o], [3, 3])
                .with_padding(PaddingConfig2d::Same)
                .init(device)
        };
        Self {
            conv1: conv(input, output),
            norm1: BatchNormConfig::new(output).init(device),
            conv2: conv(output, output),
            norm2: BatchNormConfig::new(output).init(device),
        }
    }

    fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let x = kernels::bn_relu(&self.norm1, kernels::conv2d(&self.conv1, x));
        kernels::bn_relu(&self.norm2, kernels::conv2d(&self.conv2, x))
    }
}

/// Global-average-pooled bottleneck → hidden → outputs.
#[derive(Module, Debug)]
pub struct Head {
    fc1: Linear,
    fc2: Linear,
}

impl Head {
    fn forward(&self, pooled: Tensor<2>) -> Tensor<2> {
        self.fc2.forward(relu(self.fc1.forward(pooled)))
    }
}

/// The per-pixel branch (`ModelConfig::pixel_hidden`): optical density → 1×1 conv → FiLM →
/// ReLU → 1×1 conv → ReLU → 1×1 conv to the two map logits.
#[derive(Module, Debug)]
pub struct PixelBranch {
    conv1: Conv2d,
    conv2: Conv2d,
    conv3: Conv2d,
    /// Scale and shift of the first layer from the light and camera logits: [N, 2·hidden].
    film: Option<Linear>,
}

impl PixelBranch {
    /// `x`: linear RGB [N, 3, H, W]; `cond`: the light and camera logits [N, K] (those the
    /// scene predicts). Returns the two map logits [N, 2, H, W].
    pub fn forward(&self, x: Tensor<4>, cond: Option<Tensor<2>>) -> Tensor<4> {
        // Optical density, floored where the input is black (masked pixels): bounded inputs.
        let od = x.clamp_min(1e-4).log().neg();
        let mut h = kernels::conv2d(&self.conv1, od);
        if let (Some(film), Some(cond)) = (&self.film, cond) {
            let [n, p, _, _] = h.dims();
            let code = film.forward(cond);
            let gamma = code.clone().narrow(1, 0, p).reshape([n, p, 1, 1]);
            let beta = code.narrow(1, p, p).reshape([n, p, 1, 1]);
            h = h.clone() + h * gamma + beta;
        }
        let h = relu(kernels::conv2d(&self.conv2, relu(h)));
        kernels::conv2d(&self.conv3, h)
    }
}

/// The per-pixel branch's condition: the light and camera logits side by side.
pub fn condition(light: &Option<Tensor<2>>, camera: &Option<Tensor<2>>) -> Option<Tensor<2>> {
    let parts: Vec<Tensor<2>> = light.iter().chain(camera.iter()).cloned().collect();
    (!parts.is_empty()).then(|| Tensor::cat(parts, 1))
}

#[derive(Module, Debug)]
pub struct UNet {
    down: Vec<DoubleConv>,
    up: Vec<DoubleConv>,
    /// One transposed convolution per up block (`Upsample::Transposed`); empty: bilinear.
    upsample: Vec<ConvTranspose2d>,
    pool: MaxPool2d,
    out: Conv2d,
    log_input: bool,
    pixel: Option<PixelBranch>,
    light: Option<Head>,
    camera: Option<Head>,
}

/// The encoder's raw outputs.
pub struct EncoderOutput {
    /// [N, maps, H, W]: fmel, fblood logits (+ shading, specular in a photo scene).
    pub maps: Tensor<4>,
    pub light_logits: Option<Tensor<2>>,
    pub camera_logits: Option<Tensor<2>>,
}

impl EncoderOutput {
    /// What the physics decoder consumes.
    pub fn decoder_input(&self) -> DecoderInput {
        let [n, c, h, w] = self.maps.dims();
        let map = |i: usize| self.maps.clone().narrow(1, i, 1).reshape([n, h, w]);
        DecoderInput {
            u_mel: DecoderInput::u_from_logits(map(0)),
            u_blood: DecoderInput::u_from_logits(map(1)),
            light_logits: self.light_logits.clone(),
            camera_logits: self.camera_logits.clone(),
            shading: (c == 4).then(|| map(2)),
            specular: (c == 4).then(|| map(3)),
        }
    }
}

impl UNet {
    /// `x`: linear RGB albedo [N, 3, H, W] (masked pixels zero).
    pub fn forward(&self, x: Tensor<4>) -> EncoderOutput {
        let pixel_input = self.pixel.as_ref().map(|_| x.clone());
        let mut skips = Vec::with_capacity(self.down.len());
        let mut h = if self.log_input {
            x.clamp_min(1e-4).log()
        } else {
            x
        };
        for (l, block) in self.down.iter().enumerate() {
            if l > 0 {
                h = self.pool.forward(h);
            }
            h = block.forward(h);
            skips.push(h.clone());
        }
        skips.pop();
        let [n, c, _, _] = h.dims();
        let pooled = h.clone().mean_dims(&[2, 3]).reshape([n, c]);
        for (i, block) in self.up.iter().enumerate() {
            let skip = skips.pop().expect("one skip per up block");
            let [_, _, sh, sw] = skip.dims();
            let upsampled = match self.upsample.get(i) {
                Some(t) => t.forward(h),
                None => kernels::upsample(h, [sh, sw]),
            };
            h = block.forward(Tensor::cat(vec![upsampled, skip], 1));
        }
        let mut maps = kernels::conv2d(&self.out, h);
        let light_logits = self.light.as_ref().map(|head| head.forward(pooled.clone()));
        let camera_logits = self.camera.as_ref().map(|head| head.forward(pooled));
        if let (Some(branch), Some(x)) = (&self.pixel, pixel_input) {
            let add = branch.forward(x, condition(&light_logits, &camera_logits));
            let [n, c, hh, ww] = maps.dims();
            let add = if c > 2 {
                Tensor::cat(
                    vec![add, Tensor::zeros([n, c - 2, hh, ww], &maps.device())],
                    1,
                )
            } else {
                add
            };
            maps = maps + add;
        }
        EncoderOutput {
            maps,
            light_logits,
            camera_logits,
        }
    }

    /// The per-pixel branch, when the model has one.
    pub fn pixel_branch(&self) -> Option<&PixelBranch> {
        self.pixel.as_ref()
    }
}
