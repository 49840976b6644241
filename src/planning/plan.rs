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

/// The quality measure D(q^{k+1}, q^k) of paper Sect. 5.1 whose sum over the plan the planner
/// minimizes, subject to `planner.max_robot_step_m` between consecutive configurations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Metric {
    /// D_distance = |q^{k+1} - q^k| (m, over the stacked 9-vector of robot positions): short
    /// robot paths. The first configuration takes the largest cone margin.
    Distance,
    /// D_frequency = -f_min(q^{k+1}) (Hz), f_min the payload's lowest natural frequency about
    /// the equilibrium, from the generalized eigenproblem of the reduced Hessian H and the
    /// payload's mass and inertia on the taut-cable manifold (docs/DESIGN.md Sect. 7: the paper's
    /// -eig_0(H) mixes J/m^2 and J/rad^2): a stiff equilibrium that attenuates disturbances
    /// quickly. The first configuration counts too: the sum is over every planned pose.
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

/// Which rule chose a pose's configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Selection {
    /// The first pose of a distance plan (no previous configuration): the largest cone margin
    /// (the farthest from losing uniqueness) among the feasible samples from which the rest of
    /// the trajectory can be planned within the step bound.
    MaxConeMargin,
    /// On the path of feasible samples from the first configuration that minimizes the sum of
    /// |q^{k+1} - q^k| with every robot step within the bound.
    MinDistance,
    /// On the path of feasible samples that maximizes the sum of the lowest natural
    /// frequencies with every robot step within the bound.
    MaxFrequency,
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

    /// Counts `n` more samples rejected by `kind`.
    pub fn add_count(&mut self, kind: ViolationKind, n: usize) {
        self.counts[kind.index()] += n;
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

/// One planned pose: a trajectory waypoint or a pose the planner inserted between two
/// (densification, see [`crate::planning::densify`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct PlannedWaypoint {
    /// Index of the pose in the plan (0-based); the path follower's progress counts these.
    pub index: usize,
    /// The trajectory waypoint this pose came from (0-based): the waypoint itself, or for an
    /// inserted pose the waypoint that starts its segment.
    pub trajectory_waypoint: usize,
    /// The pose's parameter along the trajectory: `trajectory_waypoint + t`, with t in [0, 1)
    /// the fraction of the segment to the next waypoint (0 for a waypoint).
    pub trajectory_s: f64,
    /// The requested payload pose.
    pub pose: EulerPose,
    /// When to reach it (s): the waypoint's time from the trajectory or, for an inserted pose
    /// between two timed waypoints, the interpolated time.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_s: Option<f64>,
    /// The payload speed on the way to this pose (m/s): that of the trajectory waypoint ending
    /// its segment, when it had one.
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
    /// The chosen configuration's D: |q^k - q^{k-1}| (m) for distance, -f_min (Hz, the lowest
    /// natural frequency) for frequency; `null` for the first pose of a distance plan (no
    /// previous configuration).
    pub metric_value: Option<f64>,
    /// Which rule chose this configuration.
    pub selection: Selection,
    /// Each robot's straight-line move from the previous pose (m), at most
    /// `planner.max_robot_step_m`; zeros at the first.
    pub step_m: [f64; 3],
    /// Samples drawn for this pose.
    pub samples_tried: usize,
    /// Samples in Q_M and stable that the plan can reach within the step bound from the
    /// previous pose's (all of them at the first pose).
    pub samples_accepted: usize,
    /// Samples rejected, per violated constraint; `robot_step` counts the feasible samples the
    /// step bound leaves out.
    pub rejected: Rejections,
}

/// Totals over a plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct PlanTotals {
    /// Each robot's path length through its planned poses, on straight lines (m).
    pub path_length: [f64; 3],
    /// Sum of the three path lengths (m).
    pub total_path_length: f64,
    /// Largest move of any robot between consecutive planned configurations (m).
    pub max_robot_step_m: f64,
    /// Smallest cone margin over the poses (dimensionless).
    pub min_cone_margin: f64,
    /// Smallest eig_min over the poses (J per unit of the (m, rad) coordinates).
    pub min_eig_min: f64,
    /// Lowest natural frequency over the poses (Hz).
    pub min_natural_frequency_hz: f64,
    /// Mean over the poses of each pose's lowest natural frequency (Hz).
    pub mean_natural_frequency_hz: f64,
    /// Largest cable tension over the poses (N).
    pub max_tension: f64,
    /// Samples drawn in all.
    pub samples_tried: usize,
    /// Samples in Q_M, stable and within the step bound of a reachable configuration of the
    /// previous pose, summed over the poses.
    pub samples_accepted: usize,
    /// Samples rejected, per violated constraint, over all poses.
    pub rejected: Rejections,
}

