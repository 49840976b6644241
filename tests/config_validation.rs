//! Configuration validation: every rejection names its field and says why.

use skyhook::config::{Config, ConfigError};

fn rejected(toml: &str) -> ConfigError {
    Config::from_toml_str(toml).expect_err("config should be rejected")
}

fn assert_field(err: &ConfigError, field: &str, reason_part: &str) {
    let s = err.to_string();
    assert_eq!(err.field(), Some(field), "{s}");
    assert!(
        s.contains(reason_part),
        "{s:?} should contain {reason_part:?}"
    );
    assert!(!s.contains('\n'), "one line: {s:?}");
}

#[test]
fn the_shipped_default_file_is_valid_and_equals_the_built_in_defaults() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/config/default.toml");
    let loaded = Config::load(path).unwrap();
    let built_in = Config::default();
    // The file writes lambda_max with 6 digits; everything else is identical.
    assert!((loaded.limits.max_tension_n - built_in.limits.max_tension_n).abs() < 1e-5);
    let mut a = loaded.clone();
    a.limits.max_tension_n = built_in.limits.max_tension_n;
    assert_eq!(a, built_in);
    assert_eq!(Config::from_toml_str("").unwrap(), built_in);
}

#[test]
fn collinear_attachment_points() {
    let e = rejected("[payload]\ny3p_m = 0.0\n");
    assert_field(&e, "payload.y3p_m", "collinear");
}

#[test]
fn centre_of_mass_outside_the_triangle() {
    let e = rejected("[payload]\ncentre_of_mass_m = [0.9, 0.8]\n");
    assert_field(&e, "payload.centre_of_mass_m", "not strictly inside");
    // On an edge is outside too (strictly inside required).
    let e = rejected("[payload]\ncentre_of_mass_m = [0.5, 0.0]\n");
    assert_field(&e, "payload.centre_of_mass_m", "not strictly inside");
    // Inside is fine.
    Config::from_toml_str("[payload]\ncentre_of_mass_m = [0.5, 0.2]\n").unwrap();
}

#[test]
fn x2p_not_greater_than_x3p() {
    let e = rejected("[payload]\nx2p_m = 0.5\nx3p_m = 0.5\n");
    assert_field(&e, "payload.x3p_m", "x2p > x3p");
}

#[test]
fn non_positive_mass() {
    assert_field(
        &rejected("[payload]\nmass_kg = 0.0\n"),
        "payload.mass_kg",
        "positive",
    );
    assert_field(
        &rejected("[payload]\nmass_kg = -1.0\n"),
        "payload.mass_kg",
        "positive",
    );
    assert_field(
        &rejected("[payload]\nmass_kg = nan\n"),
        "payload.mass_kg",
        "finite",
    );
}

#[test]
fn non_positive_cable_length() {
    let e = rejected("[payload]\ncable_lengths_m = [1.0, 0.0, 1.0]\n");
    assert_field(&e, "payload.cable_lengths_m[1]", "positive");
}

#[test]
fn unknown_keys_are_rejected_with_their_name() {
    for (toml, key) in [
        ("[payload]\nmass = 0.25\n", "mass"),
        ("[payloads]\n", "payloads"),
        ("[control]\nrate = 20\n", "rate"),
    ] {
        let e = rejected(toml);
        let s = e.to_string();
        assert!(matches!(e, ConfigError::Parse { .. }), "{s}");
        assert!(s.contains("unknown field") && s.contains(key), "{s}");
        assert!(!s.contains('\n'), "{s:?}");
    }
}

#[test]
fn wrong_types_are_parse_errors_naming_the_key() {
    let s = rejected("[payload]\nmass_kg = \"heavy\"\n").to_string();
    assert!(s.contains("mass_kg"), "{s}");
}

