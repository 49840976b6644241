//! The PX4 parameters a lab checks before a flight from the ground ([`LabParam`]): read from
//! each vehicle by name, kept per vehicle ([`VehicleParams`], in the registry) and judged by
//! the ground-start preflight ([`judge_vehicle`]).
//!
//! # Reading
//! After a vehicle connects the station asks for each parameter with PARAM_REQUEST_READ by
//! name (`param_index` -1, `param_id` null-padded to 16 characters, no terminator at 16), at
//! most [`MAX_IN_FLIGHT`] unanswered at a time, each asked again after `network.command_timeout_s`
//! until its PARAM_VALUE arrives ([`ParamRequests`]). A PARAM_VALUE counts only from the
//! vehicle's own system and component (the station drops others before the registry) and only
//! for the name it carries; it is taken whenever it comes (PX4 also echoes one after every
//! PARAM_SET, whoever sent it), so the value kept is the newest the vehicle reported.
//!
//! # Encoding
//! PX4 sends INT32 parameters byte-wise in the float field: the i32's four bytes copied into
//! `param_value` (src/modules/mavlink/mavlink_parameters.cpp, `send_param`: `memcpy(&msg.
//! param_value, &param_value, sizeof(param_value))`, type `MAVLINK_TYPE_INT32_T`), REAL32 as the
//! float itself. [`decode_value`] undoes exactly that (and the smaller integer types of
//! MAVLink's byte-wise convention, in the low bytes).
//!
//! # Judgement
//! What each parameter must be for this lab (motion capture as the only position source, no
//! RC, offboard attitude control) is [`LabParam::judge`]; the reasons are in its comments, from
//! PX4's parameter definitions. Pure: no I/O, no clock.

use crate::gateway::outcome::PreflightFailure;
use mavlink::dialects::common::MavParamType;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::fmt;

/// Length of a MAVLink `param_id` (bytes).
pub const PARAM_ID_LEN: usize = 16;

/// Parameter reads unanswered at a time per vehicle: a few, so a slow link is not flooded.
pub const MAX_IN_FLIGHT: usize = 3;

/// A PX4 parameter the ground-start preflight reads and judges. JSON: its PX4 name.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize, JsonSchema,
)]
pub enum LabParam {
    /// `EKF2_EV_CTRL`: which external-vision quantities EKF2 fuses (bit mask).
    #[serde(rename = "EKF2_EV_CTRL")]
    Ekf2EvCtrl,
    /// `EKF2_HGT_REF`: EKF2's height reference (0 baro, 1 GNSS, 2 range, 3 vision).
    #[serde(rename = "EKF2_HGT_REF")]
    Ekf2HgtRef,
    /// `COM_OF_LOSS_T`: offboard signal loss timeout (s).
    #[serde(rename = "COM_OF_LOSS_T")]
    ComOfLossT,
    /// `COM_OBL_RC_ACT`: what the vehicle does when the offboard signal is lost.
    #[serde(rename = "COM_OBL_RC_ACT")]
    ComOblRcAct,
    /// `COM_RC_IN_MODE`: which manual control sources the vehicle expects.
    #[serde(rename = "COM_RC_IN_MODE")]
    ComRcInMode,
    /// `MPC_THR_HOVER`: the vehicle's hover thrust (normalized).
    #[serde(rename = "MPC_THR_HOVER")]
    MpcThrHover,
    /// `THR_MDL_FAC`: PX4's thrust model compensation of the motors (dimensionless, [0, 1]).
    #[serde(rename = "THR_MDL_FAC")]
    ThrMdlFac,
}

/// A parameter's MAVLink wire type, as PX4 declares it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WireType {
    /// MAV_PARAM_TYPE_INT32, byte-wise in the float field.
    Int32,
    /// MAV_PARAM_TYPE_REAL32.
    Real32,
}

/// `EKF2_EV_CTRL` bit 0: fuse vision horizontal position.
pub const EV_CTRL_HPOS: i32 = 1 << 0;
/// `EKF2_EV_CTRL` bit 1: fuse vision vertical position.
pub const EV_CTRL_VPOS: i32 = 1 << 1;
/// `EKF2_EV_CTRL` bit 3: fuse vision yaw.
pub const EV_CTRL_YAW: i32 = 1 << 3;

/// `EKF2_HGT_REF` = vision.
pub const HGT_REF_VISION: i32 = 3;
/// `COM_OBL_RC_ACT` = Position mode.
pub const OBL_POSITION: i32 = 0;
/// `COM_OBL_RC_ACT` = Hold mode.
pub const OBL_HOLD: i32 = 5;
/// `COM_RC_IN_MODE` = stick input disabled.
pub const RC_IN_DISABLED: i32 = 4;

