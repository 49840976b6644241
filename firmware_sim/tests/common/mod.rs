//! A minimal in-memory ground station for tests: real MAVLink bytes into the simulator core on
//! its virtual clock, everything it sends decoded and logged.

#![allow(dead_code)]

use firmware_sim::{Destination, Scenario, Sim, SimConfig};
use skyhook_core::config::Config;
use skyhook_core::frames::q_ned_frd;
use skyhook_core::link::command::CommandRequest;
use skyhook_core::link::common::{
    self, AttitudeTargetTypemask, MavAutopilot, MavCmd, MavEstimatorType, MavModeFlag,
    MavParamType, MavResult, MavState, MavType,
};
use skyhook_core::link::{Decoder, Encoder, Frame, MavMessage};

/// Every message of variant `$v` vehicle `$i` sent, cloned, in order.
#[allow(unused_macros)]
macro_rules! sent {
    ($gs:expr, $i:expr, $v:ident) => {
        $gs.sent($i, |m| match m {
            MavMessage::$v(d) => Some(d.clone()),
            _ => None,
        })
    };
}

/// One frame the simulator sent.
#[derive(Debug, Clone)]
pub struct Rx {
    /// Simulated time it came out (s).
    pub t: f64,
    /// Which link.
    pub from: Destination,
    /// The frame.
    pub frame: Frame,
}

/// The test ground station.
pub struct Gs {
    pub sim: Sim,
    enc: Encoder,
    vehicle_dec: Vec<Decoder>,
    mocap_dec: Decoder,
    pub log: Vec<Rx>,
    pub decode_errors: usize,
}

/// The default lab and simulator with a hover start.
pub fn hover() -> Gs {
    hover_with(SimConfig::default())
}

/// The default lab and simulator with a ground start (vision from the link, no origin).
pub fn ground() -> Gs {
    ground_with(SimConfig::default())
}

/// The default lab, `cfg`, a ground start.
pub fn ground_with(cfg: SimConfig) -> Gs {
    let lab = Config::default();
    let robots = Scenario::default_ground_robots(&lab, 3);
    Gs::new(Sim::new(&lab, &cfg, &Scenario::ground(robots)).unwrap())
}

/// The default lab, `cfg`, a hover start.
pub fn hover_with(cfg: SimConfig) -> Gs {
    let lab = Config::default();
    let robots = Scenario::default_robots(&lab, 3);
    Gs::new(Sim::new(&lab, &cfg, &Scenario::hover(robots)).unwrap())
}

impl Gs {
    pub fn new(sim: Sim) -> Gs {
        let n = sim.vehicle_count();
        Gs {
            sim,
            enc: Encoder::new(255, 190),
            vehicle_dec: (0..n).map(|_| Decoder::new()).collect(),
            mocap_dec: Decoder::new(),
            log: Vec::new(),
            decode_errors: 0,
        }
    }

    /// Sends `msg` on vehicle i's link, from system 255, component 190.
    pub fn send(&mut self, i: usize, msg: &MavMessage) {
        let bytes = self.enc.encode(msg);
        self.sim.handle_datagram(i, &bytes);
    }

    /// Sends raw bytes on vehicle i's link.
    pub fn send_raw(&mut self, i: usize, bytes: &[u8]) {
        self.sim.handle_datagram(i, bytes);
    }

    /// Decodes everything the simulator sent into the log.
    pub fn pump(&mut self) {
        let mut out = Vec::new();
        self.sim.poll_outbound(&mut out);
        let t = self.sim.time_s();
        for o in out {
            let dec = match o.to {
                Destination::Vehicle(i) => &mut self.vehicle_dec[i],
                Destination::Mocap => &mut self.mocap_dec,
            };
            let d = dec.decode(&o.bytes);
            self.decode_errors += d.errors.len();
            for frame in d.frames {
                self.log.push(Rx {
                    t,
                    from: o.to,
                    frame,
                });
            }
        }
    }

    /// Runs `duration_s` in steps of `dt_s`, calling `each(gs)` before every step.
    pub fn run(&mut self, duration_s: f64, dt_s: f64, mut each: impl FnMut(&mut Gs)) {
        let n = (duration_s / dt_s).round() as usize;
        for _ in 0..n {
            each(self);
            self.sim.step(dt_s);
            self.pump();
        }
    }

    /// Runs without sending anything.
    pub fn idle(&mut self, duration_s: f64) {
        self.run(duration_s, 0.01, |_| {});
    }

    /// Forgets the log.
    pub fn clear(&mut self) {
        self.log.clear();
    }

