//! Where the vehicles land around a payload resting on the floor, and the order they take off
//! and land in.
//!
//! A landed vehicle stays tied to its attachment point, so its spot must be
//! - **within cable reach**: `|v_i - p_i| <= l_i - cable_margin` (3-D, from the attachment point
//!   to the landed vehicle's cable end), so the cable lies slack but never pulls the plate;
//! - **off the plate**: the horizontal distance from the spot to the plate's footprint (the
//!   triangle of attachment points seen from above) at least `plate_clearance` (the rotors'
//!   radius and a margin);
//! - **separated**: every two spots at least `min_separation` apart (`limits.min_separation_m`);
//! - inside the workspace.
//!
//! Candidates: for each vehicle, directions every [`DIRECTION_STEP_RAD`] within +-90 deg of the
//! outward direction (from the plate's centroid through its attachment point), at the nearest
//! distance that clears the plate and at the middle of the reach left; the layout is the triple
//! of candidates that keeps the most cable slack on its tightest vehicle (ties: the most
//! separation). When none exists the answer is a status saying why ([`LandingInfeasible`]).
//!
//! Order: the vehicle on the most cramped spot (the smallest separation to another spot) takes
//! off first and lands last, so it moves only while the others stand still on the floor or are
//! already away; landing is take-off reversed.
//!
//! Pure geometry: no I/O, no clock.

use crate::config::{Config, WorkspaceConfig};
use crate::mechanics::{InputError, Payload, Pose, Vec3, check_points, check_scalar};
use serde::Serialize;

/// Angle between candidate directions (rad): 10 deg.
pub const DIRECTION_STEP_RAD: f64 = std::f64::consts::PI / 18.0;
/// Candidate directions each side of the outward one.
const DIRECTIONS_EACH_SIDE: i32 = 9;
/// A landed vehicle's cable end above the floor when its request gives no other (m).
pub const DEFAULT_LANDED_HEIGHT_M: f64 = 0.05;
/// Default cable margin: a cable this much shorter than its length counts as reach (m).
pub const DEFAULT_CABLE_MARGIN_M: f64 = 0.15;
/// Default horizontal clearance of a landed vehicle from the plate (m): a Hummingbird-class
/// rotor radius (0.27 m) and a few centimetres.
pub const DEFAULT_PLATE_CLEARANCE_M: f64 = 0.3;

/// What a landing layout must respect.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LandingRequest {
    /// The payload's pose resting on the floor (W).
    pub payload_pose: Pose,
    /// Height of a landed vehicle's cable end (W z, m).
    pub landed_height_m: f64,
    /// Reach is the cable length minus this (m).
    pub cable_margin_m: f64,
    /// Least horizontal distance from a landed vehicle to the plate's footprint (m).
    pub plate_clearance_m: f64,
    /// Least distance between two landed vehicles (m).
    pub min_separation_m: f64,
}

impl LandingRequest {
    /// The lab's request for a payload resting at `payload_pose`: the vehicles land on the
    /// floor under the plate (its lowest attachment point) plus [`DEFAULT_LANDED_HEIGHT_M`],
    /// with the default margins and `limits.min_separation_m`.
    pub fn new(config: &Config, payload: &Payload, payload_pose: Pose) -> LandingRequest {
        let floor = payload
            .attachments_world(&payload_pose)
            .iter()
            .map(|p| p.z)
            .fold(f64::INFINITY, f64::min);
        LandingRequest {
            payload_pose,
            landed_height_m: floor + DEFAULT_LANDED_HEIGHT_M,
            cable_margin_m: DEFAULT_CABLE_MARGIN_M,
            plate_clearance_m: DEFAULT_PLATE_CLEARANCE_M,
            min_separation_m: config.limits.min_separation_m,
        }
    }

    fn check(&self) -> Result<(), InputError> {
        check_points("payload_pose.position_m", &[self.payload_pose.position_m])?;
        for (field, v) in [
            ("landed_height_m", self.landed_height_m),
            ("cable_margin_m", self.cable_margin_m),
            ("plate_clearance_m", self.plate_clearance_m),
            ("min_separation_m", self.min_separation_m),
        ] {
            check_scalar(field, v)?;
        }
        Ok(())
    }
}