impl LabParam {
    /// Every parameter, in the order they are asked for.
    pub const ALL: [LabParam; 7] = [
        LabParam::Ekf2EvCtrl,
        LabParam::Ekf2HgtRef,
        LabParam::ComOfLossT,
        LabParam::ComOblRcAct,
        LabParam::ComRcInMode,
        LabParam::MpcThrHover,
        LabParam::ThrMdlFac,
    ];

    /// The PX4 name (at most 16 characters).
    pub fn name(self) -> &'static str {
        match self {
            LabParam::Ekf2EvCtrl => "EKF2_EV_CTRL",
            LabParam::Ekf2HgtRef => "EKF2_HGT_REF",
            LabParam::ComOfLossT => "COM_OF_LOSS_T",
            LabParam::ComOblRcAct => "COM_OBL_RC_ACT",
            LabParam::ComRcInMode => "COM_RC_IN_MODE",
            LabParam::MpcThrHover => "MPC_THR_HOVER",
            LabParam::ThrMdlFac => "THR_MDL_FAC",
        }
    }

    /// The parameter named `name` (exact, as MAVLink names are).
    pub fn by_name(name: &str) -> Option<LabParam> {
        LabParam::ALL.into_iter().find(|p| p.name() == name)
    }

    /// Position in [`LabParam::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// PX4's wire type of the parameter.
    pub fn wire_type(self) -> WireType {
        match self {
            LabParam::Ekf2EvCtrl
            | LabParam::Ekf2HgtRef
            | LabParam::ComOblRcAct
            | LabParam::ComRcInMode => WireType::Int32,
            LabParam::ComOfLossT | LabParam::MpcThrHover | LabParam::ThrMdlFac => WireType::Real32,
        }
    }

    /// What an integer value means, for the sentences (PX4's `@value` documentation).
    pub fn meaning(self, value: i32) -> Option<&'static str> {
        match (self, value) {
            (LabParam::Ekf2HgtRef, 0) => Some("baro"),
            (LabParam::Ekf2HgtRef, 1) => Some("GNSS"),
            (LabParam::Ekf2HgtRef, 2) => Some("range"),
            (LabParam::Ekf2HgtRef, 3) => Some("vision"),
            (LabParam::ComOblRcAct, 0) => Some("Position"),
            (LabParam::ComOblRcAct, 1) => Some("Altitude"),
            (LabParam::ComOblRcAct, 2) => Some("Stabilized"),
            (LabParam::ComOblRcAct, 3) => Some("Return"),
            (LabParam::ComOblRcAct, 4) => Some("Land"),
            (LabParam::ComOblRcAct, 5) => Some("Hold"),
            (LabParam::ComOblRcAct, 6) => Some("Terminate"),
            (LabParam::ComOblRcAct, 7) => Some("Disarm"),
            (LabParam::ComRcInMode, 0) => Some("RC only"),
            (LabParam::ComRcInMode, 1) => Some("joystick only"),
            (LabParam::ComRcInMode, 2) => Some("RC and joystick with fallback"),
            (LabParam::ComRcInMode, 3) => Some("RC or joystick, keep first"),
            (LabParam::ComRcInMode, 4) => Some("stick input disabled"),
            _ => None,
        }
    }

    /// Judges `value` for this lab; the rule it breaks otherwise. `max_offboard_loss_s` is
    /// `mission.ground.max_offboard_loss_s` (s).
    pub fn judge(self, value: ParamValue, max_offboard_loss_s: f64) -> Result<(), Expectation> {
        let rule = self.rule(max_offboard_loss_s);
        if rule.holds(value) { Ok(()) } else { Err(rule) }
    }

    /// The rule of this parameter.
    fn rule(self, max_offboard_loss_s: f64) -> Expectation {
        match self {
            // src/modules/ekf2/params_external_vision.yaml: bit 0 horizontal position, 1
            // vertical position, 2 velocity, 3 yaw. Motion capture is the only position and
            // heading source indoors; the vertical bit too, since EKF2_HGT_REF = vision
            // fuses nothing without it (ev_height_control.cpp stops EV height fusion unless
            // VPOS is set). Velocity is optional: the station sends none.
            LabParam::Ekf2EvCtrl => Expectation::Bits {
                required: EV_CTRL_HPOS | EV_CTRL_VPOS | EV_CTRL_YAW,
            },
            // Indoors there is no GNSS, and the barometer drifts with the room's air: the
            // height must come from vision.
            LabParam::Ekf2HgtRef => Expectation::OneOf {
                values: vec![HGT_REF_VISION],
            },
            // The station's own offboard timeout acts after the vehicle's; a vehicle that waits
            // longer than the bound on a dead stream flies the last setpoint tied to the others.
            LabParam::ComOfLossT => Expectation::Interval {
                min: 0.0,
                max: max_offboard_loss_s,
                min_open: true,
                max_open: false,
            },
            // commander_params.c: 0 Position, 1 Altitude, 2 Stabilized, 3 Return, 4 Land, 5 Hold,
            // 6 Terminate, 7 Disarm. Hold keeps the vehicle where it is on the vision
            // position (the team stays put, tied to the payload). Position needs sticks; with
            // no RC (COM_RC_IN_MODE = 4) PX4's failsafe falls back along Position, Altitude,
            // Stabilized to Hold (commander/failsafe/failsafe.cpp), so it keeps position too.
            // Altitude and Stabilized drift, Return climbs to RTL_RETURN_ALT (60 m) in a room,
            // Land descends each vehicle on its own under the payload's pull, Terminate and
            // Disarm drop it.
            LabParam::ComOblRcAct => Expectation::OneOf {
                values: vec![OBL_POSITION, OBL_HOLD],
            },
            // commander_params.c: 4 "stick input disabled" is PX4's setting for a vehicle flown
            // with no RC and no joystick; any other value expects a manual control source the
            // lab does not have (a joystick would have to be streamed as MANUAL_CONTROL).
            LabParam::ComRcInMode => Expectation::OneOf {
                values: vec![RC_IN_DISABLED],
            },
            // A hover thrust outside (0, 1) is no curve the station can start from.
            LabParam::MpcThrHover => Expectation::Interval {
                min: 0.0,
                max: 1.0,
                min_open: true,
                max_open: true,
            },
            // PX4's range of the model factor (mixer_module params: min 0, max 1).
            LabParam::ThrMdlFac => Expectation::Interval {
                min: 0.0,
                max: 1.0,
                min_open: false,
                max_open: false,
            },
        }
    }
}