    /// A COMMAND_LONG to vehicle i (its system id, component 1).
    pub fn command(&mut self, i: usize, command: MavCmd, p: [f32; 7]) {
        let request = CommandRequest {
            command,
            params: p,
            target_system: self.sim.system_id(i),
            target_component: 1,
        };
        self.send(i, &MavMessage::COMMAND_LONG(request.to_message(0)));
    }

    /// Sends a command and returns the result of its ACK (within 50 ms of simulated time).
    pub fn command_ack(&mut self, i: usize, command: MavCmd, p: [f32; 7]) -> Option<MavResult> {
        let from = self.log.len();
        self.command(i, command, p);
        self.run(0.05, 0.005, |_| {});
        self.log[from..]
            .iter()
            .find_map(|r| match &r.frame.message {
                MavMessage::COMMAND_ACK(a)
                    if a.command == command && r.from == Destination::Vehicle(i) =>
                {
                    Some(a.result)
                }
                _ => None,
            })
    }

    /// Frames from vehicle i's link.
    pub fn rx(&self, i: usize) -> impl Iterator<Item = &Rx> {
        self.log
            .iter()
            .filter(move |r| r.from == Destination::Vehicle(i))
    }

    /// What `pick` takes from every message vehicle i sent, in order.
    pub fn sent<T>(&self, i: usize, pick: impl Fn(&MavMessage) -> Option<T>) -> Vec<T> {
        self.rx(i).filter_map(|r| pick(&r.frame.message)).collect()
    }

    /// Every COMMAND_ACK vehicle i sent.
    pub fn acks(&self, i: usize) -> Vec<common::COMMAND_ACK_DATA> {
        self.sent(i, |m| match m {
            MavMessage::COMMAND_ACK(a) => Some(a.clone()),
            _ => None,
        })
    }

    /// The newest HEARTBEAT of vehicle i.
    pub fn last_heartbeat(&self, i: usize) -> Option<common::HEARTBEAT_DATA> {
        self.sent(i, |m| match m {
            MavMessage::HEARTBEAT(h) => Some(h.clone()),
            _ => None,
        })
        .pop()
    }

    /// STATUSTEXTs of vehicle i.
    /// STATUSTEXTs of vehicle i, chunked ones (a shared non-zero id) joined in order.
    pub fn statustexts(&self, i: usize) -> Vec<String> {
        let parts = self.sent(i, |m| match m {
            MavMessage::STATUSTEXT(s) => Some((s.id, s.text.to_str().unwrap_or("").to_string())),
            _ => None,
        });
        let mut out: Vec<String> = Vec::new();
        let mut open: Option<u16> = None;
        for (id, text) in parts {
            match open {
                Some(o) if o == id && id != 0 => out.last_mut().unwrap().push_str(&text),
                _ => out.push(text.clone()),
            }
            // A chunk of 50 characters continues; a shorter one ends its text.
            open = (id != 0 && text.len() == 50).then_some(id);
        }
        out
    }

    /// Fails the test unless vehicle i sent the STATUSTEXT `text` (chunks joined).
    #[track_caller]
    pub fn assert_said(&self, i: usize, text: &str) {
        let texts = self.statustexts(i);
        assert!(
            texts.iter().any(|t| t == text),
            "vehicle {i} did not say {text:?}: {texts:?}"
        );
    }

    /// A SET_ATTITUDE_TARGET for vehicle i at its current attitude and thrust (it keeps
    /// roughly hovering), body rates ignored.
    pub fn hover_setpoint(&self, i: usize) -> MavMessage {
        let v = self.sim.vehicle(i);
        MavMessage::SET_ATTITUDE_TARGET(common::SET_ATTITUDE_TARGET_DATA {
            time_boot_ms: 0,
            q: q_ned_frd(&v.body.attitude.to_rotation_matrix()),
            body_roll_rate: 0.0,
            body_pitch_rate: 0.0,
            body_yaw_rate: 0.0,
            thrust: v.inputs.v4 as f32,
            target_system: self.sim.system_id(i),
            target_component: 1,
            type_mask: AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
                | AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
                | AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE,
            thrust_body: [0.0; 3],
        })
    }

    /// Streams hover setpoints to every vehicle at `rate_hz` for `duration_s`.
    pub fn stream(&mut self, duration_s: f64, rate_hz: f64) {
        let n = self.sim.vehicle_count();
        self.run(duration_s, 1.0 / rate_hz, |gs| {
            for i in 0..n {
                let sp = gs.hover_setpoint(i);
                gs.send(i, &sp);
            }
        });
    }
}

impl Gs {
    /// ODOMETRY of vehicle i's true pose as the ground station will send it: LOCAL_NED /
    /// BODY_FRD, of estimator type `kind`.
    pub fn odometry_of(&self, i: usize, kind: MavEstimatorType) -> MavMessage {
        let body = self.sim.vehicle(i).body;
        MavMessage::ODOMETRY(firmware_sim::mocap::odometry_data(
            self.sim.time_s(),
            &body,
            kind,
        ))
    }