/// Where the vehicles land and in which order.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LandingLayout {
    /// Landed position of each vehicle's cable end (W, m).
    pub vehicles_m: [Vec3; 3],
    /// Cable length left unused at each spot, `l_i - |v_i - p_i|` (m), at least the margin.
    pub cable_slack_m: [f64; 3],
    /// How high each vehicle can climb straight up from its spot before its cable tightens (m).
    pub slack_climb_m: [f64; 3],
    /// Horizontal distance of each spot from the plate's footprint (m).
    pub plate_clearance_m: [f64; 3],
    /// The smallest distance between two spots (m).
    pub min_separation_m: f64,
    /// Vehicles (team indices) in take-off order.
    pub takeoff_order: [usize; 3],
    /// Vehicles in landing order: take-off reversed.
    pub landing_order: [usize; 3],
}

/// Why no layout exists.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "reason")]
pub enum LandingInfeasible {
    /// Vehicle `vehicle`'s cable cannot reach past the plate's clearance.
    CableTooShort {
        /// Team index.
        vehicle: usize,
        /// Horizontal reach of its cable at the landed height, minus the margin (m); 0 when
        /// the cable cannot reach the landed height even straight below its attachment point.
        reach_m: f64,
        /// The least horizontal distance from its attachment point that clears the plate (m).
        needed_m: f64,
    },
    /// Every spot vehicle `vehicle` can reach clear of the plate is outside the workspace.
    OutsideWorkspace {
        /// Team index.
        vehicle: usize,
    },
    /// Spots exist for each vehicle but no three are far enough apart.
    NotSeparated {
        /// The separation asked for (m).
        min_separation_m: f64,
        /// The largest smallest separation among the candidates (m).
        best_m: f64,
    },
}

/// A layout, or why there is none.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "status")]
pub enum LandingOutcome {
    /// Where to land.
    Layout(LandingLayout),
    /// No layout satisfies the request.
    Infeasible(LandingInfeasible),
}

/// A candidate spot of one vehicle.
#[derive(Debug, Clone, Copy)]
struct Spot {
    at: Vec3,
    slack_m: f64,
    /// |angle from the outward direction| (rad): the tie-breaker toward outward spots.
    turn_rad: f64,
}

/// The landing layout for `request` around `payload` in `workspace` (see the module docs).
pub fn landing_layout(
    payload: &Payload,
    request: &LandingRequest,
    workspace: &WorkspaceConfig,
) -> Result<LandingOutcome, InputError> {
    request.check()?;
    let p = payload.attachments_world(&request.payload_pose);
    let footprint = p.map(|a| [a.x, a.y]);
    let centroid = (p[0] + p[1] + p[2]) / 3.0;
    let mut spots: [Vec<Spot>; 3] = Default::default();
    for (i, slot) in spots.iter_mut().enumerate() {
        match candidates(payload, request, workspace, &p, &footprint, &centroid, i) {
            Ok(c) => *slot = c,
            Err(why) => return Ok(LandingOutcome::Infeasible(why)),
        }
    }
    let Some((best, separation)) = choose(&spots, request.min_separation_m) else {
        let best_m = best_separation(&spots);
        return Ok(LandingOutcome::Infeasible(
            LandingInfeasible::NotSeparated {
                min_separation_m: request.min_separation_m,
                best_m,
            },
        ));
    };
    let vehicles_m = best.map(|s| s.at);
    let l = payload.cable_lengths_m();
    let takeoff_order = takeoff_order(&vehicles_m);
    let mut landing_order = takeoff_order;
    landing_order.reverse();
    Ok(LandingOutcome::Layout(LandingLayout {
        vehicles_m,
        cable_slack_m: [0, 1, 2].map(|i| l[i] - (vehicles_m[i] - p[i]).norm()),
        slack_climb_m: [0, 1, 2].map(|i| {
            let rho = horizontal(&(vehicles_m[i] - p[i]));
            (l[i] * l[i] - rho * rho).max(0.0).sqrt() - (vehicles_m[i].z - p[i].z)
        }),
        plate_clearance_m: vehicles_m.map(|v| distance_to_triangle([v.x, v.y], &footprint)),
        min_separation_m: separation,
        takeoff_order,
        landing_order,
    }))
}

fn horizontal(v: &Vec3) -> f64 {
    (v.x * v.x + v.y * v.y).sqrt()
}

