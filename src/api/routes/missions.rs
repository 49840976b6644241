//! `POST/GET /api/v1/missions`, `POST /api/v1/missions/{id}/abort`: flying stored plans through
//! the gateway's [`MissionControl`]; `GET /api/v1/missions/{id}/track` and `/tlog`: what a
//! mission recorded, for replays and downloads.

use super::{
    Content, Created, ID, Items, PageQuery, Reply, Route, created, error, inline, ok, schema,
};
use crate::api::AppState;
use crate::api::auth::Access;
use crate::api::error::ApiError;
use crate::api::extract::{ApiJson, ApiQuery, PathParam};
use crate::api::ws::{FrameAttachments, attachments};
use crate::gateway::mission::{MissionControl, MissionError, MissionStatus};
use crate::gateway::track::{MissionFiles, TrackError, TrackRecord, read_track};
use crate::store::{MissionRecord, phase_name};
use axum::Json;
use axum::body::{Body, Bytes};
use axum::extract::State;
use axum::http::{HeaderValue, Method, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::io::ErrorKind;
use std::sync::Arc;

/// The routes of this module.
pub const ROUTES: &[Route] = &[
    Route {
        method: Method::POST,
        path: "/api/v1/missions",
        operation_id: "createMission",
        tag: "missions",
        summary: "Fly a stored plan (one mission at a time)",
        access: Access::Operator,
        path_params: &[],
        query: None,
        body: Some(schema::<MissionRequest>),
        replies: &[
            created(schema::<MissionView>),
            error(404, "No plan with that plan_id"),
            error(
                409,
                "Another mission is flying, or the plan is not done (its status named)",
            ),
            error(422, "The plan cannot be flown with this team"),
            error(503, "The gateway is not running"),
        ],
        handler: || post(create),
    },
    Route {
        method: Method::GET,
        path: "/api/v1/missions",
        operation_id: "listMissions",
        tag: "missions",
        summary: "The missions, newest first (the flying one live)",
        access: Access::Observer,
        path_params: &[],
        query: Some(inline::<PageQuery>),
        body: None,
        replies: &[ok(schema::<Items<MissionView>>)],
        handler: || get(list),
    },
    Route {
        method: Method::GET,
        path: "/api/v1/missions/{id}",
        operation_id: "getMission",
        tag: "missions",
        summary: "One mission: live while it flies, else its recorded final state",
        access: Access::Observer,
        path_params: &[ID],
        query: None,
        body: None,
        replies: &[ok(schema::<MissionView>)],
        handler: || get(get_one),
    },
    Route {
        method: Method::GET,
        path: "/api/v1/missions/{id}/track",
        operation_id: "getMissionTrack",
        tag: "missions",
        summary: "The mission's recorded control steps (desired pose, goals, cone \
                  coordinates, tensions, progress, errors, setpoints), decimated, for replays",
        access: Access::Observer,
        path_params: &[ID],
        query: Some(inline::<TrackQuery>),
        body: None,
        replies: &[
            ok(schema::<MissionTrack>),
            error(404, "No mission with that id, or it recorded no track"),
        ],
        handler: || get(track),
    },
    Route {
        method: Method::GET,
        path: "/api/v1/missions/{id}/tlog",
        operation_id: "getMissionTlog",
        tag: "missions",
        summary: "The mission's tlog (every MAVLink frame sent and received, QGroundControl's \
                  format) as a download",
        access: Access::Observer,
        path_params: &[ID],
        query: None,
        body: None,
        replies: &[
            Reply {
                status: 200,
                description: "The tlog (Content-Disposition: attachment with its file name)",
                content: Content::Binary,
            },
            error(404, "No mission with that id, or it has no tlog"),
        ],
        handler: || get(tlog),
    },
    Route {
        method: Method::POST,
        path: "/api/v1/missions/{id}/abort",
        operation_id: "abortMission",
        tag: "missions",
        summary: "Abort a flying mission: the whole team holds where it is",
        access: Access::Operator,
        path_params: &[ID],
        query: None,
        body: None,
        replies: &[
            Reply {
                status: 202,
                description: "Abort sent to the gateway; the phase turns `aborted`",
                content: Content::Json(schema::<MissionView>),
            },
            error(409, "The mission is not flying"),
            error(503, "The gateway is not running"),
        ],
        handler: || post(abort),
    },
];

/// The body of `POST /api/v1/missions`.
#[derive(Debug, Clone, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct MissionRequest {
    /// The stored plan to fly.
    pub plan_id: String,
}

