//! One PhysNet training step (forward, negative Pearson, backward, Adam) on burn's flex CPU
//! backend: `cargo run --release --example physnet_step [SIZE] [BATCH] [T] [STEPS]`
//! (default 36 px, batch 4, 128 frames, 3 steps); prints each step's seconds.

use biofacenet::rppg::{loss::neg_pearson, model::PhysNet};
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Device, Distribution, Tensor};

fn main() {
    let a: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|s| s.parse().ok())
        .collect();
    let (size, batch, t, steps) = (
        *a.first().unwrap_or(&36),
        *a.get(1).unwrap_or(&4),
        *a.get(2).unwrap_or(&128),
        *a.get(3).unwrap_or(&3),
    );
    let device = Device::flex().autodiff();
    device.seed(1);
    let mut model = PhysNet::new(&device);
    let mut optim = AdamConfig::new().init();
    for s in 0..steps {
        let x = Tensor::<5>::random(
            [batch, 3, t, size, size],
            Distribution::Normal(0.0, 1.0),
            &device,
        );
        let y = Tensor::<2>::random([batch, t], Distribution::Normal(0.0, 1.0), &device);
        let start = std::time::Instant::now();
        let loss = neg_pearson(model.forward(x), y);
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        model = optim.step(1e-3, model, grads);
        println!(
            "step {s}: {:.2} s ({size} px, batch {batch}, T {t})",
            start.elapsed().as_secs_f64()
        );
    }
}