#[test]
fn other_fields_are_checked_too() {
    let cases = [
        ("[limits]\nmax_tension_n = 0.0\n", "limits.max_tension_n"),
        ("[limits]\nmax_tilt_rad = 2.0\n", "limits.max_tilt_rad"),
        (
            "[workspace]\nmin_m = [0.0, 0.0, 3.0]\n",
            "workspace.max_m[2]",
        ),
        ("[vehicle]\ncount = 4\n", "vehicle.count"),
        ("[vehicle]\nf_max_n = 4.0\n", "vehicle.f_max_n"),
        ("[vehicle]\nalpha_max_rad = 1.6\n", "vehicle.alpha_max_rad"),
        (
            "[network]\nheartbeat_timeout_s = 0.5\n",
            "network.heartbeat_timeout_s",
        ),
        ("[network]\nvehicles = []\n", "network.vehicles"),
        ("[control]\nrate_hz = 500.0\n", "control.rate_hz"),
        (
            "[control]\ngain_k = [1.0, -1.0, 1.0]\n",
            "control.gain_k[1]",
        ),
        ("[planner]\nsamples = 0\n", "planner.samples"),
        (
            "[planner]\nparam_min = [2.0, -1.5, -1.5]\n",
            "planner.param_max[0]",
        ),
        (
            "[planner]\nmax_pose_step_m = 0.0\n",
            "planner.max_pose_step_m",
        ),
        (
            "[planner]\nmax_pose_step_rad = -0.1\n",
            "planner.max_pose_step_rad",
        ),
        (
            "[planner]\nmax_robot_step_m = nan\n",
            "planner.max_robot_step_m",
        ),
        ("[api]\ntoken = \"short\"\n", "api.token"),
        (
            "[api]\ntoken = \"sixteen chars with spaces\"\n",
            "api.token",
        ),
        ("[api]\ntelemetry_hz = 1000.0\n", "api.telemetry_hz"),
        (
            "[api]\ntelemetry_send_timeout_s = 0.0\n",
            "api.telemetry_send_timeout_s",
        ),
        ("[mocap]\nsystem_id = 1\n", "mocap.system_id"),
        (
            "[network]\nsetpoint_repeats = 4\n",
            "network.setpoint_repeats",
        ),
        ("[api]\nheader_timeout_s = 0.0\n", "api.header_timeout_s"),
        ("[api]\nidle_timeout_s = nan\n", "api.idle_timeout_s"),
        ("[api]\nbody_timeout_s = 1e9\n", "api.body_timeout_s"),
        ("[api]\nmax_connections = 0\n", "api.max_connections"),
        ("[api]\nmax_queued_plans = 0\n", "api.max_queued_plans"),
        ("[api]\nmax_queued_plans = 1001\n", "api.max_queued_plans"),
        (
            "[bridge]\nstation_mocap = \"127.0.0.1:14600\"\n",
            "bridge.station_mocap",
        ),
        (
            "[bridge]\nstation_mocap = \"127.0.0.1:14541\"\n",
            "bridge.station_mocap",
        ),
        (
            "[[network.vehicles]]\nsystem_id = 1\nlisten = \"127.0.0.1:14540\"\nremote = \"127.0.0.1:14580\"\nvision_remote = \"127.0.0.1:14600\"\n[[network.vehicles]]\nsystem_id = 2\nlisten = \"127.0.0.1:14541\"\nremote = \"127.0.0.1:14581\"\n[[network.vehicles]]\nsystem_id = 3\nlisten = \"127.0.0.1:14542\"\nremote = \"127.0.0.1:14582\"\n",
            "network.vehicles[0].vision_remote",
        ),
    ];
    for (toml, field) in cases {
        let e = rejected(toml);
        assert_eq!(e.field(), Some(field), "{toml}: {e}");
    }
}

#[test]
fn duplicate_vehicle_ids_and_ports() {
    let dup_id = r#"
[[network.vehicles]]
system_id = 1
listen = "127.0.0.1:14540"
remote = "127.0.0.1:14580"
[[network.vehicles]]
system_id = 1
listen = "127.0.0.1:14541"
remote = "127.0.0.1:14581"
[[network.vehicles]]
system_id = 3
listen = "127.0.0.1:14542"
remote = "127.0.0.1:14582"
"#;
    let e = rejected(dup_id);
    assert_field(&e, "network.vehicles[1].system_id", "already used");
    let bad_addr = dup_id.replace("127.0.0.1:14541", "not-an-address");
    let s = rejected(&bad_addr).to_string();
    assert!(s.contains("listen") || s.contains("address"), "{s}");
}

