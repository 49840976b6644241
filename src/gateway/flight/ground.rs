//! The mission from the ground to the ground as one state machine ([`Stage`], one enum whose
//! variants carry their own data), driven by [`GroundFlight::step`] with what the gateway
//! measured ([`Observation`]) and answering what to fly ([`Guidance`]).
//!
//! In order: `arming` (idle setpoints streaming, OFFBOARD while disarmed, then arm: PX4 accepts
//! any mode while disarmed and arming in OFFBOARD needs the offboard signal, so
//! COM_DISARM_PRFLT never sees an armed vehicle wait), `takeoff` (straight to the pre-tension
//! configuration with slack cables, then hovering there until every vehicle's hover thrust is
//! estimated), `tension` (to the taut configuration over the resting payload), `lift` (up by
//! `lift_height_m`; the payload must measure `lift_detect_m` above where it rested),
//! `climb` (to the plan's first configuration), `following` (the executor's path following),
//! `descend` (to `lift_height_m` above the set-down configuration below the plan's last),
//! `set_down` (the payload must measure on the floor), `release` (slack), `landing` (to the
//! landing layout of [`crate::planning::landing`], onto the floor), `disarm`, then the end.
//!
//! Faults and aborts per stage ([`GroundFlight::abort`]): on the floor (arming) disarm;
//! with the payload on the floor or partly lifted (takeoff, tension, lift, set_down) set it
//! down and land; flying with it (climb, following, descend) hold in the air (`holding`: the
//! gateway's own hold, setpoints at where the team was, every vehicle staying in OFFBOARD)
//! until the operator resumes ([`GroundFlight::resume`]) or lands ([`GroundFlight::land`]);
//! release and landing carry on to the floor. A battery below `mission.min_battery_pct`
//! sets the payload down and lands.
//!
//! ## Faults no stage flies through
//!
//! A vehicle lost (no heartbeat for `network.heartbeat_timeout_s`), a vehicle out of OFFBOARD
//! in the air, motion capture stale (a body older than `mocap.timeout_s`): checked at every
//! step ([`GroundFlight::unflyable`]), the first one found reacted to as the stage says, at
//! every step while it stands (a reaction that carries on changes nothing). The mission ends
//! as `failsafe` with that reason once the team is disarmed, unless an abort came first.
//!
//! | stage | vehicle lost | vehicle out of OFFBOARD | motion capture stale |
//! |---|---|---|---|
//! | arming (on the floor) | disarm the rest, `failed` | (not judged: OFFBOARD comes in arming) | disarm, `failed` |
//! | takeoff, tension (payload resting, cables slack or going taut) | the rest land home | the rest land home, it is told to LAND | `holding` (resume: takeoff; land: home) |
//! | lift | `holding` (resume: lift; land: set down first) | same | same |
//! | climb, following, descend | `holding` | `holding` | `holding` |
//! | set_down | `holding` (resume and land: descend and set down) | same | same |
//! | release, landing (payload resting, cables slack) | the rest carry on to the floor | the rest carry on, it is told to LAND | `holding` (resume and land: the landing layout) |
//! | disarm (on the floor) | carry on (it counts in `disarm_timeout_s`) | (not judged) | carry on |
//! | holding | hold on | hold on | hold on |
//!
//! What the gateway can and cannot do: a lost vehicle hears nothing, so its own failsafes
//! fly it (PX4: its offboard-loss action after COM_OF_LOSS_T, on an estimator that also lost
//! the vision the gateway forwarded on that link, so dead reckoning for EKF2_NOAID_TOUT, then
//! LAND or its fallback chain); the rest are held in OFFBOARD by the gateway. A vehicle out of
//! OFFBOARD (its own offboard-loss fallback, an operator's HOLD) gets no more setpoints (a
//! fresh signal would pull a fallback back into OFFBOARD) and is told to HOLD once per hold,
//! so that HOLD is its own intention. With motion capture stale the vehicles' estimators lose
//! vision too (the gateway forwards only fresh samples): the gateway cannot close any loop,
//! so it holds on the last measured pose (the setpoints of the hold point at the last
//! samples: level flight at the thrust that held the team), each vehicle staying in OFFBOARD
//! (attitude setpoints need no position), and the operator can do nothing but wait.
//!
//! A fault that clears (link back, motion capture fresh, a vehicle back in OFFBOARD) leaves
//! the team holding: no automatic resume. The operator's resume and land are refused
//! ([`HoldRefusal`]) while a vehicle is lost or motion capture is stale; with a vehicle out of
//! OFFBOARD they are taken, and the gateway first brings it back ([`Rejoin`]: setpoints to
//! every connected vehicle for `stream_before_offboard_s`, then OFFBOARD asked every
//! [`REJOIN_RETRY_S`] until all are back, the choice dropped after `arming_timeout_s` or when
//! a vehicle is lost or motion capture goes stale meanwhile). A low
//! battery while holding is the land choice, taken as soon as the team can be flown.
//!
//! ## A recovery
//!
//! A team found airborne with no mission (the station process died mid-flight and was started
//! again; the vehicles kept their vision and fly PX4's offboard-loss failsafe, hovering with
//! the payload hanging) is adopted on the operator's land ([`airborne_geometry`],
//! [`GroundFlight::adopted`]): the machine starts in `holding` (reason
//! [`HoldReason::Recovery`], resuming the descent) with the land already chosen, so the
//! vehicles are brought back to OFFBOARD ([`Rejoin`]) and the team descends, sets the payload
//! down below where it hangs, releases, lands around it and disarms, then completes for
//! [`HoldReason::Recovery`]. Faults and aborts on the way are those of each stage; an abort
//! while the land waits for OFFBOARD drops it (the team holds).
//!
//! Pure: no I/O, no clock; the time comes in the observation.

use super::leg::{Leg, LegState, shifted};
use crate::config::{Config, GroundMissionConfig};
use crate::frames::euler_from_rotation;
use crate::gateway::mission::MissionPhase;
use crate::gateway::mocap::Body;
use crate::gateway::outcome::{FailsafeReason, HoldReason, LowBattery, PreflightFailure};
use crate::gateway::registry::{LandedState, LinkState, VehicleState};
use crate::link::px4::Px4Mode;
use crate::mechanics::{Payload, Pose, Vec3};
use crate::planning::landing::{LandingOutcome, LandingRequest, landing_layout};
use nalgebra::Rotation3;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// Disarm commands are sent again this often while a vehicle stays armed on the floor (s).
pub const DISARM_RETRY_S: f64 = 1.0;

/// While a hold waits for vehicles to come back to OFFBOARD on the operator's word, OFFBOARD
/// is asked again this often (s).
pub const REJOIN_RETRY_S: f64 = 1.0;

/// The configurations of a mission from the ground, fixed when preflight passes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundGeometry {
    /// The payload's pose resting on the floor, as measured in preflight.
    pub rest: Pose,
    /// Where each vehicle stood (W, m): its floor height is where it lands back.
    pub takeoff_m: [Vec3; 3],
    /// Every cable just taut over the resting payload, leaning as at the plan's start (m).
    pub taut_m: [Vec3; 3],
    /// The taut configuration lowered by `pretension_drop_m`: cables slack (m).
    pub pretension_m: [Vec3; 3],
    /// The plan's first configuration (m).
    pub start_m: [Vec3; 3],
}

impl GroundGeometry {
    /// The geometry for a payload resting at `rest`, vehicles standing at `takeoff_m` and a
    /// plan starting at `start_m` with the payload at `start_pose`.
    pub fn new(
        payload: &Payload,
        rest: Pose,
        takeoff_m: [Vec3; 3],
        start_m: [Vec3; 3],
        start_pose: &Pose,
        cfg: &GroundMissionConfig,
    ) -> GroundGeometry {
        let at_start = payload.attachments_world(start_pose);
        let at_rest = payload.attachments_world(&rest);
        let lengths = payload.cable_lengths_m();
        let taut_m = [0, 1, 2].map(|i| {
            let along = (start_m[i] - at_start[i])
                .try_normalize(1e-9)
                .unwrap_or_else(Vec3::z);
            at_rest[i] + along * lengths[i]
        });
        GroundGeometry {
            rest,
            takeoff_m,
            taut_m,
            pretension_m: shifted(&taut_m, -Vec3::z() * cfg.pretension_drop_m),
            start_m,
        }
    }

    /// The taut configuration over the payload resting level at `at_m` (its x and y) with
    /// yaw `yaw_rad`: the resting one moved and turned, cables leaning as at the plan's start.
    pub fn taut_over(&self, payload: &Payload, at_m: Vec3, yaw_rad: f64) -> [Vec3; 3] {
        let (_, _, rest_yaw) = euler_from_rotation(&self.rest.world_from_body);
        let turn = Rotation3::from_axis_angle(&Vec3::z_axis(), yaw_rad - rest_yaw);
        let pose = Pose {
            position_m: Vec3::new(at_m.x, at_m.y, self.rest.position_m.z),
            world_from_body: turn * self.rest.world_from_body,
        };
        let from = payload.attachments_world(&self.rest);
        let to = payload.attachments_world(&pose);
        [0, 1, 2].map(|i| to[i] + turn * (self.taut_m[i] - from[i]))
    }

    /// The payload's centre of mass above where it rested (m).
    pub fn payload_height_m(&self, payload: &Pose) -> f64 {
        payload.position_m.z - self.rest.position_m.z
    }
}

/// What the gateway measured at a step.
#[derive(Debug, Clone, Copy)]
pub struct Observation<'a> {
    /// Now (s, gateway clock).
    pub now_s: f64,
    /// The vehicles as the registry knows them, in team order.
    pub vehicles: &'a [VehicleState],
    /// The robots' positions from motion capture (W, m).
    pub robots_m: [Vec3; 3],
    /// The payload's pose from motion capture.
    pub payload: Pose,
    /// Which vehicles have a hover-thrust estimate.
    pub calibrated: [bool; 3],
    /// The motion-capture bodies whose newest sample is older than `mocap.timeout_s`.
    pub stale_bodies: &'a [Body],
}

/// What the vehicles fly at a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Motion {
    /// Level, zero thrust: on the floor, disarmed or about to be.
    Idle,
    /// Each robot's velocity command (m/s, W) for its setpoint controller.
    Move([Vec3; 3]),
    /// The path follower's step (the executor's following).
    Follow,
}

/// What the cables do in a stage: which load the feed-forward carries and which failsafes
/// are judged.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cables {
    /// Expected slack: no load, no cone, slack or tension failsafe.
    Slack,
    /// The payload on the floor or partly lifted: the floor problem's loads; tension judged.
    Floor,
    /// The payload hanging: the airborne loads; cone, slack and tension judged.
    Hanging,
}

/// A command the machine asks of a vehicle (team index).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Request {
    /// Switch to OFFBOARD.
    Offboard(usize),
    /// Arm.
    Arm(usize),
    /// Disarm.
    Disarm(usize),
    /// Switch to HOLD (a vehicle that left OFFBOARD while the team holds: HOLD becomes its
    /// own intention, so it stays put rather than fall back to its offboard-loss action).
    Hold(usize),
    /// Switch to LAND (a vehicle that left OFFBOARD while the cables are slack: it lands on
    /// its own estimator, nothing ties it).
    Land(usize),
}

/// The answer of a step.
#[derive(Debug, Clone, PartialEq)]
pub struct Guidance {
    /// What to fly.
    pub motion: Motion,
    /// What the cables do.
    pub cables: Cables,
    /// Feed the hover-thrust estimators (slack cables, hovering).
    pub calibrate: bool,
    /// Commands to send.
    pub requests: Vec<Request>,
    /// Which vehicles get the setpoints of a `Motion::Move`: the vehicles heard in OFFBOARD
    /// (a vehicle out of OFFBOARD by its own fallback would return to OFFBOARD on a fresh
    /// signal, and one that was told to hold or land must not be pulled back), every
    /// connected vehicle while a hold brings vehicles back on the operator's word.
    pub streams: [bool; 3],
}

/// Where arming stands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ArmingStep {
    /// Idle setpoints streaming, so that OFFBOARD finds a fresh signal.
    Streaming,
    /// OFFBOARD asked (while disarmed) at `since_s`.
    EnteringOffboard {
        /// When it was asked (s).
        since_s: f64,
    },
    /// Every vehicle in OFFBOARD; arming asked at `since_s`.
    Arming {
        /// When it was asked (s).
        since_s: f64,
    },
}

/// What the operator's hold returns to when resumed, and where its landing goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Resume {
    /// Held in takeoff or tension (payload on the floor): resumed, the takeoff again from
    /// where the team is; landed, back to where the vehicles took off.
    Takeoff,
    /// Held lifting: resumed, the lift again; landed, the payload set down first.
    Lift,
    /// The climb to the plan's first configuration, again from where the team is.
    Climb,
    /// The path following, from the closest point.
    Following,
    /// The descent, again from where the team is.
    Descend,
    /// Held in release or landing (payload on the floor, cables slack): resumed or landed,
    /// to the landing layout around the payload where it rests.
    Landing,
}

/// The operator's choice while the team holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Choice {
    /// Back to what the hold interrupted ([`Resume`]).
    Resume,
    /// Set the payload down (if it hangs) and land.
    Land,
}

/// The operator's choice, waiting for vehicles that left OFFBOARD to come back to it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rejoin {
    /// What to do once every vehicle is in OFFBOARD.
    pub choice: Choice,
    /// When the operator chose (s): setpoints stream to every connected vehicle from then.
    pub since_s: f64,
    /// When OFFBOARD was last asked (s).
    pub asked_s: Option<f64>,
}

/// Why the operator's resume or land of a hold is refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HoldRefusal {
    /// The mission is not holding (or not a mission from the ground).
    #[error("the mission is not holding")]
    NotHolding,
    /// The team cannot be flown: a vehicle is lost or motion capture is stale.
    #[error("the team cannot be flown: {0}")]
    FaultStands(FailsafeReason),
}

