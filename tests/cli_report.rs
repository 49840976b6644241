//! `skyhook report --trials 1 --json`: the whole report in lockstep from the binary; every
//! field of report.json the issue lists, and a self-contained report.html.

use serde_json::Value;
use std::process::Command;

fn number(v: &Value, path: &str) -> f64 {
    let mut at = v;
    for key in path.split('.') {
        at = &at[key];
    }
    at.as_f64()
        .unwrap_or_else(|| panic!("`{path}` is not a number: {at}"))
}

fn boolean(v: &Value, path: &str) -> bool {
    let mut at = v;
    for key in path.split('.') {
        at = &at[key];
    }
    at.as_bool()
        .unwrap_or_else(|| panic!("`{path}` is not a boolean: {at}"))
}

#[test]
fn report_writes_every_field_and_a_self_contained_page() {
    let out = tempfile::tempdir().unwrap();
    let run = Command::new(env!("CARGO_BIN_EXE_skyhook"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["report", "--trials", "1", "--json", "--out"])
        .arg(out.path())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    let v: Value = serde_json::from_slice(&run.stdout).expect("stdout is report.json");
    let file: Value =
        serde_json::from_str(&std::fs::read_to_string(out.path().join("report.json")).unwrap())
            .unwrap();
    assert_eq!(v, file, "--json prints report.json");

    let columns = [
        "robot_rms_m",
        "robot_along_track_rms_m",
        "payload_com_rms_m",
        "payload_orientation_rms_deg",
    ];
    let trials = v["table1"]["trials"].as_array().unwrap();
    assert_eq!(trials.len(), 1);
    assert_eq!(trials[0]["seed"], 1);
    for c in columns {
        let x = number(&trials[0], c);
        assert!(x.is_finite() && x > 0.0, "{c} = {x}");
        assert_eq!(number(&v, &format!("table1.mean.{c}")), x);
        assert_eq!(number(&v, &format!("table1.std.{c}")), 0.0);
    }
    // The paper's mean of its six trials.
    assert!((number(&v, "table1.paper_mean.robot_rms_m") - 0.0985).abs() < 1e-9);
    assert!((number(&v, "table1.paper_mean.payload_com_rms_m") - 0.081_333).abs() < 1e-5);
    assert!((number(&v, "table1.paper_mean.payload_orientation_rms_deg") - 3.846_667).abs() < 1e-5);

    assert_eq!(number(&v, "fig5.impulse_n_s"), 0.05);
    for plan in ["distance", "frequency"] {
        let f = number(&v, &format!("fig5.{plan}.min_natural_frequency_hz"));
        assert!(f > 0.3 && f < 5.0, "{plan}: {f} Hz");
        assert!(number(&v, &format!("fig5.{plan}.peak_deviation_m")) > 0.0);
        let settle = &v["fig5"][plan]["settling_time_s"];
        assert!(settle.is_null() || settle.as_f64().is_some(), "{settle}");
        boolean(&v, &format!("fig5.{plan}.failsafe"));
    }
    assert!(v["fig5"]["finding"].as_str().unwrap().contains("settles"));

    assert!(number(&v, "fig6.min_eta") > 0.0);
    assert!(number(&v, "fig6.final_yaw_error_deg") < 3.0);
    assert!(number(&v, "fig6.payload_com_rms_m") > 0.0);
    assert!(number(&v, "fig6.payload_orientation_rms_deg") > 0.0);
    assert!(!boolean(&v, "fig6.failsafe"));

    let predicted = number(&v, "frequency_check.predicted_hz");
    let measured = number(&v, "frequency_check.measured_hz");
    assert!(
        (measured - predicted).abs() < 0.05 * predicted,
        "{predicted} vs {measured}"
    );

    let html = std::fs::read_to_string(out.path().join("report.html")).unwrap();
    assert!(html.starts_with("<!DOCTYPE html>"));
    assert!(html.matches("<svg").count() >= 6, "inline SVG figures");
    assert!(
        !html.contains("src=\"http") && !html.contains("href=\"http"),
        "self-contained"
    );
    assert!(html.contains("<text"), "labels as SVG text, no font files");
    for fig in [
        "tracks",
        "errors",
        "fig6_cone",
        "fig5_deviation",
        "tensions",
    ] {
        assert!(out.path().join(format!("{fig}.svg")).exists(), "{fig}.svg");
    }
}
