//! The plan report: per waypoint the payload pose, the chosen robot configuration and its
//! measures; totals over the trajectory. Serialized as the JSON of `skyhook plan` (and of the
//! HTTP API), with the field names of `skyhook solve` where they mean the same thing
//! (`pose`, `robots`, `attachments`, `tensions`, `residual`, `cone_margin`, `eta`).

use crate::mechanics::{EulerPose, ViolationKind};
use schemars::{JsonSchema, Schema, SchemaGenerator, json_schema};
use serde::{Deserialize, Serialize};
use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fmt;

/// The quality measure D(q^{k+1}, q^k) of paper Sect. 5.1 the planner minimizes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Metric {
    /// D_distance = |q^{k+1} - q^k| (m, over the stacked 9-vector of robot positions): short
    /// robot paths.
    Distance,
    /// D_frequency = -eig_min(H) (J per unit of the (m, rad) coordinates): a stiff equilibrium
    /// that attenuates disturbances quickly.
    Frequency,
}

impl Metric {
    /// Both metrics.
    pub const ALL: [Metric; 2] = [Metric::Distance, Metric::Frequency];

    /// The name used in JSON and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Metric::Distance => "distance",
            Metric::Frequency => "frequency",
        }
    }
}

impl std::str::FromStr for Metric {
    type Err = String;

    fn from_str(s: &str) -> Result<Metric, String> {
        Metric::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| format!("unknown metric `{s}`; expected `distance` or `frequency`"))
    }
}

/// Which rule chose a waypoint's configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Selection {
    /// The first waypoint of a distance plan (no previous configuration): the feasible sample
    /// with the largest cone margin, the one farthest from losing uniqueness.
    MaxConeMargin,
    /// The feasible sample closest to the previous waypoint's configuration.
    MinDistance,
    /// The feasible sample with the largest eig_min(H).
    MaxEigMin,
}

/// Samples rejected per violated constraint. A sample that violates several constraints counts
/// once under each of them (and once per kind, however many robots violate it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(
    into = "BTreeMap<ViolationKind, usize>",
    from = "BTreeMap<ViolationKind, usize>"
)]
pub struct Rejections {
    counts: [usize; ViolationKind::COUNT],
}

impl Rejections {
    /// Counts one rejected sample under every distinct kind in `kinds`.
    pub fn add_sample(&mut self, kinds: impl IntoIterator<Item = ViolationKind>) {
        let mut seen = [false; ViolationKind::COUNT];
        for k in kinds {
            seen[k.index()] = true;
        }
        for (c, s) in self.counts.iter_mut().zip(seen) {
            *c += usize::from(s);
        }
    }

    /// Adds another tally to this one.
    pub fn merge(&mut self, other: &Rejections) {
        for (c, o) in self.counts.iter_mut().zip(other.counts) {
            *c += o;
        }
    }

    /// Samples rejected (among others) by `kind`.
    pub fn count(&self, kind: ViolationKind) -> usize {
        self.counts[kind.index()]
    }

    /// The kinds with a non-zero count, in [`ViolationKind::ALL`] order.
    pub fn iter(&self) -> impl Iterator<Item = (ViolationKind, usize)> + '_ {
        ViolationKind::ALL
            .into_iter()
            .map(|k| (k, self.count(k)))
            .filter(|&(_, c)| c > 0)
    }

    /// The kind that rejected the most samples (the first in check order on a tie); `None`
    /// when nothing was rejected.
    pub fn dominant(&self) -> Option<ViolationKind> {
        self.iter()
            .fold(
                None,
                |best: Option<(ViolationKind, usize)>, (k, c)| match best {
                    Some((_, bc)) if bc >= c => best,
                    _ => Some((k, c)),
                },
            )
            .map(|(k, _)| k)
    }
}

impl fmt::Display for Rejections {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut first = true;
        for (k, c) in self.iter() {
            if !first {
                f.write_str(", ")?;
            }
            write!(f, "{} {c}", k.name())?;
            first = false;
        }
        if first {
            f.write_str("none")?;
        }
        Ok(())
    }
}