    /// SET_GPS_GLOBAL_ORIGIN for vehicle i (the GRASP lab). The dialect marks it superseded
    /// by MAV_CMD_DO_SET_GLOBAL_ORIGIN; PX4 takes the message.
    #[allow(deprecated)]
    pub fn send_origin(&mut self, i: usize) {
        let msg = MavMessage::SET_GPS_GLOBAL_ORIGIN(common::SET_GPS_GLOBAL_ORIGIN_DATA {
            latitude: 399_522_000,
            longitude: -751_915_000,
            altitude: 20_000,
            target_system: self.sim.system_id(i),
            time_usec: 0,
        });
        self.send(i, &msg);
    }

    /// Streams ODOMETRY of type `kind` to every vehicle at `rate_hz` for `duration_s`.
    pub fn stream_odometry(&mut self, duration_s: f64, rate_hz: f64, kind: MavEstimatorType) {
        self.run(duration_s, 1.0 / rate_hz, |gs| gs.send_odometry(kind));
    }

    /// One ODOMETRY of type `kind` of every vehicle's true pose, on its own link.
    pub fn send_odometry(&mut self, kind: MavEstimatorType) {
        for i in 0..self.sim.vehicle_count() {
            let o = self.odometry_of(i, kind);
            self.send(i, &o);
        }
    }

    /// SET_GPS_GLOBAL_ORIGIN to every vehicle, then a second of 50 Hz VISION ODOMETRY: every
    /// estimator has a local and a global position.
    pub fn localize(&mut self) {
        for i in 0..self.sim.vehicle_count() {
            self.send_origin(i);
        }
        self.stream_odometry(1.0, 50.0, MavEstimatorType::MAV_ESTIMATOR_TYPE_VISION);
    }

    /// A ground station's HEARTBEAT to vehicle i.
    pub fn send_heartbeat(&mut self, i: usize) {
        let msg = MavMessage::HEARTBEAT(common::HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_GCS,
            autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        });
        self.send(i, &msg);
    }

    /// MAV_CMD_REQUEST_MESSAGE for message `id` to vehicle i: the ACK's result.
    pub fn request_message(&mut self, i: usize, id: u32) -> Option<MavResult> {
        let mut p = [0.0; 7];
        p[0] = id as f32;
        self.command_ack(i, MavCmd::MAV_CMD_REQUEST_MESSAGE, p)
    }

    /// PARAM_REQUEST_LIST to vehicle i: every PARAM_VALUE it answers with, in order.
    pub fn param_list(&mut self, i: usize) -> Vec<common::PARAM_VALUE_DATA> {
        let msg = MavMessage::PARAM_REQUEST_LIST(common::PARAM_REQUEST_LIST_DATA {
            target_system: self.sim.system_id(i),
            target_component: 1,
        });
        self.send(i, &msg);
        self.idle(0.05);
        self.sent(i, |m| match m {
            MavMessage::PARAM_VALUE(v) => Some(v.clone()),
            _ => None,
        })
    }

    /// PARAM_SET of an INT32 parameter on vehicle i (PX4's byte-wise encoding).
    pub fn set_int_param(&mut self, i: usize, name: &str, value: i32) {
        self.set_param(
            i,
            name,
            f32::from_bits(value as u32),
            MavParamType::MAV_PARAM_TYPE_INT32,
        );
    }

    /// PARAM_SET of a REAL32 parameter on vehicle i.
    pub fn set_real_param(&mut self, i: usize, name: &str, value: f32) {
        self.set_param(i, name, value, MavParamType::MAV_PARAM_TYPE_REAL32);
    }

    fn set_param(&mut self, i: usize, name: &str, value: f32, ty: MavParamType) {
        let msg = MavMessage::PARAM_SET(common::PARAM_SET_DATA {
            param_value: value,
            target_system: self.sim.system_id(i),
            target_component: 1,
            param_id: name.into(),
            param_type: ty,
        });
        self.send(i, &msg);
        self.idle(0.02);
    }

    /// Arms vehicle i (param2 `magic`: 21196 forces) and returns the ACK's result.
    pub fn arm(&mut self, i: usize, magic: f32) -> Option<MavResult> {
        self.command_ack(
            i,
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, magic, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
    }
}

/// DO_SET_MODE parameters for a PX4 mode (the ground station's own request).
pub fn mode_params(mode: skyhook_core::link::px4::Px4Mode) -> [f32; 7] {
    CommandRequest::set_mode(mode, 0, 0).params
}
