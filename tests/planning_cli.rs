//! `skyhook plan`: JSON on stdout with the documented fields; bad arguments and infeasible
//! trajectories exit non-zero with one line on stderr naming the problem.

use serde_json::Value;
use std::process::{Command, Output};

fn skyhook(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_skyhook"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(args)
        .output()
        .unwrap()
}

fn stderr_line(out: &Output) -> String {
    assert!(!out.status.success(), "expected failure");
    let err = String::from_utf8(out.stderr.clone()).unwrap();
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    err
}

fn check_plan_json(plan: &Value, n: usize) {
    let wps = plan["waypoints"].as_array().unwrap();
    assert_eq!(wps.len(), n);
    for w in wps {
        let pose = &w["pose"];
        assert_eq!(pose["position"].as_array().unwrap().len(), 3);
        for k in ["roll", "pitch", "yaw"] {
            assert!(pose[k].is_f64(), "{k}");
        }
        let robots = w["robots"].as_array().unwrap();
        assert_eq!(robots.len(), 3);
        assert!(robots.iter().all(|r| r.as_array().unwrap().len() == 3));
        assert_eq!(w["tensions"].as_array().unwrap().len(), 3);
        assert!(w["cone_margin"].as_f64().unwrap() > 0.0);
        assert!(w["eig_min"].as_f64().unwrap() > 0.0);
        let f = w["natural_frequencies_hz"].as_array().unwrap();
        assert!(f.len() == 3 && f.iter().all(|x| x.as_f64().unwrap() > 0.0));
        assert!(w.get("metric_value").is_some());
        assert!(w["trajectory_waypoint"].is_u64() && w["trajectory_s"].is_f64());
        let steps = w["step_m"].as_array().unwrap();
        assert!(
            steps.iter().all(|s| s.as_f64().unwrap() <= 0.3),
            "{steps:?}"
        );
    }
    let totals = &plan["totals"];
    assert_eq!(totals["path_length"].as_array().unwrap().len(), 3);
    for k in [
        "min_cone_margin",
        "min_eig_min",
        "min_natural_frequency_hz",
        "mean_natural_frequency_hz",
        "max_robot_step_m",
    ] {
        assert!(totals[k].as_f64().unwrap() > 0.0, "{k}");
    }
    assert!(totals["max_robot_step_m"].as_f64().unwrap() <= 0.3);
    for k in ["samples_tried", "samples_accepted"] {
        assert!(totals[k].as_u64().unwrap() > 0, "{k}");
    }
}

#[test]
fn plans_an_example_and_a_file() {
    let out = skyhook(&[
        "plan",
        "--config",
        "config/default.toml",
        "--example",
        "circle",
        "--metric",
        "distance",
        "--samples",
        "400",
        "--seed",
        "5",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let plan: Value = serde_json::from_slice(&out.stdout).unwrap();
    check_plan_json(&plan, 33);
    assert_eq!(plan["metric"], "distance");
    assert_eq!(plan["seed"], 5);
    assert_eq!(plan["totals"]["samples_tried"], 400 * 33);
    assert!(plan["waypoints"][0]["metric_value"].is_null());

    let out = skyhook(&[
        "plan",
        "--trajectory",
        "tests/data/trajectory_tilted_transport.json",
        "--metric",
        "frequency",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let plan: Value = serde_json::from_slice(&out.stdout).unwrap();
    // Five waypoints, densified to 0.1 m and 0.1 rad steps: 17 planned poses.
    check_plan_json(&plan, 17);
    assert_eq!(plan["trajectory_waypoints"], 5);
    assert_eq!(plan["samples_per_waypoint"], 2000);
    let third = plan["waypoints"]
        .as_array()
        .unwrap()
        .iter()
        .find(|w| w["trajectory_s"] == 3.0)
        .unwrap();
    assert_eq!(third["trajectory_waypoint"], 3);
    assert_eq!(third["time_s"], 15.0);
}

#[test]
fn bad_arguments_name_the_argument() {
    let cases: [(&[&str], &str); 6] = [
        (
            &["plan", "--example", "circle", "--metric", "speed"],
            "--metric",
        ),
        (
            &[
                "plan",
                "--example",
                "circle",
                "--metric",
                "distance",
                "--samples",
                "0",
            ],
            "--samples",
        ),
        (
            &[
                "plan",
                "--example",
                "circle",
                "--metric",
                "distance",
                "--seed",
                "-1",
            ],
            "--seed",
        ),
        (
            &["plan", "--example", "square", "--metric", "distance"],
            "--example",
        ),
        (&["plan", "--metric", "distance"], "--trajectory"),
        (
            &[
                "plan",
                "--trajectory",
                "tests/data/none.json",
                "--metric",
                "distance",
            ],
            "--trajectory",
        ),
    ];
    for (args, name) in cases {
        let err = stderr_line(&skyhook(args));
        assert!(err.contains(name), "{args:?}: {err}");
    }
    let err = stderr_line(&skyhook(&[
        "plan",
        "--config",
        "Cargo.toml",
        "--example",
        "circle",
        "--metric",
        "distance",
    ]));
    assert!(err.contains("--config"), "{err}");
}

#[test]
fn an_infeasible_trajectory_names_the_waypoint() {
    let dir = std::env::temp_dir().join(format!("skyhook-plan-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = dir.join("low_ceiling.toml");
    std::fs::write(&cfg, "[workspace]\nmax_m = [3.35, 2.2, 1.25]\n").unwrap();
    let out = skyhook(&[
        "plan",
        "--config",
        cfg.to_str().unwrap(),
        "--example",
        "line",
        "--metric",
        "frequency",
        "--samples",
        "300",
    ]);
    let err = stderr_line(&out);
    assert!(
        err.contains("waypoint 0 (planned pose 0): none of 300 samples is feasible"),
        "{err}"
    );
    assert!(err.contains("most were rejected by"), "{err}");
    let bad = dir.join("bad.json");
    std::fs::write(
        &bad,
        r#"{"waypoints":[{"pose":{"position":[0,0,1],"roll":0,"pitch":0,"yaw":0}}]}"#,
    )
    .unwrap();
    let err = stderr_line(&skyhook(&[
        "plan",
        "--trajectory",
        bad.to_str().unwrap(),
        "--metric",
        "distance",
    ]));
    assert!(
        err.contains("`waypoints`") && err.contains("at least 2"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
