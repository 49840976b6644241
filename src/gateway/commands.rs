//! COMMAND_LONG with acknowledgement, as MAVSDK does it: every command is retried on a timeout
//! and matched to its COMMAND_ACK on (command, system id, component id); the caller learns
//! whether it was accepted, denied (with the vehicle's result code) or timed out after its
//! retries. Pure state machine: the gateway feeds it ACKs, heartbeats and the time, and sends
//! what it returns.
//!
//! A command whose effect the vehicle's heartbeat reports (a mode change to the mode asked for,
//! arming or disarming) is confirmed by that heartbeat even if every COMMAND_ACK was lost: at
//! 20% loss both ways one attempt fails 36% of the time and four attempts all fail 1.7% of the
//! time, while the vehicle has long been in the new mode. The ACK still wins when it comes
//! first (it carries a denial's reason).

pub use crate::link::command::CommandRequest;
use crate::link::px4::Px4Mode;
use mavlink::dialects::common::{
    COMMAND_ACK_DATA, COMMAND_LONG_DATA, HEARTBEAT_DATA, MavCmd, MavModeFlag, MavResult,
};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::fmt;

/// A command's identity in the tracker.
pub type CommandId = u64;

/// How a command ended. JSON: `{"outcome": "accepted"}`, `{"outcome": "denied", "result": 2}`,
/// `{"outcome": "confirmed_by_heartbeat"}`, `{"outcome": "timed_out", "attempts": 4}`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case", tag = "outcome")]
pub enum CommandOutcome {
    /// MAV_RESULT_ACCEPTED.
    Accepted,
    /// Any other final result (DENIED, UNSUPPORTED, FAILED, TEMPORARILY_REJECTED, ...).
    Denied {
        /// The MAV_RESULT value (its name: [`CommandOutcome::result_name`]).
        result: u8,
    },
    /// No ACK came, but the vehicle's heartbeat reports what was asked (the mode, the armed
    /// state): the command took effect and its acknowledgements were lost.
    ConfirmedByHeartbeat,
    /// No final ACK after every attempt.
    TimedOut {
        /// How many times the command was sent.
        attempts: u32,
    },
}

impl CommandOutcome {
    /// True when the command took effect (accepted, or confirmed by the heartbeat).
    pub fn succeeded(&self) -> bool {
        matches!(
            self,
            CommandOutcome::Accepted | CommandOutcome::ConfirmedByHeartbeat
        )
    }

    /// The MAV_RESULT's name of a denial, e.g. `MAV_RESULT_DENIED`.
    pub fn result_name(&self) -> Option<&'static str> {
        match self {
            CommandOutcome::Denied { result } => Some(result_name(*result)),
            _ => None,
        }
    }
}

impl fmt::Display for CommandOutcome {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CommandOutcome::Accepted => write!(f, "accepted"),
            CommandOutcome::ConfirmedByHeartbeat => write!(f, "confirmed by the heartbeat"),
            CommandOutcome::Denied { result } => write!(f, "denied ({})", result_name(*result)),
            CommandOutcome::TimedOut { attempts } => {
                write!(f, "not acknowledged after {attempts} attempts")
            }
        }
    }
}

/// What a command asked, as the station's reasons and logs name it. JSON: `{"command": "arm"}`,
/// `{"command": "set_mode", "mode": "offboard"}` (the [`Px4Mode`] fields merged in),
/// `{"command": "other", "id": 21}`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case", tag = "command")]
pub enum CommandKind {
    /// MAV_CMD_COMPONENT_ARM_DISARM with param1 = 1.
    Arm,
    /// MAV_CMD_COMPONENT_ARM_DISARM with param1 = 0.
    Disarm,
    /// MAV_CMD_DO_SET_MODE selecting a PX4 mode.
    SetMode(Px4Mode),
    /// MAV_CMD_NAV_LAND.
    Land,
    /// MAV_CMD_DO_FLIGHTTERMINATION with param1 > 0.5 (motors off for good).
    FlightTermination,
    /// Any other MAV_CMD.
    Other {
        /// The MAV_CMD number.
        id: u32,
    },
}

