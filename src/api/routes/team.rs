//! `POST /api/v1/team/land`, `/team/resume`, `/team/terminate`: the operator's choices for the
//! whole team. Land and resume answer a team the mission holds in the air (a mission from the
//! ground in `holding`); with no mission, land starts a recovery for a team found airborne
//! (after a restart of the station: a new mission, recorded in the store with no plan, that
//! adopts the team as measured and lands it); terminate is the emergency stop, sent only with
//! `{"confirm": true}`.

use super::missions::{control_call, record_previous};
use super::vehicles::outcome_wait;
use super::{Content, Reply, Route, error, ok, schema};
use crate::api::AppState;
use crate::api::auth::Access;
use crate::api::error::ApiError;
use crate::api::extract::ApiJson;
use crate::gateway::commands::CommandOutcome;
use crate::gateway::mission::MissionError;
use crate::gateway::team::{
    TeamCommand, TeamError, TerminationReport, TerminationStatus, VehicleTermination,
};
use axum::Json;
use axum::extract::State;
use axum::http::{Method, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::post;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

const LAND_REFUSED: &str = "The mission is not holding the team in the air (only a hold of a \
                            mission from the ground can be landed), or what made it hold still \
                            stands; with no mission: the team is not airborne (nothing to land: \
                            a vehicle disarmed, the payload on the floor), a vehicle is lost or \
                            motion capture is stale, or a vehicle's parameters are not read yet";

/// The routes of this module.
pub const ROUTES: &[Route] = &[
    Route {
        method: Method::POST,
        path: "/api/v1/team/land",
        operation_id: "landTeam",
        tag: "team",
        summary: "While the mission holds the team in the air: set the payload down where it \
                  is, then land and disarm (the mission ends with its hold's reason). With no \
                  mission and the team found airborne (a restarted station): a recovery \
                  mission adopts it as measured and lands it the same way (back to OFFBOARD, \
                  descend, set_down, release, landing, disarm; `completed` for `recovery`)",
        access: Access::Operator,
        path_params: &[],
        query: None,
        body: None,
        replies: &[
            Reply {
                status: 202,
                description: "Taken by the holding mission (the phase turns `descend`), or a \
                              recovery mission started (its id; `holding` until every vehicle \
                              is back in OFFBOARD, then `descend`)",
                content: Content::Json(schema::<TeamAccepted>),
            },
            error(409, LAND_REFUSED),
            error(503, "The gateway is not running"),
        ],
        handler: || post(land),
    },
    Route {
        method: Method::POST,
        path: "/api/v1/team/resume",
        operation_id: "resumeTeam",
        tag: "team",
        summary: "While the mission holds the team in the air: go back to what the hold \
                  interrupted (climb, following or descent) from where the team is",
        access: Access::Operator,
        path_params: &[],
        query: None,
        body: None,
        replies: &[
            Reply {
                status: 202,
                description: "Taken by the mission; the phase turns back to the one the hold \
                              interrupted",
                content: Content::Json(schema::<TeamAccepted>),
            },
            error(
                409,
                "No mission is flying, it is not holding the team in the air, or what made it \
                 hold still stands (a vehicle lost, out of OFFBOARD, motion capture stale)",
            ),
            error(503, "The gateway is not running"),
        ],
        handler: || post(resume),
    },
    Route {
        method: Method::POST,
        path: "/api/v1/team/terminate",
        operation_id: "terminateTeam",
        tag: "team",
        summary: "EMERGENCY STOP: MAV_CMD_DO_FLIGHTTERMINATION to every connected, armed \
                  vehicle (motors off, the team falls); the flying mission ends `aborted` for \
                  `terminated` and nothing is streamed after it. Needs `{\"confirm\": true}`",
        access: Access::Safety,
        path_params: &[],
        query: None,
        body: Some(schema::<TerminateRequest>),
        replies: &[
            ok(schema::<TerminationReport>),
            error(503, "The gateway is not running"),
        ],
        handler: || post(terminate),
    },
];

/// The answer of a land or resume the mission took.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct TeamAccepted {
    /// The mission that took it (a land with no mission: the recovery mission it started).
    pub mission: String,
    /// What it took.
    pub command: TeamCommand,
}