/// How a mission from the ground ends once the team is disarmed.
#[derive(Debug, Clone, PartialEq)]
pub struct Ending {
    /// The final phase: completed, aborted, failsafe or failed.
    pub phase: MissionPhase,
    /// Why, unless completed.
    pub reason: Option<HoldReason>,
}

impl Ending {
    fn completed() -> Ending {
        Ending {
            phase: MissionPhase::Completed,
            reason: None,
        }
    }
}

/// The stages of a mission from the ground. See the module documentation.
#[derive(Debug, Clone, PartialEq)]
pub enum Stage {
    /// Streaming, OFFBOARD, arming; started at `since_s`.
    Arming {
        /// When arming began (s).
        since_s: f64,
        /// Where it stands.
        step: ArmingStep,
    },
    /// Up to the pre-tension configuration, then hovering for the hover-thrust estimates.
    Takeoff {
        /// The move.
        leg: Leg,
        /// Since when the team hovers there (s).
        hover_since_s: Option<f64>,
    },
    /// Taking up the slack.
    Tension {
        /// The move.
        leg: Leg,
    },
    /// Lifting the payload off the floor.
    Lift {
        /// The move.
        leg: Leg,
    },
    /// To the plan's first configuration.
    Climb {
        /// The move.
        leg: Leg,
    },
    /// The executor follows the plan.
    Following,
    /// Down to just above the set-down configuration.
    Descend {
        /// The move.
        leg: Leg,
    },
    /// Lowering the payload onto the floor.
    SetDown {
        /// The move.
        leg: Leg,
    },
    /// Slackening the cables.
    Release {
        /// The move.
        leg: Leg,
    },
    /// To the landing layout, onto the floor.
    Landing {
        /// The move.
        leg: Leg,
    },
    /// On the floor, disarming.
    Disarm {
        /// When the stage began (s).
        since_s: f64,
        /// When each vehicle was last asked to disarm (s).
        asked_s: [Option<f64>; 3],
    },
    /// The team holds in the air at `hold` (a zero-length leg), waiting for the operator.
    Holding {
        /// Why: the operator's abort or the fault that caused the hold.
        reason: HoldReason,
        /// Where the team holds.
        hold: Leg,
        /// What resuming returns to.
        resume: Resume,
        /// The vehicles out of OFFBOARD that were told to HOLD during this hold.
        told_hold: [bool; 3],
        /// The operator's choice, waiting for vehicles to come back to OFFBOARD.
        rejoin: Option<Rejoin>,
    },
    /// The team is disarmed (or arming failed): the mission is over.
    Done(Ending),
}

impl Stage {
    /// The mission phase of the stage.
    pub fn phase(&self) -> MissionPhase {
        match self {
            Stage::Arming { .. } => MissionPhase::Arming,
            Stage::Takeoff { .. } => MissionPhase::Takeoff,
            Stage::Tension { .. } => MissionPhase::Tension,
            Stage::Lift { .. } => MissionPhase::Lift,
            Stage::Climb { .. } => MissionPhase::Climb,
            Stage::Following => MissionPhase::Following,
            Stage::Descend { .. } => MissionPhase::Descend,
            Stage::SetDown { .. } => MissionPhase::SetDown,
            Stage::Release { .. } => MissionPhase::Release,
            Stage::Landing { .. } => MissionPhase::Landing,
            Stage::Disarm { .. } => MissionPhase::Disarm,
            Stage::Holding { .. } => MissionPhase::Holding,
            Stage::Done(e) => e.phase,
        }
    }

    /// What the cables do in this stage.
    pub fn cables(&self) -> Cables {
        match self {
            // Release: the payload rests on the floor, the cables carry (next to) nothing and
            // are slackening; the floor problem, which lets the plate tilt up to taut cables,
            // would have the robots carry it and hold them up pulling on it.
            Stage::Arming { .. }
            | Stage::Takeoff { .. }
            | Stage::Release { .. }
            | Stage::Landing { .. }
            | Stage::Disarm { .. }
            | Stage::Done(_) => Cables::Slack,
            Stage::Tension { .. } | Stage::Lift { .. } | Stage::SetDown { .. } => Cables::Floor,
            Stage::Climb { .. }
            | Stage::Following
            | Stage::Descend { .. }
            | Stage::Holding { .. } => Cables::Hanging,
        }
    }
}

/// What a reaction answers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Why {
    /// A failsafe threshold, a timeout, a refused command.
    Fault,
    /// The operator's abort.
    Abort,
    /// A battery below `mission.min_battery_pct`: set down and land.
    Battery,
}

/// A mission from the ground. See the module documentation.
#[derive(Debug, Clone)]
pub struct GroundFlight {
    stage: Stage,
    geometry: GroundGeometry,
    cfg: GroundMissionConfig,
    min_battery_pct: f64,
    persistence_s: f64,
    payload: Payload,
    config: Config,
    /// How the mission ends once disarmed (completed unless a fault or abort said otherwise).
    ending: Ending,
    /// The reason of the last transition a fault or abort caused, for its event.
    reason: Option<HoldReason>,
    /// Since when the payload measures lifted (lift) or down (set-down) (s).
    detected_since_s: Option<f64>,
    /// Where the payload is set down (W; its x and y count): the plan's last waypoint, or
    /// where it was when a descent began early.
    set_down_at_m: Option<Vec3>,
    /// The vehicles told to LAND on their own (out of OFFBOARD with slack cables).
    told_land: [bool; 3],
    /// A low battery was reacted to.
    battery_handled: bool,
    /// A recovery ([`GroundFlight::adopted`]): a team found airborne, landed on the
    /// operator's word; it completes with [`HoldReason::Recovery`].
    recovery: bool,
}

/// The largest horizontal shift of the team bringing the payload over its set-down position
/// (m): a correction, never a move.
pub const MAX_SET_DOWN_SHIFT_M: f64 = 0.1;

/// Ground-start preflight on one measurement: every body resting on the floor, no vehicle
/// armed, batteries above `mission.min_battery_pct`. The geometry when it passes.
pub fn ground_preflight(
    config: &Config,
    payload: &Payload,
    vehicles: &[VehicleState],
    robots_m: [Vec3; 3],
    rest: Pose,
    start_m: [Vec3; 3],
    start_pose: &Pose,
) -> Result<GroundGeometry, PreflightFailure> {
    let floor = config.workspace.min_m[2];
    let tolerance_m = config.mission.start_tolerance_m;
    let payload_height = rest.position_m.z - floor;
    if payload_height > tolerance_m {
        return Err(PreflightFailure::NotOnTheFloor {
            robot: None,
            height_m: payload_height,
            tolerance_m,
        });
    }
    for (robot, q) in robots_m.iter().enumerate() {
        if q.z - floor > tolerance_m {
            return Err(PreflightFailure::NotOnTheFloor {
                robot: Some(robot),
                height_m: q.z - floor,
                tolerance_m,
            });
        }
    }
    for (vehicle, v) in vehicles.iter().enumerate().take(3) {
        if v.armed {
            return Err(PreflightFailure::AlreadyArmed { vehicle });
        }
        if let Some(low) = low_battery(vehicle, v, config.mission.min_battery_pct) {
            return Err(PreflightFailure::LowBattery(low));
        }
    }
    Ok(GroundGeometry::new(
        payload,
        rest,
        robots_m,
        start_m,
        start_pose,
        &config.mission.ground,
    ))
}

/// Why a team with no mission is not one to adopt and land ([`airborne_geometry`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum NotAirborne {
    /// These vehicles (team indices) are disarmed: a team on the floor, nothing to land.
    Disarmed {
        /// The disarmed vehicles.
        vehicles: Vec<usize>,
    },
    /// Every vehicle armed, but the payload's centre of mass measures `height_m` above the
    /// floor, less than `lift_detect_m` (`mission.ground.lift_detect_m`): it rests on the
    /// floor, nobody carries it.
    PayloadOnFloor {
        /// Its height above the workspace floor (m).
        height_m: f64,
        /// Off the floor from this height (m).
        lift_detect_m: f64,
    },
}

impl std::fmt::Display for NotAirborne {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            NotAirborne::Disarmed { vehicles } => write!(
                f,
                "vehicles {:?} are disarmed",
                vehicles.iter().map(|i| i + 1).collect::<Vec<_>>()
            ),
            NotAirborne::PayloadOnFloor {
                height_m,
                lift_detect_m,
            } => write!(
                f,
                "the payload rests on the floor (its centre of mass {height_m:.3} m above it, \
                 off it from {lift_detect_m} m)"
            ),
        }
    }
}

/// Why the team found with no mission is not adopted ([`airborne_geometry`]).
#[derive(Debug, Clone, PartialEq)]
pub enum AdoptRefusal {
    /// Not an airborne team carrying the payload: nothing to land.
    NotAirborne(NotAirborne),
    /// Airborne, but it cannot be flown while this stands (a vehicle lost, motion capture
    /// stale), as for a hold.
    FaultStands(FailsafeReason),
}

/// The team found with no mission (a station restarted while it flew), measured in `obs`:
/// airborne when every vehicle is connected and armed, motion capture fresh and the payload
/// off the floor (its centre of mass at least `mission.ground.lift_detect_m` above the
/// workspace floor). Then the geometry a recovery ([`GroundFlight::adopted`]) lands it with,
/// rebuilt from the measurement and the config (nothing of the interrupted mission is known):
/// - the payload rests level on the workspace floor below where it hangs, at its measured yaw,
///   its centre of mass at the floor's height: the payload model puts the centre of mass in
///   the plane of the attachment points (`payload.centre_of_mass_m`), which is where the floor
///   problem ([`crate::mechanics::floor`]) rests the plate on a floor at the attachment points'
///   lowest height;
/// - each vehicle's floor height is the workspace floor (what [`ground_preflight`] accepts as
///   standing on it, within `mission.start_tolerance_m`), below where it hovers;
/// - the cables lean as measured (the team as found stands in for the plan's start).
pub fn airborne_geometry(
    config: &Config,
    payload: &Payload,
    obs: &Observation,
) -> Result<GroundGeometry, AdoptRefusal> {
    if let Some(reason) = GroundFlight::blocking_fault(obs) {
        return Err(AdoptRefusal::FaultStands(reason));
    }
    let disarmed = indices(&obs.vehicles[..3], |v| !v.armed);
    if !disarmed.is_empty() {
        return Err(AdoptRefusal::NotAirborne(NotAirborne::Disarmed {
            vehicles: disarmed,
        }));
    }
    let floor = config.workspace.min_m[2];
    let lift_detect_m = config.mission.ground.lift_detect_m;
    let height_m = obs.payload.position_m.z - floor;
    if height_m < lift_detect_m {
        return Err(AdoptRefusal::NotAirborne(NotAirborne::PayloadOnFloor {
            height_m,
            lift_detect_m,
        }));
    }
    let (_, _, yaw) = euler_from_rotation(&obs.payload.world_from_body);
    let c = obs.payload.position_m;
    let rest = Pose::from_euler(Vec3::new(c.x, c.y, floor), 0.0, 0.0, yaw);
    let takeoff_m = obs.robots_m.map(|q| Vec3::new(q.x, q.y, floor));
    Ok(GroundGeometry::new(
        payload,
        rest,
        takeoff_m,
        obs.robots_m,
        &obs.payload,
        &config.mission.ground,
    ))
}

/// When vehicle `vehicle` (`v`) reports a battery below `min_pct` (0: never).
fn low_battery(vehicle: usize, v: &VehicleState, min_pct: f64) -> Option<LowBattery> {
    v.battery_percent
        .filter(|&p| min_pct > 0.0 && p >= 0.0 && p < min_pct)
        .map(|percent| LowBattery {
            vehicle,
            percent,
            min_pct,
        })
}

impl GroundFlight {
    /// A mission from the ground with `geometry` (from [`ground_preflight`]), arming from
    /// `now_s`.
    pub fn new(config: &Config, payload: &Payload, geometry: GroundGeometry, now_s: f64) -> Self {
        GroundFlight {
            stage: Stage::Arming {
                since_s: now_s,
                step: ArmingStep::Streaming,
            },
            geometry,
            cfg: config.mission.ground.clone(),
            min_battery_pct: config.mission.min_battery_pct,
            persistence_s: config.failsafe.persistence_s,
            payload: payload.clone(),
            config: config.clone(),
            ending: Ending::completed(),
            reason: None,
            detected_since_s: None,
            set_down_at_m: None,
            told_land: [false; 3],
            battery_handled: false,
            recovery: false,
        }
    }

    /// A recovery: the team found airborne with no mission (see [`airborne_geometry`]),
    /// adopted as measured in `obs` and landed with the machinery of a mission from the
    /// ground. It starts holding where it is (`holding`, reason [`HoldReason::Recovery`],
    /// what it interrupted the descent) with the operator's land already chosen, so the team
    /// is first brought back to OFFBOARD ([`Rejoin`]: setpoints to every connected vehicle,
    /// then OFFBOARD asked), then descends, sets the payload down below where it hangs,
    /// releases, lands around it and disarms; it ends `completed` with the reason
    /// [`HoldReason::Recovery`] (a fault on the way ends it `failsafe` as any mission's).
    /// A choice dropped (a vehicle lost, motion capture stale, OFFBOARD not regained within
    /// `arming_timeout_s`) leaves the team holding for the operator's next land.
    pub fn adopted(
        config: &Config,
        payload: &Payload,
        geometry: GroundGeometry,
        obs: &Observation,
    ) -> Self {
        let mut flight = GroundFlight::new(config, payload, geometry, obs.now_s);
        flight.recovery = true;
        flight.hold(obs, Resume::Descend, HoldReason::Recovery);
        flight.reason = Some(HoldReason::Recovery);
        if let Stage::Holding { rejoin, .. } = &mut flight.stage {
            *rejoin = Some(Rejoin {
                choice: Choice::Land,
                since_s: obs.now_s,
                asked_s: None,
            });
        }
        flight
    }