impl fmt::Display for LabParam {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A parameter's value as the vehicle reported it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum ParamValue {
    /// An integer type (MAV_PARAM_TYPE_INT32 and the smaller ones), decoded byte-wise.
    Int(i64),
    /// MAV_PARAM_TYPE_REAL32, finite.
    Real(f32),
    /// MAV_PARAM_TYPE_REAL32, NaN or infinite (JSON has no such numbers).
    NotFinite,
}

impl ParamValue {
    /// The value as a number.
    pub fn as_f64(self) -> f64 {
        match self {
            ParamValue::Int(i) => i as f64,
            ParamValue::Real(x) => f64::from(x),
            ParamValue::NotFinite => f64::NAN,
        }
    }
}

impl fmt::Display for ParamValue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ParamValue::Int(i) => write!(f, "{i}"),
            ParamValue::Real(x) => write!(f, "{x}"),
            ParamValue::NotFinite => f.write_str("not a finite number"),
        }
    }
}

/// What a parameter must be (the rule a failed judgement names).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "rule", rename_all = "snake_case")]
pub enum Expectation {
    /// An integer with every bit of `required` set.
    Bits {
        /// The bits that must be set.
        required: i32,
    },
    /// An integer, one of `values`.
    OneOf {
        /// The values accepted.
        values: Vec<i32>,
    },
    /// A real within an interval.
    Interval {
        /// Lower bound.
        min: f64,
        /// Upper bound.
        max: f64,
        /// The lower bound itself is excluded.
        min_open: bool,
        /// The upper bound itself is excluded.
        max_open: bool,
    },
}

impl Expectation {
    /// True when `value` is what this rule asks (of the rule's type: an integer rule refuses a
    /// real, a real rule an integer, as PX4 declares each parameter with one type).
    pub fn holds(&self, value: ParamValue) -> bool {
        match (self, value) {
            (Expectation::Bits { required }, ParamValue::Int(v)) => {
                v & i64::from(*required) == i64::from(*required)
            }
            (Expectation::OneOf { values }, ParamValue::Int(v)) => {
                values.iter().any(|&a| i64::from(a) == v)
            }
            (
                Expectation::Interval {
                    min,
                    max,
                    min_open,
                    max_open,
                },
                ParamValue::Real(x),
            ) => {
                let x = f64::from(x);
                let above = if *min_open { x > *min } else { x >= *min };
                let below = if *max_open { x < *max } else { x <= *max };
                above && below
            }
            _ => false,
        }
    }

