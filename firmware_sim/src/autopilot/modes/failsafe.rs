//! PX4's failsafe state machine (commander/failsafe/failsafe.cpp, framework.cpp), for the
//! triggers the simulator has: the offboard signal, the ground-station link, and modes that
//! cannot run.
//!
//! - Mode fallback: in OFFBOARD without the offboard signal, `COM_OBL_RC_ACT` picks the action
//!   (0 Position, 1 Altitude, 2 Stabilized, 3 Return, 4 Land, 5 Hold, 6 Terminate, 7 Disarm);
//!   Position falls back to Altitude and Altitude to Stabilized when they cannot run; a
//!   manual-mode fallback without manual control becomes the `NAV_RCL_ACT` action; an intended
//!   mode that cannot run becomes Return. The action clears when its condition clears (the
//!   signal back: OFFBOARD again) and the user may take over by a mode change at once.
//! - Ground-station link loss (`NAV_DLL_ACT`, not in LAND): the user may take over only after
//!   `COM_FAIL_ACT_T` in Hold ("Failsafe activated: entering Hold for N seconds"), then the
//!   action; it clears on a mode change once the link is back, or on disarm.
//! - Every action runs if its mode can, else falls along Position, Altitude, Stabilized, Hold,
//!   Return, Land, Descend, Terminate. Termination never clears.

use super::{Conditions, NavState, Requirement};
use crate::config::{LinkLossAction, OffboardLossAction};

/// A failsafe action, in rising precedence (framework.h `Action`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Action {
    /// None.
    None,
    /// A warning only.
    Warn,
    /// Fall back to Position.
    FallbackPosCtrl,
    /// Fall back to Altitude.
    FallbackAltCtrl,
    /// Fall back to Stabilized.
    FallbackStab,
    /// Hold.
    Hold,
    /// Return.
    Return,
    /// Land.
    Land,
    /// Descend.
    Descend,
    /// Disarm.
    Disarm,
    /// Flight termination.
    Terminate,
}

impl Action {
    /// The mode the action flies, if it flies one.
    pub fn mode(self) -> Option<NavState> {
        match self {
            Action::FallbackPosCtrl => Some(NavState::Position),
            Action::FallbackAltCtrl => Some(NavState::Altitude),
            Action::FallbackStab => Some(NavState::Stabilized),
            Action::Hold => Some(NavState::Hold),
            Action::Return => Some(NavState::Return),
            Action::Land => Some(NavState::Land),
            Action::Descend => Some(NavState::Descend),
            Action::Terminate => Some(NavState::Termination),
            Action::None | Action::Warn | Action::Disarm => None,
        }
    }

    fn is_manual_fallback(self) -> bool {
        matches!(
            self,
            Action::FallbackPosCtrl | Action::FallbackAltCtrl | Action::FallbackStab
        )
    }

    fn allows_user_takeover(self) -> bool {
        matches!(
            self,
            Action::Hold | Action::Return | Action::Land | Action::Descend
        )
    }

    fn can_be_delayed(self) -> bool {
        !matches!(
            self,
            Action::None | Action::Warn | Action::Disarm | Action::Terminate | Action::Hold
        )
    }

    /// The action of a link-loss parameter (`fromNavDllOrRclActParam`).
    pub fn from_link_loss(a: Option<LinkLossAction>) -> Action {
        match a {
            Some(LinkLossAction::Hold) => Action::Hold,
            Some(LinkLossAction::Return) => Action::Return,
            Some(LinkLossAction::Land) => Action::Land,
            Some(LinkLossAction::Terminate) => Action::Terminate,
            Some(LinkLossAction::Disarm) => Action::Disarm,
            Some(LinkLossAction::Disabled | LinkLossAction::HoldNoFailsafe) | None => Action::None,
        }
    }

    /// The action of `COM_OBL_RC_ACT` and the mode it intends (`fromOffboardLossActParam`;
    /// an unknown value is Position, PX4's default branch).
    pub fn from_offboard_loss(a: Option<OffboardLossAction>) -> (Action, Option<NavState>) {
        match a.unwrap_or(OffboardLossAction::Position) {
            OffboardLossAction::Position => (Action::FallbackPosCtrl, Some(NavState::Position)),
            OffboardLossAction::Altitude => (Action::FallbackAltCtrl, Some(NavState::Altitude)),
            OffboardLossAction::Stabilized => (Action::FallbackStab, Some(NavState::Stabilized)),
            OffboardLossAction::Return => (Action::Return, Some(NavState::Return)),
            OffboardLossAction::Land => (Action::Land, Some(NavState::Land)),
            OffboardLossAction::Hold => (Action::Hold, Some(NavState::Hold)),
            OffboardLossAction::Terminate => (Action::Terminate, Some(NavState::Termination)),
            OffboardLossAction::Disarm => (Action::Disarm, None),
        }
    }
}

