//! The ground-start preflight's PX4 parameters and estimator health in lockstep (issue 11):
//! the simulator's `--scenario ground` answers PARAM_REQUEST_READ and streams
//! ESTIMATOR_STATUS as PX4 does, and the ground station refuses to arm a team with one vehicle
//! whose EKF2_HGT_REF an operator set to GNSS, one whose vehicles never receive motion capture
//! (no horizontal position in ESTIMATOR_STATUS), and one whose vehicles never hear the
//! parameter reads. Each fails in `preflight` with its typed reason, and nobody arms.

#[path = "common/lockstep.rs"]
mod lockstep;

use firmware_sim::autopilot::params::Param;
use lockstep::{Lockstep, lab_sim, phases, plan_example, thrust_priors};
use mavlink::dialects::common::{MavMessage, MavParamType, PARAM_SET_DATA};
use skyhook::config::Config;
use skyhook::gateway::health::EstimatorFlag;
use skyhook::gateway::mission::{MissionPhase, MissionStatus};
use skyhook::gateway::outcome::{HoldReason, PreflightFailure};
use skyhook::gateway::params::{Expectation, LabParam, ParamValue, decode_param_id};
use skyhook::link::codec::Encoder;
use skyhook::link::tlog::read_tlog_file;
use skyhook::planning::Metric;

/// ODOMETRY's message id (the station's vision to the vehicles).
const ODOMETRY: u32 = 331;
/// PARAM_REQUEST_READ's message id.
const PARAM_REQUEST_READ: u32 = 20;

/// The lab on the floor in lockstep, the vehicles never receiving the message ids `dropped`
/// from the station, connected.
fn ground(name: &str, dropped: &[u32]) -> Lockstep {
    let dir = std::env::temp_dir().join(format!("skyhook-{name}-{}", std::process::id()));
    let mut ls = Lockstep::from_ground(Config::default(), lab_sim(), &dir.display().to_string())
        .expect("the lockstep loop starts");
    ls.uplink_dropped = dropped.to_vec();
    ls.connect(5.0).expect("the links come up");
    ls
}

/// Starts the circle and runs until the mission is over (at most 20 s): it must fail in
/// preflight, and nothing may arm.
fn fails_in_preflight(ls: &mut Lockstep) -> MissionStatus {
    let plan = plan_example(&Config::default(), "circle", Metric::Distance);
    ls.station.start_mission("preflight".into(), plan).unwrap();
    let mut armed = false;
    ls.run(20.0, |l| {
        armed |= (0..3).any(|i| l.sim.autopilot(i).status().armed);
        l.station.mission_active()
    });
    let m = ls.station.mission().expect("a mission");
    assert_eq!(m.phase, MissionPhase::Failed, "{m:#?}");
    assert!(!armed, "a vehicle armed");
    assert_eq!(phases(&m), [MissionPhase::Preflight, MissionPhase::Failed]);
    println!("{}", m.hold_reason.as_ref().unwrap());
    m
}