/// A mission as the API shows it.
#[derive(Debug, Clone, Serialize, JsonSchema)]
#[schemars(rename = "Mission")]
pub struct MissionView {
    /// Its id.
    pub id: String,
    /// The plan it flies; `null` for a recovery (the team found airborne with no mission,
    /// landed on the operator's word by `POST /api/v1/team/land`: no plan).
    pub plan_id: Option<String>,
    /// When it was created (RFC 3339, UTC).
    #[schemars(extend("format" = "date-time"))]
    pub created_at: String,
    /// When its state was last recorded in the store (RFC 3339, UTC).
    #[schemars(extend("format" = "date-time"))]
    pub updated_at: String,
    /// True when `status` comes from the gateway's live telemetry (the current mission), false
    /// when it is the recorded state.
    pub live: bool,
    /// True when the phase is final: nothing more will happen to this mission.
    #[serde(rename = "final")]
    pub is_final: bool,
    /// Phase, progress, metrics, failsafe reason, tlog path, events.
    pub status: MissionStatus,
}

impl MissionView {
    /// The record, with the live status when the gateway's current mission is this one.
    fn new(record: MissionRecord, live: Option<&MissionStatus>) -> MissionView {
        let (live, status) = match live {
            Some(s) if s.id == record.id => (true, s.clone()),
            _ => (false, record.status),
        };
        MissionView {
            id: record.id,
            plan_id: record.plan_id,
            created_at: record.created_at,
            updated_at: record.updated_at,
            live,
            is_final: status.phase.is_final(),
            status,
        }
    }
}

/// Calls the gateway on the blocking pool: the trait's methods return promptly, but an
/// implementation may wait for its own thread (the UDP gateway waits up to 2 s for a reply).
pub(super) async fn control_call<T: Send + 'static>(
    state: &AppState,
    f: impl FnOnce(&dyn MissionControl) -> T + Send + 'static,
) -> Result<T, ApiError> {
    let control = state.control().clone();
    tokio::task::spawn_blocking(move || f(control.as_ref()))
        .await
        .map_err(ApiError::internal)
}

/// Records the previous mission's final state before a new mission replaces it in the
/// telemetry: it may not have reached the recorder yet (it skips snapshots).
pub(super) async fn record_previous(state: &AppState) -> Result<(), ApiError> {
    if let Some(previous) = current(state).filter(|m| m.phase.is_final()) {
        state
            .store()
            .update_mission(previous, state.now_unix_ms())
            .await?;
    }
    Ok(())
}

fn current(state: &AppState) -> Option<MissionStatus> {
    state.control().telemetry().mission.clone()
}

/// `POST /api/v1/missions`: takes the `done` plan job `plan_id` (409 naming the status of one
/// that is not), records the mission, then asks the gateway to fly it; if the
/// gateway refuses (busy 409, bad plan 422, not running 503), the record is removed again.
pub async fn create(
    State(state): State<AppState>,
    ApiJson(req): ApiJson<MissionRequest>,
) -> Result<Created<MissionView>, ApiError> {
    let plan = super::plans::done_plan(&state, &req.plan_id, "plan_id").await?;
    record_previous(&state).await?;
    let record = state
        .store()
        .insert_mission(
            plan.id.clone(),
            plan.plan.waypoints.len(),
            state.now_unix_ms(),
        )
        .await?;
    let started = control_call(&state, {
        let id = record.id.clone();
        let plan = Arc::new(plan.plan);
        move |c| c.start(id, plan)
    })
    .await?;
    if let Err(e) = started {
        state.store().delete_mission(&record.id).await?;
        return Err(e.into());
    }
    let view = MissionView::new(record, current(&state).as_ref());
    Ok(Created::new("/api/v1/missions", &view.id.clone(), view))
}