/// How the user may take over from an action (framework.h `UserTakeoverAllowed`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Takeover {
    Always,
    ModeSwitchOnly,
    Never,
}

/// The failsafe parameters in use.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FailsafeParams {
    /// `COM_OBL_RC_ACT`.
    pub offboard_loss: Option<OffboardLossAction>,
    /// `NAV_RCL_ACT`.
    pub manual_loss: Option<LinkLossAction>,
    /// `NAV_DLL_ACT`.
    pub datalink_loss: Option<LinkLossAction>,
    /// `COM_FAIL_ACT_T` (s).
    pub action_delay_s: f64,
}

/// One update's inputs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FailsafeInputs {
    /// Armed.
    pub armed: bool,
    /// The user's intended mode.
    pub intention: NavState,
    /// A mode was commanded since the last update.
    pub intention_updated: bool,
    /// The conditions.
    pub conditions: Conditions,
    /// The parameters.
    pub params: FailsafeParams,
}

/// What the failsafe decided.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FailsafeOutcome {
    /// The selected action.
    pub action: Action,
    /// The action a Hold delays, if the Hold is a delay.
    pub delayed: Option<Action>,
    /// The mode to fly.
    pub mode: NavState,
    /// The user's intended mode, as the failsafe leaves it.
    pub intention: NavState,
    /// A STATUSTEXT to send: the action escalated.
    pub notice: Option<Notice>,
}

/// A failsafe announcement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Notice {
    /// "Failsafe activated".
    Activated,
    /// "Failsafe activated: entering Hold for N seconds".
    HoldFor {
        /// Whole seconds.
        seconds: u32,
    },
}

impl std::fmt::Display for Notice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Notice::Activated => write!(f, "Failsafe activated"),
            Notice::HoldFor { seconds } => {
                write!(f, "Failsafe activated: entering Hold for {seconds} seconds")
            }
        }
    }
}

/// The ground-station link-loss action while it is registered.
#[derive(Debug, Clone, Copy, PartialEq)]
struct DataLinkAction {
    action: Action,
    /// The link is (still) lost.
    failing: bool,
    takeover: Takeover,
}

/// The failsafe state machine.
#[derive(Debug, Clone, PartialEq)]
pub struct Failsafe {
    selected: Action,
    datalink: Option<DataLinkAction>,
    delay_s: f64,
    start_delay_s: f64,
    takeover_active: bool,
    last_armed: bool,
    last_intention: NavState,
}

impl Failsafe {
    /// Idle, with the action delay `action_delay_s` (COM_FAIL_ACT_T).
    pub fn new(armed: bool, intention: NavState, action_delay_s: f64) -> Failsafe {
        Failsafe {
            selected: Action::None,
            datalink: None,
            delay_s: 0.0,
            start_delay_s: action_delay_s,
            takeover_active: false,
            last_armed: armed,
            last_intention: intention,
        }
    }

    /// The selected action: anything above a warning is a failsafe (HEARTBEAT CRITICAL).
    pub fn selected(&self) -> Action {
        self.selected
    }

    /// In a failsafe.
    pub fn active(&self) -> bool {
        self.selected > Action::Warn
    }

    /// One update of `dt_s` (FailsafeBase::update).
    pub fn update(&mut self, dt_s: f64, gcs_lost: bool, i: &FailsafeInputs) -> FailsafeOutcome {
        let cond = &i.conditions;
        if i.armed != self.last_armed {
            self.datalink = None;
            self.takeover_active = false;
        }
        let mode_changed = i.intention_updated || self.last_intention != i.intention;
        if (mode_changed || self.takeover_active) && self.datalink.is_some_and(|d| !d.failing) {
            self.datalink = None;
        }
        self.delay_s = (self.delay_s - dt_s).max(0.0);

        let fallback = mode_fallback(cond, i.intention, &i.params);
        self.check_datalink(gcs_lost, i);
        if self.selected > Action::Hold
            || cond.failsafe_can_run(NavState::Hold).is_err()
            || self.takeover_active
        {
            self.delay_s = 0.0;
        }

        let mut out = self.select(fallback, i, mode_changed);
        self.update_start_delay(dt_s, out.delayed.is_some(), i.params.action_delay_s);
        out.notice = (out.action > self.selected).then(|| match out.delayed {
            Some(_) if out.action == Action::Hold => Notice::HoldFor {
                seconds: (self.delay_s + 0.5) as u32,
            },
            _ => Notice::Activated,
        });
        if out.action == Action::Warn && self.selected == Action::Warn {
            out.notice = None;
        }
        self.selected = out.action;
        self.last_armed = i.armed;
        self.last_intention = out.intention;
        out
    }