    /// True for a recovery ([`GroundFlight::adopted`]).
    pub fn is_recovery(&self) -> bool {
        self.recovery
    }

    /// How the mission ends now that the team is disarmed: a recovery that completes says so.
    fn final_ending(&self) -> Ending {
        match (&self.ending, self.recovery) {
            (
                Ending {
                    phase: MissionPhase::Completed,
                    reason: None,
                },
                true,
            ) => Ending {
                phase: MissionPhase::Completed,
                reason: Some(HoldReason::Recovery),
            },
            (e, _) => e.clone(),
        }
    }

    /// The current stage.
    pub fn stage(&self) -> &Stage {
        &self.stage
    }

    /// The current phase.
    pub fn phase(&self) -> MissionPhase {
        self.stage.phase()
    }

    /// The geometry fixed in preflight.
    pub fn geometry(&self) -> &GroundGeometry {
        &self.geometry
    }

    /// The reason of the last fault- or abort-caused transition, once.
    pub fn take_reason(&mut self) -> Option<HoldReason> {
        self.reason.take()
    }

    /// The reason the mission will end with (`None`: completing).
    pub fn ending_reason(&self) -> Option<&HoldReason> {
        self.ending.reason.as_ref()
    }

    fn leg(&self, q: &[Vec3; 3], to: [Vec3; 3], speed_m_s: f64, now_s: f64) -> Leg {
        Leg::new(*q, to, speed_m_s, now_s)
    }

    /// A leg from the measured robots of `obs`, now, to `to` at `speed_m_s`.
    fn leg_from(&self, obs: &Observation, to: [Vec3; 3], speed_m_s: f64) -> Leg {
        self.leg(&obs.robots_m, to, speed_m_s, obs.now_s)
    }

    fn guidance(&self, obs: &Observation, motion: Motion, requests: Vec<Request>) -> Guidance {
        Guidance {
            motion,
            cables: self.stage.cables(),
            calibrate: matches!(
                self.stage,
                Stage::Takeoff {
                    hover_since_s: Some(_),
                    ..
                }
            ),
            requests,
            streams: self.streams(obs),
        }
    }

    /// Which vehicles get the team's setpoints (see [`Guidance::streams`]).
    fn streams(&self, obs: &Observation) -> [bool; 3] {
        let heard = |i: usize, offboard_only: bool| {
            obs.vehicles.get(i).is_some_and(|v| {
                v.link == LinkState::Connected
                    && (!offboard_only || v.mode == Some(Px4Mode::Offboard))
            })
        };
        match &self.stage {
            Stage::Arming { .. } | Stage::Disarm { .. } | Stage::Done(_) => [true; 3],
            Stage::Holding {
                rejoin: Some(_), ..
            } => [0, 1, 2].map(|i| heard(i, false)),
            _ => [0, 1, 2].map(|i| heard(i, true)),
        }
    }

    /// The first fault that no stage can fly through, on `obs`: a vehicle lost, out of
    /// OFFBOARD in the air (`offboard` true), motion capture stale.
    fn team_fault(obs: &Observation, offboard: bool) -> Option<FailsafeReason> {
        for (vehicle, v) in obs.vehicles.iter().enumerate().take(3) {
            if v.link != LinkState::Connected {
                return Some(FailsafeReason::VehicleLost { vehicle });
            }
            if offboard && v.mode != Some(Px4Mode::Offboard) {
                return Some(FailsafeReason::LeftOffboard {
                    vehicle,
                    mode: v.mode,
                });
            }
        }
        if obs.vehicles.len() < 3 {
            let vehicle = obs.vehicles.len();
            return Some(FailsafeReason::VehicleLost { vehicle });
        }
        if !obs.stale_bodies.is_empty() {
            return Some(FailsafeReason::MotionCaptureLost {
                bodies: obs.stale_bodies.to_vec(),
            });
        }
        None
    }

    /// The fault that keeps the gateway from flying the team now (see [`Self::team_fault`]):
    /// OFFBOARD counts in the air, not on the floor.
    pub fn unflyable(&self, obs: &Observation) -> Option<FailsafeReason> {
        let offboard = !matches!(
            self.stage,
            Stage::Arming { .. } | Stage::Disarm { .. } | Stage::Done(_)
        );
        Self::team_fault(obs, offboard)
    }

    /// What stops the operator's choice while holding: a vehicle lost or motion capture
    /// stale. A vehicle out of OFFBOARD does not: the gateway asks it back.
    pub fn blocking_fault(obs: &Observation) -> Option<FailsafeReason> {
        Self::team_fault(obs, false)
    }

    /// One step: the reaction to a fault no stage flies through, the stage's transition on
    /// `obs`, then what to fly in the stage it is in.
    pub fn step(&mut self, obs: &Observation) -> Guidance {
        let mut requests = Vec::new();
        if let Some(reason) = self.unflyable(obs) {
            self.react_unflyable(obs, reason, &mut requests);
        }
        self.check_battery(obs);
        self.transition(obs, &mut requests);
        let q = &obs.robots_m;
        let gain = self.cfg.leg_gain_per_s;
        let motion = match &self.stage {
            Stage::Arming { .. } | Stage::Disarm { .. } | Stage::Done(_) => Motion::Idle,
            Stage::Following => Motion::Follow,
            Stage::Takeoff { leg, .. }
            | Stage::Tension { leg }
            | Stage::Lift { leg }
            | Stage::Climb { leg }
            | Stage::Release { leg }
            | Stage::Landing { leg }
            | Stage::Holding { hold: leg, .. } => Motion::Move(leg.velocity(obs.now_s, q, gain)),
            Stage::Descend { leg } | Stage::SetDown { leg } => {
                let shift = self.set_down_shift(&obs.payload);
                Motion::Move(leg.velocity_offset(obs.now_s, q, gain, shift))
            }
        };
        self.guidance(obs, motion, requests)
    }

    fn transition(&mut self, obs: &Observation, requests: &mut Vec<Request>) {
        let now = obs.now_s;
        let q = obs.robots_m;
        let (tol, settle, timeout) = (
            self.cfg.arrive_tolerance_m,
            self.cfg.settle_s,
            self.cfg.leg_timeout_s,
        );
        let phase = self.phase();
        let leg_state = |leg: &mut Leg| leg.update(now, &q, tol, settle, timeout);
        match &mut self.stage {
            Stage::Arming { since_s, step } => {
                let (since, step) = (*since_s, *step);
                self.arming(obs, since, step, requests);
            }
            Stage::Takeoff { leg, hover_since_s } => {
                let state = leg_state(leg);
                let hover_since = *hover_since_s;
                self.takeoff(obs, state, hover_since);
            }
            Stage::Release { leg } => {
                // Done once every cable measures slack after the schedule (the cables, not the
                // robots' arrival, are the point), or at the leg's end; a release that runs out
                // of time lands all the same: the landing layout is within cable reach.
                let scheduled = leg.fraction(now) >= 1.0;
                let state = leg_state(leg);
                if state != LegState::Moving || (scheduled && self.all_slack(obs)) {
                    self.start_landing(obs);
                }
            }
            Stage::Tension { leg } | Stage::Climb { leg } | Stage::Descend { leg } => {
                match leg_state(leg) {
                    LegState::Done => self.leg_done(obs),
                    LegState::TimedOut => self.leg_timeout(obs, phase),
                    LegState::Moving => {}
                }
            }
            Stage::Lift { leg } => {
                let state = leg_state(leg);
                self.lift(obs, state);
            }
            Stage::SetDown { leg } => {
                let state = leg_state(leg);
                self.set_down(obs, state);
            }
            Stage::Holding { .. } => self.holding(obs, requests),
            Stage::Following | Stage::Done(_) => {}
            Stage::Landing { leg } => {
                let scheduled = leg.fraction(now) >= 1.0;
                let timed_out = leg_state(leg) == LegState::TimedOut;
                let on_floor = (0..3)
                    .all(|i| q[i].z - self.geometry.takeoff_m[i].z <= self.cfg.landed_tolerance_m);
                if (scheduled && on_floor) || timed_out {
                    self.start_disarm(now);
                }
            }
            Stage::Disarm { since_s, asked_s } => {
                let since = *since_s;
                let mut asked = *asked_s;
                self.disarm(obs, since, &mut asked, requests);
                if let Stage::Disarm { asked_s, .. } = &mut self.stage {
                    *asked_s = asked;
                }
            }
        }
    }

    /// The next stage once a plain leg (tension, climb, descend) is done: the lift, the
    /// following, the set-down.
    fn leg_done(&mut self, obs: &Observation) {
        let (q, now) = (obs.robots_m, obs.now_s);
        self.detected_since_s = None;
        self.stage = match self.stage {
            Stage::Tension { .. } => {
                let to = shifted(&self.geometry.taut_m, Vec3::z() * self.cfg.lift_height_m);
                Stage::Lift {
                    leg: self.leg(&q, to, self.cfg.pickup_speed_m_s, now),
                }
            }
            Stage::Climb { .. } => Stage::Following,
            Stage::Descend { .. } => {
                let to = self.set_down_configuration(&obs.payload);
                Stage::SetDown {
                    leg: self.leg(&q, to, self.cfg.pickup_speed_m_s, now),
                }
            }
            _ => return,
        };
    }

    fn arming(
        &mut self,
        obs: &Observation,
        since_s: f64,
        step: ArmingStep,
        requests: &mut Vec<Request>,
    ) {
        let now = obs.now_s;
        let vehicles = &obs.vehicles[..obs.vehicles.len().min(3)];
        let next = match step {
            ArmingStep::Streaming if now - since_s >= self.cfg.stream_before_offboard_s => {
                requests.extend((0..3).map(Request::Offboard));
                Some(ArmingStep::EnteringOffboard { since_s: now })
            }
            ArmingStep::EnteringOffboard { .. }
                if vehicles.iter().all(|v| v.mode == Some(Px4Mode::Offboard)) =>
            {
                requests.extend((0..3).map(Request::Arm));
                Some(ArmingStep::Arming { since_s: now })
            }
            ArmingStep::Arming { .. } if vehicles.iter().all(|v| v.armed) => {
                let leg = self.leg(
                    &obs.robots_m,
                    self.geometry.pretension_m,
                    self.cfg.takeoff_speed_m_s,
                    now,
                );
                self.stage = Stage::Takeoff {
                    leg,
                    hover_since_s: None,
                };
                return;
            }
            _ => None,
        };
        if let Some(step) = next {
            self.stage = Stage::Arming { since_s, step };
            return;
        }
        let limit = self.cfg.stream_before_offboard_s + self.cfg.arming_timeout_s;
        if now - since_s > limit {
            let failure = match step {
                ArmingStep::Arming { .. } => PreflightFailure::NotArmed {
                    vehicles: indices(vehicles, |v| !v.armed),
                },
                _ => PreflightFailure::NotInOffboard {
                    vehicles: indices(vehicles, |v| v.mode != Some(Px4Mode::Offboard)),
                },
            };
            self.fail_on_floor(HoldReason::Preflight(failure), now);
        }
    }

    fn takeoff(&mut self, obs: &Observation, state: LegState, hover_since: Option<f64>) {
        let now = obs.now_s;
        match (state, hover_since) {
            (LegState::TimedOut, None) => self.leg_timeout(obs, MissionPhase::Takeoff),
            (LegState::Done, None) => {
                if let Stage::Takeoff { hover_since_s, .. } = &mut self.stage {
                    *hover_since_s = Some(now);
                }
            }
            (_, Some(_)) if obs.calibrated.iter().all(|&c| c) => {
                let leg = self.leg(
                    &obs.robots_m,
                    self.geometry.taut_m,
                    self.cfg.pickup_speed_m_s,
                    now,
                );
                self.stage = Stage::Tension { leg };
            }
            (_, Some(since)) if now - since > self.cfg.calibration_timeout_s => {
                let vehicles = (0..3).filter(|&i| !obs.calibrated[i]).collect();
                self.fault(obs, FailsafeReason::CalibrationTimeout { vehicles });
            }
            _ => {}
        }
    }

    fn lift(&mut self, obs: &Observation, state: LegState) {
        let height = self.geometry.payload_height_m(&obs.payload);
        let lifted = self.detected(
            height >= self.cfg.lift_detect_m,
            obs.now_s,
            self.persistence_s,
        );
        match state {
            LegState::Done if lifted => {
                let leg = self.leg(
                    &obs.robots_m,
                    self.geometry.start_m,
                    self.cfg.climb_speed_m_s,
                    obs.now_s,
                );
                self.stage = Stage::Climb { leg };
            }
            LegState::Done => self.fault(
                obs,
                FailsafeReason::PayloadNotDetected {
                    phase: MissionPhase::Lift,
                    height_m: height,
                },
            ),
            LegState::TimedOut => self.leg_timeout(obs, MissionPhase::Lift),
            LegState::Moving => {}
        }
    }

    fn set_down(&mut self, obs: &Observation, state: LegState) {
        let height = self.geometry.payload_height_m(&obs.payload);
        let down = self.detected(
            height <= self.cfg.set_down_detect_m,
            obs.now_s,
            self.persistence_s,
        );
        match state {
            // Down (a tilted plate levels out on the floor before the leg's end): release.
            _ if down => {
                let to = self.release_configuration(obs);
                let leg = self.leg(&obs.robots_m, to, self.cfg.pickup_speed_m_s, obs.now_s);
                self.stage = Stage::Release { leg };
            }
            LegState::Done => self.fault(
                obs,
                FailsafeReason::PayloadNotDetected {
                    phase: MissionPhase::SetDown,
                    height_m: height,
                },
            ),
            LegState::TimedOut => self.leg_timeout(obs, MissionPhase::SetDown),
            LegState::Moving => {}
        }
    }

    /// Where the release ends: each robot `pretension_drop_m` along its cable towards its
    /// attachment point on the resting plate, so every cable slackens by that much at once.
    fn release_configuration(&self, obs: &Observation) -> [Vec3; 3] {
        let p = self.payload.attachments_world(&obs.payload);
        let q = obs.robots_m;
        [0, 1, 2].map(|i| {
            let along = (p[i] - q[i]).try_normalize(1e-9).unwrap_or(-Vec3::z());
            q[i] + along * self.cfg.pretension_drop_m
        })
    }