/// `GET /api/v1/missions`.
pub async fn list(
    State(state): State<AppState>,
    ApiQuery(q): ApiQuery<PageQuery>,
) -> Result<Json<Items<MissionView>>, ApiError> {
    let live = current(&state);
    let items = state
        .store()
        .missions(q.page()?)
        .await?
        .into_iter()
        .map(|r| MissionView::new(r, live.as_ref()))
        .collect();
    Ok(Json(Items { items }))
}

async fn find(state: &AppState, id: &str) -> Result<MissionRecord, ApiError> {
    state
        .store()
        .mission(id)
        .await?
        .ok_or_else(|| ApiError::not_found("id", format!("no mission `{id}`")))
}

/// `GET /api/v1/missions/{id}`.
pub async fn get_one(
    State(state): State<AppState>,
    PathParam(id): PathParam,
) -> Result<Json<MissionView>, ApiError> {
    let record = find(&state, &id).await?;
    Ok(Json(MissionView::new(record, current(&state).as_ref())))
}

/// `POST /api/v1/missions/{id}/abort`: 202 when the gateway took the abort, 409 when the mission
/// is not flying.
pub async fn abort(
    State(state): State<AppState>,
    PathParam(id): PathParam,
) -> Result<Response, ApiError> {
    let record = find(&state, &id).await?;
    let aborted = control_call(&state, {
        let id = id.clone();
        move |c| c.abort(&id)
    })
    .await?;
    match aborted {
        Ok(()) => {}
        Err(MissionError::NotActive(_)) => {
            let view = MissionView::new(record, current(&state).as_ref());
            return Err(ApiError::conflict(format!(
                "mission `{id}` is not flying (phase `{}`)",
                phase_name(view.status.phase)
            )));
        }
        Err(e) => return Err(e.into()),
    }
    let view = MissionView::new(record, current(&state).as_ref());
    Ok((StatusCode::ACCEPTED, Json(view)).into_response())
}

/// Samples a track answer holds by default.
pub const DEFAULT_TRACK_POINTS: usize = 2000;
/// Fewest samples a track answer may be asked for: the first and the last.
pub const MIN_TRACK_POINTS: usize = 2;
/// Most samples a track answer holds.
pub const MAX_TRACK_POINTS: usize = 20_000;

/// `?max_points=` of `GET /api/v1/missions/{id}/track`.
#[derive(Debug, Clone, Default, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TrackQuery {
    /// Most samples to return: evenly spaced, the last one always included.
    #[schemars(
        range(min = MIN_TRACK_POINTS, max = MAX_TRACK_POINTS),
        extend("default" = DEFAULT_TRACK_POINTS)
    )]
    #[serde(default, deserialize_with = "crate::api::whole::query")]
    pub max_points: Option<usize>,
}

/// One sample of a track answer: the recorded step and the payload triangle's corners.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct TrackPoint {
    /// The step as the station recorded it.
    #[serde(flatten)]
    pub record: TrackRecord,
    /// The payload's attachment points at the measured and the desired pose (m, world).
    pub payload_attachments_m: FrameAttachments,
}

/// `GET /api/v1/missions/{id}/track`: the mission's recorded control steps, decimated.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct MissionTrack {
    /// The mission.
    pub mission_id: String,
    /// Control steps recorded.
    pub total_samples: usize,
    /// One sample kept out of every `stride` (the last one always kept).
    pub stride: usize,
    /// Damaged lines skipped (a torn last line after a crash).
    pub skipped: usize,
    /// The samples, oldest first.
    pub samples: Vec<TrackPoint>,
}

/// The 404 of a mission that is stored but has no `what` file.
fn not_recorded(id: &str, what: &str) -> ApiError {
    ApiError::not_found(
        "id",
        format!("mission `{id}` has no {what} (it never reached the gateway's control loop)"),
    )
}

