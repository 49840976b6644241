//! Payload trajectories: the waypoints A^0..A^n of paper Sect. 5.1, as JSON, validated against
//! the configuration, and the named examples of Sect. 6.2.
//!
//! The JSON form is the one `POST /api/v1/trajectories` takes:
//!
//! ```json
//! { "waypoints": [
//!     { "pose": { "position": [0.45, 0.5, 1.0], "roll": 0.3, "pitch": 0.0, "yaw": 0.0 } },
//!     { "pose": { "position": [0.95, 0.0, 1.0], "roll": 0.0, "pitch": 0.3, "yaw": 0.0 },
//!       "time_s": 4.0 }
//! ] }
//! ```
//!
//! Every error carries a machine-readable field path (`waypoints[3].pose.roll`) and a reason.

use crate::config::Config;
use crate::mechanics::{EulerPose, InputError, Payload};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Most waypoints a trajectory may have (bounds the planner's work and memory on external input).
pub const MAX_WAYPOINTS: usize = 10_000;

/// Fewest waypoints a trajectory may have: a start and an end.
pub const MIN_WAYPOINTS: usize = 2;

/// Largest |yaw| of a waypoint (rad): two turns either way, room for a trajectory that keeps
/// its yaw unwrapped over a few turns; beyond it a number is a mistake, not a heading.
pub const MAX_ABS_YAW_RAD: f64 = 4.0 * PI;

/// Latest `time_s` of a waypoint (s): a day.
pub const MAX_TIME_S: f64 = 86_400.0;

/// Slowest `speed_m_s` of a waypoint (m/s): below a millimetre per second the payload does not
/// move; the fastest is the robots' own limit, `control.max_speed_m_s`.
pub const MIN_SPEED_M_S: f64 = 1e-3;

/// A payload trajectory: the payload poses to pass through, in order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Trajectory {
    /// The waypoints, at least two.
    #[schemars(length(min = MIN_WAYPOINTS, max = MAX_WAYPOINTS))]
    pub waypoints: Vec<Waypoint>,
}

/// One payload waypoint. Its schema states what it can of the checks: not both a time and a
/// speed; that the times increase from waypoint to waypoint relates two waypoints, which no
/// JSON Schema can say (the server answers 422 naming the later `time_s`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
#[schemars(extend("not" = {
    "required": ["time_s", "speed_m_s"],
    "properties": { "time_s": { "type": "number" }, "speed_m_s": { "type": "number" } }
}))]
pub struct Waypoint {
    /// The payload pose: centre of mass in W (m) and Z-Y-X Euler angles (rad).
    #[schemars(with = "TrajectoryPose")]
    pub pose: EulerPose,
    /// When to reach this waypoint, from the trajectory's start (s). Optional; where given, the
    /// times must be in 0..=[`MAX_TIME_S`] and strictly increasing. Between two timed
    /// waypoints the mission's path following advances at 1 / (t_{k+1} - t_k) waypoints per
    /// second.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(range(min = 0.0, max = MAX_TIME_S))]
    pub time_s: Option<f64>,
    /// Payload speed on the way to this waypoint (m/s), instead of a time. Optional, in
    /// [`MIN_SPEED_M_S`]..=`control.max_speed_m_s` (the robots cannot carry it faster than
    /// they fly); the mission's path following then advances along that segment at this
    /// speed. Segments with neither use `control.path_speed_wp_s`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(extend(
        "minimum" = MIN_SPEED_M_S,
        "x-maximum-from-config" = "control.max_speed_m_s"
    ))]
    pub speed_m_s: Option<f64>,
}

/// The JSON Schema of a waypoint's pose ([`EulerPose`] with the bounds a trajectory is held
/// to): the centre of mass inside `workspace.min_m..workspace.max_m` per axis, |roll| and
/// |pitch| within `limits.max_tilt_rad` (marks the API document resolves from the loaded
/// configuration), |yaw| within [`MAX_ABS_YAW_RAD`]. The attachment points inside the workspace
/// too is a check no schema can state: a pose that fails it is answered as infeasible.
pub struct TrajectoryPose;