    /// The sentence of this rule for `param`.
    fn describe(&self, param: LabParam, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Expectation::Bits { required } => {
                let bits: Vec<String> = (0..31)
                    .filter(|b| required & (1 << b) != 0)
                    .map(|b| b.to_string())
                    .collect();
                write!(f, "an integer with bits {} set", bits.join(", "))
            }
            Expectation::OneOf { values } => {
                let named: Vec<String> = values.iter().map(|&v| named_value(param, v)).collect();
                write!(f, "an integer, {}", named.join(" or "))
            }
            Expectation::Interval {
                min,
                max,
                min_open,
                max_open,
            } => {
                if param == LabParam::ComOfLossT {
                    write!(
                        f,
                        "a real in {}{min}, {max}{} s (mission.ground.max_offboard_loss_s)",
                        if *min_open { "(" } else { "[" },
                        if *max_open { ")" } else { "]" },
                    )
                } else {
                    write!(
                        f,
                        "a real in {}{min}, {max}{}",
                        if *min_open { "(" } else { "[" },
                        if *max_open { ")" } else { "]" },
                    )
                }
            }
        }
    }
}

/// `value` with its meaning, e.g. "3 (vision)".
fn named_value(param: LabParam, value: i32) -> String {
    match param.meaning(value) {
        Some(m) => format!("{value} ({m})"),
        None => value.to_string(),
    }
}

/// A failed judgement: the vehicle reported `value` for `param`, which breaks `expected`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct WrongParameter {
    /// Team index.
    pub vehicle: usize,
    /// The parameter.
    pub param: LabParam,
    /// Its value as reported.
    pub value: ParamValue,
    /// What it must be.
    pub expected: Expectation,
}

impl fmt::Display for WrongParameter {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "vehicle {} has {} = ", self.vehicle + 1, self.param)?;
        match self.value {
            ParamValue::Int(v) => match i32::try_from(v).ok().and_then(|v| self.param.meaning(v)) {
                Some(m) => write!(f, "{v} ({m})")?,
                None => write!(f, "{v}")?,
            },
            v => write!(f, "{v}")?,
        }
        write!(f, ", expected ")?;
        self.expected.describe(self.param, f)
    }
}

/// The 16-byte `param_id` of `name`: its bytes, null-padded; exactly 16 bytes carry no
/// terminator (MAVLink's rule); longer names are cut at 16.
pub fn encode_param_id(name: &str) -> [u8; PARAM_ID_LEN] {
    let mut id = [0u8; PARAM_ID_LEN];
    for (d, s) in id.iter_mut().zip(name.bytes()) {
        *d = s;
    }
    id
}

/// The name in a 16-byte `param_id`: the bytes up to the first null (all 16 when there is
/// none); `None` when they are not UTF-8.
pub fn decode_param_id(id: &[u8; PARAM_ID_LEN]) -> Option<&str> {
    let end = id.iter().position(|&b| b == 0).unwrap_or(PARAM_ID_LEN);
    std::str::from_utf8(&id[..end]).ok()
}

/// The value a PARAM_VALUE carries in `param_value` with `param_type`, decoded as PX4 encodes
/// it: integers byte-wise (the float's bits are the integer's bytes, little-endian, in the low
/// bytes for the smaller types), REAL32 as is (NaN and infinities as [`ParamValue::NotFinite`]). `None` for the 64-bit types, which do not fit
/// the field.
pub fn decode_value(param_value: f32, param_type: MavParamType) -> Option<ParamValue> {
    use MavParamType as T;
    let bits = param_value.to_bits();
    Some(match param_type {
        T::MAV_PARAM_TYPE_REAL32 if param_value.is_finite() => ParamValue::Real(param_value),
        T::MAV_PARAM_TYPE_REAL32 => ParamValue::NotFinite,
        T::MAV_PARAM_TYPE_INT32 => ParamValue::Int(i64::from(bits as i32)),
        T::MAV_PARAM_TYPE_UINT32 => ParamValue::Int(i64::from(bits)),
        T::MAV_PARAM_TYPE_INT16 => ParamValue::Int(i64::from(bits as u16 as i16)),
        T::MAV_PARAM_TYPE_UINT16 => ParamValue::Int(i64::from(bits as u16)),
        T::MAV_PARAM_TYPE_INT8 => ParamValue::Int(i64::from(bits as u8 as i8)),
        T::MAV_PARAM_TYPE_UINT8 => ParamValue::Int(i64::from(bits as u8)),
        _ => return None,
    })
}

/// One parameter as read from a vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ParamReading {
    /// The parameter.
    pub param: LabParam,
    /// Its value.
    pub value: ParamValue,
    /// When its PARAM_VALUE arrived (s, gateway clock).
    pub read_s: f64,
}

/// The lab's parameters as one vehicle reported them (only those answered so far).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct VehicleParams {
    /// The answered parameters, in [`LabParam::ALL`] order.
    pub read: Vec<ParamReading>,
}

