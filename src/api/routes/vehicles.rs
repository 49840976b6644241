//! `POST /api/v1/vehicles/{system_id}/command`: the operator's arm, disarm, land or hold to one
//! vehicle, answered with the vehicle's own outcome; refused (409) when it would split a team
//! that is airborne and tied to its payload, unless forced.

use super::missions::control_call;
use super::{Param, ParamKind, Route, error, ok, schema};
use crate::api::AppState;
use crate::api::auth::Access;
use crate::api::auth::Caller;
use crate::api::error::ApiError;
use crate::api::extract::{ApiJson, PathParam};
use crate::config::Role;
use crate::gateway::operator::{OperatorCommand, OperatorError, OperatorOutcome};
use axum::extract::State;
use axum::http::Method;
use axum::routing::post;
use axum::{Extension, Json};
use schemars::JsonSchema;
use serde::Deserialize;
use std::time::Duration;

/// The `{system_id}` of a vehicle: its MAVLink system id.
pub const SYSTEM_ID: Param = Param {
    name: "system_id",
    description: "the vehicle's MAVLink system id (`network.vehicles[i].system_id`)",
    kind: ParamKind::Integer { min: 1, max: 255 },
};

/// The routes of this module.
pub const ROUTES: &[Route] = &[Route {
    method: Method::POST,
    path: "/api/v1/vehicles/{system_id}/command",
    operation_id: "commandVehicle",
    tag: "vehicles",
    summary: "Send arm, disarm, land or hold to one vehicle and answer with its outcome \
              (accepted, denied with the MAV_RESULT, or timed out after the retries)",
    access: Access::Operator,
    path_params: &[SYSTEM_ID],
    query: None,
    body: Some(schema::<VehicleCommandRequest>),
    replies: &[
        ok(schema::<OperatorOutcome>),
        error(
            403,
            "The token lacks the operator role, or `force` is set and it lacks the safety role",
        ),
        error(
            409,
            "Refused by the interlock (the team is airborne and tied: disarm, land or hold \
             of one vehicle needs `force`), the vehicle is not connected, or the same \
             command still waits for its acknowledgement",
        ),
        error(503, "The gateway is not running"),
    ],
    handler: || post(command),
}];

/// The body of `POST /api/v1/vehicles/{system_id}/command`.
#[derive(Debug, Clone, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct VehicleCommandRequest {
    /// What to send.
    pub command: OperatorCommand,
    /// Send it even though the team is airborne and tied to its payload (disarm, land, hold);
    /// needs the safety role as well as the operator's.
    #[serde(default)]
    pub force: bool,
}

/// Longest a handler waits for a vehicle's outcome beyond the tracker's own retries (s): the
/// gateway thread's poll and the reply's trip.
const OUTCOME_SLACK_S: f64 = 1.0;

/// How long a handler waits for the outcome of a command it had sent: every attempt the
/// tracker makes (`network.command_retries` + 1, each `network.command_timeout_s`) plus
/// [`OUTCOME_SLACK_S`]. Also the attempts, which a reply that never came reports.
pub(super) fn outcome_wait(net: &crate::config::NetworkConfig) -> (Duration, u32) {
    let attempts = net.command_retries.saturating_add(1);
    let wait_s = net.command_timeout_s * f64::from(attempts) + OUTCOME_SLACK_S;
    (Duration::from_secs_f64(wait_s), attempts)
}

/// `POST /api/v1/vehicles/{system_id}/command`: 200 with the vehicle's outcome (a denial is an
/// answer, not an error), 404 for a system id not in the team, 409 when refused before sending.
/// A forced command needs the safety role as well (403 naming it).
pub async fn command(
    State(state): State<AppState>,
    Extension(caller): Extension<Caller>,
    PathParam(raw_id): PathParam,
    ApiJson(req): ApiJson<VehicleCommandRequest>,
) -> Result<Json<OperatorOutcome>, ApiError> {
    let system_id = parse_system_id(&raw_id)?;
    let VehicleCommandRequest { command, force } = req;
    if force {
        caller.require(Role::Safety, "a forced vehicle command (`force: true`)")?;
    }
    let submitted = control_call(&state, move |c| {
        c.vehicle_command(system_id, command, force)
    })
    .await?;
    let receiver = submitted.map_err(operator_error)?;
    let (wait, _) = outcome_wait(&state.config().network);
    let outcome = tokio::time::timeout(wait, receiver)
        .await
        .map_err(|_| ApiError::unavailable("the gateway did not report the command's outcome"))?
        .map_err(|_| ApiError::unavailable("the gateway stopped before the command ended"))?;
    Ok(Json(OperatorOutcome {
        system_id,
        command,
        outcome,
    }))
}

/// The path's system id: a whole number 1..=255 (MAVLink's 0 is the broadcast address).
fn parse_system_id(raw: &str) -> Result<u8, ApiError> {
    match raw.parse::<u8>() {
        Ok(id) if id >= 1 => Ok(id),
        _ => Err(ApiError::invalid(
            SYSTEM_ID.name,
            format!("`{raw}` is not a system id (a whole number from 1 to 255)"),
        )),
    }
}

fn operator_error(e: OperatorError) -> ApiError {
    let message = e.to_string();
    match e {
        OperatorError::UnknownVehicle { .. } => ApiError::not_found(SYSTEM_ID.name, message),
        OperatorError::NotConnected { .. }
        | OperatorError::Interlock { .. }
        | OperatorError::Busy { .. } => ApiError::conflict(message),
        OperatorError::Unavailable => ApiError::unavailable(message),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::api::error::ErrorCode;

    #[test]
    fn system_ids_are_whole_numbers_from_one() {
        assert_eq!(parse_system_id("3").unwrap(), 3);
        assert_eq!(parse_system_id("255").unwrap(), 255);
        for bad in ["0", "256", "-1", "1.5", "x", ""] {
            let e = parse_system_id(bad).unwrap_err();
            assert_eq!(e.code(), ErrorCode::Invalid, "{bad}");
        }
    }
}