impl CommandKind {
    /// What `request` asks.
    pub fn of(request: &CommandRequest) -> CommandKind {
        let [p1, p2, p3, ..] = request.params;
        match request.command {
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM if p1 >= 0.5 => CommandKind::Arm,
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => CommandKind::Disarm,
            MavCmd::MAV_CMD_DO_SET_MODE => match Px4Mode::from_set_mode_params(p1, p2, p3) {
                Some(mode) => CommandKind::SetMode(mode),
                None => CommandKind::Other {
                    id: request.command as u32,
                },
            },
            MavCmd::MAV_CMD_NAV_LAND => CommandKind::Land,
            MavCmd::MAV_CMD_DO_FLIGHTTERMINATION if p1 > 0.5 => CommandKind::FlightTermination,
            other => CommandKind::Other { id: other as u32 },
        }
    }
}

impl fmt::Display for CommandKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CommandKind::Arm => write!(f, "arm"),
            CommandKind::Disarm => write!(f, "disarm"),
            CommandKind::SetMode(mode) => write!(f, "set mode {}", mode.name()),
            CommandKind::Land => write!(f, "land"),
            CommandKind::FlightTermination => write!(f, "flight termination"),
            CommandKind::Other { id } => write!(f, "command {id}"),
        }
    }
}

/// What a vehicle's HEARTBEAT says about the state commands change.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HeartbeatReport {
    /// MAV_MODE_FLAG_SAFETY_ARMED.
    pub armed: bool,
    /// The PX4 mode in `custom_mode` (when MAV_MODE_FLAG_CUSTOM_MODE_ENABLED is set).
    pub mode: Option<Px4Mode>,
}

impl HeartbeatReport {
    /// What `heartbeat` reports.
    pub fn from_heartbeat(heartbeat: &HEARTBEAT_DATA) -> HeartbeatReport {
        let flags = heartbeat.base_mode;
        HeartbeatReport {
            armed: flags.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED),
            mode: flags
                .contains(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
                .then(|| Px4Mode::from_custom_mode(heartbeat.custom_mode)),
        }
    }

    /// True when the state this heartbeat reports is what `request` asks for: a DO_SET_MODE to
    /// the reported mode, an arm while armed, a disarm while disarmed. Other commands have no
    /// effect a heartbeat shows.
    pub fn confirms(&self, request: &CommandRequest) -> bool {
        match CommandKind::of(request) {
            CommandKind::SetMode(mode) => self.mode == Some(mode),
            CommandKind::Arm => self.armed,
            CommandKind::Disarm => !self.armed,
            CommandKind::Land | CommandKind::FlightTermination | CommandKind::Other { .. } => false,
        }
    }
}

/// Why a command could not be submitted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SubmitError {
    /// The same command to the same component is still waiting for its ACK (MAVSDK refuses
    /// these too: two in flight could not be told apart by their ACKs).
    #[error("{command:?} to system {target_system} is still waiting for its acknowledgement")]
    Busy {
        /// The command.
        command: MavCmd,
        /// The target.
        target_system: u8,
    },
}

/// A command that finished.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Finished {
    /// Its id from [`CommandTracker::submit`].
    pub id: CommandId,
    /// What was asked.
    pub request: CommandRequest,
    /// How it ended.
    pub outcome: CommandOutcome,
    /// When it ended (s, the gateway's clock).
    pub at_s: f64,
}

#[derive(Debug, Clone)]
struct Pending {
    id: CommandId,
    request: CommandRequest,
    attempts: u32,
    last_sent_s: f64,
}

impl Pending {
    fn timed_out(&self, now_s: f64) -> Finished {
        Finished {
            id: self.id,
            request: self.request,
            outcome: CommandOutcome::TimedOut {
                attempts: self.attempts,
            },
            at_s: now_s,
        }
    }
}

/// Retries and ACK matching for every vehicle's commands.
#[derive(Debug, Clone)]
pub struct CommandTracker {
    timeout_s: f64,
    retries: u32,
    next_id: CommandId,
    pending: Vec<Pending>,
}