impl VehicleParams {
    /// Takes in a PARAM_VALUE's name, value and type at `now_s` (s); ignores names that are
    /// not lab parameters and values that do not decode. True when it was taken.
    pub fn on_value(
        &mut self,
        param_id: &[u8; PARAM_ID_LEN],
        param_value: f32,
        param_type: MavParamType,
        now_s: f64,
    ) -> bool {
        let Some(param) = decode_param_id(param_id).and_then(LabParam::by_name) else {
            return false;
        };
        let Some(value) = decode_value(param_value, param_type) else {
            return false;
        };
        let reading = ParamReading {
            param,
            value,
            read_s: now_s,
        };
        match self.read.iter_mut().find(|r| r.param == param) {
            Some(r) => *r = reading,
            None => {
                self.read.push(reading);
                self.read.sort_by_key(|r| r.param);
            }
        }
        true
    }

    /// The value of `param`, if read.
    pub fn get(&self, param: LabParam) -> Option<ParamValue> {
        self.read.iter().find(|r| r.param == param).map(|r| r.value)
    }

    /// The real value of `param`, if read as a real.
    pub fn real(&self, param: LabParam) -> Option<f64> {
        match self.get(param)? {
            ParamValue::Real(x) => Some(f64::from(x)),
            ParamValue::Int(_) | ParamValue::NotFinite => None,
        }
    }

    /// The parameters not answered yet, in [`LabParam::ALL`] order.
    pub fn unread(&self) -> Vec<LabParam> {
        LabParam::ALL
            .into_iter()
            .filter(|p| self.get(*p).is_none())
            .collect()
    }

    /// Forgets every value (a lost link, a new mission: they are read again).
    pub fn clear(&mut self) {
        self.read.clear();
    }
}

/// What a vehicle's thrust parameters give the station once judged: its own hover thrust and
/// PX4's thrust model compensation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThrustParams {
    /// `MPC_THR_HOVER` (normalized, in (0, 1)).
    pub hover_thrust: f64,
    /// `THR_MDL_FAC` (dimensionless, [0, 1]).
    pub model_factor: f64,
}

/// The judgement of one vehicle's parameters.
#[derive(Debug, Clone, PartialEq)]
pub enum ParamVerdict {
    /// Every parameter read and as the lab needs it.
    Good(ThrustParams),
    /// Some not answered yet (in [`LabParam::ALL`] order); those read are fine so far.
    Unread(Vec<LabParam>),
    /// One read and wrong (the first in [`LabParam::ALL`] order).
    Wrong(WrongParameter),
}

impl ParamVerdict {
    /// The preflight failure of this verdict, unless good.
    pub fn failure(&self, vehicle: usize) -> Option<PreflightFailure> {
        match self {
            ParamVerdict::Good(_) => None,
            ParamVerdict::Unread(params) => Some(PreflightFailure::ParameterUnread {
                vehicle,
                params: params.clone(),
            }),
            ParamVerdict::Wrong(w) => Some(PreflightFailure::ParameterWrong(w.clone())),
        }
    }
}

/// Judges vehicle `vehicle`'s parameters: a wrong value first (it will not change by
/// waiting), then the unread ones, else the thrust parameters.
pub fn judge_vehicle(
    vehicle: usize,
    params: &VehicleParams,
    max_offboard_loss_s: f64,
) -> ParamVerdict {
    for r in &params.read {
        if let Err(expected) = r.param.judge(r.value, max_offboard_loss_s) {
            return ParamVerdict::Wrong(WrongParameter {
                vehicle,
                param: r.param,
                value: r.value,
                expected,
            });
        }
    }
    let unread = params.unread();
    if !unread.is_empty() {
        return ParamVerdict::Unread(unread);
    }
    match (
        params.real(LabParam::MpcThrHover),
        params.real(LabParam::ThrMdlFac),
    ) {
        (Some(hover_thrust), Some(model_factor)) => ParamVerdict::Good(ThrustParams {
            hover_thrust,
            model_factor,
        }),
        // Both judged as reals above, so read as reals.
        _ => ParamVerdict::Unread(vec![LabParam::MpcThrHover, LabParam::ThrMdlFac]),
    }
}

/// When each lab parameter was last asked of one vehicle: which to ask now.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ParamRequests {
    sent_s: [Option<f64>; LabParam::ALL.len()],
}

