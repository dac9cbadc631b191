//! The burn encoder's raw outputs on one image, for `scripts/torch_reference.py --load`:
//! the run's best model (the one `train` exports to `RUN/model.safetensors`) in inference
//! mode (BatchNorm on its running statistics) on IMAGE loaded as `decompose` loads it.
//!
//!     cargo run --release --example encoder_reference -- RUN IMAGE OUT_DIR
//!
//! Writes OUT_DIR/input.npy (the encoder's input, float32 [1, 3, H, W], linear RGB, masked
//! pixels zero), maps.npy ([1, maps, H, W] logits), light.npy ([1, 15]) and camera.npy ([1, 2])
//! (each head only when the run's scene predicts it).

use std::path::{Path, PathBuf};

use biofacenet::backend::Backend;
use biofacenet::learn::checkpoint::{RunPaths, load_model};
use biofacenet::learn::config::TrainConfig;
use biofacenet::learn::data::{Dataset, Item, load_albedo_and_mask};
use burn::tensor::Tensor;
use ndarray::{ArrayD, IxDyn};
use ndarray_npy::WriteNpyExt;

fn write<const D: usize>(dir: &Path, name: &str, t: Tensor<D>) -> anyhow::Result<()> {
    let dims = t.dims().to_vec();
    let values: Vec<f32> = t
        .into_data()
        .try_to_vec::<f32>()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let arr = ArrayD::from_shape_vec(IxDyn(&dims), values)?;
    let path = dir.join(format!("{name}.npy"));
    arr.write_npy(std::io::BufWriter::new(std::fs::File::create(&path)?))?;
    println!("wrote {} {:?}", path.display(), dims);
    Ok(())
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [run, image, out] = args.as_slice() else {
        anyhow::bail!("usage: encoder_reference RUN IMAGE OUT_DIR");
    };
    let (run, image, out) = (PathBuf::from(run), PathBuf::from(image), PathBuf::from(out));
    std::fs::create_dir_all(&out)?;
    let paths = RunPaths { root: run.clone() };
    let cfg = TrainConfig::load(&paths.config())?;
    let device = Backend::Flex.device()?;
    let model = load_model(&cfg, &paths.best_model(), &device)?;
    let size = cfg.data.size;
    let (rgb, mask) = load_albedo_and_mask(&image, None, size, cfg.data.transfer)?;
    let data = Dataset {
        size,
        items: vec![Item {
            id: "reference".into(),
            rgb,
            mask,
            truth: None,
        }],
    };
    let (x, _) = data.batch(&[0], &device);
    let enc = model.forward(x.clone());
    write(&out, "input", x)?;
    write(&out, "maps", enc.maps)?;
    if let Some(l) = enc.light_logits {
        write(&out, "light", l)?;
    }
    if let Some(c) = enc.camera_logits {
        write(&out, "camera", c)?;
    }
    Ok(())
}