#[test]
fn a_missing_file_names_the_path() {
    let e = Config::load("/nonexistent/skyhook.toml").unwrap_err();
    assert!(e.to_string().contains("/nonexistent/skyhook.toml"));
}

#[test]
fn vision_rate_covariance_and_origin_are_checked() {
    for (toml, field, reason) in [
        ("[vision]\nrate_hz = 10.0\n", "vision.rate_hz", "200 ms"),
        ("[vision]\nrate_hz = 250.0\n", "vision.rate_hz", "20..=200"),
        (
            "[mocap]\nrate_hz = 25.0\n[vision]\nrate_hz = 30.0\n",
            "vision.rate_hz",
            "mocap.rate_hz",
        ),
        (
            "[vision]\nposition_std_m = 0.0\n",
            "vision.position_std_m",
            "positive",
        ),
        (
            "[vision]\nattitude_std_rad = nan\n",
            "vision.attitude_std_rad",
            "finite",
        ),
        (
            "[vision]\nvelocity_std_m_s = -1.0\n",
            "vision.velocity_std_m_s",
            "positive",
        ),
        (
            "[vision]\norigin_lat_deg = 91.0\n",
            "vision.origin_lat_deg",
            "-90..=90",
        ),
        (
            "[vision]\norigin_lon_deg = -180.5\n",
            "vision.origin_lon_deg",
            "-180..=180",
        ),
        (
            "[vision]\norigin_alt_m = 20000.0\n",
            "vision.origin_alt_m",
            "mean sea level",
        ),
        (
            "[vision]\norigin_resend_s = 0.0\n",
            "vision.origin_resend_s",
            "positive",
        ),
        (
            "[vision]\norigin_max_sends = 0\n",
            "vision.origin_max_sends",
            "at least 1",
        ),
    ] {
        assert_field(&rejected(toml), field, reason);
    }
    // The edges of the ranges are valid.
    let ok = Config::from_toml_str(
        "[mocap]\nrate_hz = 200.0\n[vision]\nrate_hz = 200.0\norigin_lat_deg = -90.0\n\
         origin_lon_deg = 180.0\norigin_alt_m = -500.0\n",
    )
    .unwrap();
    assert_eq!(ok.vision.rate_hz, 200.0);
    assert_eq!(Config::default().vision.rate_hz, 30.0);
}