/// The name of MAV_RESULT value `result`.
fn result_name(result: u8) -> &'static str {
    const NAMES: [(MavResult, &str); 7] = [
        (MavResult::MAV_RESULT_ACCEPTED, "MAV_RESULT_ACCEPTED"),
        (
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
            "MAV_RESULT_TEMPORARILY_REJECTED",
        ),
        (MavResult::MAV_RESULT_DENIED, "MAV_RESULT_DENIED"),
        (MavResult::MAV_RESULT_UNSUPPORTED, "MAV_RESULT_UNSUPPORTED"),
        (MavResult::MAV_RESULT_FAILED, "MAV_RESULT_FAILED"),
        (MavResult::MAV_RESULT_IN_PROGRESS, "MAV_RESULT_IN_PROGRESS"),
        (MavResult::MAV_RESULT_CANCELLED, "MAV_RESULT_CANCELLED"),
    ];
    NAMES
        .iter()
        .find(|(r, _)| *r as u8 == result)
        .map_or("MAV_RESULT_OTHER", |(_, name)| name)
}

impl CommandTracker {
    /// `timeout_s` per attempt, `retries` resends after the first attempt.
    pub fn new(timeout_s: f64, retries: u32) -> CommandTracker {
        CommandTracker {
            timeout_s,
            retries,
            next_id: 1,
            pending: Vec::new(),
        }
    }

    /// Registers a command and returns its id and the first COMMAND_LONG to send to
    /// `request.target_system`.
    pub fn submit(
        &mut self,
        request: CommandRequest,
        now_s: f64,
    ) -> Result<(CommandId, COMMAND_LONG_DATA), SubmitError> {
        if self.pending.iter().any(|p| same_key(&p.request, &request)) {
            return Err(SubmitError::Busy {
                command: request.command,
                target_system: request.target_system,
            });
        }
        let id = self.next_id;
        self.next_id += 1;
        self.pending.push(Pending {
            id,
            request,
            attempts: 1,
            last_sent_s: now_s,
        });
        Ok((id, request.to_message(0)))
    }

    /// Handles a COMMAND_ACK that came from (`from_system`, `from_component`). Returns the
    /// command it finishes, if any. IN_PROGRESS acknowledgements restart the timeout instead.
    pub fn on_ack(
        &mut self,
        from_system: u8,
        from_component: u8,
        ack: &COMMAND_ACK_DATA,
        now_s: f64,
    ) -> Option<Finished> {
        let idx = self.pending.iter().position(|p| {
            p.request.command == ack.command
                && p.request.target_system == from_system
                && p.request.target_component == from_component
        })?;
        if ack.result == MavResult::MAV_RESULT_IN_PROGRESS {
            self.pending[idx].last_sent_s = now_s;
            return None;
        }
        let p = self.pending.remove(idx);
        let outcome = if ack.result == MavResult::MAV_RESULT_ACCEPTED {
            CommandOutcome::Accepted
        } else {
            CommandOutcome::Denied {
                result: ack.result as u8,
            }
        };
        Some(Finished {
            id: p.id,
            request: p.request,
            outcome,
            at_s: now_s,
        })
    }

    /// Handles a HEARTBEAT from (`from_system`, `from_component`): finishes, as
    /// [`CommandOutcome::ConfirmedByHeartbeat`], every pending command to that component whose
    /// effect `report` shows (see [`HeartbeatReport::confirms`]).
    pub fn on_heartbeat(
        &mut self,
        from_system: u8,
        from_component: u8,
        report: &HeartbeatReport,
        now_s: f64,
    ) -> Vec<Finished> {
        let mut done = Vec::new();
        self.pending.retain(|p| {
            let r = &p.request;
            let confirmed = r.target_system == from_system
                && r.target_component == from_component
                && report.confirms(r);
            if confirmed {
                done.push(Finished {
                    id: p.id,
                    request: p.request,
                    outcome: CommandOutcome::ConfirmedByHeartbeat,
                    at_s: now_s,
                });
            }
            !confirmed
        });
        done
    }

    /// Advances time: appends resends due to `resend` and returns the commands that timed out.
    pub fn poll(&mut self, now_s: f64, resend: &mut Vec<(u8, COMMAND_LONG_DATA)>) -> Vec<Finished> {
        let mut done = Vec::new();
        let (timeout, retries) = (self.timeout_s, self.retries);
        self.pending.retain_mut(|p| {
            if now_s - p.last_sent_s < timeout {
                return true;
            }
            if p.attempts <= retries {
                resend.push((p.request.target_system, p.request.to_message(p.attempts)));
                p.attempts += 1;
                p.last_sent_s = now_s;
                true
            } else {
                done.push(p.timed_out(now_s));
                false
            }
        });
        done
    }