    /// True when every cable measures slack: its robot closer to its attachment point on the
    /// measured plate than its length by more than `failsafe.slack_tolerance_m`.
    fn all_slack(&self, obs: &Observation) -> bool {
        let p = self.payload.attachments_world(&obs.payload);
        let lengths = self.payload.cable_lengths_m();
        let tol = self.config.failsafe.slack_tolerance_m;
        (0..3).all(|i| (obs.robots_m[i] - p[i]).norm() < lengths[i] - tol)
    }

    /// True once `condition` has held for `hold_s`.
    fn detected(&mut self, condition: bool, now_s: f64, hold_s: f64) -> bool {
        if !condition {
            self.detected_since_s = None;
            return false;
        }
        now_s - *self.detected_since_s.get_or_insert(now_s) >= hold_s
    }

    /// Where the set-down ends: the taut configuration over the payload level at its set-down
    /// position with its yaw now, lowered by `pretension_drop_m` so that the plate surely comes
    /// to rest well before the end (the set-down ends once the payload measures down).
    fn set_down_configuration(&self, payload: &Pose) -> [Vec3; 3] {
        shifted(
            &self.level_over_set_down(payload),
            -Vec3::z() * self.cfg.pretension_drop_m,
        )
    }

    /// Where the descent ends: `lift_height_m` above the taut configuration over the payload
    /// level at its set-down position, so that it comes down level (a tilted plate touches
    /// with one corner and slides as it settles).
    fn descent_configuration(&self, payload: &Pose) -> [Vec3; 3] {
        shifted(
            &self.level_over_set_down(payload),
            Vec3::z() * self.cfg.lift_height_m,
        )
    }

    fn level_over_set_down(&self, payload: &Pose) -> [Vec3; 3] {
        let at = self.set_down_at_m.unwrap_or(payload.position_m);
        let (_, _, yaw) = euler_from_rotation(&payload.world_from_body);
        self.geometry.taut_over(&self.payload, at, yaw)
    }

    /// The horizontal shift of the team that brings the payload measured at `payload` over
    /// its set-down position, at most [`MAX_SET_DOWN_SHIFT_M`].
    fn set_down_shift(&self, payload: &Pose) -> Vec3 {
        let Some(at) = self.set_down_at_m else {
            return Vec3::zeros();
        };
        let e = at - payload.position_m;
        let e = Vec3::new(e.x, e.y, 0.0);
        if e.norm() > MAX_SET_DOWN_SHIFT_M {
            e * (MAX_SET_DOWN_SHIFT_M / e.norm())
        } else {
            e
        }
    }

    fn start_descent(&mut self, obs: &Observation) {
        self.set_down_at_m.get_or_insert(obs.payload.position_m);
        let to = self.descent_configuration(&obs.payload);
        let leg = self.leg(&obs.robots_m, to, self.cfg.climb_speed_m_s, obs.now_s);
        self.stage = Stage::Descend { leg };
    }

    fn start_set_down(&mut self, obs: &Observation) {
        self.set_down_at_m.get_or_insert(obs.payload.position_m);
        let to = self.set_down_configuration(&obs.payload);
        let leg = self.leg(&obs.robots_m, to, self.cfg.pickup_speed_m_s, obs.now_s);
        self.detected_since_s = None;
        self.stage = Stage::SetDown { leg };
    }

    /// The landing layout around the payload where it rests now; each vehicle aims below the
    /// height it took off from.
    fn start_landing(&mut self, obs: &Observation) {
        let request = LandingRequest::new(&self.config, &self.payload, obs.payload);
        let outcome = landing_layout(&self.payload, &request, &self.config.workspace);
        let layout = match outcome {
            Ok(LandingOutcome::Layout(l)) => l,
            Ok(LandingOutcome::Infeasible(why)) => {
                let reason = serde_json::to_string(&why).unwrap_or_default();
                return self.fault(obs, FailsafeReason::NoLandingLayout { reason });
            }
            Err(e) => {
                let reason = e.to_string();
                return self.fault(obs, FailsafeReason::NoLandingLayout { reason });
            }
        };
        let to = [0, 1, 2].map(|i| {
            let spot = layout.vehicles_m[i];
            Vec3::new(
                spot.x,
                spot.y,
                self.geometry.takeoff_m[i].z - self.cfg.landing_sink_m,
            )
        });
        self.land_to(obs, to);
    }

    fn land_to(&mut self, obs: &Observation, to: [Vec3; 3]) {
        let leg = self.leg(&obs.robots_m, to, self.cfg.landing_speed_m_s, obs.now_s);
        self.stage = Stage::Landing { leg };
    }

    /// Back down onto the spots the vehicles took off from (cables slack).
    fn land_home(&mut self, obs: &Observation) {
        let to = self
            .geometry
            .takeoff_m
            .map(|p| p - Vec3::z() * self.cfg.landing_sink_m);
        self.land_to(obs, to);
    }

    fn start_disarm(&mut self, now_s: f64) {
        self.stage = Stage::Disarm {
            since_s: now_s,
            asked_s: [None; 3],
        };
    }

    fn disarm(
        &mut self,
        obs: &Observation,
        since_s: f64,
        asked_s: &mut [Option<f64>; 3],
        requests: &mut Vec<Request>,
    ) {
        let now = obs.now_s;
        let vehicles = &obs.vehicles[..obs.vehicles.len().min(3)];
        if vehicles.iter().all(|v| !v.armed) {
            self.stage = Stage::Done(self.final_ending());
            return;
        }
        if now - since_s > self.cfg.disarm_timeout_s {
            let reason = HoldReason::Failsafe(FailsafeReason::DisarmTimeout {
                vehicles: indices(vehicles, |v| v.armed),
            });
            self.reason = Some(reason.clone());
            self.ending = Ending {
                phase: MissionPhase::Failsafe,
                reason: Some(reason),
            };
            self.stage = Stage::Done(self.ending.clone());
            return;
        }
        for (i, v) in vehicles.iter().enumerate() {
            // PX4 refuses to disarm before its land detector says landed: ask once it does (or
            // when the vehicle reports no landed state), and again while it stays armed.
            let landed = v.landed_state.is_none_or(|s| s == LandedState::OnGround);
            if v.armed && landed && asked_s[i].is_none_or(|t| now - t >= DISARM_RETRY_S) {
                asked_s[i] = Some(now);
                requests.push(Request::Disarm(i));
            }
        }
    }

    /// A battery below `mission.min_battery_pct`: set down and land, once. While holding, as
    /// the operator's land choice, taken as soon as the team can be flown.
    fn check_battery(&mut self, obs: &Observation) {
        if self.battery_handled || matches!(self.stage, Stage::Done(_)) {
            return;
        }
        let low = obs
            .vehicles
            .iter()
            .take(3)
            .enumerate()
            .find_map(|(i, v)| low_battery(i, v, self.min_battery_pct));
        let Some(low) = low else {
            return;
        };
        let reason = HoldReason::Failsafe(FailsafeReason::LowBattery(low));
        if matches!(self.stage, Stage::Holding { .. }) {
            self.record(reason, Why::Battery);
            self.battery_handled = self.choose(obs, Choice::Land).is_ok();
        } else {
            self.react(obs, reason, Why::Battery);
            self.battery_handled = true;
        }
    }

    fn leg_timeout(&mut self, obs: &Observation, phase: MissionPhase) {
        let largest_error_m = match &self.stage {
            Stage::Takeoff { leg, .. }
            | Stage::Tension { leg }
            | Stage::Lift { leg }
            | Stage::Climb { leg }
            | Stage::Descend { leg }
            | Stage::SetDown { leg }
            | Stage::Release { leg }
            | Stage::Landing { leg } => leg.largest_error_m(&obs.robots_m),
            _ => f64::NAN,
        };
        self.fault(
            obs,
            FailsafeReason::LegTimeout {
                phase,
                largest_error_m,
            },
        );
    }

    /// A fault of the current stage (a failsafe threshold, a timeout, a command): the stage's
    /// reaction, ending the mission as `failsafe` once disarmed.
    pub fn fault(&mut self, obs: &Observation, reason: FailsafeReason) {
        self.react(obs, HoldReason::Failsafe(reason), Why::Fault);
    }

    /// The operator's abort: the stage's reaction, ending the mission as `aborted`.
    pub fn abort(&mut self, obs: &Observation) {
        self.react(obs, HoldReason::Aborted, Why::Abort);
    }

    /// Records `reason` as the mission's ending (the first one counts: `why` says how it
    /// ends once the team is disarmed) and as the reason of the transition it causes.
    fn record(&mut self, reason: HoldReason, why: Why) {
        // On the floor before anything flew, a fault is a failed start.
        let phase = match (&self.stage, why) {
            (_, Why::Abort) => MissionPhase::Aborted,
            (Stage::Arming { .. }, _) => MissionPhase::Failed,
            _ => MissionPhase::Failsafe,
        };
        if self.ending.reason.is_none() {
            self.ending = Ending {
                phase,
                reason: Some(reason.clone()),
            };
        }
        self.reason = Some(reason);
    }

    /// The reaction of the current stage to `reason` (see the module documentation); the
    /// mission ends as `why` says once the team is disarmed.
    fn react(&mut self, obs: &Observation, reason: HoldReason, why: Why) {
        if matches!(self.stage, Stage::Done(_)) {
            return;
        }
        self.record(reason.clone(), why);
        let hold = |f: &mut Self, resume| f.hold(obs, resume, reason.clone());
        match (&self.stage, why) {
            (Stage::Arming { .. }, _) => self.start_disarm(obs.now_s),
            (Stage::Takeoff { .. } | Stage::Tension { .. }, _) => self.land_home(obs),
            (Stage::Lift { .. }, _) => self.start_set_down(obs),
            // A set-down that went wrong holds; an abort or a low battery carries it on.
            (Stage::SetDown { .. }, Why::Fault) => hold(self, Resume::Descend),
            (Stage::Climb { .. } | Stage::Following, Why::Battery) => self.start_descent(obs),
            (Stage::Climb { .. }, Why::Fault | Why::Abort) => hold(self, Resume::Climb),
            (Stage::Following, Why::Fault | Why::Abort) => hold(self, Resume::Following),
            (Stage::Descend { .. }, Why::Fault | Why::Abort) => hold(self, Resume::Descend),
            // Holding with the operator's choice waiting for vehicles to rejoin OFFBOARD (a
            // recovery's land): the abort drops it, the team holds on.
            (Stage::Holding { .. }, Why::Abort) => {
                if let Stage::Holding { rejoin, .. } = &mut self.stage {
                    *rejoin = None;
                }
            }
            // Descend (low battery), set-down, release, landing, disarm, holding: carry on.
            _ => {}
        }
    }

    /// The reaction of the current stage to a fault no stage flies through (a vehicle lost or
    /// out of OFFBOARD, motion capture stale; see the module documentation's table). Called
    /// at every step the fault stands: a reaction that carries on changes nothing.
    fn react_unflyable(
        &mut self,
        obs: &Observation,
        reason: FailsafeReason,
        requests: &mut Vec<Request>,
    ) {
        let mocap = matches!(reason, FailsafeReason::MotionCaptureLost { .. });
        let left = match reason {
            FailsafeReason::LeftOffboard { vehicle, .. } => Some(vehicle),
            _ => None,
        };
        let before = self.phase();
        let resume = match (&self.stage, mocap) {
            (Stage::Done(_), _) => return,
            // On the floor: the arming fails (the rest disarm), the disarm carries on.
            (Stage::Arming { .. }, _) => {
                return self.react(obs, HoldReason::Failsafe(reason), Why::Fault);
            }
            (Stage::Disarm { .. }, _) => return,
            // Held already: the hold goes on (a choice waiting for vehicles to come back is
            // dropped in `holding` when a vehicle is lost or motion capture goes stale).
            (Stage::Holding { .. }, _) => return,
            // Blind: nobody can be flown anywhere; hold on the last measured pose.
            (Stage::Takeoff { .. } | Stage::Tension { .. }, true) => Some(Resume::Takeoff),
            (Stage::Release { .. } | Stage::Landing { .. }, true) => Some(Resume::Landing),
            // Slack cables: the rest land, the one out of OFFBOARD lands on its own.
            (Stage::Takeoff { .. } | Stage::Tension { .. }, false) => {
                self.land_home(obs);
                None
            }
            (Stage::Release { .. } | Stage::Landing { .. }, false) => None,
            // Tied to a payload off the floor (or about to be): the team holds.
            (Stage::Lift { .. }, _) => Some(Resume::Lift),
            (Stage::Climb { .. }, _) => Some(Resume::Climb),
            (Stage::Following, _) => Some(Resume::Following),
            (Stage::Descend { .. } | Stage::SetDown { .. }, _) => Some(Resume::Descend),
        };
        let reason = HoldReason::Failsafe(reason);
        if let Some(resume) = resume {
            self.hold(obs, resume, reason.clone());
        }
        if let Some(k) = left.filter(|_| resume.is_none())
            && !std::mem::replace(&mut self.told_land[k], true)
        {
            requests.push(Request::Land(k));
        }
        if self.phase() != before {
            self.record(reason, Why::Fault);
        } else if self.ending.reason.is_none() {
            // Carried on: the mission still ends as a failsafe, without a transition of its own.
            self.record(reason, Why::Fault);
            self.reason = None;
        }
    }

    fn fail_on_floor(&mut self, reason: HoldReason, now_s: f64) {
        self.ending = Ending {
            phase: MissionPhase::Failed,
            reason: Some(reason.clone()),
        };
        self.reason = Some(reason);
        self.start_disarm(now_s);
    }