    /// Registers, updates or keeps the ground-station link-loss action.
    fn check_datalink(&mut self, gcs_lost: bool, i: &FailsafeInputs) {
        let ignored = matches!(i.intention, NavState::Land | NavState::Precland) || !i.armed;
        let action = Action::from_link_loss(i.params.datalink_loss);
        let failing = gcs_lost && !ignored && action != Action::None;
        match (&mut self.datalink, failing) {
            (Some(d), f) => d.failing = f,
            (None, true) => {
                // UserTakeoverAllowed::Auto: a Hold delay first when COM_FAIL_ACT_T > 0.1 s.
                let takeover = if matches!(action, Action::Terminate | Action::Disarm) {
                    Takeover::Never
                } else if i.params.action_delay_s > 0.1 {
                    if self.delay_s == 0.0 {
                        self.delay_s = self.start_delay_s;
                    }
                    Takeover::Always
                } else {
                    Takeover::ModeSwitchOnly
                };
                if action >= Action::Hold {
                    self.takeover_active = false;
                }
                self.datalink = Some(DataLinkAction {
                    action,
                    failing: true,
                    takeover,
                });
            }
            (None, false) => {}
        }
    }

    /// FailsafeBase::getSelectedAction.
    fn select(
        &mut self,
        fallback: Action,
        i: &FailsafeInputs,
        mode_changed: bool,
    ) -> FailsafeOutcome {
        let cond = &i.conditions;
        let mut out = FailsafeOutcome {
            action: Action::None,
            delayed: None,
            mode: i.intention,
            intention: i.intention,
            notice: None,
        };
        if i.intention == NavState::Termination || self.selected == Action::Terminate {
            out.action = Action::Terminate;
            out.mode = NavState::Termination;
            return out;
        }
        if !i.armed {
            self.takeover_active = false;
            return out;
        }
        let mut action = fallback;
        let mut takeover = Takeover::Always;
        if let Some(d) = self.datalink {
            takeover = takeover.max(d.takeover);
            action = action.max(d.action);
        }
        if self.delay_s > 0.0
            && !self.takeover_active
            && takeover <= Takeover::ModeSwitchOnly
            && action.can_be_delayed()
        {
            out.delayed = Some(action);
            action = Action::Hold;
            takeover = Takeover::ModeSwitchOnly;
        }
        let want = mode_changed && self.selected > Action::Warn;
        let allowed = takeover != Takeover::Never && (self.takeover_active || want);
        self.takeover_active = false;
        if action.allows_user_takeover() && allowed {
            action = Action::Warn;
            out.delayed = None;
            self.takeover_active = true;
            action = action.max(mode_fallback(cond, i.intention, &i.params));
        }
        action = resolve_chain(action, cond);
        // Already landing or returning: not into Return again.
        let resumes = |mode: NavState, a: Option<Action>| {
            i.intention == mode && a == Some(Action::Return) && cond.failsafe_can_run(mode).is_ok()
        };
        if resumes(NavState::Land, Some(action))
            || resumes(NavState::Land, out.delayed)
            || resumes(NavState::Return, Some(action))
            || resumes(NavState::Return, out.delayed)
        {
            action = Action::Warn;
            out.delayed = None;
        }
        out.action = action;
        out.mode = action.mode().unwrap_or(i.intention);
        out
    }

    /// FailsafeBase::updateStartDelay: the delay shortens while delaying and regrows slowly.
    fn update_start_delay(&mut self, dt_s: f64, delaying: bool, configured_s: f64) {
        if delaying {
            self.start_delay_s = (self.start_delay_s - dt_s).max(0.0);
        } else {
            self.start_delay_s = (self.start_delay_s + dt_s / 4.0).min(configured_s);
        }
    }
}

/// Failsafe::checkModeFallback.
fn mode_fallback(cond: &Conditions, intention: NavState, p: &FailsafeParams) -> Action {
    let mut action = Action::None;
    let mut mode = intention;
    let needs_signal = mode.requirements().contains(Requirement::OffboardSignal);
    if !cond.offboard_signal && needs_signal {
        let (a, m) = Action::from_offboard_loss(p.offboard_loss);
        if a == Action::Disarm {
            return a;
        }
        action = a;
        if let Some(m) = m {
            mode = m;
        }
    }
    if mode == NavState::Position && cond.failsafe_can_run(mode).is_err() {
        action = Action::FallbackAltCtrl;
        mode = NavState::Altitude;
    }
    if mode == NavState::Altitude && cond.failsafe_can_run(mode).is_err() {
        action = Action::FallbackStab;
        mode = NavState::Stabilized;
    }
    if !cond.manual_control && action.is_manual_fallback() {
        action = Action::from_link_loss(p.manual_loss);
    }
    if cond.failsafe_can_run(mode).is_err() {
        action = Action::Return;
    }
    action
}