/// One of the repository's `cargo mutants` configurations, parsed.
fn mutants_config(name: &str) -> toml::Table {
    let path = format!("{}/.cargo/{name}", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    text.parse().unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// The `--test` targets of a configuration's `additional_cargo_args`.
fn mutants_targets(cfg: &toml::Table) -> Vec<String> {
    let args: Vec<&str> = cfg["additional_cargo_args"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a.as_str().unwrap())
        .collect();
    args.windows(2)
        .filter(|w| w[0] == "--test")
        .map(|w| w[1].to_string())
        .collect()
}

#[test]
fn the_quick_mutation_pass_mutates_what_the_full_one_does_with_fewer_of_its_tests() {
    // docs/TESTING.md, "Two passes": the second pass retests the first's missed mutants, so
    // both must name the same mutants (and build alike), the quick one judging them with a
    // part of the full one's tests. Every target named must exist.
    let full = mutants_config("mutants.toml");
    let quick = mutants_config("mutants-math.toml");
    for key in [
        "exclude_globs",
        "profile",
        "copy_target",
        "timeout_multiplier",
    ] {
        assert_eq!(full.get(key), quick.get(key), "{key}");
    }
    let (full_targets, quick_targets) = (mutants_targets(&full), mutants_targets(&quick));
    assert!(quick_targets.len() < full_targets.len());
    for t in &full_targets {
        let path = format!("{}/tests/{t}.rs", env!("CARGO_MANIFEST_DIR"));
        assert!(std::path::Path::new(&path).exists(), "no test target {t}");
    }
    for t in &quick_targets {
        assert!(
            full_targets.contains(t),
            "{t} is not judged in the full pass"
        );
    }
}

#[test]
fn motion_capture_sources_and_body_names() {
    let ok = Config::from_toml_str(
        "[mocap]\nsource = \"natnet\"\nup_axis = \"y\"\n[mocap.natnet]\ntransport = \"unicast\"\n",
    )
    .unwrap();
    assert_eq!(ok.mocap.source, skyhook::config::MocapSourceKind::Natnet);
    let e = rejected("[mocap]\nsource = \"optitrack\"\n");
    assert!(e.to_string().contains("source"), "{e}");
    assert_field(
        &rejected("[mocap]\nvelocity_window_s = 0.0\n"),
        "mocap.velocity_window_s",
        "0.005 to 1 s",
    );
    assert_field(
        &rejected("[payload]\nmocap_body = \"plate@motive\"\n"),
        "payload.mocap_body",
        "without '@'",
    );
    let twice = "[[network.vehicles]]\nsystem_id = 1\nlisten = \"127.0.0.1:14540\"\n\
                 remote = \"127.0.0.1:14580\"\nmocap_body = \"hb\"\n\
                 [[network.vehicles]]\nsystem_id = 2\nlisten = \"127.0.0.1:14541\"\n\
                 remote = \"127.0.0.1:14581\"\nmocap_body = \"hb\"\n\
                 [[network.vehicles]]\nsystem_id = 3\nlisten = \"127.0.0.1:14542\"\n\
                 remote = \"127.0.0.1:14582\"\n";
    assert_field(
        &rejected(twice),
        "network.vehicles[1].mocap_body",
        "names another body",
    );
    assert_field(
        &rejected("[mocap.natnet]\nmulticast_group = \"10.0.0.1\"\n"),
        "mocap.natnet.multicast_group",
        "not a multicast address",
    );
    assert_field(
        &rejected("[mocap.natnet]\ndata_port = 1510\n"),
        "mocap.natnet.data_port",
        "other than 0",
    );
    assert_field(
        &rejected("[mocap.vrpn]\nreconnect_s = -1.0\n"),
        "mocap.vrpn.reconnect_s",
        "positive",
    );
}

/// The stock ground stations of `[gcs]`, and no two parties on one (system, component) id.
#[test]
fn ground_stations_and_shared_ids_are_checked() {
    let c = Config::default();
    assert!(c.gcs.forward.is_empty(), "off by default");
    assert_ne!(c.network.gcs_system_id, 255, "QGroundControl's id");
    assert_ne!(c.network.gcs_system_id, 245, "MAVSDK's id");
    let ok = Config::from_toml_str(
        "[gcs]\nforward = [\"127.0.0.1:14550\", \"10.0.0.9:14550\"]\nmode = \"observe\"",
    )
    .unwrap();
    assert_eq!(ok.gcs.forward.len(), 2);
    let cases = [
        (
            "[network]\ngcs_component_id = 197",
            "network.gcs_component_id",
            "vision bridge",
        ),
        (
            "[network]\ngcs_system_id = 250",
            "network.gcs_system_id",
            "mocap.system_id",
        ),
        (
            "[network]\ngcs_system_id = 2",
            "network.vehicles[1].system_id",
            "network.gcs_system_id",
        ),
        (
            "[gcs]\nforward = [\"127.0.0.1:14540\"]",
            "gcs.forward[0]",
            "vehicle",
        ),
        (
            "[gcs]\nforward = [\"127.0.0.1:14600\"]",
            "gcs.forward[0]",
            "motion-capture",
        ),
        (
            "[gcs]\nforward = [\"127.0.0.1:14550\", \"127.0.0.1:14550\"]",
            "gcs.forward[1]",
            "listed twice",
        ),
        (
            "[gcs]\nforward = [\"127.0.0.1:0\"]",
            "gcs.forward[0]",
            "port",
        ),
        (
            "[gcs]\nrate_limit_hz = 0.0",
            "gcs.rate_limit_hz",
            "positive",
        ),
        ("[gcs]\nqueue_frames = 0", "gcs.queue_frames", "1..="),
    ];
    for (toml, field, reason) in cases {
        assert_field(&rejected(toml), field, reason);
    }
    let s = rejected("[gcs]\nmode = \"command\"").to_string();
    assert!(s.contains("mode") || s.contains("variant"), "{s}");
}