#[test]
fn a_vehicle_with_gnss_height_fails_preflight_naming_it() {
    let mut ls = ground("hgt-ref", &[]);
    // An operator sets vehicle 2's EKF2_HGT_REF to GNSS (1), as QGroundControl would:
    // PARAM_SET from a ground station, INT32 byte-wise.
    let mut qgc = Encoder::new(255, 190);
    let set = MavMessage::PARAM_SET(PARAM_SET_DATA {
        param_value: f32::from_bits(1),
        target_system: 2,
        target_component: 1,
        param_id: "EKF2_HGT_REF".into(),
        param_type: MavParamType::MAV_PARAM_TYPE_INT32,
    });
    ls.sim.handle_datagram(1, &qgc.encode(&set));
    let started_s = ls.sim.time_s();
    let m = fails_in_preflight(&mut ls);
    let Some(HoldReason::Preflight(PreflightFailure::ParameterWrong(w))) = &m.hold_reason else {
        panic!("{:?}", m.hold_reason);
    };
    assert_eq!(w.vehicle, 1);
    assert_eq!(w.param, LabParam::Ekf2HgtRef);
    assert_eq!(w.value, ParamValue::Int(1));
    assert_eq!(w.expected, Expectation::OneOf { values: vec![3] });
    // A wrong value fails at once: it will not change by waiting.
    let failed_s = m.events.last().unwrap().t_s;
    assert!(
        failed_s - started_s < 1.0,
        "failed {failed_s} s, started {started_s} s"
    );
    // The other vehicles' parameters as the lab sets them, read again for this mission.
    let vehicles = ls.station.vehicles();
    for i in [0, 2] {
        assert_eq!(
            vehicles[i].params.get(LabParam::Ekf2HgtRef),
            Some(ParamValue::Int(3))
        );
        assert_eq!(
            vehicles[i].params.get(LabParam::ComRcInMode),
            Some(ParamValue::Int(4))
        );
        assert!(
            vehicles[i]
                .params
                .read
                .iter()
                .all(|r| r.read_s >= started_s)
        );
    }
    // The reads are in the mission's tlog: requests by name to the vehicle, its answer.
    let records = read_tlog_file(m.tlog.expect("a tlog"), 0).expect("the tlog parses");
    let (mut asked, mut answered) = (false, false);
    for r in &records {
        match &r.message {
            MavMessage::PARAM_REQUEST_READ(q) if q.target_system == 2 => {
                assert_eq!(q.param_index, -1);
                asked |= decode_param_id(&q.param_id) == Some("EKF2_HGT_REF");
            }
            MavMessage::PARAM_VALUE(v) if r.system_id == 2 => {
                answered |= decode_param_id(&v.param_id) == Some("EKF2_HGT_REF")
                    && v.param_value.to_bits() == 1;
            }
            _ => {}
        }
    }
    assert!(asked && answered, "asked {asked}, answered {answered}");
}

#[test]
fn vehicles_without_vision_have_no_position_and_fail_preflight() {
    let mut ls = ground("no-vision", &[ODOMETRY]);
    let m = fails_in_preflight(&mut ls);
    let Some(HoldReason::Preflight(PreflightFailure::EstimatorUnhealthy {
        vehicle, missing, ..
    })) = &m.hold_reason
    else {
        panic!("{:?}", m.hold_reason);
    };
    assert_eq!(*vehicle, 0);
    assert!(missing.contains(&EstimatorFlag::PosHorizRel), "{missing:?}");
    // Every parameter was read: only the estimator held it back.
    for v in ls.station.vehicles() {
        assert!(v.params.unread().is_empty(), "{:?}", v.params);
    }
}

#[test]
fn vehicles_that_never_hear_the_reads_fail_preflight_with_the_unread_parameters() {
    let mut ls = ground("params-unheard", &[PARAM_REQUEST_READ]);
    let m = fails_in_preflight(&mut ls);
    assert_eq!(
        m.hold_reason,
        Some(HoldReason::Preflight(PreflightFailure::ParameterUnread {
            vehicle: 0,
            params: LabParam::ALL.to_vec(),
        }))
    );
}

#[test]
fn each_vehicles_thrust_prior_comes_from_its_own_parameters() {
    let mut ls = ground("thrust-prior", &[]);
    // Vehicle 3's PX4 compensates the motors' whole curve (THR_MDL_FAC = k): the station must
    // see its thrust as linear; the others keep THR_MDL_FAC = 0 and the motors' curve.
    let motors = Config::default().mission.ground.thrust_curve_prior;
    let mut qgc = Encoder::new(255, 190);
    let set = MavMessage::PARAM_SET(PARAM_SET_DATA {
        param_value: motors as f32,
        target_system: 3,
        target_component: 1,
        param_id: "THR_MDL_FAC".into(),
        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
    });
    ls.sim.handle_datagram(2, &qgc.encode(&set));
    let plan = plan_example(&Config::default(), "circle", Metric::Distance);
    ls.station.start_mission("prior".into(), plan).unwrap();
    ls.run(5.0, |l| {
        l.station.mission_phase() == Some(MissionPhase::Preflight)
    });
    let m = ls.station.mission().unwrap();
    assert_eq!(m.phase, MissionPhase::Arming, "{:?}", m.hold_reason);
    let priors = thrust_priors(&m);
    assert_eq!(priors.len(), 3, "{priors:?}");
    for (vehicle, hover, factor) in priors {
        let reported = ls
            .sim
            .autopilot(vehicle)
            .params()
            .stored(Param::MpcThrHover);
        assert!(
            (hover - reported).abs() < 1e-6,
            "vehicle {vehicle}: {hover} vs {reported}"
        );
        let want = if vehicle == 2 { 0.0 } else { motors };
        assert!((factor - want).abs() < 1e-12, "vehicle {vehicle}: {factor}");
    }
}
