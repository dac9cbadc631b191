//! rPPG-Toolbox's released PhysNet state dicts (`final_model_release/*PhysNet*.pth`, PyTorch
//! files; the Responsible AI Licence forbids shipping them: the user brings the file) loaded
//! into our PhysNet through burn-store's PyTorch reader. The toolbox's keys
//! (`ConvBlockN.0.weight`, `ConvBlockN.1.running_mean`, `upsample.0.weight`, an optional
//! `module.` prefix from DataParallel) are renamed to ours; every tensor of the model must be
//! found with its shape, or the file is refused naming what is wrong.

use std::path::Path;

use burn::store::{ModuleSnapshot, PytorchStore};
use burn::tensor::Device;

use crate::error::{Error, Result};
use crate::rppg::model::PhysNet;

/// The toolbox's PhysNet weights at `path` in a fresh PhysNet on `device`.
pub fn load_toolbox_physnet(path: &Path, device: &Device) -> Result<PhysNet> {
    if !path.is_file() {
        return Err(Error::input(
            path,
            "a PhysNet state dict (.pth) from rPPG-Toolbox's final_model_release/",
        ));
    }
    let mut store = PytorchStore::from_file(path)
        .map_indices_contiguous(false)
        .allow_partial(true)
        .with_key_remapping(r"^module\.", "")
        .with_key_remapping(r"^ConvBlock10\.", "conv_block10.")
        .with_key_remapping(r"^ConvBlock(\d)\.0\.", "conv_block$1.conv.")
        .with_key_remapping(r"^ConvBlock(\d)\.1\.", "conv_block$1.bn.")
        .with_key_remapping(r"^upsample(2?)\.0\.", "upsample$1.conv.")
        .with_key_remapping(r"^upsample(2?)\.1\.", "upsample$1.bn.");
    let mut model = PhysNet::new(device);
    let r = model.load_from(&mut store).map_err(|e| {
        Error::input(
            path,
            format!("a PyTorch state dict burn-store can read ({e})"),
        )
    })?;
    if !r.errors.is_empty() || !r.missing.is_empty() {
        let what: Vec<String> = r
            .errors
            .iter()
            .map(|e| format!("{e:?}"))
            .chain(
                r.missing
                    .iter()
                    .map(|(k, why)| format!("{k} missing ({why})")),
            )
            .take(6)
            .collect();
        return Err(Error::input(
            path,
            format!(
                "rPPG-Toolbox's PhysNet_padding_Encoder_Decoder_MAX weights with their shapes: {}",
                what.join("; ")
            ),
        ));
    }
    // Only the BatchNorm batch counters may be left over.
    let unused: Vec<&String> = r
        .unused
        .iter()
        .filter(|k| !k.ends_with("num_batches_tracked"))
        .collect();
    if !unused.is_empty() {
        return Err(Error::input(
            path,
            format!("a PhysNet state dict; these keys are not PhysNet's: {unused:?}"),
        ));
    }
    Ok(model)
}
