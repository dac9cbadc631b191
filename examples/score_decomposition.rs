//! Score what `biofacenet decompose` wrote against a simulated set's truth: the files a user
//! gets, not an in-process evaluation. Pearson r of fblood and fmel over the masked pixels of
//! every image, overall and per Fitzpatrick group, across and within images.
//!
//!     cargo run --release --example score_decomposition -- DECOMPOSE_DIR SIM_DIR
//!
//! DECOMPOSE_DIR holds `ID_fmel.npy` and `ID_fblood.npy` (0 outside the mask); SIM_DIR is the
//! `biofacenet simulate` folder they came from (`truth/ID_*.npy`, `truth/ID.json`). The maps
//! must be the truth's size (decompose at the run's `data.size` = simulate's `--size`).

use std::path::Path;

use anyhow::{Context, Result, bail};
use biofacenet::learn::evaluate::Agreement;
use biofacenet::simulate::{Truth, fitzpatrick_group};

fn map(path: &Path) -> Result<Vec<f32>> {
    let arr: ndarray::Array2<f32> =
        ndarray_npy::read_npy(path).with_context(|| format!("{}", path.display()))?;
    Ok(arr.iter().copied().collect())
}

/// Across-image and within-image agreement of one map, overall and per group.
#[derive(Default)]
struct Scores {
    across: Vec<(String, Agreement)>,
    within: Vec<(String, Agreement)>,
}

impl Scores {
    fn add(&mut self, group: &str, pred: &[f32], truth: &[f32], inside: &[usize]) {
        let n = inside.len().max(1) as f64;
        let mp = inside.iter().map(|&k| f64::from(pred[k])).sum::<f64>() / n;
        let mt = inside.iter().map(|&k| f64::from(truth[k])).sum::<f64>() / n;
        for g in ["all", group] {
            let find = |v: &mut Vec<(String, Agreement)>| -> usize {
                match v.iter().position(|e| e.0 == g) {
                    Some(i) => i,
                    None => {
                        v.push((g.to_string(), Agreement::default()));
                        v.len() - 1
                    }
                }
            };
            let (a, w) = (find(&mut self.across), find(&mut self.within));
            for &k in inside {
                let (p, t) = (f64::from(pred[k]), f64::from(truth[k]));
                self.across[a].1.add(p, t);
                self.within[w].1.add(p - mp, t - mt);
            }
        }
    }

    fn print(&self, name: &str) {
        for ((g, a), (_, w)) in self.across.iter().zip(&self.within) {
            println!(
                "{name}\t{g}\tr {:.4}\twithin-image r {:.4}\tMAE {:.5}\tpixels {}",
                a.pearson(),
                w.pearson(),
                a.mae(),
                a.count()
            );
        }
    }
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() != 2 {
        bail!("usage: score_decomposition DECOMPOSE_DIR SIM_DIR");
    }
    let (dec, sim) = (Path::new(&args[0]), Path::new(&args[1]));
    let (mut fmel, mut fblood) = (Scores::default(), Scores::default());
    let mut ids: Vec<String> = std::fs::read_dir(sim.join("truth"))
        .with_context(|| format!("{}/truth", sim.display()))?
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            e.file_name()
                .to_str()?
                .strip_suffix(".json")
                .map(String::from)
        })
        .collect();
    ids.sort();
    if ids.is_empty() {
        bail!(
            "{}: expected truth/ID.json files (a simulated set)",
            sim.display()
        );
    }
    for id in &ids {
        let text = std::fs::read_to_string(sim.join("truth").join(format!("{id}.json")))?;
        let truth: Truth = serde_json::from_str(&text).with_context(|| id.clone())?;
        let group = fitzpatrick_group(truth.skin_type);
        let t_mel = map(&sim.join("truth").join(format!("{id}_fmel.npy")))?;
        let t_blood = map(&sim.join("truth").join(format!("{id}_fblood.npy")))?;
        let p_mel = map(&dec.join(format!("{id}_fmel.npy")))?;
        let p_blood = map(&dec.join(format!("{id}_fblood.npy")))?;
        if p_mel.len() != t_mel.len() {
            bail!(
                "{id}: decomposed maps of {} pixels, truth {}",
                p_mel.len(),
                t_mel.len()
            );
        }
        let side = (t_mel.len() as f64).sqrt().round() as usize;
        let mask = biofacenet::learn::data::load_mask(
            &sim.join("mask").join(format!("{id}.png")),
            side,
            (side as u32, side as u32),
        )?;
        let inside: Vec<usize> = (0..mask.len()).filter(|&k| mask[k] > 0.5).collect();
        fmel.add(group, &p_mel, &t_mel, &inside);
        fblood.add(group, &p_blood, &t_blood, &inside);
    }
    println!("{} images", ids.len());
    fmel.print("fmel");
    fblood.print("fblood");
    Ok(())
}