/// The body of `POST /api/v1/team/terminate`.
#[derive(Debug, Clone, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TerminateRequest {
    /// Must be `true`: the operator confirms that every motor stops and the team falls.
    #[schemars(extend("const" = true))]
    pub confirm: bool,
}

/// `POST /api/v1/team/land`: 202 when the holding mission took it, or with no mission when a
/// recovery of the team found airborne started (recorded first, removed again if refused).
pub async fn land(State(state): State<AppState>) -> Result<Response, ApiError> {
    let command = TeamCommand::Land;
    match control_call(&state, move |c| c.team_command(command)).await? {
        Err(TeamError::NoMission) => recover(state).await,
        answer => accepted(answer.map_err(team_error)?, command),
    }
}

/// A recovery mission recorded (no plan), then started by the gateway.
async fn recover(state: AppState) -> Result<Response, ApiError> {
    record_previous(&state).await?;
    let record = state.store().insert_recovery(state.now_unix_ms()).await?;
    let started = control_call(&state, {
        let id = record.id.clone();
        move |c| c.recover(id)
    })
    .await?;
    if let Err(e) = started {
        state.store().delete_mission(&record.id).await?;
        return Err(team_error(e));
    }
    accepted(record.id, TeamCommand::Land)
}

/// `POST /api/v1/team/resume`: 202 when the holding mission took it.
pub async fn resume(State(state): State<AppState>) -> Result<Response, ApiError> {
    team(state, TeamCommand::Resume).await
}

async fn team(state: AppState, command: TeamCommand) -> Result<Response, ApiError> {
    let mission = control_call(&state, move |c| c.team_command(command))
        .await?
        .map_err(team_error)?;
    accepted(mission, command)
}

/// 202 with the mission that took `command`.
fn accepted(mission: String, command: TeamCommand) -> Result<Response, ApiError> {
    let body = TeamAccepted { mission, command };
    Ok((StatusCode::ACCEPTED, Json(body)).into_response())
}

/// `POST /api/v1/team/terminate`: 200 with every vehicle's part once each sent command ended
/// (a vehicle that did not answer in time reads `timed_out`).
pub async fn terminate(
    State(state): State<AppState>,
    ApiJson(req): ApiJson<TerminateRequest>,
) -> Result<Json<TerminationReport>, ApiError> {
    if !req.confirm {
        return Err(ApiError::invalid(
            "confirm",
            "must be true: flight termination stops every motor and the team falls",
        ));
    }
    let pending = control_call(&state, |c| c.terminate())
        .await?
        .map_err(team_error)?;
    let (wait, attempts) = outcome_wait(&state.config().network);
    let waits = pending
        .vehicles
        .into_iter()
        .map(|(system_id, sent)| async move {
            match sent {
                Err(status) => VehicleTermination {
                    system_id,
                    status,
                    outcome: None,
                },
                Ok(receiver) => {
                    let outcome = match tokio::time::timeout(wait, receiver).await {
                        Ok(Ok(outcome)) => outcome,
                        // The gateway stopped, or it did not report in time: no answer is known.
                        _ => CommandOutcome::TimedOut { attempts },
                    };
                    VehicleTermination {
                        system_id,
                        status: TerminationStatus::Sent,
                        outcome: Some(outcome),
                    }
                }
            }
        });
    let vehicles = futures_util::future::join_all(waits).await;
    Ok(Json(TerminationReport {
        mission: pending.mission,
        vehicles,
    }))
}

fn team_error(e: TeamError) -> ApiError {
    let message = e.to_string();
    match e {
        TeamError::NoMission
        | TeamError::NotHolding { .. }
        | TeamError::CannotFly { .. }
        | TeamError::NotAirborne(_)
        | TeamError::AirborneCannotFly { .. }
        | TeamError::AirborneNotReady(_) => ApiError::conflict(message),
        // A mission started between the land and the recovery: it flies the team.
        TeamError::NoRecovery(MissionError::Busy(_)) => ApiError::conflict(message),
        TeamError::NoRecovery(e) => ApiError::internal(e),
        TeamError::Unavailable => ApiError::unavailable(message),
    }
}
