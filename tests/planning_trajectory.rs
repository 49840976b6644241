//! Trajectory input (paper Sect. 5.1 waypoints): JSON parsing and validation, one test per
//! class of rejected field, each error naming the field's path and the reason.

use skyhook::config::Config;
use skyhook::mechanics::EulerPose;
use skyhook::planning::{MAX_WAYPOINTS, Trajectory, TrajectoryError, Waypoint};

fn three() -> Trajectory {
    Trajectory {
        waypoints: vec![
            Waypoint::at([0.0, 0.0, 1.0], 0.0, 0.0, 0.0),
            Waypoint::at([0.2, 0.0, 1.0], 0.1, 0.0, 0.0),
            Waypoint::at([0.4, 0.0, 1.0], 0.0, 0.1, 0.0),
        ],
    }
}

fn invalid(t: &Trajectory) -> TrajectoryError {
    t.validate(&Config::default()).unwrap_err()
}

#[test]
fn the_file_in_tests_data_is_valid() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/trajectory_tilted_transport.json"
    ))
    .unwrap();
    let t = Trajectory::from_json_str(&text).unwrap();
    assert_eq!(t.waypoints.len(), 5);
    assert_eq!(t.waypoints[2].time_s, Some(10.0));
    t.validate(&Config::default()).unwrap();
}

#[test]
fn fewer_than_two_or_too_many_waypoints() {
    let mut t = three();
    t.waypoints.truncate(1);
    let e = invalid(&t);
    assert_eq!(e.field(), "waypoints");
    assert!(e.reason().contains("at least 2"), "{e}");
    t.waypoints = vec![three().waypoints[0]; MAX_WAYPOINTS + 1];
    assert_eq!(invalid(&t).field(), "waypoints");
}

#[test]
fn non_finite_numbers() {
    let mut t = three();
    t.waypoints[1].pose.position[1] = f64::NAN;
    let e = invalid(&t);
    assert_eq!(e.field(), "waypoints[1].pose.position.y");
    assert!(e.reason().contains("finite"), "{e}");
    let mut t = three();
    t.waypoints[2].pose.yaw = f64::INFINITY;
    assert_eq!(invalid(&t).field(), "waypoints[2].pose.yaw");
}

#[test]
fn roll_and_pitch_beyond_the_tilt_bound() {
    let max = Config::default().limits.max_tilt_rad;
    let mut t = three();
    t.waypoints[2].pose.roll = -(max + 0.01);
    let e = invalid(&t);
    assert_eq!(e.field(), "waypoints[2].pose.roll");
    assert!(e.reason().contains("limits.max_tilt_rad"), "{e}");
    let mut t = three();
    t.waypoints[1].pose.pitch = max + 0.01;
    assert_eq!(invalid(&t).field(), "waypoints[1].pose.pitch");
    // At the bound is fine.
    let mut t = three();
    t.waypoints[1].pose.pitch = max;
    t.validate(&Config::default()).unwrap();
}

#[test]
fn outside_the_workspace() {
    let mut t = three();
    t.waypoints[0].pose.position = [10.0, 0.0, 1.0];
    let e = invalid(&t);
    assert_eq!(e.field(), "waypoints[0].pose.position");
    assert!(e.reason().contains("workspace"), "{e}");
    // The centre is inside but the tilted plate dips through the floor.
    let mut t = three();
    t.waypoints[2].pose = EulerPose {
        position: [0.0, 0.0, 0.1],
        roll: 0.5,
        pitch: 0.0,
        yaw: 0.0,
    };
    let e = invalid(&t);
    assert_eq!(e.field(), "waypoints[2].pose");
    assert!(e.reason().contains("attachment point"), "{e}");
    // Every number is within its bound: no payload can take the pose, which is infeasible,
    // not a value out of range.
    assert!(e.is_infeasible());
    let mut t = three();
    t.waypoints[0].pose.position = [10.0, 0.0, 1.0];
    assert!(!invalid(&t).is_infeasible());
}

#[test]
fn yaw_time_and_speed_have_physical_bounds() {
    let cfg = Config::default();
    let mut t = three();
    t.waypoints[1].pose.yaw = 4.0 * std::f64::consts::PI + 1e-9;
    assert_eq!(invalid(&t).field(), "waypoints[1].pose.yaw");
    t.waypoints[1].pose.yaw = -4.0 * std::f64::consts::PI;
    t.validate(&cfg).unwrap();
    let mut t = three();
    t.waypoints[2].time_s = Some(86_400.5);
    assert_eq!(invalid(&t).field(), "waypoints[2].time_s");
    for (speed, ok) in [
        (5e-324, false),
        (9e-4, false),
        (1e-3, true),
        (cfg.control.max_speed_m_s, true),
        (cfg.control.max_speed_m_s * 1.01, false),
    ] {
        let mut t = three();
        t.waypoints[1].speed_m_s = Some(speed);
        assert_eq!(t.validate(&cfg).is_ok(), ok, "{speed}");
    }
}

#[test]
fn times_and_speeds() {
    let mut t = three();
    t.waypoints[0].time_s = Some(0.0);
    t.waypoints[2].time_s = Some(0.0);
    let e = invalid(&t);
    assert_eq!(e.field(), "waypoints[2].time_s");
    assert!(e.reason().contains("waypoints[0].time_s"), "{e}");
    let mut t = three();
    t.waypoints[1].time_s = Some(-1.0);
    assert_eq!(invalid(&t).field(), "waypoints[1].time_s");
    let mut t = three();
    t.waypoints[1].speed_m_s = Some(0.0);
    assert_eq!(invalid(&t).field(), "waypoints[1].speed_m_s");
    let mut t = three();
    t.waypoints[1].speed_m_s = Some(0.2);
    t.waypoints[1].time_s = Some(3.0);
    let e = invalid(&t);
    assert_eq!(e.field(), "waypoints[1].speed_m_s");
    assert!(e.reason().contains("not both"), "{e}");
    // Increasing times and positive speeds are fine.
    let mut t = three();
    t.waypoints[0].time_s = Some(0.0);
    t.waypoints[1].speed_m_s = Some(0.1);
    t.waypoints[2].time_s = Some(4.0);
    t.validate(&Config::default()).unwrap();
}

#[test]
fn json_errors_name_the_path() {
    let cases = [
        (
            r#"{"waypoints":[{"pose":{"position":[0,0,1],"roll":"a","pitch":0,"yaw":0}}]}"#,
            "waypoints[0].pose.roll",
            "invalid type",
        ),
        (
            r#"{"waypoints":[{"pose":{"position":[0,0,1],"roll":0,"pitch":0,"yaw":0}},
                {"pose":{"position":[0,0],"roll":0,"pitch":0,"yaw":0}}]}"#,
            "waypoints[1].pose.position",
            "length",
        ),
        (
            r#"{"waypoints":[{"pose":{"position":[0,0,1],"roll":0,"pitch":0,"yaw":0},"colour":1}]}"#,
            "waypoints[0].colour",
            "unknown field",
        ),
        (
            r#"{"waypoints":[{"pose":{"position":[0,0,1],"roll":0,"pitch":0}}]}"#,
            "waypoints[0].pose",
            "missing field `yaw`",
        ),
        (r#"{"waypoints":[]} trailing"#, ".", "trailing"),
        ("not json", ".", "expected"),
    ];
    for (text, field, reason) in cases {
        let e = Trajectory::from_json_str(text).unwrap_err();
        assert_eq!(e.field(), field, "{text}: {e}");
        assert!(e.reason().contains(reason), "{text}: {e}");
        assert!(e.to_string().contains(field));
    }
}