/// Vehicle `i`'s candidate spots, or why it has none.
fn candidates(
    payload: &Payload,
    request: &LandingRequest,
    workspace: &WorkspaceConfig,
    p: &[Vec3; 3],
    footprint: &[[f64; 2]; 3],
    centroid: &Vec3,
    i: usize,
) -> Result<Vec<Spot>, LandingInfeasible> {
    let reach = payload.cable_lengths_m()[i] - request.cable_margin_m;
    let dz = request.landed_height_m - p[i].z;
    // The cable's horizontal reach at the landed height; `None` when it cannot reach that
    // height even straight below its attachment point.
    let rho_max = (reach >= dz.abs()).then(|| (reach * reach - dz * dz).sqrt());
    let out = p[i] - centroid;
    let outward = out.y.atan2(out.x);
    let mut spots = Vec::new();
    let mut needed = f64::INFINITY;
    let mut any_clear = false;
    for k in -DIRECTIONS_EACH_SIDE..=DIRECTIONS_EACH_SIDE {
        let angle = outward + f64::from(k) * DIRECTION_STEP_RAD;
        let u = Vec3::new(angle.cos(), angle.sin(), 0.0);
        let at = |d: f64| p[i] + u * d + Vec3::z() * dz;
        let clear = |d: f64| {
            let v = at(d);
            distance_to_triangle([v.x, v.y], footprint) >= request.plate_clearance_m
        };
        let d_min = nearest_clear(
            &clear,
            rho_max
                .unwrap_or(0.0)
                .max(4.0 * request.plate_clearance_m + 1.0),
        );
        needed = needed.min(d_min);
        let Some(rho_max) = rho_max.filter(|&r| d_min <= r) else {
            continue;
        };
        any_clear = true;
        for d in [d_min, 0.5 * (d_min + rho_max)] {
            let v = at(d);
            if workspace.contains([v.x, v.y, v.z]) {
                spots.push(Spot {
                    at: v,
                    slack_m: reach - (v - p[i]).norm(),
                    turn_rad: (f64::from(k) * DIRECTION_STEP_RAD).abs(),
                });
            }
        }
    }
    if !any_clear {
        return Err(LandingInfeasible::CableTooShort {
            vehicle: i,
            reach_m: rho_max.unwrap_or(0.0),
            needed_m: needed,
        });
    }
    if spots.is_empty() {
        return Err(LandingInfeasible::OutsideWorkspace { vehicle: i });
    }
    Ok(spots)
}