    /// The team holds where it is.
    fn hold(&mut self, obs: &Observation, resume: Resume, reason: HoldReason) {
        let q = obs.robots_m;
        self.stage = Stage::Holding {
            reason,
            hold: Leg::new(q, q, 1.0, obs.now_s),
            resume,
            told_hold: [false; 3],
            rejoin: None,
        };
    }

    /// One step of a hold: a vehicle out of OFFBOARD is told to HOLD (once per hold) until
    /// the operator chooses; then every vehicle out of OFFBOARD is asked back to it (after
    /// `stream_before_offboard_s` of setpoints, again every [`REJOIN_RETRY_S`]), and the
    /// choice is carried out once all are back. A choice still waiting after
    /// `arming_timeout_s`, or when a vehicle is lost or motion capture goes stale, is dropped:
    /// the team goes on holding.
    fn holding(&mut self, obs: &Observation, requests: &mut Vec<Request>) {
        let now = obs.now_s;
        let out: Vec<usize> = (0..3)
            .filter(|&i| {
                obs.vehicles.get(i).is_some_and(|v| {
                    v.link == LinkState::Connected && v.mode != Some(Px4Mode::Offboard)
                })
            })
            .collect();
        let (stream, timeout) = (self.cfg.stream_before_offboard_s, self.cfg.arming_timeout_s);
        let Stage::Holding {
            told_hold, rejoin, ..
        } = &mut self.stage
        else {
            return;
        };
        let Some(r) = rejoin else {
            for &i in &out {
                if !std::mem::replace(&mut told_hold[i], true) {
                    requests.push(Request::Hold(i));
                }
            }
            return;
        };
        let choice = r.choice;
        if Self::blocking_fault(obs).is_some() {
            // Refused now, so dropped: the operator chooses again once the team can be flown.
            *rejoin = None;
            return;
        }
        if out.is_empty() {
            *rejoin = None;
            return self.carry_out(obs, choice);
        }
        if now - r.since_s > stream + timeout {
            *rejoin = None;
            *told_hold = [false; 3];
            return;
        }
        if now - r.since_s >= stream && r.asked_s.is_none_or(|t| now - t >= REJOIN_RETRY_S) {
            r.asked_s = Some(now);
            requests.extend(out.iter().map(|&i| Request::Offboard(i)));
        }
    }

    /// The operator's `choice` while holding: refused while a vehicle is lost or motion
    /// capture is stale; carried out at once when every vehicle is in OFFBOARD, else once the
    /// vehicles out of it are back (see [`Self::holding`]).
    fn choose(&mut self, obs: &Observation, choice: Choice) -> Result<(), HoldRefusal> {
        let Stage::Holding { rejoin, .. } = &mut self.stage else {
            return Err(HoldRefusal::NotHolding);
        };
        if let Some(reason) = Self::blocking_fault(obs) {
            return Err(HoldRefusal::FaultStands(reason));
        }
        let all_offboard = obs
            .vehicles
            .iter()
            .take(3)
            .all(|v| v.mode == Some(Px4Mode::Offboard));
        if all_offboard {
            self.carry_out(obs, choice);
        } else {
            *rejoin = Some(Rejoin {
                choice,
                since_s: obs.now_s,
                asked_s: None,
            });
        }
        Ok(())
    }

    /// The operator's choice out of a hold, every vehicle in OFFBOARD.
    fn carry_out(&mut self, obs: &Observation, choice: Choice) {
        let Stage::Holding { resume, .. } = &self.stage else {
            return;
        };
        let resume = *resume;
        self.told_land = [false; 3];
        match (choice, resume) {
            (Choice::Resume, Resume::Takeoff) => {
                let leg =
                    self.leg_from(obs, self.geometry.pretension_m, self.cfg.takeoff_speed_m_s);
                self.stage = Stage::Takeoff {
                    leg,
                    hover_since_s: None,
                };
            }
            (Choice::Resume, Resume::Lift) => {
                let to = shifted(&self.geometry.taut_m, Vec3::z() * self.cfg.lift_height_m);
                let leg = self.leg_from(obs, to, self.cfg.pickup_speed_m_s);
                self.detected_since_s = None;
                self.stage = Stage::Lift { leg };
            }
            (Choice::Resume, Resume::Climb) => {
                let leg = self.leg_from(obs, self.geometry.start_m, self.cfg.climb_speed_m_s);
                self.stage = Stage::Climb { leg };
            }
            (Choice::Resume, Resume::Following) => self.stage = Stage::Following,
            (Choice::Land, Resume::Takeoff) => self.land_home(obs),
            (Choice::Land, Resume::Lift) => self.start_set_down(obs),
            (_, Resume::Descend) | (Choice::Land, Resume::Climb | Resume::Following) => {
                self.start_descent(obs)
            }
            (_, Resume::Landing) => self.start_landing(obs),
        }
    }

    /// The operator's resume of a hold: back to what it interrupted, from where the team is
    /// (see [`Self::choose`]). The mission's ending is completed again.
    pub fn resume(&mut self, obs: &Observation) -> Result<(), HoldRefusal> {
        self.choose(obs, Choice::Resume)?;
        self.ending = Ending::completed();
        Ok(())
    }

    /// The operator's choice, while holding, to land: the payload set down first where it
    /// hangs (see [`Resume`] and [`Self::choose`]).
    pub fn land(&mut self, obs: &Observation) -> Result<(), HoldRefusal> {
        self.choose(obs, Choice::Land)
    }

    /// The end of the plan's following: down towards the floor, the payload set down at
    /// `last_waypoint_m` (the plan's last waypoint; its x and y count). The executor calls it
    /// when the following completes.
    pub fn finish_following(&mut self, obs: &Observation, last_waypoint_m: Vec3) {
        if self.stage == Stage::Following {
            self.set_down_at_m = Some(last_waypoint_m);
            self.start_descent(obs);
        }
    }
}

