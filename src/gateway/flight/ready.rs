//! The vehicles' own readiness in a ground-start preflight: the PX4 parameters a lab checks
//! ([`crate::gateway::params`]) and the estimators' health ([`crate::gateway::health`]), over
//! the team. A wrong parameter fails at once (waiting will not change it); unread parameters
//! and an estimator without its solutions keep preflight waiting until its timeout, then fail
//! with that reason. Pure: the time comes in.

use crate::config::Config;
use crate::gateway::health::{EstimatorVerdict, judge_estimator};
use crate::gateway::outcome::PreflightFailure;
use crate::gateway::params::{ParamVerdict, ThrustParams, judge_vehicle};
use crate::gateway::registry::VehicleState;

/// Where the vehicles' readiness stands.
#[derive(Debug, Clone, PartialEq)]
pub enum Readiness {
    /// Every vehicle's parameters good and its estimator healthy: their thrust parameters,
    /// in team order.
    Ready([ThrustParams; 3]),
    /// Not yet: the reason preflight fails with if it stays so until its timeout.
    Waiting(PreflightFailure),
    /// A vehicle's parameter is wrong.
    Failed(PreflightFailure),
}

/// The readiness of the first three `vehicles` at `now_s` (s): parameters judged against
/// `mission.ground.max_offboard_loss_s`, estimator reports older than
/// `network.heartbeat_timeout_s` counted as none.
pub fn vehicles_ready(config: &Config, vehicles: &[VehicleState], now_s: f64) -> Readiness {
    let max_loss_s = config.mission.ground.max_offboard_loss_s;
    let max_age_s = config.network.heartbeat_timeout_s;
    let mut waiting: Option<PreflightFailure> = None;
    let mut thrust = [None; 3];
    for (i, v) in vehicles.iter().enumerate().take(3) {
        match judge_vehicle(i, &v.params, max_loss_s) {
            ParamVerdict::Good(t) => thrust[i] = Some(t),
            ParamVerdict::Wrong(w) => {
                return Readiness::Failed(PreflightFailure::ParameterWrong(w));
            }
            unread @ ParamVerdict::Unread(_) => {
                if waiting.is_none() {
                    waiting = unread.failure(i);
                }
            }
        }
    }
    for (i, v) in vehicles.iter().enumerate().take(3) {
        if let EstimatorVerdict::Unhealthy(f) =
            judge_estimator(i, v.estimator.as_ref(), now_s, max_age_s)
        {
            waiting.get_or_insert(f);
        }
    }
    match (waiting, thrust) {
        (Some(f), _) => Readiness::Waiting(f),
        (None, [Some(a), Some(b), Some(c)]) => Readiness::Ready([a, b, c]),
        // Fewer than three vehicles: the link checks before this one fail preflight.
        (None, _) => Readiness::Waiting(PreflightFailure::NotConnected {
            vehicle: vehicles.len(),
            link: crate::gateway::registry::LinkState::Waiting,
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gateway::health::{EstimatorFlag, EstimatorReport};
    use crate::gateway::params::{LabParam, ParamValue, encode_param_id};
    use mavlink::dialects::common::{EstimatorStatusFlags as E, MavParamType};

    /// Vehicle `i` with every lab parameter as a lab sets it, hover thrust `hover`, and a
    /// healthy estimator reported at t = 10 s.
    fn vehicle(i: usize, hover: f32) -> VehicleState {
        let mut v = VehicleState::new(i, i as u8 + 1);
        let int = |x: i32| (f32::from_bits(x as u32), MavParamType::MAV_PARAM_TYPE_INT32);
        let real = |x: f32| (x, MavParamType::MAV_PARAM_TYPE_REAL32);
        for (p, (value, ty)) in [
            (LabParam::Ekf2EvCtrl, int(15)),
            (LabParam::Ekf2HgtRef, int(3)),
            (LabParam::ComOfLossT, real(1.0)),
            (LabParam::ComOblRcAct, int(5)),
            (LabParam::ComRcInMode, int(4)),
            (LabParam::MpcThrHover, real(hover)),
            (LabParam::ThrMdlFac, real(0.0)),
        ] {
            v.params
                .on_value(&encode_param_id(p.name()), value, ty, 9.0);
        }
        v.estimator = Some(EstimatorReport {
            flags: (E::ESTIMATOR_ATTITUDE | E::ESTIMATOR_POS_HORIZ_REL | E::ESTIMATOR_POS_VERT_ABS)
                .bits(),
            at_s: 10.0,
        });
        v
    }

    fn team() -> Vec<VehicleState> {
        vec![vehicle(0, 0.42), vehicle(1, 0.46), vehicle(2, 0.5)]
    }

    #[test]
    fn a_lab_team_is_ready_with_each_vehicles_hover_thrust() {
        let Readiness::Ready(t) = vehicles_ready(&Config::default(), &team(), 10.5) else {
            panic!("not ready");
        };
        for (t, want) in t.iter().zip([0.42, 0.46, 0.5]) {
            assert!((t.hover_thrust - want).abs() < 1e-6);
            assert_eq!(t.model_factor, 0.0);
        }
    }

    #[test]
    fn a_wrong_parameter_fails_even_while_others_wait() {
        let mut vs = team();
        vs[0].params.clear();
        vs[2].params.on_value(
            &encode_param_id("EKF2_HGT_REF"),
            f32::from_bits(1),
            MavParamType::MAV_PARAM_TYPE_INT32,
            10.0,
        );
        match vehicles_ready(&Config::default(), &vs, 10.5) {
            Readiness::Failed(PreflightFailure::ParameterWrong(w)) => {
                assert_eq!(w.vehicle, 2);
                assert_eq!(w.param, LabParam::Ekf2HgtRef);
                assert_eq!(w.value, ParamValue::Int(1));
            }
            r => panic!("{r:?}"),
        }
    }

    #[test]
    fn the_offboard_loss_bound_is_the_configs() {
        let mut config = Config::default();
        let mut vs = team();
        for (v, loss_s) in vs.iter_mut().zip([0.4, 0.8, 0.5]) {
            v.params.on_value(
                &encode_param_id("COM_OF_LOSS_T"),
                loss_s,
                MavParamType::MAV_PARAM_TYPE_REAL32,
                10.0,
            );
        }
        assert!(matches!(
            vehicles_ready(&config, &vs, 10.5),
            Readiness::Ready(_)
        ));
        config.mission.ground.max_offboard_loss_s = 0.5;
        assert!(matches!(
            vehicles_ready(&config, &vs, 10.5),
            Readiness::Failed(PreflightFailure::ParameterWrong(w)) if w.vehicle == 1
        ));
    }

    #[test]
    fn unread_parameters_then_the_estimator_keep_it_waiting() {
        let mut vs = team();
        vs[1].params.clear();
        vs[2].estimator = None;
        assert_eq!(
            vehicles_ready(&Config::default(), &vs, 10.5),
            Readiness::Waiting(PreflightFailure::ParameterUnread {
                vehicle: 1,
                params: LabParam::ALL.to_vec()
            })
        );
        let mut vs = team();
        vs[2].estimator = None;
        assert_eq!(
            vehicles_ready(&Config::default(), &vs, 10.5),
            Readiness::Waiting(PreflightFailure::NoEstimatorStatus { vehicle: 2 })
        );
        let mut vs = team();
        vs[0].estimator = Some(EstimatorReport {
            flags: (E::ESTIMATOR_ATTITUDE | E::ESTIMATOR_POS_VERT_ABS).bits(),
            at_s: 10.0,
        });
        assert_eq!(
            vehicles_ready(&Config::default(), &vs, 10.5),
            Readiness::Waiting(PreflightFailure::EstimatorUnhealthy {
                vehicle: 0,
                missing: vec![EstimatorFlag::PosHorizRel],
                faults: vec![],
            })
        );
        // A report older than network.heartbeat_timeout_s is none.
        assert_eq!(
            vehicles_ready(&Config::default(), &team(), 13.5),
            Readiness::Waiting(PreflightFailure::NoEstimatorStatus { vehicle: 0 })
        );
    }
}