impl JsonSchema for TrajectoryPose {
    fn schema_name() -> std::borrow::Cow<'static, str> {
        "TrajectoryPose".into()
    }

    fn json_schema(_: &mut schemars::SchemaGenerator) -> schemars::Schema {
        let axis = |k: usize| {
            serde_json::json!({
                "type": "number",
                "x-minimum-from-config": format!("workspace.min_m.{k}"),
                "x-maximum-from-config": format!("workspace.max_m.{k}"),
            })
        };
        let tilt = serde_json::json!({
            "type": "number",
            "x-minimum-from-config": "-limits.max_tilt_rad",
            "x-maximum-from-config": "limits.max_tilt_rad",
        });
        schemars::json_schema!({
            "description": "A payload pose: centre of mass (x, y, z) in W (m) and Z-Y-X Euler \
                            angles (rad), within the workspace and the tilt limit",
            "type": "object",
            "additionalProperties": false,
            "required": ["position", "roll", "pitch", "yaw"],
            "properties": {
                "position": {
                    "description": "Centre of mass (x, y, z) in W (m).",
                    "type": "array",
                    "prefixItems": [axis(0), axis(1), axis(2)],
                    "items": false,
                    "minItems": 3,
                    "maxItems": 3,
                },
                "roll": tilt,
                "pitch": tilt,
                "yaw": {
                    "type": "number",
                    "minimum": -MAX_ABS_YAW_RAD,
                    "maximum": MAX_ABS_YAW_RAD,
                },
            },
        })
    }
}

impl Waypoint {
    /// A waypoint at centre-of-mass `position` (W, m) with Z-Y-X Euler angles (rad), without
    /// time or speed.
    pub fn at(position: [f64; 3], roll: f64, pitch: f64, yaw: f64) -> Waypoint {
        Waypoint {
            pose: EulerPose {
                position,
                roll,
                pitch,
                yaw,
            },
            time_s: None,
            speed_m_s: None,
        }
    }
}

/// Why a trajectory was rejected: the field, as a path into the JSON, and the reason; and
/// whether the values are well-formed but no payload can take the pose (an attachment point
/// outside the workspace: [`TrajectoryError::is_infeasible`]) rather than out of their bounds.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("trajectory field `{field}`: {reason}")]
pub struct TrajectoryError {
    field: String,
    reason: String,
    infeasible: bool,
}

impl TrajectoryError {
    /// An error about `field` (a path such as `waypoints[3].pose.roll`).
    pub fn new(field: impl Into<String>, reason: impl Into<String>) -> TrajectoryError {
        TrajectoryError {
            field: field.into(),
            reason: reason.into(),
            infeasible: false,
        }
    }

    /// A pose of `field` within every bound the payload cannot take (see the type's doc).
    pub fn infeasible(field: impl Into<String>, reason: impl Into<String>) -> TrajectoryError {
        TrajectoryError {
            infeasible: true,
            ..TrajectoryError::new(field, reason)
        }
    }

    /// True when the values are within their bounds but the payload cannot take the pose.
    pub fn is_infeasible(&self) -> bool {
        self.infeasible
    }

    /// The offending field's path into the JSON, e.g. `waypoints[3].pose.roll`; `.` for the
    /// document as a whole.
    pub fn field(&self) -> &str {
        &self.field
    }

    /// What is wrong with it.
    pub fn reason(&self) -> &str {
        &self.reason
    }
}

/// The built-in example trajectories, by name.
pub const EXAMPLES: [&str; 3] = ["circle", "line", "rotate120"];

impl Trajectory {
    /// Parses the JSON form (does not validate against a configuration: see
    /// [`Trajectory::validate`]). Errors name the JSON path of the offending value.
    pub fn from_json_str(text: &str) -> Result<Trajectory, TrajectoryError> {
        let mut de = serde_json::Deserializer::from_str(text);
        let t: Trajectory = serde_path_to_error::deserialize(&mut de).map_err(|e| {
            let field = e.path().to_string();
            TrajectoryError::new(field, e.into_inner().to_string())
        })?;
        de.end()
            .map_err(|e| TrajectoryError::new(".", e.to_string()))?;
        Ok(t)
    }

    /// A built-in example by name (one of [`EXAMPLES`]):
    /// - `circle`: paper Sect. 6.2.1, x = 0.5 sin(theta) + 0.45, y = 0.5 cos(theta), z = 1 m,
    ///   roll = 0.3 cos(theta), pitch = 0.3 sin(theta), yaw = 0, theta = n pi / 16, n = 0..=32;
    /// - `line`: a level 2 m translation along x at 1 m height in 0.2 m steps, the transport
    ///   during which Sect. 6.2.2 applies its disturbance;
    /// - `rotate120`: Sect. 6.2.3, two level waypoints at the same place, yaw 0 then 120 deg.
    pub fn example(name: &str) -> Result<Trajectory, TrajectoryError> {
        let pose = Waypoint::at;
        let waypoints = match name {
            "circle" => (0..=32)
                .map(|n| {
                    let th = n as f64 * PI / 16.0;
                    pose(
                        [0.5 * th.sin() + 0.45, 0.5 * th.cos(), 1.0],
                        0.3 * th.cos(),
                        0.3 * th.sin(),
                        0.0,
                    )
                })
                .collect(),
            "line" => (0..=10)
                .map(|n| pose([-0.55 + 0.2 * n as f64, 0.0, 1.0], 0.0, 0.0, 0.0))
                .collect(),
            "rotate120" => vec![
                pose([0.45, 0.0, 1.0], 0.0, 0.0, 0.0),
                pose([0.45, 0.0, 1.0], 0.0, 0.0, 2.0 * PI / 3.0),
            ],
            other => {
                return Err(TrajectoryError::new(
                    "example",
                    format!("unknown example `{other}`; known: {}", EXAMPLES.join(", ")),
                ));
            }
        };
        Ok(Trajectory { waypoints })
    }