/// The JSON of [`Rejections`]: an object from violation kinds to counts, kinds without
/// rejections left out (the map its serde `into` / `from` go through, with the keys named).
impl JsonSchema for Rejections {
    fn schema_name() -> Cow<'static, str> {
        "Rejections".into()
    }

    fn json_schema(generator: &mut SchemaGenerator) -> Schema {
        let kinds = generator.subschema_for::<ViolationKind>();
        let counts = generator.subschema_for::<usize>();
        json_schema!({
            "type": "object",
            "description": "Samples rejected per violated constraint (kinds without rejections \
                            left out)",
            "propertyNames": kinds,
            "additionalProperties": counts,
        })
    }
}

impl From<Rejections> for BTreeMap<ViolationKind, usize> {
    fn from(r: Rejections) -> Self {
        r.iter().collect()
    }
}

impl From<BTreeMap<ViolationKind, usize>> for Rejections {
    fn from(m: BTreeMap<ViolationKind, usize>) -> Self {
        let mut r = Rejections::default();
        for (k, c) in m {
            r.counts[k.index()] += c;
        }
        r
    }
}

/// One waypoint of a plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct PlannedWaypoint {
    /// Index of the waypoint in the trajectory (0-based).
    pub index: usize,
    /// The requested payload pose.
    pub pose: EulerPose,
    /// The waypoint's time from the trajectory (s), when it had one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_s: Option<f64>,
    /// The payload speed on the way to this waypoint from the trajectory (m/s), when it had one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed_m_s: Option<f64>,
    /// The chosen free parameters (x1^, y1^, y2^) (dimensionless).
    pub params: [f64; 3],
    /// Robot positions q_i in W (m).
    pub robots: [[f64; 3]; 3],
    /// Attachment points p_i in W (m).
    pub attachments: [[f64; 3]; 3],
    /// Cable tensions (N).
    pub tensions: [f64; 3],
    /// Statics residual |W lambda + g| of the configuration.
    pub residual: f64,
    /// min_ij eta_ij (dimensionless).
    pub cone_margin: f64,
    /// eta_ij per robot.
    pub eta: [[f64; 3]; 3],
    /// Smallest eigenvalue of the reduced Hessian (J per unit of the (m, rad) coordinates).
    pub eig_min: f64,
    /// All three eigenvalues of the reduced Hessian, ascending.
    pub hessian_eigenvalues: [f64; 3],
    /// Natural frequencies of the payload about this equilibrium (Hz), ascending.
    pub natural_frequencies_hz: [f64; 3],
    /// The chosen configuration's D: |q^k - q^{k-1}| (m) for distance, -eig_min for frequency;
    /// `null` for the first waypoint of a distance plan (no previous configuration).
    pub metric_value: Option<f64>,
    /// Which rule chose this configuration.
    pub selection: Selection,
    /// Each robot's straight-line move from the previous waypoint (m); zeros at the first.
    pub step_m: [f64; 3],
    /// Samples drawn at this waypoint.
    pub samples_tried: usize,
    /// Samples that passed every check run on them (see [`PlanTotals::samples_accepted`]).
    pub samples_accepted: usize,
    /// Samples rejected, per violated constraint.
    pub rejected: Rejections,
}

/// Totals over a plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct PlanTotals {
    /// Each robot's path length through its waypoints, on straight lines (m).
    pub path_length: [f64; 3],
    /// Sum of the three path lengths (m).
    pub total_path_length: f64,
    /// Smallest cone margin over the waypoints (dimensionless).
    pub min_cone_margin: f64,
    /// Smallest eig_min over the waypoints (J per unit of the (m, rad) coordinates).
    pub min_eig_min: f64,
    /// Lowest natural frequency over the waypoints (Hz).
    pub min_natural_frequency_hz: f64,
    /// Largest cable tension over the waypoints (N).
    pub max_tension: f64,
    /// Samples drawn in all.
    pub samples_tried: usize,
    /// Samples that passed every check run on them. Stability is checked on every feasible
    /// sample for the frequency metric; for the distance metric only on the candidates tried in
    /// order of preference until one is stable, so there it counts samples in Q_M.
    pub samples_accepted: usize,
    /// Samples rejected, per violated constraint, over all waypoints.
    pub rejected: Rejections,
}