impl Plan {
    /// The path speed of each segment (planned waypoints/s; segment k from pose k to k+1) that
    /// the trajectory's timing asks for: `1 / (t_{k+1} - t_k)` where both poses have a time,
    /// `speed / |r_{k+1} - r_k|` where pose k+1 has a payload speed (and the payload moves),
    /// otherwise `default_wp_s` trajectory waypoints per second, i.e. `default_wp_s /
    /// (s_{k+1} - s_k)` with s the poses' [`PlannedWaypoint::trajectory_s`] (a segment the planner
    /// split into n steps takes as long as it would unsplit). `None` when neither timing nor
    /// densification makes any segment differ from `default_wp_s`.
    pub fn segment_speeds_wp_s(&self, default_wp_s: f64) -> Option<Vec<f64>> {
        let w = &self.waypoints;
        let timed = w
            .iter()
            .any(|p| p.time_s.is_some() || p.speed_m_s.is_some());
        let densified = w
            .windows(2)
            .any(|p| p[1].trajectory_s - p[0].trajectory_s != 1.0);
        if !timed && !densified {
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
                let default = default_wp_s / (b.trajectory_s - a.trajectory_s);
                from_time
                    .or(from_speed)
                    .filter(|v| v.is_finite() && *v > 0.0)
                    .or(Some(default).filter(|v| v.is_finite() && *v > 0.0))
                    .unwrap_or(default_wp_s)
            })
            .collect();
        Some(speeds)
    }

    /// The parameter along the trajectory (input waypoints, see
    /// [`PlannedWaypoint::trajectory_s`]) at progress `s` along the plan (planned poses, as the
    /// path follower counts), interpolated linearly; `s` is clamped to [0, n-1] (NaN reads 0).
    pub fn trajectory_s_at(&self, s: f64) -> f64 {
        let w = &self.waypoints;
        let Some(last) = w.len().checked_sub(1) else {
            return 0.0;
        };
        let s = if s.is_nan() {
            0.0
        } else {
            s.clamp(0.0, last as f64)
        };
        let k = (s.floor() as usize).min(last);
        match w.get(k + 1) {
            Some(next) => {
                let t = s - k as f64;
                w[k].trajectory_s + t * (next.trajectory_s - w[k].trajectory_s)
            }
            None => w[k].trajectory_s,
        }
    }
}

