//! File output that never leaves a half-written result: atomic files (temp + rename) and
//! output folders built aside and moved into place when complete.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// Write `bytes` to `path` atomically: a temp file in the same folder, fsync, rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    use std::io::Write;
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .ok_or_else(|| Error::invalid("path", format!("a file path, got {}", path.display())))?;
    let tmp = dir.join(format!(
        ".{}.tmp-{}",
        name.to_string_lossy(),
        std::process::id()
    ));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.map_err(|e| Error::io(path, e))
}

/// Serialize `value` as pretty JSON to `path`, atomically.
pub fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<()> {
    let text = serde_json::to_string_pretty(value).map_err(|e| Error::Internal(e.to_string()))?;
    write_atomic(path, (text + "\n").as_bytes())
}

/// Check that `out` may be written: refuse an existing non-empty folder without `force`, and
/// an output whose parent cannot be created.
pub fn check_output_dir(out: &Path, force: bool) -> Result<()> {
    if out.exists() {
        let non_empty = std::fs::read_dir(out)
            .map_err(|e| Error::io(out, e))?
            .next()
            .is_some();
        if non_empty && !force {
            return Err(Error::invalid(
                "out",
                format!(
                    "a new or empty folder: {} exists (use --force to replace it)",
                    out.display()
                ),
            ));
        }
    }
    Ok(())
}

/// Create `dir` (on the way to the output `out`), or say that `out` cannot be written there.
pub fn create_output_dir(dir: &Path, out: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| {
        Error::input(
            out,
            format!(
                "an output path whose folder {} can be created ({e})",
                dir.display()
            ),
        )
    })
}

/// An output folder built beside its final place and renamed into it when finished, so an
/// interrupted or failed run leaves nothing at `out`. Dropped unfinished, it removes itself.
pub struct StagedDir {
    staging: PathBuf,
    out: PathBuf,
    done: bool,
}

impl StagedDir {
    pub fn new(out: &Path, force: bool) -> Result<Self> {
        check_output_dir(out, force)?;
        let parent = out
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        create_output_dir(parent, out)?;
        let name = out
            .file_name()
            .ok_or_else(|| Error::invalid("out", "a folder path"))?;
        let staging = parent.join(format!(
            ".{}.partial-{}",
            name.to_string_lossy(),
            std::process::id()
        ));
        if staging.exists() {
            std::fs::remove_dir_all(&staging).map_err(|e| Error::io(&staging, e))?;
        }
        create_output_dir(&staging, out)?;
        Ok(Self {
            staging,
            out: out.to_path_buf(),
            done: false,
        })
    }

    /// Where to write while the folder is being built.
    pub fn path(&self) -> &Path {
        &self.staging
    }

    /// Move the finished folder into place (replacing an old one only if allowed by `new`).
    pub fn finish(mut self) -> Result<PathBuf> {
        if self.out.exists() {
            std::fs::remove_dir_all(&self.out).map_err(|e| Error::io(&self.out, e))?;
        }
        std::fs::rename(&self.staging, &self.out).map_err(|e| Error::io(&self.out, e))?;
        self.done = true;
        Ok(self.out.clone())
    }
}

impl Drop for StagedDir {
    fn drop(&mut self) {
        if !self.done {
            let _ = std::fs::remove_dir_all(&self.staging);
        }
    }
}

/// Tool name, version and the burn version, for every output's provenance.
pub fn versions() -> serde_json::Value {
    serde_json::json!({
        "biofacenet": env!("CARGO_PKG_VERSION"),
        "burn": "0.22.1",
    })
}

/// PNG bytes of an image (8- or 16-bit, any channel layout).
pub fn png_bytes(img: image::DynamicImage) -> Result<Vec<u8>> {
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .map_err(|e| Error::Internal(format!("PNG encoding: {e}")))?;
    Ok(bytes)
}