impl Plan {
    /// The path speed of each segment (waypoints/s; segment k from waypoint k to k+1) that the
    /// trajectory's timing asks for: `1 / (t_{k+1} - t_k)` where both waypoints have a time,
    /// `speed / |r_{k+1} - r_k|` where waypoint k+1 has a payload speed (and the payload moves),
    /// `default_wp_s` otherwise. `None` when the trajectory gave no timing at all.
    pub fn segment_speeds_wp_s(&self, default_wp_s: f64) -> Option<Vec<f64>> {
        let w = &self.waypoints;
        let timed = w
            .iter()
            .any(|p| p.time_s.is_some() || p.speed_m_s.is_some());
        if !timed {
            return None;
        }
        let speeds = w
            .windows(2)
            .map(|pair| {
                let (a, b) = (&pair[0], &pair[1]);
                let from_time = a.time_s.zip(b.time_s).map(|(t0, t1)| 1.0 / (t1 - t0));
                let distance = (0..3)
                    .map(|k| (b.pose.position[k] - a.pose.position[k]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                let from_speed = b
                    .speed_m_s
                    .filter(|_| distance > 1e-9)
                    .map(|v| v / distance);
                from_time
                    .or(from_speed)
                    .filter(|v| v.is_finite() && *v > 0.0)
                    .unwrap_or(default_wp_s)
            })
            .collect();
        Some(speeds)
    }
}

/// A motion plan: robot configurations for every waypoint of a payload trajectory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Plan {
    /// The quality measure used.
    pub metric: Metric,
    /// The sampler's seed.
    pub seed: u64,
    /// Samples drawn per waypoint.
    pub samples_per_waypoint: usize,
    /// One entry per trajectory waypoint, in order.
    pub waypoints: Vec<PlannedWaypoint>,
    /// Totals over the plan.
    pub totals: PlanTotals,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segment_speeds_follow_the_trajectorys_timing() {
        use crate::planning::{Metric, PlanOptions, Planner, Trajectory};
        let config = crate::config::Config::default();
        let mut traj = Trajectory::example("line").unwrap();
        let options = PlanOptions {
            samples: 300,
            ..PlanOptions::from_config(&config.planner, Metric::Distance)
        };
        let untimed = Planner::new(&config).plan(&traj, &options).unwrap();
        assert_eq!(untimed.segment_speeds_wp_s(0.25), None);
        // Waypoints 0.2 m apart: times 0, 4, 6 s on the first three, a speed of 0.1 m/s into
        // the fourth, nothing after.
        traj.waypoints[0].time_s = Some(0.0);
        traj.waypoints[1].time_s = Some(4.0);
        traj.waypoints[2].time_s = Some(6.0);
        traj.waypoints[3].speed_m_s = Some(0.1);
        let timed = Planner::new(&config).plan(&traj, &options).unwrap();
        let v = timed.segment_speeds_wp_s(0.25).unwrap();
        assert_eq!(v.len(), traj.waypoints.len() - 1);
        assert!(
            (v[0] - 0.25).abs() < 1e-12 && (v[1] - 0.5).abs() < 1e-12,
            "{v:?}"
        );
        let step = (0..3)
            .map(|k| {
                (traj.waypoints[3].pose.position[k] - traj.waypoints[2].pose.position[k]).powi(2)
            })
            .sum::<f64>()
            .sqrt();
        assert!((v[2] - 0.1 / step).abs() < 1e-9, "{v:?}");
        assert!(v[3..].iter().all(|&x| x == 0.25), "{v:?}");
    }

    #[test]
    fn rejections_count_once_per_kind_and_serialize_as_a_map() {
        let mut r = Rejections::default();
        r.add_sample([
            ViolationKind::Cone,
            ViolationKind::Cone,
            ViolationKind::Workspace,
        ]);
        r.add_sample([ViolationKind::Cone]);
        assert_eq!(r.count(ViolationKind::Cone), 2);
        assert_eq!(r.count(ViolationKind::Workspace), 1);
        assert_eq!(r.dominant(), Some(ViolationKind::Cone));
        assert_eq!(r.to_string(), "cone 2, workspace 1");
        let json = serde_json::to_string(&r).unwrap();
        assert_eq!(json, r#"{"cone":2,"workspace":1}"#);
        assert_eq!(serde_json::from_str::<Rejections>(&json).unwrap(), r);
        assert_eq!(Rejections::default().dominant(), None);
        assert_eq!("frequency".parse::<Metric>(), Ok(Metric::Frequency));
        assert!("speed".parse::<Metric>().unwrap_err().contains("distance"));
    }
}