/// `GET /api/v1/missions/{id}/track`: at most `max_points` evenly spaced control steps of the
/// mission's track (desired pose, goals, cone coordinates, tensions, progress, errors,
/// setpoints), with the payload triangles; live while the mission flies.
pub async fn track(
    State(state): State<AppState>,
    PathParam(id): PathParam,
    ApiQuery(q): ApiQuery<TrackQuery>,
) -> Result<Json<MissionTrack>, ApiError> {
    let max_points = q.max_points.unwrap_or(DEFAULT_TRACK_POINTS);
    if !(MIN_TRACK_POINTS..=MAX_TRACK_POINTS).contains(&max_points) {
        return Err(ApiError::invalid(
            "max_points",
            format!("must be in {MIN_TRACK_POINTS}..={MAX_TRACK_POINTS}, got {max_points}"),
        ));
    }
    find(&state, &id).await?;
    let path = MissionFiles::of(state.config(), &id).track;
    let read = tokio::task::spawn_blocking(move || read_track(&path, max_points))
        .await
        .map_err(ApiError::internal)?;
    let track = match read {
        Ok(t) => t,
        Err(TrackError::Io { source, .. }) if source.kind() == ErrorKind::NotFound => {
            return Err(not_recorded(&id, "recorded track"));
        }
        Err(e) => return Err(ApiError::internal(e)),
    };
    let payload = state.payload();
    let samples = track
        .records
        .into_iter()
        .map(|record| TrackPoint {
            payload_attachments_m: FrameAttachments {
                measured: attachments(payload, Some(&record.step.payload)),
                desired: attachments(payload, record.step.desired.as_ref()),
            },
            record,
        })
        .collect();
    Ok(Json(MissionTrack {
        mission_id: id,
        total_samples: track.total,
        stride: track.stride,
        skipped: track.skipped,
        samples,
    }))
}

/// Bytes per chunk of a streamed tlog.
const TLOG_CHUNK_BYTES: usize = 64 * 1024;

/// `GET /api/v1/missions/{id}/tlog`: the mission's tlog as a download
/// (`application/octet-stream`, `Content-Disposition: attachment; filename="<id>.tlog"`),
/// streamed from disk in chunks; while the mission flies, the bytes written so far.
pub async fn tlog(
    State(state): State<AppState>,
    PathParam(id): PathParam,
) -> Result<Response, ApiError> {
    find(&state, &id).await?;
    let path = MissionFiles::of(state.config(), &id).tlog;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_else(|| "mission.tlog".into());
    let opened = tokio::task::spawn_blocking(move || {
        let file = std::fs::File::open(&path)?;
        let len = file.metadata()?.len();
        Ok::<_, std::io::Error>((file, len))
    })
    .await
    .map_err(ApiError::internal)?;
    let (file, len) = match opened {
        Ok(f) => f,
        Err(e) if e.kind() == ErrorKind::NotFound => return Err(not_recorded(&id, "tlog")),
        Err(e) => return Err(ApiError::internal(e)),
    };
    let (tx, rx) = tokio::sync::mpsc::channel::<std::io::Result<Bytes>>(4);
    tokio::task::spawn_blocking(move || {
        use std::io::Read;
        // Exactly the length announced, even if the log grows meanwhile.
        let mut reader = file.take(len);
        let mut buf = vec![0u8; TLOG_CHUNK_BYTES];
        loop {
            let chunk = match reader.read(&mut buf) {
                Ok(0) => break,
                Ok(n) => Ok(Bytes::copy_from_slice(&buf[..n])),
                Err(e) => Err(e),
            };
            let failed = chunk.is_err();
            if tx.blocking_send(chunk).is_err() || failed {
                break;
            }
        }
    });
    let chunks = futures_util::stream::unfold(rx, |mut rx| async move {
        rx.recv().await.map(|chunk| (chunk, rx))
    });
    let headers = [
        (
            header::CONTENT_TYPE,
            HeaderValue::from_static("application/octet-stream"),
        ),
        (
            header::CONTENT_DISPOSITION,
            HeaderValue::from_str(&format!("attachment; filename=\"{name}\""))
                .map_err(ApiError::internal)?,
        ),
        (header::CONTENT_LENGTH, HeaderValue::from(len)),
    ];
    Ok((StatusCode::OK, headers, Body::from_stream(chunks)).into_response())
}