impl ParamRequests {
    /// The parameters to ask for at `now_s` (s): unread ones never asked or asked more than
    /// `timeout_s` (s) ago, while fewer than [`MAX_IN_FLIGHT`] asked within `timeout_s` are
    /// unanswered. Marks them asked.
    pub fn due(
        &mut self,
        now_s: f64,
        params: &VehicleParams,
        timeout_s: f64,
        out: &mut Vec<LabParam>,
    ) {
        let waiting = |sent: Option<f64>| sent.is_some_and(|t| now_s - t < timeout_s);
        let unread = params.unread();
        let mut in_flight = unread
            .iter()
            .filter(|p| waiting(self.sent_s[p.index()]))
            .count();
        for p in unread {
            if in_flight >= MAX_IN_FLIGHT {
                break;
            }
            if waiting(self.sent_s[p.index()]) {
                continue;
            }
            self.sent_s[p.index()] = Some(now_s);
            in_flight += 1;
            out.push(p);
        }
    }

    /// Forgets every request (with [`VehicleParams::clear`]: all are asked again).
    pub fn reset(&mut self) {
        self.sent_s = [None; LabParam::ALL.len()];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// PX4's encoding of an INT32 (mavlink_parameters.cpp: the i32's bytes copied into the
    /// float).
    fn px4_int(v: i32) -> f32 {
        f32::from_bits(v as u32)
    }

    /// Every lab parameter read as the simulator's lab defaults have them.
    fn lab_values() -> VehicleParams {
        let mut p = VehicleParams::default();
        for (param, value, ty) in [
            (
                LabParam::Ekf2EvCtrl,
                px4_int(15),
                MavParamType::MAV_PARAM_TYPE_INT32,
            ),
            (
                LabParam::Ekf2HgtRef,
                px4_int(3),
                MavParamType::MAV_PARAM_TYPE_INT32,
            ),
            (
                LabParam::ComOfLossT,
                1.0,
                MavParamType::MAV_PARAM_TYPE_REAL32,
            ),
            (
                LabParam::ComOblRcAct,
                px4_int(5),
                MavParamType::MAV_PARAM_TYPE_INT32,
            ),
            (
                LabParam::ComRcInMode,
                px4_int(4),
                MavParamType::MAV_PARAM_TYPE_INT32,
            ),
            (
                LabParam::MpcThrHover,
                0.46,
                MavParamType::MAV_PARAM_TYPE_REAL32,
            ),
            (
                LabParam::ThrMdlFac,
                0.0,
                MavParamType::MAV_PARAM_TYPE_REAL32,
            ),
        ] {
            assert!(p.on_value(&encode_param_id(param.name()), value, ty, 1.0));
        }
        p
    }

    #[test]
    fn param_ids_are_null_padded_to_16_and_16_has_no_terminator() {
        let id = encode_param_id("EKF2_HGT_REF");
        assert_eq!(&id[..12], b"EKF2_HGT_REF");
        assert!(id[12..].iter().all(|&b| b == 0));
        assert_eq!(decode_param_id(&id), Some("EKF2_HGT_REF"));
        let full = encode_param_id("ABCDEFGHIJKLMNOP");
        assert_eq!(&full, b"ABCDEFGHIJKLMNOP");
        assert_eq!(decode_param_id(&full), Some("ABCDEFGHIJKLMNOP"));
        assert_eq!(&encode_param_id("ABCDEFGHIJKLMNOPQR"), b"ABCDEFGHIJKLMNOP");
        let mut bad = [0u8; 16];
        bad[0] = 0xFF;
        assert_eq!(decode_param_id(&bad), None);
        for p in LabParam::ALL {
            assert!(p.name().len() <= PARAM_ID_LEN);
            assert_eq!(decode_param_id(&encode_param_id(p.name())), Some(p.name()));
            assert_eq!(LabParam::by_name(p.name()), Some(p));
            assert_eq!(LabParam::ALL[p.index()], p);
        }
        assert_eq!(LabParam::by_name("EKF2_HGT_RE"), None);
    }

    #[test]
    fn integers_decode_bytewise_as_px4_encodes_them_and_reals_as_is() {
        use MavParamType as T;
        for v in [0, 1, 3, 15, -1, i32::MAX, i32::MIN] {
            assert_eq!(
                decode_value(px4_int(v), T::MAV_PARAM_TYPE_INT32),
                Some(ParamValue::Int(i64::from(v)))
            );
        }
        // Not the float's numeric value: 3 as a float would be 0x40400000.
        assert_eq!(
            decode_value(3.0, T::MAV_PARAM_TYPE_INT32),
            Some(ParamValue::Int(0x4040_0000))
        );
        assert_eq!(
            decode_value(0.46, T::MAV_PARAM_TYPE_REAL32),
            Some(ParamValue::Real(0.46))
        );
        assert_eq!(
            decode_value(f32::from_bits(0xFFFF_FF80), T::MAV_PARAM_TYPE_INT8),
            Some(ParamValue::Int(-128))
        );
        assert_eq!(
            decode_value(f32::from_bits(0x0001_FFFF), T::MAV_PARAM_TYPE_UINT16),
            Some(ParamValue::Int(0xFFFF))
        );
        assert_eq!(
            decode_value(f32::from_bits(u32::MAX), T::MAV_PARAM_TYPE_UINT32),
            Some(ParamValue::Int(i64::from(u32::MAX)))
        );
        assert_eq!(decode_value(1.0, T::MAV_PARAM_TYPE_REAL64), None);
        assert_eq!(decode_value(1.0, T::MAV_PARAM_TYPE_INT64), None);
    }

    #[test]
    fn values_are_kept_by_name_newest_wins_and_others_are_ignored() {
        let mut p = VehicleParams::default();
        assert_eq!(p.unread(), LabParam::ALL.to_vec());
        let ty = MavParamType::MAV_PARAM_TYPE_INT32;
        assert!(!p.on_value(&encode_param_id("MAV_SYS_ID"), px4_int(1), ty, 0.5));
        assert!(!p.on_value(
            &encode_param_id("EKF2_HGT_REF"),
            1.0,
            MavParamType::MAV_PARAM_TYPE_REAL64,
            0.5
        ));
        assert!(p.on_value(&encode_param_id("EKF2_HGT_REF"), px4_int(1), ty, 1.0));
        assert!(p.on_value(&encode_param_id("EKF2_EV_CTRL"), px4_int(9), ty, 1.1));
        assert!(p.on_value(&encode_param_id("EKF2_HGT_REF"), px4_int(3), ty, 2.0));
        assert_eq!(p.get(LabParam::Ekf2HgtRef), Some(ParamValue::Int(3)));
        assert_eq!(p.read.len(), 2);
        assert_eq!(p.read[0].param, LabParam::Ekf2EvCtrl, "in ALL order");
        assert_eq!(p.read[1].read_s, 2.0);
        assert_eq!(p.unread().len(), 5);
        p.clear();
        assert_eq!(p.unread().len(), 7);
    }

    #[test]
    fn the_lab_values_pass_and_give_the_thrust_parameters() {
        let p = lab_values();
        match judge_vehicle(1, &p, 1.0) {
            ParamVerdict::Good(t) => {
                assert!((t.hover_thrust - 0.46).abs() < 1e-6);
                assert_eq!(t.model_factor, 0.0);
            }
            v => panic!("{v:?}"),
        }
        assert_eq!(
            ParamVerdict::Good(ThrustParams {
                hover_thrust: 0.5,
                model_factor: 0.0
            })
            .failure(0),
            None
        );
    }

    /// `lab_values` with `param` reported as `value` of `ty`.
    fn with(param: LabParam, value: f32, ty: MavParamType) -> VehicleParams {
        let mut p = lab_values();
        p.on_value(&encode_param_id(param.name()), value, ty, 3.0);
        p
    }

    fn wrong(param: LabParam, value: f32, ty: MavParamType, bound_s: f64) -> WrongParameter {
        match judge_vehicle(2, &with(param, value, ty), bound_s) {
            ParamVerdict::Wrong(w) => {
                assert_eq!(w.vehicle, 2);
                assert_eq!(w.param, param);
                w
            }
            v => panic!("{param} = {value}: {v:?}"),
        }
    }

    #[test]
    fn each_rule_refuses_what_a_lab_must_not_fly_with() {
        use MavParamType::{MAV_PARAM_TYPE_INT32 as I, MAV_PARAM_TYPE_REAL32 as R};
        // EKF2_EV_CTRL: horizontal position, vertical position and yaw all needed.
        for bad in [0, 1, 3, 9, 10, 7] {
            wrong(LabParam::Ekf2EvCtrl, px4_int(bad), I, 1.0);
        }
        for good in [11, 15] {
            assert!(matches!(
                judge_vehicle(0, &with(LabParam::Ekf2EvCtrl, px4_int(good), I), 1.0),
                ParamVerdict::Good(_)
            ));
        }
        let w = wrong(LabParam::Ekf2HgtRef, px4_int(1), I, 1.0);
        assert_eq!(w.value, ParamValue::Int(1));
        assert_eq!(
            w.to_string(),
            "vehicle 3 has EKF2_HGT_REF = 1 (GNSS), expected an integer, 3 (vision)"
        );
        // COM_OF_LOSS_T: (0, bound].
        for bad in [0.0, 1.01, 5.0, f32::NAN] {
            wrong(LabParam::ComOfLossT, bad, R, 1.0);
        }
        assert!(matches!(
            judge_vehicle(0, &with(LabParam::ComOfLossT, 2.0, R), 2.0),
            ParamVerdict::Good(_)
        ));
        assert_eq!(
            wrong(LabParam::ComOfLossT, 1.5, R, 1.0).to_string(),
            "vehicle 3 has COM_OF_LOSS_T = 1.5, expected a real in (0, 1] s \
             (mission.ground.max_offboard_loss_s)"
        );
        // COM_OBL_RC_ACT: Position or Hold only.
        for bad in [1, 2, 3, 4, 6, 7, -1] {
            wrong(LabParam::ComOblRcAct, px4_int(bad), I, 1.0);
        }
        for good in [0, 5] {
            assert!(matches!(
                judge_vehicle(0, &with(LabParam::ComOblRcAct, px4_int(good), I), 1.0),
                ParamVerdict::Good(_)
            ));
        }
        assert_eq!(
            wrong(LabParam::ComOblRcAct, px4_int(3), I, 1.0).to_string(),
            "vehicle 3 has COM_OBL_RC_ACT = 3 (Return), expected an integer, 0 (Position) or \
             5 (Hold)"
        );
        // COM_RC_IN_MODE: stick input disabled only (PX4's default 3 expects RC or joystick).
        for bad in [0, 1, 2, 3] {
            wrong(LabParam::ComRcInMode, px4_int(bad), I, 1.0);
        }
        // MPC_THR_HOVER in (0, 1), THR_MDL_FAC in [0, 1].
        for bad in [0.0, 1.0, -0.1, f32::INFINITY] {
            wrong(LabParam::MpcThrHover, bad, R, 1.0);
        }
        for bad in [-0.01, 1.01, f32::NAN] {
            wrong(LabParam::ThrMdlFac, bad, R, 1.0);
        }
        assert!(matches!(
            judge_vehicle(0, &with(LabParam::ThrMdlFac, 1.0, R), 1.0),
            ParamVerdict::Good(_)
        ));
        // A value of the wrong type breaks the rule (PX4 declares one type per parameter).
        let w = wrong(LabParam::Ekf2HgtRef, 3.0, R, 1.0);
        assert_eq!(w.value, ParamValue::Real(3.0));
        wrong(LabParam::MpcThrHover, px4_int(0), I, 1.0);
        assert_eq!(
            wrong(LabParam::Ekf2EvCtrl, px4_int(9), I, 1.0).to_string(),
            "vehicle 3 has EKF2_EV_CTRL = 9, expected an integer with bits 0, 1, 3 set"
        );
    }

    #[test]
    fn unread_parameters_wait_and_a_wrong_one_fails_first() {
        let mut p = VehicleParams::default();
        assert_eq!(
            judge_vehicle(0, &p, 1.0),
            ParamVerdict::Unread(LabParam::ALL.to_vec())
        );
        assert_eq!(
            judge_vehicle(0, &p, 1.0).failure(0),
            Some(PreflightFailure::ParameterUnread {
                vehicle: 0,
                params: LabParam::ALL.to_vec()
            })
        );
        let ty = MavParamType::MAV_PARAM_TYPE_INT32;
        p.on_value(&encode_param_id("COM_RC_IN_MODE"), px4_int(3), ty, 1.0);
        let v = judge_vehicle(0, &p, 1.0);
        assert!(matches!(v, ParamVerdict::Wrong(_)), "{v:?}");
        assert!(matches!(
            v.failure(0),
            Some(PreflightFailure::ParameterWrong(WrongParameter {
                param: LabParam::ComRcInMode,
                ..
            }))
        ));
    }

    #[test]
    fn requests_keep_a_few_in_flight_and_retry_after_the_timeout() {
        let mut r = ParamRequests::default();
        let mut p = VehicleParams::default();
        let mut out = Vec::new();
        r.due(0.0, &p, 0.5, &mut out);
        assert_eq!(out, LabParam::ALL[..MAX_IN_FLIGHT].to_vec());
        out.clear();
        r.due(0.1, &p, 0.5, &mut out);
        assert!(out.is_empty(), "three in flight: {out:?}");
        // One answered: the next one goes.
        p.on_value(
            &encode_param_id("EKF2_EV_CTRL"),
            px4_int(15),
            MavParamType::MAV_PARAM_TYPE_INT32,
            0.2,
        );
        r.due(0.2, &p, 0.5, &mut out);
        assert_eq!(out, vec![LabParam::ALL[MAX_IN_FLIGHT]]);
        out.clear();
        // The two unanswered from t = 0 time out at 0.5 and go again.
        r.due(0.5, &p, 0.5, &mut out);
        assert_eq!(out, vec![LabParam::Ekf2HgtRef, LabParam::ComOfLossT]);
        out.clear();
        r.due(0.6, &p, 0.5, &mut out);
        assert!(out.is_empty(), "{out:?}");
        r.reset();
        r.due(0.6, &p, 0.5, &mut out);
        assert_eq!(out.len(), MAX_IN_FLIGHT);
    }
}