    /// Commands still waiting.
    pub fn pending(&self) -> usize {
        self.pending.len()
    }

    /// Forgets every pending command to `target_system` (its link is gone), reporting each as
    /// timed out.
    pub fn abandon(&mut self, target_system: u8, now_s: f64) -> Vec<Finished> {
        let mut done = Vec::new();
        self.pending.retain(|p| {
            if p.request.target_system != target_system {
                return true;
            }
            done.push(p.timed_out(now_s));
            false
        });
        done
    }

    /// The earliest time a pending command needs attention (s), if any.
    pub fn next_deadline(&self) -> Option<f64> {
        self.pending
            .iter()
            .map(|p| p.last_sent_s + self.timeout_s)
            .min_by(f64::total_cmp)
    }
}

fn same_key(a: &CommandRequest, b: &CommandRequest) -> bool {
    a.command == b.command
        && a.target_system == b.target_system
        && a.target_component == b.target_component
}

#[cfg(test)]
mod tests {
    use super::*;

    fn arm(target: u8) -> CommandRequest {
        CommandRequest::arm(target, 1)
    }

    fn ack(command: MavCmd, result: MavResult) -> COMMAND_ACK_DATA {
        COMMAND_ACK_DATA {
            command,
            result,
            ..COMMAND_ACK_DATA::DEFAULT
        }
    }

    #[test]
    fn ack_matches_only_the_right_command_and_sender() {
        let mut t = CommandTracker::new(0.5, 2);
        let (id, msg) = t.submit(arm(2), 0.0).unwrap();
        assert_eq!(msg.confirmation, 0);
        assert_eq!(msg.target_system, 2);
        assert!(matches!(
            t.submit(arm(2), 0.1),
            Err(SubmitError::Busy { .. })
        ));
        // Same command from another vehicle, another command from this one: not ours.
        let a = ack(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            MavResult::MAV_RESULT_ACCEPTED,
        );
        assert!(t.on_ack(3, 1, &a, 0.1).is_none());
        assert!(
            t.on_ack(
                2,
                1,
                &ack(MavCmd::MAV_CMD_DO_SET_MODE, MavResult::MAV_RESULT_ACCEPTED),
                0.1
            )
            .is_none()
        );
        assert!(t.on_ack(2, 2, &a, 0.1).is_none());
        let f = t.on_ack(2, 1, &a, 0.2).unwrap();
        assert_eq!(f.id, id);
        assert_eq!(f.outcome, CommandOutcome::Accepted);
        assert_eq!(t.pending(), 0);
    }