/// The fall-through of getSelectedAction: the first action of the chain from `action` whose
/// mode can run.
fn resolve_chain(action: Action, cond: &Conditions) -> Action {
    const CHAIN: [Action; 7] = [
        Action::FallbackPosCtrl,
        Action::FallbackAltCtrl,
        Action::FallbackStab,
        Action::Hold,
        Action::Return,
        Action::Land,
        Action::Descend,
    ];
    let Some(start) = CHAIN.iter().position(|a| *a == action) else {
        return action;
    };
    for a in &CHAIN[start..] {
        if let Some(m) = a.mode()
            && cond.failsafe_can_run(m).is_ok()
        {
            return *a;
        }
    }
    Action::Terminate
}

#[cfg(test)]
mod tests {
    use super::*;

    fn inputs(c: Conditions, obl: OffboardLossAction) -> FailsafeInputs {
        FailsafeInputs {
            armed: true,
            intention: NavState::Offboard,
            intention_updated: false,
            conditions: c,
            params: FailsafeParams {
                offboard_loss: Some(obl),
                manual_loss: Some(LinkLossAction::Return),
                datalink_loss: Some(LinkLossAction::Disabled),
                action_delay_s: 5.0,
            },
        }
    }

    #[test]
    fn offboard_loss_follows_com_obl_rc_act_and_its_fallback_chain() {
        let mut lost = Conditions::all_met();
        lost.offboard_signal = false;
        let run = |c: Conditions, a: OffboardLossAction| {
            let mut f = Failsafe::new(true, NavState::Offboard, 5.0);
            f.update(0.01, false, &inputs(c, a))
        };
        assert_eq!(run(lost, OffboardLossAction::Hold).mode, NavState::Hold);
        assert_eq!(run(lost, OffboardLossAction::Land).mode, NavState::Land);
        assert_eq!(
            run(lost, OffboardLossAction::Position).mode,
            NavState::Position
        );
        assert_eq!(
            run(lost, OffboardLossAction::Terminate).mode,
            NavState::Termination
        );
        assert_eq!(run(lost, OffboardLossAction::Disarm).action, Action::Disarm);
        // No global position: Hold cannot run, Return cannot either; Land.
        let mut no_global = lost;
        no_global.global_position = false;
        assert_eq!(
            run(no_global, OffboardLossAction::Hold).mode,
            NavState::Land
        );
        // No position at all: Descend.
        no_global.local_position = false;
        assert_eq!(
            run(no_global, OffboardLossAction::Hold).mode,
            NavState::Descend
        );
        // Position without manual control becomes NAV_RCL_ACT (Return).
        let mut no_rc = lost;
        no_rc.manual_control = false;
        assert_eq!(
            run(no_rc, OffboardLossAction::Position).mode,
            NavState::Return
        );
        // The signal back: OFFBOARD again (the action clears with its condition).
        let mut f = Failsafe::new(true, NavState::Offboard, 5.0);
        let o = f.update(0.01, false, &inputs(lost, OffboardLossAction::Hold));
        assert_eq!(o.notice, Some(Notice::Activated));
        assert!(f.active());
        let o = f.update(
            0.01,
            false,
            &inputs(Conditions::all_met(), OffboardLossAction::Hold),
        );
        assert_eq!(o.mode, NavState::Offboard);
        assert!(!f.active());
    }

    #[test]
    fn a_lost_ground_station_holds_com_fail_act_t_before_its_action() {
        let mut f = Failsafe::new(true, NavState::Hold, 5.0);
        let mut i = inputs(Conditions::all_met(), OffboardLossAction::Hold);
        i.intention = NavState::Hold;
        i.params.datalink_loss = Some(LinkLossAction::Land);
        let o = f.update(0.01, true, &i);
        assert_eq!(o.action, Action::Hold);
        assert_eq!(o.delayed, Some(Action::Land));
        assert_eq!(o.notice, Some(Notice::HoldFor { seconds: 5 }));
        let mut t: f64 = 0.01;
        let mut landed_at = None;
        while t < 7.0 {
            let o = f.update(0.01, true, &i);
            t += 0.01;
            if o.mode == NavState::Land && landed_at.is_none() {
                landed_at = Some(t);
            }
        }
        let at = landed_at.expect("Land after the delay");
        assert!((at - 5.0).abs() < 0.05, "Land at {at} s");
        // Not in LAND: the link-loss failsafe is ignored there.
        let mut g = Failsafe::new(true, NavState::Land, 5.0);
        i.intention = NavState::Land;
        assert_eq!(g.update(0.01, true, &i).action, Action::None);
    }
}