    /// Checks the trajectory against the configuration: 2..=[`MAX_WAYPOINTS`] waypoints, finite
    /// numbers, |roll| and |pitch| within `limits.max_tilt_rad`, the centre of mass and every
    /// attachment point inside the workspace, times non-negative and strictly increasing, speeds
    /// positive, not both a time and a speed on one waypoint. The first problem is returned.
    pub fn validate(&self, config: &Config) -> Result<(), TrajectoryError> {
        let n = self.waypoints.len();
        if n < MIN_WAYPOINTS {
            return Err(TrajectoryError::new(
                "waypoints",
                format!("a trajectory needs at least {MIN_WAYPOINTS} waypoints, got {n}"),
            ));
        }
        if n > MAX_WAYPOINTS {
            return Err(TrajectoryError::new(
                "waypoints",
                format!("at most {MAX_WAYPOINTS} waypoints, got {n}"),
            ));
        }
        let payload = Payload::from_config(&config.payload);
        let mut last_time: Option<(usize, f64)> = None;
        for (k, wp) in self.waypoints.iter().enumerate() {
            let at = |field: &str| format!("waypoints[{k}].{field}");
            check_pose(&wp.pose, config, &payload, &at("pose"))?;
            if wp.time_s.is_some() && wp.speed_m_s.is_some() {
                return Err(TrajectoryError::new(
                    at("speed_m_s"),
                    "give either time_s or speed_m_s for a waypoint, not both",
                ));
            }
            if let Some(t) = wp.time_s {
                if !(0.0..=MAX_TIME_S).contains(&t) {
                    return Err(TrajectoryError::new(
                        at("time_s"),
                        format!("must be a number in 0..={MAX_TIME_S} s, got {t}"),
                    ));
                }
                if let Some((j, tj)) = last_time
                    && t <= tj
                {
                    return Err(TrajectoryError::new(
                        at("time_s"),
                        format!("{t} s is not after waypoints[{j}].time_s = {tj} s"),
                    ));
                }
                last_time = Some((k, t));
            }
            let max_speed = config.control.max_speed_m_s;
            if let Some(v) = wp.speed_m_s
                && !(MIN_SPEED_M_S..=max_speed).contains(&v)
            {
                return Err(TrajectoryError::new(
                    at("speed_m_s"),
                    format!(
                        "must be a number in {MIN_SPEED_M_S}..={max_speed} m/s \
                         (control.max_speed_m_s), got {v}"
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// Checks one payload pose against the configuration: finite numbers, |roll| and |pitch| within
/// `limits.max_tilt_rad`, the centre of mass and every attachment point inside the workspace.
/// Errors name fields under `prefix` (e.g. `waypoints[3].pose`).
pub(crate) fn check_pose(
    pose: &EulerPose,
    config: &Config,
    payload: &Payload,
    prefix: &str,
) -> Result<(), TrajectoryError> {
    let at = |field: &str| format!("{prefix}.{field}");
    pose.check(prefix).map_err(|e| match e {
        InputError::NonFinite { field, value } => {
            TrajectoryError::new(field, format!("must be a finite number, got {value}"))
        }
    })?;
    let max_tilt = config.limits.max_tilt_rad;
    for (name, angle) in [("roll", pose.roll), ("pitch", pose.pitch)] {
        if angle.abs() > max_tilt {
            return Err(TrajectoryError::new(
                at(name),
                format!(
                    "|{name}| = {:.4} rad exceeds limits.max_tilt_rad = {max_tilt} rad",
                    angle.abs()
                ),
            ));
        }
    }
    if pose.yaw.abs() > MAX_ABS_YAW_RAD {
        return Err(TrajectoryError::new(
            at("yaw"),
            format!(
                "|yaw| = {:.4} rad exceeds {MAX_ABS_YAW_RAD:.4} rad (two turns)",
                pose.yaw.abs()
            ),
        ));
    }
    let ws = &config.workspace;
    if !ws.contains(pose.position) {
        return Err(TrajectoryError::new(
            at("position"),
            format!(
                "centre of mass {:?} m is outside the workspace {:?}..{:?} m",
                pose.position, ws.min_m, ws.max_m
            ),
        ));
    }
    for (i, p) in payload
        .attachments_world(&pose.to_pose())
        .iter()
        .enumerate()
    {
        if !ws.contains([p.x, p.y, p.z]) {
            return Err(TrajectoryError::infeasible(
                prefix,
                format!(
                    "attachment point P{} at ({:.3}, {:.3}, {:.3}) m is outside the workspace \
                     {:?}..{:?} m",
                    i + 1,
                    p.x,
                    p.y,
                    p.z,
                    ws.min_m,
                    ws.max_m
                ),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn examples_are_valid_and_unknown_names_are_listed() {
        let cfg = Config::default();
        for name in EXAMPLES {
            let t = Trajectory::example(name).unwrap();
            t.validate(&cfg).unwrap();
        }
        assert_eq!(Trajectory::example("circle").unwrap().waypoints.len(), 33);
        let e = Trajectory::example("square").unwrap_err();
        assert_eq!(e.field(), "example");
        assert!(e.reason().contains("circle, line, rotate120"), "{e}");
    }

    #[test]
    fn examples_follow_the_papers_formulas() {
        let circle = Trajectory::example("circle").unwrap();
        // theta = n pi / 16: n = 0 and n = 8 (theta = pi / 2), and the last, n = 32, back at
        // the start.
        for (n, want) in [
            (0, ([0.45, 0.5, 1.0], 0.3, 0.0)),
            (8, ([0.95, 0.0, 1.0], 0.0, 0.3)),
            (32, ([0.45, 0.5, 1.0], 0.3, 0.0)),
        ] {
            let p = circle.waypoints[n].pose;
            for k in 0..3 {
                assert!((p.position[k] - want.0[k]).abs() < 1e-12, "n = {n}: {p:?}");
            }
            assert!((p.roll - want.1).abs() < 1e-12, "n = {n}: {p:?}");
            assert!((p.pitch - want.2).abs() < 1e-12, "n = {n}: {p:?}");
            assert_eq!(p.yaw, 0.0);
        }
        let line = Trajectory::example("line").unwrap();
        assert_eq!(line.waypoints.len(), 11);
        assert_eq!(line.waypoints[0].pose.position, [-0.55, 0.0, 1.0]);
        assert!((line.waypoints[10].pose.position[0] - 1.45).abs() < 1e-12);
        let turn = Trajectory::example("rotate120").unwrap();
        assert_eq!(
            turn.waypoints[0].pose.position,
            turn.waypoints[1].pose.position
        );
        assert_eq!(turn.waypoints[0].pose.yaw, 0.0);
        assert!((turn.waypoints[1].pose.yaw - 120f64.to_radians()).abs() < 1e-12);
    }

    #[test]
    fn the_pose_schema_states_its_bounds() {
        let schema = schemars::SchemaGenerator::default()
            .into_root_schema_for::<TrajectoryPose>()
            .to_value();
        let props = &schema["properties"];
        assert_eq!(
            schema["required"],
            serde_json::json!(["position", "roll", "pitch", "yaw"])
        );
        assert_eq!(
            props["roll"]["x-maximum-from-config"],
            "limits.max_tilt_rad"
        );
        assert_eq!(
            props["pitch"]["x-minimum-from-config"],
            "-limits.max_tilt_rad"
        );
        assert_eq!(props["yaw"]["maximum"], MAX_ABS_YAW_RAD);
        let z = &props["position"]["prefixItems"][2];
        assert_eq!(z["x-minimum-from-config"], "workspace.min_m.2");
        assert_eq!(z["x-maximum-from-config"], "workspace.max_m.2");
    }

    #[test]
    fn the_waypoint_count_bounds_are_inclusive() {
        let cfg = Config::default();
        let wp = Trajectory::example("line").unwrap().waypoints[0];
        for (n, ok) in [
            (MIN_WAYPOINTS - 1, false),
            (MIN_WAYPOINTS, true),
            (MAX_WAYPOINTS, true),
            (MAX_WAYPOINTS + 1, false),
        ] {
            let t = Trajectory {
                waypoints: vec![wp; n],
            };
            let got = t.validate(&cfg);
            assert_eq!(got.is_ok(), ok, "{n} waypoints: {got:?}");
            if let Err(e) = got {
                assert_eq!(e.field(), "waypoints");
            }
        }
    }

    #[test]
    fn json_round_trip() {
        let t = Trajectory::example("rotate120").unwrap();
        let text = serde_json::to_string(&t).unwrap();
        assert_eq!(Trajectory::from_json_str(&text).unwrap(), t);
    }
}