    #[test]
    fn retries_then_times_out() {
        let mut t = CommandTracker::new(0.5, 2);
        t.submit(arm(1), 0.0).unwrap();
        let mut out = Vec::new();
        assert!(t.poll(0.4, &mut out).is_empty() && out.is_empty());
        assert!(t.poll(0.5, &mut out).is_empty());
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].1.confirmation, 1);
        assert!(t.poll(1.0, &mut out).is_empty());
        assert_eq!(out[1].1.confirmation, 2);
        let done = t.poll(1.5, &mut out);
        assert_eq!(out.len(), 2);
        assert_eq!(done[0].outcome, CommandOutcome::TimedOut { attempts: 3 });
        assert_eq!(t.pending(), 0);
    }

    #[test]
    fn a_heartbeat_in_the_mode_asked_for_confirms_a_mode_change_whose_acks_were_lost() {
        let mut t = CommandTracker::new(0.5, 1);
        let offboard = CommandRequest::set_mode(Px4Mode::Offboard, 2, 1);
        let (id, _) = t.submit(offboard, 0.0).unwrap();
        let (arm_id, _) = t.submit(arm(2), 0.0).unwrap();
        let in_hold = HeartbeatReport {
            armed: false,
            mode: Some(Px4Mode::Hold),
        };
        let in_offboard = HeartbeatReport {
            armed: true,
            mode: Some(Px4Mode::Offboard),
        };
        // Still in HOLD and disarmed: nothing confirmed; the wrong sender confirms nothing.
        assert!(t.on_heartbeat(2, 1, &in_hold, 0.2).is_empty());
        assert!(t.on_heartbeat(3, 1, &in_offboard, 0.2).is_empty());
        assert!(t.on_heartbeat(2, 2, &in_offboard, 0.2).is_empty());
        // Every ACK lost; the heartbeat reports OFFBOARD and armed before the retries run out.
        let mut out = Vec::new();
        assert!(t.poll(0.5, &mut out).is_empty());
        let done = t.on_heartbeat(2, 1, &in_offboard, 0.7);
        assert_eq!(done.len(), 2);
        for (f, want) in done.iter().zip([id, arm_id]) {
            assert_eq!(f.id, want);
            assert_eq!(f.outcome, CommandOutcome::ConfirmedByHeartbeat);
            assert!(f.outcome.succeeded());
            assert_eq!(f.at_s, 0.7);
        }
        assert_eq!(t.pending(), 0);
        // Nothing left to time out, and a late ACK finds nothing.
        assert!(t.poll(5.0, &mut out).is_empty());
        let late = ack(MavCmd::MAV_CMD_DO_SET_MODE, MavResult::MAV_RESULT_ACCEPTED);
        assert!(t.on_ack(2, 1, &late, 5.1).is_none());
    }

    #[test]
    fn only_the_effect_asked_for_confirms() {
        let hold = CommandRequest::set_mode(Px4Mode::Hold, 1, 1);
        let disarm = CommandRequest::disarm(1, 1);
        let land = CommandRequest::land(1, 1);
        let armed_in_hold = HeartbeatReport {
            armed: true,
            mode: Some(Px4Mode::Hold),
        };
        assert!(armed_in_hold.confirms(&hold));
        assert!(armed_in_hold.confirms(&arm(1)));
        assert!(!armed_in_hold.confirms(&disarm));
        assert!(
            !armed_in_hold.confirms(&land),
            "only mode changes and arming"
        );
        let no_mode = HeartbeatReport {
            armed: false,
            mode: None,
        };
        assert!(!no_mode.confirms(&hold));
        assert!(no_mode.confirms(&disarm));
        assert!(!CommandOutcome::TimedOut { attempts: 4 }.succeeded());
    }

    #[test]
    fn denied_and_in_progress() {
        let mut t = CommandTracker::new(0.5, 0);
        t.submit(arm(1), 0.0).unwrap();
        let ip = ack(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            MavResult::MAV_RESULT_IN_PROGRESS,
        );
        assert!(t.on_ack(1, 1, &ip, 0.4).is_none());
        let mut out = Vec::new();
        // The timeout restarted at 0.4.
        assert!(t.poll(0.8, &mut out).is_empty());
        let d = ack(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            MavResult::MAV_RESULT_DENIED,
        );
        let f = t.on_ack(1, 1, &d, 0.85).unwrap();
        assert_eq!(f.outcome, CommandOutcome::Denied { result: 2 });
        assert_eq!(f.outcome.result_name(), Some("MAV_RESULT_DENIED"));
    }

    #[test]
    fn command_kinds_read_the_request() {
        let kinds = [
            (CommandRequest::arm(1, 1), CommandKind::Arm),
            (CommandRequest::disarm(1, 1), CommandKind::Disarm),
            (
                CommandRequest::set_mode(Px4Mode::Offboard, 1, 1),
                CommandKind::SetMode(Px4Mode::Offboard),
            ),
            (
                CommandRequest::set_mode(Px4Mode::Hold, 1, 1),
                CommandKind::SetMode(Px4Mode::Hold),
            ),
            (CommandRequest::land(1, 1), CommandKind::Land),
        ];
        for (request, kind) in kinds {
            assert_eq!(CommandKind::of(&request), kind);
            let json = serde_json::to_value(kind).unwrap();
            assert_eq!(serde_json::from_value::<CommandKind>(json).unwrap(), kind);
        }
        let json = serde_json::to_value(CommandKind::SetMode(Px4Mode::Offboard)).unwrap();
        assert_eq!(
            json,
            serde_json::json!({"command": "set_mode", "mode": "offboard"})
        );
        for o in [
            CommandOutcome::Accepted,
            CommandOutcome::Denied { result: 4 },
            CommandOutcome::TimedOut { attempts: 4 },
        ] {
            let json = serde_json::to_value(o).unwrap();
            assert_eq!(serde_json::from_value::<CommandOutcome>(json).unwrap(), o);
        }
    }
}