/// A motion plan: robot configurations for every waypoint of a payload trajectory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Plan {
    /// The quality measure used.
    pub metric: Metric,
    /// The sampler's seed.
    pub seed: u64,
    /// Samples drawn per planned pose.
    pub samples_per_waypoint: usize,
    /// Waypoints of the trajectory planned (before densification).
    pub trajectory_waypoints: usize,
    /// One entry per planned pose, in order: the trajectory's waypoints and the poses inserted
    /// between them (each says which waypoint it came from).
    pub waypoints: Vec<PlannedWaypoint>,
    /// Totals over the plan.
    pub totals: PlanTotals,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segment_speeds_follow_the_trajectorys_timing_through_densification() {
        use crate::planning::{Metric, PlanOptions, Planner, Trajectory};
        let config = crate::config::Config::default();
        let planner = Planner::new(&config);
        let options = PlanOptions {
            samples: 300,
            ..PlanOptions::from_config(&config.planner, Metric::Distance)
        };
        // The circle is not densified: untimed, every segment at the default.
        let circle = planner
            .plan(&Trajectory::example("circle").unwrap(), &options)
            .unwrap();
        assert_eq!(circle.waypoints.len(), circle.trajectory_waypoints);
        assert_eq!(circle.segment_speeds_wp_s(0.25), None);
        // The line's 0.2 m segments are split in two: twice the planned waypoints per second
        // keeps 0.25 trajectory waypoints per second.
        let mut traj = Trajectory::example("line").unwrap();
        let untimed = planner.plan(&traj, &options).unwrap();
        assert_eq!(
            (untimed.trajectory_waypoints, untimed.waypoints.len()),
            (11, 21)
        );
        let v = untimed.segment_speeds_wp_s(0.25).unwrap();
        assert_eq!(v.len(), 20);
        assert!(v.iter().all(|&x| (x - 0.5).abs() < 1e-9), "{v:?}");
        // Times 0, 4, 6 s on the first three waypoints, a speed of 0.1 m/s into the fourth,
        // nothing after.
        traj.waypoints[0].time_s = Some(0.0);
        traj.waypoints[1].time_s = Some(4.0);
        traj.waypoints[2].time_s = Some(6.0);
        traj.waypoints[3].speed_m_s = Some(0.1);
        let timed = planner.plan(&traj, &options).unwrap();
        let v = timed.segment_speeds_wp_s(0.25).unwrap();
        let expect = [0.5, 0.5, 1.0, 1.0, 1.0, 1.0];
        for (k, (got, want)) in v.iter().zip(expect).enumerate() {
            assert!((got - want).abs() < 1e-9, "segment {k}: {v:?}");
        }
        assert!(v[6..].iter().all(|&x| (x - 0.5).abs() < 1e-9), "{v:?}");
        assert_eq!(timed.waypoints[1].time_s, Some(2.0));
        // Progress along the plan maps back to the trajectory.
        assert_eq!(timed.trajectory_s_at(0.0), 0.0);
        assert!((timed.trajectory_s_at(3.0) - 1.5).abs() < 1e-12);
        assert!((timed.trajectory_s_at(2.5) - 1.25).abs() < 1e-12);
        assert_eq!(timed.trajectory_s_at(99.0), 10.0);
        assert_eq!(timed.trajectory_s_at(f64::NAN), 0.0);
    }

    /// A planned pose at `x` m along W x, parameter `s`, with the timing given; the rest zero.
    fn posed(s: f64, x: f64, time_s: Option<f64>, speed_m_s: Option<f64>) -> PlannedWaypoint {
        PlannedWaypoint {
            index: 0,
            trajectory_waypoint: s.floor() as usize,
            trajectory_s: s,
            pose: EulerPose {
                position: [x, 0.0, 1.0],
                roll: 0.0,
                pitch: 0.0,
                yaw: 0.0,
            },
            time_s,
            speed_m_s,
            params: [0.0; 3],
            robots: [[0.0; 3]; 3],
            attachments: [[0.0; 3]; 3],
            tensions: [0.0; 3],
            residual: 0.0,
            cone_margin: 0.0,
            eta: [[0.0; 3]; 3],
            eig_min: 0.0,
            hessian_eigenvalues: [0.0; 3],
            natural_frequencies_hz: [0.0; 3],
            metric_value: None,
            selection: Selection::MinDistance,
            step_m: [0.0; 3],
            samples_tried: 0,
            samples_accepted: 0,
            rejected: Rejections::default(),
        }
    }

    fn plan_of(waypoints: Vec<PlannedWaypoint>) -> Plan {
        Plan {
            metric: Metric::Distance,
            seed: 0,
            samples_per_waypoint: 0,
            trajectory_waypoints: waypoints.len(),
            waypoints,
            totals: PlanTotals {
                path_length: [0.0; 3],
                total_path_length: 0.0,
                max_robot_step_m: 0.0,
                min_cone_margin: 0.0,
                min_eig_min: 0.0,
                min_natural_frequency_hz: 0.0,
                mean_natural_frequency_hz: 0.0,
                max_tension: 0.0,
                samples_tried: 0,
                samples_accepted: 0,
                rejected: Rejections::default(),
            },
        }
    }

    #[test]
    fn each_segment_takes_its_time_else_its_speed_else_the_default_over_its_parameter() {
        let plan = plan_of(vec![
            posed(0.0, 0.0, Some(0.0), None),
            // Both ends timed, 2 s apart.
            posed(1.0, 0.25, Some(2.0), None),
            // A speed of 0.375 m/s over 0.25 m (the start's time alone does not count).
            posed(2.0, 0.5, None, Some(0.375)),
            // A speed where the payload does not move: the default over a parameter of 1.
            posed(3.0, 0.5, None, Some(0.1)),
            // Half a trajectory segment, untimed.
            posed(3.5, 0.75, None, None),
            // Only the end timed.
            posed(4.0, 1.0, Some(9.0), None),
            // Back in time over two trajectory segments: the default over 2.
            posed(6.0, 1.25, Some(8.0), None),
            // No speed at all over two more.
            posed(8.0, 1.5, None, Some(0.0)),
            // The same parameter twice: the default as it is.
            posed(8.0, 1.75, None, None),
        ]);
        let v = plan.segment_speeds_wp_s(0.25).unwrap();
        assert_eq!(v, [0.5, 1.5, 0.25, 0.5, 0.5, 0.125, 0.125, 0.25], "{v:?}");
        // Untimed and undensified: nothing differs from the default.
        let plain = plan_of(
            (0..4)
                .map(|k| posed(f64::from(k), 0.0, None, None))
                .collect(),
        );
        assert_eq!(plain.segment_speeds_wp_s(0.25), None);
        // One timed pose is enough to give every segment its speed.
        let mut timed = plain.clone();
        timed.waypoints[2].time_s = Some(1.0);
        assert_eq!(timed.segment_speeds_wp_s(0.25), Some(vec![0.25; 3]));
        let mut paced = plain;
        paced.waypoints[3].speed_m_s = Some(0.1);
        assert_eq!(paced.segment_speeds_wp_s(0.25), Some(vec![0.25; 3]));
        // A nanometre is standing still: a speed over it means nothing.
        let creep = plan_of(vec![
            posed(0.0, 0.0, None, None),
            posed(1.0, 1e-9, None, Some(0.1)),
        ]);
        assert_eq!(creep.segment_speeds_wp_s(0.25), Some(vec![0.25]));
    }

    #[test]
    fn progress_maps_to_the_trajectory_parameter_clamped_to_the_plan() {
        let plan = plan_of(vec![
            posed(2.0, 0.0, None, None),
            posed(2.5, 0.0, None, None),
            posed(4.0, 0.0, None, None),
        ]);
        assert_eq!(plan.trajectory_s_at(-1.0), 2.0);
        assert_eq!(plan.trajectory_s_at(0.5), 2.25);
        assert_eq!(plan.trajectory_s_at(1.5), 3.25);
        assert_eq!(plan.trajectory_s_at(2.0), 4.0);
        assert_eq!(plan.trajectory_s_at(f64::INFINITY), 4.0);
        let single = plan_of(vec![posed(3.0, 0.0, None, None)]);
        assert_eq!(single.trajectory_s_at(0.7), 3.0);
        assert_eq!(plan_of(Vec::new()).trajectory_s_at(0.7), 0.0);
    }

    #[test]
    fn rejections_add_merge_and_name_the_dominant_kind_first_in_check_order_on_a_tie() {
        use ViolationKind::{Cone, RobotStep, Unstable, UpsideDown, Workspace};
        let mut a = Rejections::default();
        assert_eq!(a.to_string(), "none");
        assert_eq!(a.iter().count(), 0);
        a.add_count(Workspace, 3);
        a.add_count(Cone, 3);
        a.add_count(RobotStep, 0);
        // A tie goes to the first in check order: cone before workspace.
        assert_eq!(a.dominant(), Some(Cone));
        assert_eq!(a.iter().collect::<Vec<_>>(), [(Cone, 3), (Workspace, 3)]);
        let mut b = Rejections::default();
        b.add_count(Workspace, 2);
        b.add_sample([Unstable]);
        a.merge(&b);
        assert_eq!(
            a.iter().collect::<Vec<_>>(),
            [(Cone, 3), (Workspace, 5), (Unstable, 1)]
        );
        assert_eq!(a.dominant(), Some(Workspace));
        assert_eq!(a.to_string(), "cone 3, workspace 5, unstable 1");
        assert_eq!(b.count(Unstable), 1, "merge leaves its argument alone");
        // From a map: each kind's count.
        let r = Rejections::from(BTreeMap::from([(Unstable, 4), (UpsideDown, 1)]));
        assert_eq!(
            r.iter().collect::<Vec<_>>(),
            [(UpsideDown, 1), (Unstable, 4)]
        );
        assert_eq!(BTreeMap::from(r).len(), 2);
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
