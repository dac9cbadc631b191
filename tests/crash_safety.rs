//! Training killed with SIGKILL at seeded random points never leaves a corrupt checkpoint, and
//! `--resume` continues to the same result as an uninterrupted run.

use std::path::Path;
use std::time::{Duration, Instant};

use assert_cmd::cargo::CommandCargoExt;

const CFG: &str = "seed = 4\n[data]\nsize = 16\nsimulate_count = 40\nval_fraction = 0.25\n[model]\nfilters = [4, 8]\nhead_hidden = 8\n[train]\nepochs = 8\nbatch_size = 4\n";

fn train_cmd(cfg: &Path, out: &Path, resume: bool) -> std::process::Command {
    let mut c = std::process::Command::cargo_bin("biofacenet").unwrap();
    c.args([
        "train",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    if resume {
        c.arg("--resume");
    }
    c.stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped());
    c
}

fn val_losses(run: &Path) -> Vec<f64> {
    let text = std::fs::read_to_string(run.join("metrics.csv")).unwrap();
    text.lines()
        .skip(1)
        .map(|l| l.split(',').nth(2).unwrap().parse().unwrap())
        .collect()
}

/// Whatever a kill left: no state, or a state whose files exist and load (checked by resuming).
fn check_consistent(run: &Path) {
    let state = run.join("checkpoint/state.json");
    if state.is_file() {
        let s: serde_json::Value = serde_json::from_slice(&std::fs::read(&state).unwrap())
            .expect("state.json is always complete JSON");
        for k in ["model_file", "optim_file"] {
            let f = run.join("checkpoint").join(s[k].as_str().unwrap());
            assert!(
                f.is_file() && std::fs::metadata(&f).unwrap().len() > 0,
                "{k}: {}",
                f.display()
            );
        }
        let rows = val_losses(run).len() as u64;
        assert_eq!(
            rows,
            s["epoch"].as_u64().unwrap(),
            "metrics.csv matches the checkpoint"
        );
    }
}

#[test]
fn sigkill_at_random_points_then_resume_matches_an_uninterrupted_run() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = tmp.path().join("cfg.toml");
    std::fs::write(&cfg, CFG).unwrap();
    let full = tmp.path().join("full");
    let t0 = Instant::now();
    assert!(train_cmd(&cfg, &full, false).status().unwrap().success());
    let total = t0.elapsed();
    let reference = val_losses(&full);
    assert_eq!(reference.len(), 8);

    let run = tmp.path().join("killed");
    // A seeded LCG spreads the kill times over the run's duration (and its start-up).
    let mut x: u64 = 0x5eed;
    let mut kills = 0;
    for attempt in 0..8 {
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let frac = (x >> 11) as f64 / (1u64 << 53) as f64;
        let at = total.mul_f64(0.03 + 0.25 * frac);
        let mut child = train_cmd(&cfg, &run, attempt > 0).spawn().unwrap();
        std::thread::sleep(at);
        match child.try_wait().unwrap() {
            Some(status) => {
                assert!(status.success(), "attempt {attempt} failed on its own");
                break;
            }
            None => {
                child.kill().unwrap(); // SIGKILL on Unix
                child.wait().unwrap();
                kills += 1;
            }
        }
        check_consistent(&run);
    }
    assert!(kills >= 3, "only {kills} kills landed");
    let mut c = train_cmd(&cfg, &run, true);
    let out = c.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    check_consistent(&run);
    let resumed = val_losses(&run);
    assert_eq!(resumed.len(), reference.len());
    for (a, b) in reference.iter().zip(&resumed) {
        assert!(
            (a - b).abs() <= 1e-4 * a.abs().max(1e-6),
            "resumed {b} vs uninterrupted {a}"
        );
    }
    // Kill time resolution: the uninterrupted run took this long.
    assert!(
        total > Duration::from_millis(200),
        "{total:?}: too short to kill meaningfully"
    );
}