/// Team indices of the vehicles for which `pick` holds.
fn indices(vehicles: &[VehicleState], pick: impl Fn(&VehicleState) -> bool) -> Vec<usize> {
    vehicles
        .iter()
        .enumerate()
        .filter(|(_, v)| pick(v))
        .map(|(i, _)| i)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gateway::registry::LinkState;
    use nalgebra::Rotation3;

    /// The team as the tests see it: synthetic vehicles, robots and payload.
    struct Team {
        config: Config,
        payload: Payload,
        vehicles: Vec<VehicleState>,
        q: [Vec3; 3],
        pose: Pose,
        calibrated: [bool; 3],
        /// The motion-capture bodies out of date.
        stale: Vec<Body>,
        /// The geometry of the team as it started.
        at_rest: GroundGeometry,
    }

    fn level(x: f64, y: f64, z: f64) -> Pose {
        Pose {
            position_m: Vec3::new(x, y, z),
            world_from_body: Rotation3::identity(),
        }
    }

    impl Team {
        /// Disarmed in HOLD on the floor around the payload resting at the origin.
        fn on_the_floor() -> Team {
            let config = Config::default();
            let payload = Payload::from_config(&config.payload);
            let floor = config.workspace.min_m[2];
            let pose = level(0.0, 0.0, floor);
            let p = payload.attachments_world(&pose);
            let q = p.map(|a| {
                let out = Vec3::new(a.x, a.y, 0.0).normalize();
                Vec3::new(a.x, a.y, floor) + out * 0.6
            });
            let vehicles = (0..3)
                .map(|i| {
                    let mut v = VehicleState::new(i, i as u8 + 1);
                    v.link = LinkState::Connected;
                    v.mode = Some(Px4Mode::Hold);
                    v.battery_percent = Some(90.0);
                    v
                })
                .collect();
            let mut team = Team {
                at_rest: GroundGeometry::new(&payload, pose, q, q, &pose, &config.mission.ground),
                config,
                payload,
                vehicles,
                q,
                pose,
                calibrated: [false; 3],
                stale: Vec::new(),
            };
            team.at_rest = team.geometry().unwrap();
            team
        }

        /// The plan's start: the taut configuration over a payload 1 m up, cables vertical.
        fn plan_start(&self) -> ([Vec3; 3], Pose) {
            let pose = level(0.0, 0.0, 1.0);
            let p = self.payload.attachments_world(&pose);
            let l = self.payload.cable_lengths_m();
            ([0, 1, 2].map(|i| p[i] + Vec3::z() * l[i]), pose)
        }

        fn geometry(&self) -> Result<GroundGeometry, PreflightFailure> {
            let (start, start_pose) = self.plan_start();
            ground_preflight(
                &self.config,
                &self.payload,
                &self.vehicles,
                self.q,
                self.pose,
                start,
                &start_pose,
            )
        }

        fn flight(&self, now_s: f64) -> GroundFlight {
            GroundFlight::new(&self.config, &self.payload, self.at_rest, now_s)
        }

        fn obs(&self, now_s: f64) -> Observation<'_> {
            Observation {
                now_s,
                vehicles: &self.vehicles,
                robots_m: self.q,
                payload: self.pose,
                calibrated: self.calibrated,
                stale_bodies: &self.stale,
            }
        }

        fn step(&self, f: &mut GroundFlight, now_s: f64) -> Guidance {
            f.step(&self.obs(now_s))
        }

        fn modes(&mut self, mode: Px4Mode) {
            self.vehicles.iter_mut().for_each(|v| v.mode = Some(mode));
        }

        fn armed(&mut self, armed: bool) {
            self.vehicles.iter_mut().for_each(|v| v.armed = armed);
        }

        /// The robots at the end of the current stage's leg.
        fn at_leg_end(&mut self, f: &GroundFlight) {
            self.q = leg_of(f).to_m;
        }

        /// Steps at `t` and `t + settle_s`: a leg the robots are at the end of is done.
        fn settle(&self, f: &mut GroundFlight) -> Guidance {
            let t = leg_end(f);
            self.step(f, t);
            self.step(f, t + self.config.mission.ground.settle_s + 1e-6)
        }

        fn payload_up(&mut self, height_m: f64) {
            self.pose.position_m.z = self.config.workspace.min_m[2] + height_m;
        }
    }

    /// Just after the current leg's schedule ran out (s).
    fn leg_end(f: &GroundFlight) -> f64 {
        let leg = leg_of(f);
        leg.start_s + leg.duration_s + 1e-6
    }

    fn leg_of(f: &GroundFlight) -> Leg {
        match f.stage() {
            Stage::Takeoff { leg, .. }
            | Stage::Tension { leg }
            | Stage::Lift { leg }
            | Stage::Climb { leg }
            | Stage::Descend { leg }
            | Stage::SetDown { leg }
            | Stage::Release { leg }
            | Stage::Landing { leg }
            | Stage::Holding { hold: leg, .. } => *leg,
            s => panic!("no leg in {s:?}"),
        }
    }

    fn reason(f: &GroundFlight) -> Option<FailsafeReason> {
        match f.ending_reason() {
            Some(HoldReason::Failsafe(r)) => Some(r.clone()),
            _ => None,
        }
    }

    /// A flight armed and taking off at t = 10 s.
    fn taking_off(team: &mut Team) -> GroundFlight {
        let mut f = team.flight(0.0);
        team.step(&mut f, 2.0);
        team.modes(Px4Mode::Offboard);
        team.step(&mut f, 3.0);
        team.armed(true);
        team.step(&mut f, 4.0);
        assert_eq!(f.phase(), MissionPhase::Takeoff);
        f
    }

    /// A flight whose stage is `stage`, the team armed in OFFBOARD.
    fn in_stage(team: &mut Team, stage: Stage) -> GroundFlight {
        let mut f = team.flight(0.0);
        team.modes(Px4Mode::Offboard);
        team.armed(true);
        f.stage = stage;
        f
    }

    /// The disarm stage from t = 0, nobody asked yet.
    fn disarming() -> Stage {
        Stage::Disarm {
            since_s: 0.0,
            asked_s: [None; 3],
        }
    }

    /// The descent's leg ends `lift_h` above the taut configuration; returns its end.
    fn assert_descends_over_taut(f: &GroundFlight, lift_h: f64) -> [Vec3; 3] {
        let to = leg_of(f).to_m;
        let taut = f.geometry().taut_m;
        for i in 0..3 {
            assert!(
                (to[i] - (taut[i] + Vec3::z() * lift_h)).norm() < 1e-9,
                "{i}"
            );
        }
        to
    }

    fn leg_to(team: &Team, to: [Vec3; 3], t: f64) -> Leg {
        Leg::new(team.q, to, 0.2, t)
    }

    /// The team found airborne with no mission: armed in HOLD (PX4's offboard-loss
    /// failsafe), hanging the payload level 1 m up at (0.4, -0.2) yawed 0.3 rad, every cable
    /// leaning out by 0.1 m.
    fn found_airborne() -> Team {
        let mut team = Team::on_the_floor();
        team.pose = Pose::from_euler(Vec3::new(0.4, -0.2, 1.0), 0.0, 0.0, 0.3);
        let p = team.payload.attachments_world(&team.pose);
        let l = team.payload.cable_lengths_m();
        team.q = [0, 1, 2].map(|i| {
            let out = Vec3::new(p[i].x - 0.4, p[i].y + 0.2, 0.0).normalize() * 0.1;
            let up = (l[i] * l[i] - 0.01).sqrt();
            p[i] + out + Vec3::z() * up
        });
        team.armed(true);
        team
    }

    fn adopt(team: &Team, now_s: f64) -> Result<GroundGeometry, AdoptRefusal> {
        airborne_geometry(&team.config, &team.payload, &team.obs(now_s))
    }

    #[test]
    fn a_team_found_airborne_is_adopted_with_its_payload_resting_below_it() {
        let team = found_airborne();
        let g = adopt(&team, 5.0).unwrap();
        let floor = team.config.workspace.min_m[2];
        // The payload rests level on the floor below where it hangs, at its yaw.
        assert!((g.rest.position_m - Vec3::new(0.4, -0.2, floor)).norm() < 1e-12);
        let (roll, pitch, yaw) = euler_from_rotation(&g.rest.world_from_body);
        assert!(roll.abs() < 1e-12 && pitch.abs() < 1e-12 && (yaw - 0.3).abs() < 1e-12);
        // Each vehicle's floor below it; the team as found is the configuration it left.
        for i in 0..3 {
            let below = Vec3::new(team.q[i].x, team.q[i].y, floor);
            assert!((g.takeoff_m[i] - below).norm() < 1e-12, "{i}");
        }
        assert_eq!(g.start_m, team.q);
        // Taut over the resting payload, each cable leaning as measured.
        let (at_rest, hanging) = (
            team.payload.attachments_world(&g.rest),
            team.payload.attachments_world(&team.pose),
        );
        for i in 0..3 {
            let l = team.payload.cable_lengths_m()[i];
            assert!(((g.taut_m[i] - at_rest[i]).norm() - l).abs() < 1e-9, "{i}");
            let (a, b) = (g.taut_m[i] - at_rest[i], team.q[i] - hanging[i]);
            assert!(a.normalize().dot(&b.normalize()) > 1.0 - 1e-9, "{i}");
        }
    }

    #[test]
    fn a_team_not_airborne_or_unflyable_is_not_adopted() {
        let mut team = found_airborne();
        team.vehicles[1].armed = false;
        let disarmed = NotAirborne::Disarmed { vehicles: vec![1] };
        assert_eq!(adopt(&team, 5.0), Err(AdoptRefusal::NotAirborne(disarmed)));
        // On the floor, disarmed: nothing to land.
        let floor = Team::on_the_floor();
        let all = NotAirborne::Disarmed {
            vehicles: vec![0, 1, 2],
        };
        assert_eq!(
            adopt(&floor, 5.0),
            Err(AdoptRefusal::NotAirborne(all.clone()))
        );
        assert_eq!(all.to_string(), "vehicles [1, 2, 3] are disarmed");
        // Armed, the payload below the lift detection: nobody carries it.
        team.armed(true);
        let detect = team.config.mission.ground.lift_detect_m;
        team.payload_up(0.5 * detect);
        match adopt(&team, 5.0) {
            Err(AdoptRefusal::NotAirborne(NotAirborne::PayloadOnFloor {
                height_m,
                lift_detect_m,
            })) => {
                assert!((height_m - 0.5 * detect).abs() < 1e-12);
                assert_eq!(lift_detect_m, detect);
            }
            other => panic!("{other:?}"),
        }
        // Airborne, but a vehicle lost or motion capture stale: as a hold refuses.
        let mut team = found_airborne();
        team.vehicles[2].link = LinkState::Lost;
        assert_eq!(
            adopt(&team, 5.0),
            Err(AdoptRefusal::FaultStands(FailsafeReason::VehicleLost {
                vehicle: 2
            }))
        );
        let mut team = found_airborne();
        team.stale = vec![Body::Payload];
        assert_eq!(
            adopt(&team, 5.0),
            Err(AdoptRefusal::FaultStands(
                FailsafeReason::MotionCaptureLost {
                    bodies: vec![Body::Payload]
                }
            ))
        );
    }

    #[test]
    fn a_recovery_rejoins_offboard_then_descends_sets_down_lands_and_completes_as_a_recovery() {
        let mut team = found_airborne();
        let g = adopt(&team, 10.0).unwrap();
        let mut f = GroundFlight::adopted(&team.config, &team.payload, g, &team.obs(10.0));
        assert!(f.is_recovery());
        assert_eq!(f.phase(), MissionPhase::Holding);
        assert_eq!(f.take_reason(), Some(HoldReason::Recovery));
        match f.stage() {
            Stage::Holding {
                reason,
                resume,
                rejoin: Some(r),
                ..
            } => {
                assert_eq!(reason, &HoldReason::Recovery);
                assert_eq!(*resume, Resume::Descend);
                assert_eq!((r.choice, r.since_s, r.asked_s), (Choice::Land, 10.0, None));
            }
            s => panic!("{s:?}"),
        }
        // Setpoints to every connected vehicle, none told to HOLD; OFFBOARD asked after
        // stream_before_offboard_s.
        let guidance = team.step(&mut f, 10.05);
        assert_eq!(guidance.streams, [true; 3]);
        assert!(guidance.requests.is_empty(), "{:?}", guidance.requests);
        let stream = team.config.mission.ground.stream_before_offboard_s;
        let guidance = team.step(&mut f, 10.0 + stream + 1e-6);
        assert_eq!(
            guidance.requests,
            vec![
                Request::Offboard(0),
                Request::Offboard(1),
                Request::Offboard(2)
            ]
        );
        team.modes(Px4Mode::Offboard);
        team.step(&mut f, 11.5);
        assert_eq!(f.phase(), MissionPhase::Descend);
        // Down towards the payload level on the floor below where it hangs.
        let lift_h = team.config.mission.ground.lift_height_m;
        assert_descends_over_taut(&f, lift_h);
        team.at_leg_end(&f);
        team.payload_up(lift_h);
        team.settle(&mut f);
        assert_eq!(f.phase(), MissionPhase::SetDown);
        team.payload_up(0.0);
        let t = leg_of(&f).start_s + 0.1;
        team.step(&mut f, t);
        team.step(&mut f, t + 2.0);
        assert_eq!(f.phase(), MissionPhase::Release);
        team.at_leg_end(&f);
        team.settle(&mut f);
        assert_eq!(f.phase(), MissionPhase::Landing);
        // Onto each vehicle's floor (the workspace's).
        let to = leg_of(&f).to_m;
        let floor = team.config.workspace.min_m[2];
        let sink = team.config.mission.ground.landing_sink_m;
        assert!(to.iter().all(|p| (p.z - (floor - sink)).abs() < 1e-12));
        let t = leg_end(&f);
        team.q = to.map(|p| Vec3::new(p.x, p.y, floor));
        team.step(&mut f, t);
        assert_eq!(f.phase(), MissionPhase::Disarm);
        team.armed(false);
        team.step(&mut f, t + 0.1);
        assert_eq!(f.phase(), MissionPhase::Completed);
        assert_eq!(
            f.stage(),
            &Stage::Done(Ending {
                phase: MissionPhase::Completed,
                reason: Some(HoldReason::Recovery),
            })
        );
    }

    #[test]
    fn an_abort_of_a_recovery_drops_its_land_and_holds() {
        let mut team = found_airborne();
        let g = adopt(&team, 10.0).unwrap();
        let mut f = GroundFlight::adopted(&team.config, &team.payload, g, &team.obs(10.0));
        f.abort(&team.obs(10.5));
        assert!(matches!(f.stage(), Stage::Holding { rejoin: None, .. }));
        assert_eq!(f.ending_reason(), Some(&HoldReason::Aborted));
        // Nothing asked back to OFFBOARD; the vehicles out of it are told to HOLD.
        let stream = team.config.mission.ground.stream_before_offboard_s;
        let g = team.step(&mut f, 11.0 + stream);
        assert_eq!(
            g.requests,
            vec![Request::Hold(0), Request::Hold(1), Request::Hold(2)]
        );
        // The operator's land again: taken, and once landed the mission ends aborted.
        team.modes(Px4Mode::Offboard);
        f.land(&team.obs(13.0)).unwrap();
        assert_eq!(f.phase(), MissionPhase::Descend);
        assert_eq!(f.final_ending().phase, MissionPhase::Aborted);
    }

    #[test]
    fn preflight_wants_every_body_on_the_floor_disarmed_and_charged() {
        let team = Team::on_the_floor();
        let g = team.geometry().unwrap();
        // Taut over the resting payload with the plan's cable directions, slack below.
        let p = team.payload.attachments_world(&team.pose);
        for (i, p) in p.iter().enumerate() {
            let l = team.payload.cable_lengths_m()[i];
            assert!(((g.taut_m[i] - p).norm() - l).abs() < 1e-9);
            let drop = team.config.mission.ground.pretension_drop_m;
            assert!((g.taut_m[i].z - g.pretension_m[i].z - drop).abs() < 1e-12);
        }
        let tol = team.config.mission.start_tolerance_m;
        let mut t = Team::on_the_floor();
        t.payload_up(tol + 0.1);
        assert!(matches!(
            t.geometry(),
            Err(PreflightFailure::NotOnTheFloor { robot: None, .. })
        ));
        let mut t = Team::on_the_floor();
        t.q[2].z += tol + 0.1;
        assert!(matches!(
            t.geometry(),
            Err(PreflightFailure::NotOnTheFloor { robot: Some(2), .. })
        ));
        let mut t = Team::on_the_floor();
        t.vehicles[1].armed = true;
        assert_eq!(
            t.geometry(),
            Err(PreflightFailure::AlreadyArmed { vehicle: 1 })
        );
        let mut t = Team::on_the_floor();
        t.config.mission.min_battery_pct = 30.0;
        t.vehicles[0].battery_percent = Some(25.0);
        assert!(matches!(
            t.geometry(),
            Err(PreflightFailure::LowBattery(LowBattery { vehicle: 0, .. }))
        ));
        // 0 %: never judged.
        t.config.mission.min_battery_pct = 0.0;
        assert!(t.geometry().is_ok());
    }

    #[test]
    fn arming_streams_then_asks_offboard_while_disarmed_then_arms_then_takes_off() {
        let mut team = Team::on_the_floor();
        let mut f = team.flight(0.0);
        let stream = team.config.mission.ground.stream_before_offboard_s;
        let g = team.step(&mut f, 0.5 * stream);
        assert_eq!(g.motion, Motion::Idle);
        assert_eq!(g.cables, Cables::Slack);
        assert!(g.requests.is_empty());
        let g = team.step(&mut f, stream);
        assert_eq!(
            g.requests,
            (0..3).map(Request::Offboard).collect::<Vec<_>>()
        );
        assert!(matches!(
            f.stage(),
            Stage::Arming {
                step: ArmingStep::EnteringOffboard { .. },
                ..
            }
        ));
        // Not every vehicle in OFFBOARD: no arming yet.
        team.vehicles[0].mode = Some(Px4Mode::Offboard);
        assert!(team.step(&mut f, stream + 0.5).requests.is_empty());
        team.modes(Px4Mode::Offboard);
        let g = team.step(&mut f, stream + 1.0);
        assert_eq!(g.requests, (0..3).map(Request::Arm).collect::<Vec<_>>());
        team.vehicles[2].armed = true;
        team.step(&mut f, stream + 1.5);
        assert_eq!(f.phase(), MissionPhase::Arming);
        team.armed(true);
        let g = team.step(&mut f, stream + 2.0);
        assert_eq!(f.phase(), MissionPhase::Takeoff);
        let Motion::Move(u) = g.motion else {
            panic!("{:?}", g.motion)
        };
        assert!(u.iter().all(|v| v.z > 0.0), "up from the floor: {u:?}");
        assert_eq!(leg_of(&f).to_m, f.geometry().pretension_m);
    }

    #[test]
    fn arming_that_times_out_disarms_and_fails() {
        let mut team = Team::on_the_floor();
        let mut f = team.flight(0.0);
        let g = &team.config.mission.ground;
        let limit = g.stream_before_offboard_s + g.arming_timeout_s;
        team.step(&mut f, 1.5);
        team.vehicles[0].mode = Some(Px4Mode::Offboard);
        team.step(&mut f, limit + 0.1);
        assert_eq!(f.phase(), MissionPhase::Disarm);
        assert_eq!(
            f.ending_reason(),
            Some(&HoldReason::Preflight(PreflightFailure::NotInOffboard {
                vehicles: vec![1, 2]
            }))
        );
        // Nobody armed: over at once, failed.
        team.step(&mut f, limit + 0.2);
        assert_eq!(f.phase(), MissionPhase::Failed);
        // Armed but not all: NotArmed.
        let mut team = Team::on_the_floor();
        let mut f = team.flight(0.0);
        team.step(&mut f, 1.5);
        team.modes(Px4Mode::Offboard);
        team.step(&mut f, 2.0);
        team.vehicles[1].armed = true;
        team.step(&mut f, limit + 0.1);
        assert_eq!(
            f.ending_reason(),
            Some(&HoldReason::Preflight(PreflightFailure::NotArmed {
                vehicles: vec![0, 2]
            }))
        );
        let g = team.step(&mut f, limit + 0.2);
        assert_eq!(g.requests, vec![Request::Disarm(1)]);
    }

    #[test]
    fn takeoff_hovers_until_every_hover_thrust_is_estimated_then_tensions() {
        let mut team = Team::on_the_floor();
        let mut f = taking_off(&mut team);
        team.at_leg_end(&f);
        let g = team.settle(&mut f);
        assert!(g.calibrate, "hovering with slack cables: calibrating");
        assert_eq!(g.cables, Cables::Slack);
        assert_eq!(f.phase(), MissionPhase::Takeoff);
        team.calibrated = [true, true, false];
        team.step(&mut f, 30.0);
        assert_eq!(f.phase(), MissionPhase::Takeoff);
        team.calibrated = [true; 3];
        let g = team.step(&mut f, 31.0);
        assert_eq!(f.phase(), MissionPhase::Tension);
        assert_eq!(g.cables, Cables::Floor);
        assert!(!g.calibrate);
        assert_eq!(leg_of(&f).to_m, f.geometry().taut_m);
    }

    #[test]
    fn a_takeoff_without_hover_estimates_lands_back_where_it_took_off() {
        let mut team = Team::on_the_floor();
        let mut f = taking_off(&mut team);
        team.at_leg_end(&f);
        team.settle(&mut f);
        let Stage::Takeoff {
            hover_since_s: Some(since),
            ..
        } = *f.stage()
        else {
            panic!("{:?}", f.stage())
        };
        team.calibrated = [true, false, true];
        team.step(
            &mut f,
            since + team.config.mission.ground.calibration_timeout_s + 0.1,
        );
        assert_eq!(f.phase(), MissionPhase::Landing);
        assert_eq!(
            reason(&f),
            Some(FailsafeReason::CalibrationTimeout { vehicles: vec![1] })
        );
        let sink = team.config.mission.ground.landing_sink_m;
        let home = f.geometry().takeoff_m;
        for (to, from) in leg_of(&f).to_m.iter().zip(&home) {
            assert!((to - (from - Vec3::z() * sink)).norm() < 1e-12);
        }
    }

    #[test]
    fn a_takeoff_leg_that_never_arrives_times_out_into_landing() {
        let mut team = Team::on_the_floor();
        let mut f = taking_off(&mut team);
        let leg = leg_of(&f);
        let late = leg.start_s + leg.duration_s + team.config.mission.ground.leg_timeout_s + 0.1;
        team.step(&mut f, late);
        assert_eq!(f.phase(), MissionPhase::Landing);
        assert!(matches!(
            reason(&f),
            Some(FailsafeReason::LegTimeout {
                phase: MissionPhase::Takeoff,
                ..
            })
        ));
    }

    #[test]
    fn tension_then_lift_detected_in_motion_capture_then_climb_to_the_start() {
        let mut team = Team::on_the_floor();
        let taut = team.geometry().unwrap().taut_m;
        let leg = leg_to(&team, taut, 0.0);
        let mut f = in_stage(&mut team, Stage::Tension { leg });
        team.at_leg_end(&f);
        team.settle(&mut f);
        assert_eq!(f.phase(), MissionPhase::Lift);
        let h = team.config.mission.ground.lift_height_m;
        assert!((leg_of(&f).to_m[0].z - taut[0].z - h).abs() < 1e-12);
        team.at_leg_end(&f);
        // The payload lifted, for the persistence.
        team.payload_up(2.0 * team.config.mission.ground.lift_detect_m);
        let t0 = leg_end(&f);
        team.step(&mut f, t0);
        team.step(&mut f, t0 + 2.0);
        assert_eq!(f.phase(), MissionPhase::Climb);
        assert_eq!(f.stage().cables(), Cables::Hanging);
        let (start, _) = team.plan_start();
        assert_eq!(leg_of(&f).to_m, start);
        team.at_leg_end(&f);
        let g = team.settle(&mut f);
        assert_eq!(f.phase(), MissionPhase::Following);
        assert_eq!(g.motion, Motion::Follow);
        assert!(f.ending_reason().is_none());
    }

    #[test]
    fn a_lift_that_leaves_the_payload_on_the_floor_sets_it_down_again() {
        let mut team = Team::on_the_floor();
        let leg = leg_to(&team, team.q, 0.0);
        let mut f = in_stage(&mut team, Stage::Lift { leg });
        team.settle(&mut f);
        assert_eq!(f.phase(), MissionPhase::SetDown);
        assert!(matches!(
            reason(&f),
            Some(FailsafeReason::PayloadNotDetected {
                phase: MissionPhase::Lift,
                ..
            })
        ));
    }

    #[test]
    fn the_end_of_the_plan_descends_sets_down_releases_lands_and_disarms() {
        let mut team = Team::on_the_floor();
        let mut f = in_stage(&mut team, Stage::Following);
        let (start, start_pose) = team.plan_start();
        team.q = start;
        team.pose = start_pose;
        f.finish_following(&team.obs(100.0), start_pose.position_m);
        assert_eq!(f.phase(), MissionPhase::Descend);
        let g = &team.config.mission.ground;
        let (lift_h, detect, drop) = (g.lift_height_m, g.set_down_detect_m, g.pretension_drop_m);
        // Down to lift_height above the taut configuration over the payload level on the
        // floor at the last waypoint.
        let to = assert_descends_over_taut(&f, lift_h);
        assert!((start[0].z - to[0].z - (1.0 - lift_h)).abs() < 1e-9);
        team.at_leg_end(&f);
        team.payload_up(lift_h);
        team.settle(&mut f);
        assert_eq!(f.phase(), MissionPhase::SetDown);
        assert_eq!(f.stage().cables(), Cables::Floor);
        let to = leg_of(&f).to_m;
        assert!((start[0].z - to[0].z - (1.0 + drop)).abs() < 1e-9);
        // Down before the leg's end (for the persistence): released from where the team is.
        team.q = shifted(&team.q, -Vec3::z() * 0.5);
        team.payload_up(0.5 * detect);
        let t = leg_of(&f).start_s + 0.1;
        team.step(&mut f, t);
        team.step(&mut f, t + 2.0);
        assert_eq!(f.phase(), MissionPhase::Release);
        // Along each cable towards its attachment point by the drop.
        let p = team.payload.attachments_world(&team.pose);
        for (i, p) in p.iter().enumerate() {
            let to = leg_of(&f).to_m[i];
            let (before, after) = ((team.q[i] - p).norm(), (to - p).norm());
            assert!((before - after - drop).abs() < 1e-9, "{i}");
        }
        team.at_leg_end(&f);
        team.settle(&mut f);
        assert_eq!(f.phase(), MissionPhase::Landing);
        assert_eq!(f.stage().cables(), Cables::Slack);
        // Onto the floor at the landing layout: every spot off the plate, within reach.
        let to = leg_of(&f).to_m;
        let p = team.payload.attachments_world(&team.pose);
        for i in 0..3 {
            let l = team.payload.cable_lengths_m()[i];
            let flat = Vec3::new(to[i].x - p[i].x, to[i].y - p[i].y, 0.0).norm();
            assert!(
                flat < l && flat > 0.1,
                "spot {i} {flat} m from its attachment"
            );
        }
        // Still above the floor: landing goes on.
        let t = leg_end(&f);
        team.step(&mut f, t);
        assert_eq!(f.phase(), MissionPhase::Landing);
        team.q = [0, 1, 2].map(|i| Vec3::new(to[i].x, to[i].y, f.geometry().takeoff_m[i].z));
        let g = team.step(&mut f, t + 0.1);
        assert_eq!(f.phase(), MissionPhase::Disarm);
        assert_eq!(g.motion, Motion::Idle);
        // Vehicle 2's land detector still says landing: not asked yet.
        team.vehicles[1].landed_state = Some(crate::gateway::registry::LandedState::Landing);
        let g = team.step(&mut f, t + 0.15);
        assert_eq!(g.requests, vec![Request::Disarm(0), Request::Disarm(2)]);
        team.vehicles[1].landed_state = Some(crate::gateway::registry::LandedState::OnGround);
        let g = team.step(&mut f, t + 0.2);
        assert_eq!(g.requests, vec![Request::Disarm(1)]);
        // Asked again only after DISARM_RETRY_S.
        assert!(team.step(&mut f, t + 0.3).requests.is_empty());
        team.vehicles[0].armed = false;
        let g = team.step(&mut f, t + 0.15 + DISARM_RETRY_S);
        assert_eq!(g.requests, vec![Request::Disarm(2)]);
        team.armed(false);
        team.step(&mut f, t + 2.0);
        assert_eq!(f.phase(), MissionPhase::Completed);
        assert!(f.ending_reason().is_none());
    }

    #[test]
    fn a_release_ends_when_every_cable_is_slack_or_its_time_ran_out() {
        let mut team = Team::on_the_floor();
        let p = team.payload.attachments_world(&team.pose);
        let l = *team.payload.cable_lengths_m();
        // Taut over the resting payload, releasing towards slack.
        team.q = [0, 1, 2].map(|i| p[i] + Vec3::z() * l[i]);
        let to = [0, 1, 2].map(|i| p[i] + Vec3::z() * (l[i] - 0.15));
        let leg = leg_to(&team, to, 0.0);
        let mut f = in_stage(&mut team, Stage::Release { leg });
        // Still taut at the schedule's end: on.
        let t = leg_end(&f);
        team.step(&mut f, t);
        assert_eq!(f.phase(), MissionPhase::Release);
        // Slack (though short of the leg's end): landing.
        team.q = [0, 1, 2].map(|i| p[i] + Vec3::z() * (l[i] - 0.05));
        team.step(&mut f, t + 0.1);
        assert_eq!(f.phase(), MissionPhase::Landing);
        assert!(f.ending_reason().is_none());
        // Never slack, never there: landing at the timeout, and no fault.
        team.q = [0, 1, 2].map(|i| p[i] + Vec3::z() * l[i]);
        let mut f = in_stage(&mut team, Stage::Release { leg });
        let late = leg_end(&f) + team.config.mission.ground.leg_timeout_s + 0.1;
        team.step(&mut f, late);
        assert_eq!(f.phase(), MissionPhase::Landing);
        assert!(f.ending_reason().is_none());
    }

    #[test]
    fn a_set_down_that_never_touches_holds_and_a_disarm_that_never_comes_is_a_failsafe() {
        let mut team = Team::on_the_floor();
        team.payload_up(0.5);
        let leg = leg_to(&team, team.q, 0.0);
        let mut f = in_stage(&mut team, Stage::SetDown { leg });
        team.settle(&mut f);
        assert_eq!(f.phase(), MissionPhase::Holding);
        assert!(matches!(
            reason(&f),
            Some(FailsafeReason::PayloadNotDetected {
                phase: MissionPhase::SetDown,
                ..
            })
        ));
        // Resumed: the descent again.
        assert_eq!(f.resume(&team.obs(10.0)), Ok(()));
        assert_eq!(f.phase(), MissionPhase::Descend);
        // Disarm refused for good.
        let mut f = in_stage(&mut team, disarming());
        team.vehicles[0].armed = false;
        team.step(&mut f, team.config.mission.ground.disarm_timeout_s + 0.1);
        assert_eq!(f.phase(), MissionPhase::Failsafe);
        assert_eq!(
            reason(&f),
            Some(FailsafeReason::DisarmTimeout {
                vehicles: vec![1, 2]
            })
        );
    }

    #[test]
    fn aborts_per_phase() {
        let mut team = Team::on_the_floor();
        let q = team.q;
        let leg = leg_to(&team, q, 0.0);
        let cases = [
            (
                Stage::Takeoff {
                    leg,
                    hover_since_s: None,
                },
                MissionPhase::Landing,
            ),
            (Stage::Tension { leg }, MissionPhase::Landing),
            (Stage::Lift { leg }, MissionPhase::SetDown),
            (Stage::Climb { leg }, MissionPhase::Holding),
            (Stage::Following, MissionPhase::Holding),
            (Stage::Descend { leg }, MissionPhase::Holding),
            (Stage::SetDown { leg }, MissionPhase::SetDown),
            (Stage::Release { leg }, MissionPhase::Release),
            (Stage::Landing { leg }, MissionPhase::Landing),
            (disarming(), MissionPhase::Disarm),
        ];
        for (stage, then) in cases {
            let from = stage.phase();
            let mut f = in_stage(&mut team, stage);
            f.abort(&team.obs(1.0));
            assert_eq!(f.phase(), then, "abort in {from}");
            assert_eq!(f.ending_reason(), Some(&HoldReason::Aborted), "{from}");
            assert_eq!(f.take_reason(), Some(HoldReason::Aborted));
        }
        // On the floor while arming: disarm, and the mission ends aborted.
        let mut f = team.flight(0.0);
        team.armed(false);
        f.abort(&team.obs(1.0));
        assert_eq!(f.phase(), MissionPhase::Disarm);
        team.step(&mut f, 1.1);
        assert_eq!(f.phase(), MissionPhase::Aborted);
        // Done: nothing more.
        f.abort(&team.obs(2.0));
        assert_eq!(f.phase(), MissionPhase::Aborted);
    }

    #[test]
    fn a_hold_in_the_air_resumes_or_sets_down_and_lands_on_the_operators_word() {
        let mut team = Team::on_the_floor();
        let mut f = in_stage(&mut team, Stage::Following);
        assert_eq!(f.resume(&team.obs(0.0)), Err(HoldRefusal::NotHolding));
        assert_eq!(f.land(&team.obs(0.0)), Err(HoldRefusal::NotHolding));
        f.fault(
            &team.obs(1.0),
            FailsafeReason::ConeMargin {
                margin: Some(-0.2),
                min_margin: -0.05,
            },
        );
        assert_eq!(f.phase(), MissionPhase::Holding);
        let g = team.step(&mut f, 2.0);
        let Motion::Move(u) = g.motion else {
            panic!("{:?}", g.motion)
        };
        assert!(u.iter().all(|v| v.norm() < 1e-12), "holds where it is");
        assert_eq!(g.cables, Cables::Hanging);
        assert_eq!(f.resume(&team.obs(3.0)), Ok(()));
        assert_eq!(f.phase(), MissionPhase::Following);
        assert!(f.ending_reason().is_none(), "resumed: completes again");
        // Held from the climb: resumes the climb; or lands.
        let leg = leg_to(&team, team.q, 0.0);
        let mut f = in_stage(&mut team, Stage::Climb { leg });
        f.abort(&team.obs(1.0));
        assert_eq!(f.phase(), MissionPhase::Holding);
        assert_eq!(f.land(&team.obs(2.0)), Ok(()));
        assert_eq!(f.phase(), MissionPhase::Descend);
        assert_eq!(f.ending_reason(), Some(&HoldReason::Aborted));
    }

    #[test]
    fn a_low_battery_sets_the_payload_down_and_lands() {
        let mut team = Team::on_the_floor();
        team.config.mission.min_battery_pct = 20.0;
        let mut f = in_stage(&mut team, Stage::Following);
        team.step(&mut f, 1.0);
        assert_eq!(f.phase(), MissionPhase::Following);
        team.vehicles[2].battery_percent = Some(15.0);
        team.payload_up(1.0);
        team.step(&mut f, 2.0);
        assert_eq!(f.phase(), MissionPhase::Descend);
        assert_eq!(
            reason(&f),
            Some(FailsafeReason::LowBattery(LowBattery {
                vehicle: 2,
                percent: 15.0,
                min_pct: 20.0
            }))
        );
        // Once: the descent is not restarted at every step.
        let leg = leg_of(&f);
        team.step(&mut f, 3.0);
        assert_eq!(leg_of(&f), leg);
        // Holding: set down and land rather than wait.
        let leg = leg_to(&team, team.q, 0.0);
        let mut f = in_stage(
            &mut team,
            Stage::Holding {
                reason: HoldReason::Aborted,
                hold: leg,
                resume: Resume::Following,
                told_hold: [false; 3],
                rejoin: None,
            },
        );
        team.step(&mut f, 1.0);
        assert_eq!(f.phase(), MissionPhase::Descend);
        // Lifting: set down.
        let mut f = in_stage(&mut team, Stage::Lift { leg });
        team.step(&mut f, 1.0);
        assert_eq!(f.phase(), MissionPhase::SetDown);
    }

    /// The three faults no stage flies through, on vehicle 2 (team index 1) or its body.
    #[derive(Debug, Clone, Copy, PartialEq)]
    enum Unflyable {
        Lost,
        LeftOffboard,
        Stale,
    }

    impl Team {
        /// Vehicle 2 lost, out of OFFBOARD (in HOLD), or its body unseen.
        fn break_(&mut self, fault: Unflyable) {
            match fault {
                Unflyable::Lost => self.vehicles[1].link = LinkState::Lost,
                Unflyable::LeftOffboard => self.vehicles[1].mode = Some(Px4Mode::Hold),
                Unflyable::Stale => self.stale = vec![Body::Robot(1)],
            }
        }

        /// Every fault cleared: vehicle 2 back in OFFBOARD, its body seen.
        fn mend(&mut self) {
            self.vehicles[1].link = LinkState::Connected;
            self.vehicles[1].mode = Some(Px4Mode::Offboard);
            self.stale.clear();
        }
    }

    fn expected_reason(fault: Unflyable) -> FailsafeReason {
        match fault {
            Unflyable::Lost => FailsafeReason::VehicleLost { vehicle: 1 },
            Unflyable::LeftOffboard => FailsafeReason::LeftOffboard {
                vehicle: 1,
                mode: Some(Px4Mode::Hold),
            },
            Unflyable::Stale => FailsafeReason::MotionCaptureLost {
                bodies: vec![Body::Robot(1)],
            },
        }
    }

    /// A reaction as the table test states it: the phase after, the resume when holding, and
    /// whether vehicle 2 is told to LAND.
    type Reaction = (MissionPhase, Option<Resume>, bool);

    /// What a hold resumes to, and why it holds.
    fn resume_of(f: &GroundFlight) -> (Resume, HoldReason) {
        match f.stage() {
            Stage::Holding { resume, reason, .. } => (*resume, reason.clone()),
            s => panic!("not holding: {s:?}"),
        }
    }

    #[test]
    fn faults_no_stage_flies_through_per_stage() {
        use MissionPhase as P;
        use Unflyable::*;
        let team = Team::on_the_floor();
        // A leg still under way at the steps below (5 s long).
        let leg = leg_to(&team, shifted(&team.q, Vec3::z()), 0.0);
        // (stage, fault, (phase after, resume when holding, vehicle 2 told to LAND))
        let hold = |r| (P::Holding, Some(r), false);
        let cases: Vec<(Stage, Unflyable, Reaction)> = vec![
            (
                Stage::Takeoff {
                    leg,
                    hover_since_s: None,
                },
                Lost,
                (P::Landing, None, false),
            ),
            (
                Stage::Takeoff {
                    leg,
                    hover_since_s: None,
                },
                LeftOffboard,
                (P::Landing, None, true),
            ),
            (
                Stage::Takeoff {
                    leg,
                    hover_since_s: None,
                },
                Stale,
                hold(Resume::Takeoff),
            ),
            (Stage::Tension { leg }, Lost, (P::Landing, None, false)),
            (
                Stage::Tension { leg },
                LeftOffboard,
                (P::Landing, None, true),
            ),
            (Stage::Tension { leg }, Stale, hold(Resume::Takeoff)),
            (Stage::Lift { leg }, Lost, hold(Resume::Lift)),
            (Stage::Lift { leg }, LeftOffboard, hold(Resume::Lift)),
            (Stage::Lift { leg }, Stale, hold(Resume::Lift)),
            (Stage::Climb { leg }, Lost, hold(Resume::Climb)),
            (Stage::Following, LeftOffboard, hold(Resume::Following)),
            (Stage::Following, Stale, hold(Resume::Following)),
            (Stage::Descend { leg }, Lost, hold(Resume::Descend)),
            (Stage::SetDown { leg }, LeftOffboard, hold(Resume::Descend)),
            (Stage::Release { leg }, Lost, (P::Release, None, false)),
            (Stage::Release { leg }, Stale, hold(Resume::Landing)),
            (
                Stage::Landing { leg },
                LeftOffboard,
                (P::Landing, None, true),
            ),
            (Stage::Landing { leg }, Stale, hold(Resume::Landing)),
        ];
        for (stage, fault, (phase, resume, told_land)) in cases {
            let from = stage.phase();
            let mut team = Team::on_the_floor();
            let mut f = in_stage(&mut team, stage);
            team.break_(fault);
            let g = team.step(&mut f, 1.0);
            assert_eq!(f.phase(), phase, "{fault:?} in {from}");
            if let Some(r) = resume {
                let why = HoldReason::Failsafe(expected_reason(fault));
                assert_eq!(resume_of(&f), (r, why), "{fault:?} in {from}");
            }
            assert_eq!(
                g.requests.contains(&Request::Land(1)),
                told_land,
                "{fault:?} in {from}: {:?}",
                g.requests
            );
            assert_eq!(
                reason(&f),
                Some(expected_reason(fault)),
                "{fault:?} in {from}"
            );
            // While the fault stands nothing more happens, and LAND is asked once.
            let g = team.step(&mut f, 1.05);
            assert_eq!(f.phase(), phase, "{fault:?} in {from}, next step");
            assert!(
                !g.requests.contains(&Request::Land(1)),
                "{fault:?} in {from}"
            );
        }
    }

    #[test]
    fn on_the_floor_a_lost_vehicle_or_stale_motion_capture_fails_the_arming() {
        for fault in [Unflyable::Lost, Unflyable::Stale] {
            let mut team = Team::on_the_floor();
            let mut f = team.flight(0.0);
            team.step(&mut f, 0.5);
            team.vehicles[0].armed = true;
            team.break_(fault);
            team.step(&mut f, 1.0);
            assert_eq!(f.phase(), MissionPhase::Disarm, "{fault:?}");
            team.step(&mut f, 1.05);
            assert_eq!(
                f.phase(),
                MissionPhase::Disarm,
                "{fault:?}: vehicle 1 armed"
            );
            team.armed(false);
            team.step(&mut f, 1.1);
            assert_eq!(f.phase(), MissionPhase::Failed, "{fault:?}");
            assert_eq!(reason(&f), Some(expected_reason(fault)));
        }
        // Out of OFFBOARD on the floor is not a fault: arming asks for it.
        let mut team = Team::on_the_floor();
        let mut f = team.flight(0.0);
        team.step(&mut f, 0.5);
        assert_eq!(f.phase(), MissionPhase::Arming);
        // Disarming on the floor carries on with a vehicle lost.
        let mut f = in_stage(&mut team, disarming());
        team.break_(Unflyable::Lost);
        team.armed(false);
        team.step(&mut f, 0.5);
        assert_eq!(f.phase(), MissionPhase::Completed);
    }

    #[test]
    fn a_hold_on_a_lost_vehicle_or_stale_motion_capture_refuses_the_operator_until_it_clears() {
        for fault in [Unflyable::Lost, Unflyable::Stale] {
            let mut team = Team::on_the_floor();
            let mut f = in_stage(&mut team, Stage::Following);
            team.break_(fault);
            let g = team.step(&mut f, 1.0);
            assert_eq!(f.phase(), MissionPhase::Holding, "{fault:?}");
            // Held on the last measured pose: zero velocity at the hold point.
            let Motion::Move(u) = g.motion else {
                panic!("{:?}", g.motion)
            };
            assert!(u.iter().all(|v| v.norm() < 1e-12), "{u:?}");
            let refused = Err(HoldRefusal::FaultStands(expected_reason(fault)));
            assert_eq!(f.resume(&team.obs(2.0)), refused, "{fault:?}");
            assert_eq!(f.land(&team.obs(2.0)), refused, "{fault:?}");
            // Cleared: no automatic resume.
            team.mend();
            team.step(&mut f, 3.0);
            assert_eq!(f.phase(), MissionPhase::Holding, "{fault:?} cleared");
            assert_eq!(f.resume(&team.obs(4.0)), Ok(()), "{fault:?}");
            assert_eq!(f.phase(), MissionPhase::Following);
            assert!(f.ending_reason().is_none(), "resumed: completes again");
            // Or landed: set down first.
            let leg = leg_to(&team, team.q, 0.0);
            let mut f = in_stage(&mut team, Stage::Climb { leg });
            team.break_(fault);
            team.step(&mut f, 1.0);
            team.mend();
            assert_eq!(f.land(&team.obs(2.0)), Ok(()), "{fault:?}");
            assert_eq!(f.phase(), MissionPhase::Descend);
            assert_eq!(reason(&f), Some(expected_reason(fault)), "ends a failsafe");
        }
    }

    #[test]
    fn a_low_battery_while_held_on_a_lost_vehicle_lands_once_the_team_can_be_flown() {
        let mut team = Team::on_the_floor();
        team.config.mission.min_battery_pct = 20.0;
        let mut f = in_stage(&mut team, Stage::Following);
        team.break_(Unflyable::Lost);
        team.step(&mut f, 1.0);
        assert_eq!(f.phase(), MissionPhase::Holding);
        team.vehicles[2].battery_percent = Some(15.0);
        team.step(&mut f, 2.0);
        assert_eq!(f.phase(), MissionPhase::Holding, "cannot be flown yet");
        team.mend();
        team.step(&mut f, 3.0);
        assert_eq!(
            f.phase(),
            MissionPhase::Descend,
            "the land choice, taken now"
        );
        assert_eq!(
            reason(&f),
            Some(expected_reason(Unflyable::Lost)),
            "the first reason ends the mission"
        );
        // A low battery after an abort's hold: set down and land rather than wait.
        let mut team = Team::on_the_floor();
        team.config.mission.min_battery_pct = 20.0;
        let mut f = in_stage(&mut team, Stage::Following);
        f.abort(&team.obs(1.0));
        assert_eq!(f.phase(), MissionPhase::Holding);
        team.vehicles[0].battery_percent = Some(10.0);
        team.step(&mut f, 2.0);
        assert_eq!(f.phase(), MissionPhase::Descend);
        assert_eq!(f.ending_reason(), Some(&HoldReason::Aborted));
    }

    #[test]
    fn a_vehicle_out_of_offboard_is_told_to_hold_then_brought_back_on_the_operators_word() {
        let mut team = Team::on_the_floor();
        let mut f = in_stage(&mut team, Stage::Following);
        team.break_(Unflyable::LeftOffboard);
        let g = team.step(&mut f, 1.0);
        assert_eq!(f.phase(), MissionPhase::Holding);
        assert_eq!(g.requests, vec![Request::Hold(1)]);
        assert_eq!(g.streams, [true, false, true], "no setpoints to vehicle 2");
        // Once per hold.
        assert!(team.step(&mut f, 1.05).requests.is_empty());
        // The operator lands: setpoints to every vehicle, OFFBOARD asked after the stream.
        assert_eq!(f.land(&team.obs(2.0)), Ok(()));
        assert_eq!(f.phase(), MissionPhase::Holding, "waits for vehicle 2");
        let stream = team.config.mission.ground.stream_before_offboard_s;
        let g = team.step(&mut f, 2.0 + 0.5 * stream);
        assert!(g.requests.is_empty(), "{:?}", g.requests);
        assert_eq!(g.streams, [true; 3]);
        let g = team.step(&mut f, 2.0 + stream);
        assert_eq!(g.requests, vec![Request::Offboard(1)]);
        assert!(team.step(&mut f, 2.0 + stream + 0.5).requests.is_empty());
        let g = team.step(&mut f, 2.0 + stream + REJOIN_RETRY_S);
        assert_eq!(g.requests, vec![Request::Offboard(1)]);
        // Back: the choice is carried out.
        team.mend();
        team.step(&mut f, 2.0 + stream + 1.5);
        assert_eq!(f.phase(), MissionPhase::Descend);
        assert_eq!(
            reason(&f),
            Some(expected_reason(Unflyable::LeftOffboard)),
            "ends a failsafe"
        );

        // A vehicle that never comes back: the choice is dropped, the team holds on.
        let mut f = in_stage(&mut team, Stage::Following);
        team.break_(Unflyable::LeftOffboard);
        team.step(&mut f, 1.0);
        assert_eq!(f.resume(&team.obs(2.0)), Ok(()));
        let late = 2.0 + stream + team.config.mission.ground.arming_timeout_s + 0.1;
        team.step(&mut f, late);
        assert!(matches!(f.stage(), Stage::Holding { rejoin: None, .. }));
        let g = team.step(&mut f, late + 0.05);
        assert_eq!(g.requests, vec![Request::Hold(1)], "told to hold again");
        assert_eq!(g.streams, [true, false, true]);

        // Another vehicle lost while waiting (vehicle 2 still out of OFFBOARD, the first
        // fault found): the choice is dropped, and not taken when vehicle 2 comes back.
        let mut f = in_stage(&mut team, Stage::Following);
        team.break_(Unflyable::LeftOffboard);
        team.step(&mut f, 1.0);
        assert_eq!(f.phase(), MissionPhase::Holding);
        assert_eq!(f.land(&team.obs(2.0)), Ok(()));
        team.vehicles[2].link = LinkState::Lost;
        team.step(&mut f, 2.1);
        assert!(matches!(f.stage(), Stage::Holding { rejoin: None, .. }));
        team.mend();
        team.step(&mut f, 2.2);
        assert_eq!(f.phase(), MissionPhase::Holding, "no automatic landing");
        team.vehicles[2].link = LinkState::Connected;
        team.step(&mut f, 2.3);
        assert_eq!(f.phase(), MissionPhase::Holding, "no automatic landing");
    }
}