/// The least distance in [0, `limit`] along a ray at which `clear` holds and keeps holding to
/// `limit` (scanned in 1/64 steps, refined by bisection); `INFINITY` if it never does.
fn nearest_clear(clear: &impl Fn(f64) -> bool, limit: f64) -> f64 {
    const STEPS: usize = 64;
    let mut first_clear = None;
    for s in (0..=STEPS).rev() {
        let d = limit * s as f64 / STEPS as f64;
        if clear(d) {
            first_clear = Some(d);
        } else {
            break;
        }
    }
    let Some(mut hi) = first_clear else {
        return f64::INFINITY;
    };
    let mut lo = (hi - limit / STEPS as f64).max(0.0);
    if clear(lo) {
        return lo;
    }
    for _ in 0..40 {
        let mid = 0.5 * (lo + hi);
        if clear(mid) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    hi
}

/// A triple of spots, its smallest separation (m) and its score (see [`choose`]).
type Scored = ([Spot; 3], f64, (f64, f64, f64));

/// The feasible triple with the most slack on its tightest vehicle, then the most separation,
/// then the least turned from outward; with its smallest separation.
fn choose(spots: &[Vec<Spot>; 3], min_separation_m: f64) -> Option<([Spot; 3], f64)> {
    let mut best: Option<Scored> = None;
    for a in &spots[0] {
        for b in &spots[1] {
            let ab = (a.at - b.at).norm();
            if ab < min_separation_m {
                continue;
            }
            for c in &spots[2] {
                let sep = ab.min((b.at - c.at).norm()).min((c.at - a.at).norm());
                if sep < min_separation_m {
                    continue;
                }
                let score = (
                    a.slack_m.min(b.slack_m).min(c.slack_m),
                    sep,
                    -(a.turn_rad + b.turn_rad + c.turn_rad),
                );
                if best.as_ref().is_none_or(|(_, _, s)| better(&score, s)) {
                    best = Some(([*a, *b, *c], sep, score));
                }
            }
        }
    }
    best.map(|(s, sep, _)| (s, sep))
}

/// Lexicographic comparison with a tolerance on the first two keys (m).
fn better(a: &(f64, f64, f64), b: &(f64, f64, f64)) -> bool {
    const TOL_M: f64 = 1e-6;
    if (a.0 - b.0).abs() > TOL_M {
        return a.0 > b.0;
    }
    if (a.1 - b.1).abs() > TOL_M {
        return a.1 > b.1;
    }
    a.2 > b.2
}

/// The largest smallest pairwise separation over all triples of candidates (m).
fn best_separation(spots: &[Vec<Spot>; 3]) -> f64 {
    let mut best: f64 = 0.0;
    for a in &spots[0] {
        for b in &spots[1] {
            for c in &spots[2] {
                let sep = (a.at - b.at)
                    .norm()
                    .min((b.at - c.at).norm())
                    .min((c.at - a.at).norm());
                best = best.max(sep);
            }
        }
    }
    best
}

/// Most cramped first: ascending distance to the nearest other spot (ties: team order).
fn takeoff_order(v: &[Vec3; 3]) -> [usize; 3] {
    let nearest = |i: usize| {
        (0..3)
            .filter(|&j| j != i)
            .map(|j| (v[i] - v[j]).norm())
            .fold(f64::INFINITY, f64::min)
    };
    let mut order = [0, 1, 2];
    order.sort_by(|&a, &b| nearest(a).total_cmp(&nearest(b)).then(a.cmp(&b)));
    order
}

/// Horizontal distance (m) from `x` to the triangle `t` (0 inside).
pub fn distance_to_triangle(x: [f64; 2], t: &[[f64; 2]; 3]) -> f64 {
    let cross = |a: [f64; 2], b: [f64; 2], c: [f64; 2]| {
        (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
    };
    let s = [
        cross(t[0], t[1], x),
        cross(t[1], t[2], x),
        cross(t[2], t[0], x),
    ];
    if s.iter().all(|&v| v >= 0.0) || s.iter().all(|&v| v <= 0.0) {
        return 0.0;
    }
    (0..3)
        .map(|k| segment_distance(x, t[k], t[(k + 1) % 3]))
        .fold(f64::INFINITY, f64::min)
}

fn segment_distance(x: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let s = if len2 > 0.0 {
        (((x[0] - a[0]) * dx + (x[1] - a[1]) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (px, py) = (a[0] + s * dx - x[0], a[1] + s * dy - x[1]);
    (px * px + py * py).sqrt()
}

#[cfg(test)]
// Per vehicle i: spots, attachment points and cable lengths are parallel arrays.
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::*;

    fn lab() -> (Config, Payload) {
        let c = Config::default();
        let p = Payload::from_config(&c.payload);
        (c, p)
    }

    fn resting_at(x: f64, y: f64, yaw: f64) -> Pose {
        Pose::from_euler(Vec3::new(x, y, 0.0), 0.0, 0.0, yaw)
    }

    fn layout(outcome: LandingOutcome) -> LandingLayout {
        match outcome {
            LandingOutcome::Layout(l) => l,
            LandingOutcome::Infeasible(why) => panic!("no layout: {why:?}"),
        }
    }

    /// Every constraint, checked from scratch.
    fn assert_respects(l: &LandingLayout, p: &Payload, req: &LandingRequest, ws: &WorkspaceConfig) {
        let att = p.attachments_world(&req.payload_pose);
        let fp = att.map(|a| [a.x, a.y]);
        for i in 0..3 {
            let v = l.vehicles_m[i];
            let reach = p.cable_lengths_m()[i] - req.cable_margin_m;
            assert!(
                (v - att[i]).norm() <= reach + 1e-9,
                "vehicle {i} out of reach"
            );
            assert!(distance_to_triangle([v.x, v.y], &fp) >= req.plate_clearance_m - 1e-9);
            assert!(ws.contains([v.x, v.y, v.z]));
            assert!((v.z - req.landed_height_m).abs() < 1e-12);
            assert!(l.cable_slack_m[i] >= req.cable_margin_m - 1e-9);
            // The reported slack and clearance are those of the spot.
            let slack = p.cable_lengths_m()[i] - (v - att[i]).norm();
            assert!((l.cable_slack_m[i] - slack).abs() < 1e-12, "vehicle {i}");
            let clearance = distance_to_triangle([v.x, v.y], &fp);
            assert!(
                (l.plate_clearance_m[i] - clearance).abs() < 1e-12,
                "vehicle {i}"
            );
            assert!(l.slack_climb_m[i] > 0.0);
            // Climbing slack_climb straight up makes the cable exactly taut.
            let top = v + Vec3::z() * l.slack_climb_m[i];
            assert!(((top - att[i]).norm() - p.cable_lengths_m()[i]).abs() < 1e-9);
            for j in 0..i {
                assert!((v - l.vehicles_m[j]).norm() >= req.min_separation_m - 1e-12);
            }
        }
        let mut seen = l.takeoff_order;
        seen.sort();
        assert_eq!(seen, [0, 1, 2]);
        let mut rev = l.takeoff_order;
        rev.reverse();
        assert_eq!(l.landing_order, rev);
    }

    #[test]
    fn the_lab_payload_gets_a_layout_that_respects_every_constraint() {
        let (c, p) = lab();
        for pose in [resting_at(0.0, 0.0, 0.0), resting_at(0.5, -0.4, 1.1)] {
            let req = LandingRequest::new(&c, &p, pose);
            let l = layout(landing_layout(&p, &req, &c.workspace).unwrap());
            assert_respects(&l, &p, &req, &c.workspace);
            // Close to the plate: the spots keep most of the cable slack.
            assert!(
                l.cable_slack_m.iter().all(|&s| s > 0.4),
                "{:?}",
                l.cable_slack_m
            );
        }
    }

    #[test]
    fn cables_of_other_lengths_and_a_raised_plate_get_the_slack_of_their_own_geometry() {
        // Unit cables and a plate at z = 0 make l * l equal l / l and v_z - p_z equal v_z + p_z.
        let (mut c, _) = lab();
        c.payload.cable_lengths_m = [1.3, 1.2, 1.4];
        let p = Payload::from_config(&c.payload);
        let pose = Pose::from_euler(Vec3::new(0.2, -0.1, 0.15), 0.0, 0.0, 0.4);
        let req = LandingRequest::new(&c, &p, pose);
        let l = layout(landing_layout(&p, &req, &c.workspace).unwrap());
        assert_respects(&l, &p, &req, &c.workspace);
        assert!(
            l.slack_climb_m.iter().all(|&h| h > 0.5),
            "{:?}",
            l.slack_climb_m
        );
    }

    #[test]
    fn near_a_wall_the_spots_stay_in_the_room() {
        let (c, p) = lab();
        // The plate's P2 corner 0.35 m from the +x wall: its outward spot would be outside.
        let pose = resting_at(c.workspace.max_m[0] - 1.0, 0.0, 0.0);
        let req = LandingRequest::new(&c, &p, pose);
        let l = layout(landing_layout(&p, &req, &c.workspace).unwrap());
        assert_respects(&l, &p, &req, &c.workspace);
    }

    #[test]
    fn spots_lie_on_directions_every_10_deg_within_90_deg_of_outward() {
        let (c, p) = lab();
        let wall_x = c.workspace.max_m[0];
        for pose in [
            resting_at(0.0, 0.0, 0.0),
            resting_at(wall_x - 0.7, 0.0, 0.0),
        ] {
            let req = LandingRequest::new(&c, &p, pose);
            let l = layout(landing_layout(&p, &req, &c.workspace).unwrap());
            let att = p.attachments_world(&pose);
            let centroid = (att[0] + att[1] + att[2]) / 3.0;
            let mut turns = [0.0; 3];
            for i in 0..3 {
                let (out, to) = (att[i] - centroid, l.vehicles_m[i] - att[i]);
                let turn = (out.x * to.y - out.y * to.x).atan2(out.x * to.x + out.y * to.y);
                let steps = turn / (10f64).to_radians();
                assert!(
                    (steps - steps.round()).abs() < 1e-9,
                    "vehicle {i}: {turn} rad"
                );
                assert!(steps.round().abs() <= 9.0, "vehicle {i}: {turn} rad");
                turns[i] = turn;
            }
            if pose.position_m.x > 0.0 {
                // The plate's corner 0.2 m from the +x wall cannot land straight outward.
                let nearest = (0..3)
                    .max_by(|&a, &b| att[a].x.total_cmp(&att[b].x))
                    .unwrap();
                assert!(turns[nearest].abs() > 0.1, "{turns:?}");
            } else {
                // In the open, straight outward: the least turned of equally good spots.
                assert!(turns.iter().all(|t| t.abs() < 1e-9), "{turns:?}");
            }
        }
    }

    #[test]
    fn short_cables_crowding_and_walls_are_statuses() {
        let (mut c, _) = lab();
        c.payload.cable_lengths_m = [1.0, 0.35, 1.0];
        let p = Payload::from_config(&c.payload);
        let req = LandingRequest::new(&c, &p, resting_at(0.0, 0.0, 0.0));
        match landing_layout(&p, &req, &c.workspace).unwrap() {
            LandingOutcome::Infeasible(LandingInfeasible::CableTooShort {
                vehicle,
                reach_m,
                needed_m,
            }) => {
                assert_eq!(vehicle, 1);
                assert!(reach_m < needed_m && needed_m >= req.plate_clearance_m);
                // The cable's horizontal reach 0.05 m above the plate: reach 0.35 - 0.15 m.
                let want = (0.2f64 * 0.2 - 0.05 * 0.05).sqrt();
                assert!((reach_m - want).abs() < 1e-12, "{reach_m} vs {want}");
                // Straight outward from a corner of the plate the clearance is reached at
                // its own distance.
                assert!(
                    (needed_m - req.plate_clearance_m).abs() < 1e-9,
                    "{needed_m}"
                );
            }
            other => panic!("{other:?}"),
        }
        let (c, p) = lab();
        let mut crowded = LandingRequest::new(&c, &p, resting_at(0.0, 0.0, 0.0));
        crowded.min_separation_m = 4.0;
        match landing_layout(&p, &crowded, &c.workspace).unwrap() {
            LandingOutcome::Infeasible(LandingInfeasible::NotSeparated { best_m, .. }) => {
                assert!(best_m < 4.0 && best_m > 1.0, "{best_m}");
            }
            other => panic!("{other:?}"),
        }
        // A room barely larger than the plate.
        let tight = WorkspaceConfig {
            min_m: [-0.5, -0.4, 0.0],
            max_m: [0.6, 0.6, 2.0],
        };
        let req = LandingRequest::new(&c, &p, resting_at(0.0, 0.0, 0.0));
        assert!(matches!(
            landing_layout(&p, &req, &tight).unwrap(),
            LandingOutcome::Infeasible(LandingInfeasible::OutsideWorkspace { .. })
        ));
        let mut bad = req;
        bad.cable_margin_m = f64::NAN;
        let err = landing_layout(&p, &bad, &c.workspace).unwrap_err();
        assert!(err.to_string().contains("cable_margin_m"), "{err}");
    }

    #[test]
    fn each_direction_offers_the_nearest_clear_spot_and_the_middle_of_the_reach_left() {
        let (c, p) = lab();
        let pose = resting_at(0.1, -0.2, 0.3);
        let req = LandingRequest::new(&c, &p, pose);
        let att = p.attachments_world(&pose);
        let fp = att.map(|a| [a.x, a.y]);
        let centroid = (att[0] + att[1] + att[2]) / 3.0;
        for i in 0..3 {
            let spots = candidates(&p, &req, &c.workspace, &att, &fp, &centroid, i).unwrap();
            // In the open every direction keeps both of its spots, in order from -90 deg.
            assert_eq!(spots.len(), 38, "vehicle {i}");
            let reach = p.cable_lengths_m()[i] - req.cable_margin_m;
            let dz = req.landed_height_m - att[i].z;
            let rho_max = (reach * reach - dz * dz).sqrt();
            let out = att[i] - centroid;
            for (k, pair) in (-9..=9i32).zip(spots.chunks(2)) {
                let (near, mid) = (pair[0].at - att[i], pair[1].at - att[i]);
                let angle = out.y.atan2(out.x) + f64::from(k) * 10f64.to_radians();
                let (c, sn) = (angle.cos(), angle.sin());
                for (spot, v) in pair.iter().zip([near, mid]) {
                    assert!((v.z - dz).abs() < 1e-12);
                    // Along the direction itself, not its opposite.
                    assert!((v.x * sn - v.y * c).abs() < 1e-12, "{i} {k}");
                    assert!(v.x * c + v.y * sn > 0.0, "{i} {k}");
                    assert!(
                        (spot.turn_rad - f64::from(k.abs()) * 10f64.to_radians()).abs() < 1e-12
                    );
                    // A candidate's slack is the reach it leaves.
                    assert!((spot.slack_m - (reach - v.norm())).abs() < 1e-12);
                }
                // The nearest spot clears the plate by exactly the clearance asked for.
                let clearance = distance_to_triangle([pair[0].at.x, pair[0].at.y], &fp);
                assert!((clearance - req.plate_clearance_m).abs() < 1e-9, "{i} {k}");
                // The other halves the distance left to the cable's horizontal reach.
                let want = 0.5 * (horizontal(&near) + rho_max);
                assert!(
                    (horizontal(&mid) - want).abs() < 1e-12,
                    "{i} {k}: {} vs {want}",
                    horizontal(&mid)
                );
            }
        }
    }

    #[test]
    fn a_cable_that_just_reaches_the_landed_height_lands_right_below_its_point() {
        let (c, p) = lab();
        // The plate on a stand 1 m high.
        let pose = Pose::from_euler(Vec3::new(0.0, 0.0, 1.0), 0.0, 0.0, 0.0);
        let att = p.attachments_world(&pose);
        let l = p.cable_lengths_m();
        // The cable's end 0.75 m below the plate, a margin that leaves exactly 0.75 m of
        // reach, and no clearance asked: each vehicle's only spot is straight below.
        let mut req = LandingRequest::new(&c, &p, pose);
        req.landed_height_m = att[0].z - 0.75;
        req.cable_margin_m = l[0] - 0.75;
        req.plate_clearance_m = 0.0;
        req.min_separation_m = 0.1;
        for i in 0..3 {
            assert_eq!(l[i] - req.cable_margin_m, att[i].z - req.landed_height_m);
        }
        let layout = layout(landing_layout(&p, &req, &c.workspace).unwrap());
        for i in 0..3 {
            let below = Vec3::new(att[i].x, att[i].y, req.landed_height_m);
            assert!((layout.vehicles_m[i] - below).norm() < 1e-12, "vehicle {i}");
            assert!((layout.cable_slack_m[i] - req.cable_margin_m).abs() < 1e-12);
        }
        // A millimetre less reach: no spot at all, though nothing is asked of the plate.
        req.cable_margin_m += 1e-3;
        match landing_layout(&p, &req, &c.workspace).unwrap() {
            LandingOutcome::Infeasible(LandingInfeasible::CableTooShort {
                vehicle,
                reach_m,
                ..
            }) => assert_eq!((vehicle, reach_m), (0, 0.0)),
            other => panic!("{other:?}"),
        }
    }

    fn spot(x: f64, y: f64, slack_m: f64, turn_rad: f64) -> Spot {
        Spot {
            at: Vec3::new(x, y, 0.0),
            slack_m,
            turn_rad,
        }
    }

    #[test]
    fn the_choice_keeps_spots_exactly_the_separation_apart() {
        // Vehicles 0 and 1 exactly 1 m apart, 2 farther from both: the separation asked for
        // is met, not missed.
        let spots = [
            vec![spot(0.0, 0.0, 0.5, 0.0)],
            vec![spot(1.0, 0.0, 0.5, 0.0)],
            vec![spot(0.0, 2.0, 0.5, 0.0)],
        ];
        let (best, sep) = choose(&spots, 1.0).unwrap();
        assert_eq!(sep, 1.0);
        assert_eq!(best.map(|s| s.at.x), [0.0, 1.0, 0.0]);
        assert!(choose(&spots, 1.0 + 1e-12).is_none());
        assert_eq!(best_separation(&spots), 1.0);
    }

    #[test]
    fn the_choice_ranks_slack_then_separation_then_turn() {
        let pair = [
            vec![spot(0.0, 0.0, 0.5, 0.0)],
            vec![spot(3.0, 0.0, 0.5, 0.0)],
        ];
        let pick = |third: Vec<Spot>| {
            let spots = [pair[0].clone(), pair[1].clone(), third];
            let (best, _) = choose(&spots, 1.0).unwrap();
            (best[2].at.x, best[2].at.y)
        };
        // The tightest vehicle's slack first, even against more separation.
        assert_eq!(
            pick(vec![spot(1.5, 1.0, 0.3, 0.0), spot(1.5, 2.0, 0.2, 0.0)]),
            (1.5, 1.0)
        );
        // A slack above the others' does not count: the tightest is the pair's 0.5.
        assert_eq!(
            pick(vec![spot(1.5, 1.0, 0.9, 0.0), spot(1.5, 2.0, 0.6, 0.0)]),
            (1.5, 2.0)
        );
        // Equal slack (within a micrometre): the larger separation.
        assert_eq!(
            pick(vec![
                spot(1.5, 1.0, 0.4, 0.0),
                spot(1.5, 2.0, 0.4 - 1e-7, 0.0)
            ]),
            (1.5, 2.0)
        );
        // Equal slack and separation: the least turned from outward.
        assert_eq!(
            pick(vec![
                spot(1.5, 2.0, 0.4, 0.3),
                spot(1.5, 2.0 + 1e-7, 0.4, 0.1)
            ]),
            (1.5, 2.0 + 1e-7)
        );
        assert_eq!(
            pick(vec![
                spot(1.5, 2.0, 0.4, 0.1),
                spot(1.5, 2.0 + 1e-7, 0.4, 0.3)
            ]),
            (1.5, 2.0)
        );
    }

    #[test]
    fn the_best_separation_is_the_largest_smallest_pairwise_distance() {
        let on_x =
            |xs: [&[f64]; 3]| xs.map(|v| v.iter().map(|&x| spot(x, 0.0, 0.5, 0.0)).collect());
        // Each pair in turn the closest, 1 m apart.
        for xs in [[10.0, 11.0, 13.0], [10.0, 12.0, 13.0], [13.0, 10.0, 12.0]] {
            assert_eq!(
                best_separation(&on_x([&[xs[0]], &[xs[1]], &[xs[2]]])),
                1.0,
                "{xs:?}"
            );
        }
        // The best of the triples: 0, 11, 13 are at least 2 m apart.
        assert_eq!(
            best_separation(&on_x([&[10.0, 0.0], &[11.0], &[13.0]])),
            2.0
        );
    }

    #[test]
    fn the_turn_that_breaks_a_tie_is_the_triples_total() {
        let at = |x: f64, y: f64, turns: &[f64]| -> Vec<Spot> {
            turns.iter().map(|&t| spot(x, y, 0.5, t)).collect()
        };
        let turns_of = |spots: [Vec<Spot>; 3]| choose(&spots, 1.0).unwrap().0.map(|s| s.turn_rad);
        // The same place, turned differently: the least total, each vehicle's own least.
        let spots = [
            at(0.0, 0.0, &[0.4, 0.0]),
            at(3.0, 0.0, &[0.3, 0.1]),
            at(1.5, 2.0, &[0.3, 0.1]),
        ];
        assert_eq!(turns_of(spots), [0.0, 0.1, 0.1]);
        // Two straight outward: the third's turn still counts.
        let spots = [
            at(0.0, 0.0, &[0.0]),
            at(3.0, 0.0, &[0.0]),
            at(1.5, 2.0, &[0.3, 0.1]),
        ];
        assert_eq!(turns_of(spots), [0.0, 0.0, 0.1]);
    }

    #[test]
    fn the_tolerance_makes_keys_within_a_micrometre_equal_and_a_tie_is_not_better() {
        // Slack 1 um apart (exactly the tolerance) ties: the separation decides.
        assert!(!better(&(1e-6, 0.0, 0.0), &(0.0, 1.0, 0.0)));
        assert!(better(&(2e-6, 0.0, 0.0), &(0.0, 1.0, 0.0)));
        // Separation likewise: the turn decides.
        assert!(!better(&(0.0, 1e-6, 0.0), &(0.0, 0.0, 1.0)));
        assert!(better(&(0.0, 2e-6, 0.0), &(0.0, 0.0, 1.0)));
        // Equal in all three: the first found stays.
        assert!(!better(&(0.5, 1.0, -0.2), &(0.5, 1.0, -0.2)));
        assert!(better(&(0.5, 1.0, -0.1), &(0.5, 1.0, -0.2)));
    }

    #[test]
    fn the_most_cramped_vehicle_takes_off_first() {
        let v = [
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(3.0, 0.0, 0.0),
            Vec3::new(0.7, 0.0, 0.0),
        ];
        // 0 and 2 are 0.7 apart (0 first by team order), then 1.
        assert_eq!(takeoff_order(&v), [0, 2, 1]);
        // Either side of the origin: 1 and 2 are 0.5 apart, 0 is 10 m from both.
        let v = [-5.0, 5.0, 5.5].map(|x| Vec3::new(x, 0.0, 0.0));
        assert_eq!(takeoff_order(&v), [1, 2, 0]);
    }

    #[test]
    fn distance_to_the_footprint() {
        let t = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]];
        assert_eq!(distance_to_triangle([0.2, 0.2], &t), 0.0);
        assert!((distance_to_triangle([2.0, 0.0], &t) - 1.0).abs() < 1e-12);
        assert!((distance_to_triangle([-1.0, -1.0], &t) - 2f64.sqrt()).abs() < 1e-12);
        assert!((distance_to_triangle([1.0, 1.0], &t) - 0.5f64.sqrt()).abs() < 1e-12);
        // Away from the origin, in either orientation and from any first corner: inside and
        // on an edge 0; beyond each edge and a corner, the distance to that edge or corner.
        let ccw = [[1.0, 1.0], [3.0, 1.0], [1.0, 3.0]];
        let cw = [ccw[0], ccw[2], ccw[1]];
        let s2 = 2f64.sqrt();
        for t in [ccw, cw, [ccw[1], ccw[2], ccw[0]], [cw[2], cw[0], cw[1]]] {
            for (x, want) in [
                ([1.5, 1.5], 0.0),
                ([2.0, 1.0], 0.0),
                ([3.0, 3.0], s2),
                ([2.0, 0.0], 1.0),
                ([0.0, 2.0], 1.0),
                ([4.0, 0.0], s2),
            ] {
                let d = distance_to_triangle(x, &t);
                assert!((d - want).abs() < 1e-12, "{t:?} {x:?}: {d} vs {want}");
            }
        }
        // A segment of zero length is its point.
        assert_eq!(segment_distance([4.0, 5.0], [1.0, 1.0], [1.0, 1.0]), 5.0);
    }
}
