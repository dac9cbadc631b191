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
