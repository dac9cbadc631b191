//! `biofacenet bench --quick` writes its table, summary and plots.

use assert_cmd::Command;

#[test]
fn quick_bench_writes_csv_json_and_plots() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("bench");
    let o = Command::cargo_bin("biofacenet")
        .unwrap()
        .args(["bench", "--quick", "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(out.join("bench.csv")).unwrap();
    assert!(csv.starts_with("knob,variant,time_ms,"), "{csv}");
    assert!(csv.lines().count() >= 10, "{csv}");
    for rec in csv::Reader::from_reader(csv.as_bytes()).records() {
        let rec = rec.unwrap();
        for cell in rec.iter().skip(2) {
            assert!(cell.parse::<f64>().unwrap().is_finite(), "{rec:?}");
        }
    }
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("bench.json")).unwrap()).unwrap();
    assert!(!json["pareto"].as_array().unwrap().is_empty());
    assert!(json["training"].as_array().unwrap().len() >= 4);
    // The 1 nm analytic variant is the reference's own model in f32: its colour error is tiny.
    let one_nm = json["knobs"]
        .as_array()
        .unwrap()
        .iter()
        .find(|k| k["variant"] == "analytic, 1 nm")
        .unwrap();
    assert!(one_nm["de2000_max"].as_f64().unwrap() < 0.01);
    for png in ["bench.png", "training.png"] {
        let img = image::open(out.join(png)).unwrap();
        assert!(img.width() >= 800, "{png}");
    }
    assert!(String::from_utf8_lossy(&o.stdout).contains("| knob | variant |"));
}

#[test]
fn fidelity_bench_writes_its_plot_and_json_and_keeps_them_without_force() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("fid");
    let run = |force: bool| {
        let mut args = vec![
            "bench",
            "--only",
            "fidelity",
            "--quick",
            "--out",
            out.to_str().unwrap(),
        ];
        if force {
            args.push("--force");
        }
        Command::cargo_bin("biofacenet")
            .unwrap()
            .args(&args)
            .output()
            .unwrap()
    };
    let o = run(false);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("| Layered | light |") && stdout.contains("locus bends back"));
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("fidelity.json")).unwrap()).unwrap();
    assert_eq!(
        json["rows"].as_array().unwrap().len(),
        18,
        "6 types × 3 presets"
    );
    assert!(json["versions"]["biofacenet"].is_string());
    // The frames' tone (issue 33): every type and preset, against the grey card.
    assert_eq!(json["frames"].as_array().unwrap().len(), 18);
    assert_eq!(json["frame_groups"].as_array().unwrap().len(), 12);
    assert!(stdout.contains("against the grey card"));
    assert!(image::open(out.join("fidelity.png")).unwrap().width() >= 800);
    let before = std::fs::read(out.join("fidelity.json")).unwrap();
    let o = run(false);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--force"));
    assert_eq!(std::fs::read(out.join("fidelity.json")).unwrap(), before);
    assert!(run(true).status.success());
}
