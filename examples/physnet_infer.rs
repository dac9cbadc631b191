//! PhysNet inference time on burn's flex backend, plain and autodiff devices:
//! `cargo run --release --example physnet_infer [SIZE] [BATCH] [T]`.
use biofacenet::rppg::model::PhysNet;
use burn::module::Module;
use burn::tensor::{Device, Distribution, Tensor};

fn main() {
    let a: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|s| s.parse().ok())
        .collect();
    let (size, batch, t) = (
        *a.first().unwrap_or(&32),
        *a.get(1).unwrap_or(&4),
        *a.get(2).unwrap_or(&64),
    );
    for (name, device) in [
        ("flex", Device::flex()),
        ("flex autodiff, valid()", Device::flex().autodiff()),
    ] {
        let m = PhysNet::new(&device).valid();
        let dev = device.clone().inner();
        for _ in 0..2 {
            let x = Tensor::<5>::random(
                [batch, 3, t, size, size],
                Distribution::Normal(0.0, 1.0),
                &dev,
            );
            let s = std::time::Instant::now();
            let y = m.forward(x);
            let _ = biofacenet::decoder::to_vec(y);
            println!("{name}: {:.3} s", s.elapsed().as_secs_f64());
        }
    }
}
