//! `GET /api/v1/audit`: the audit trail ([`crate::audit`]), newest first, filtered by time and
//! actor, paginated; an observer may read it.

use super::{Items, MAX_PAGE, PageQuery, Route, inline, ok, schema};
use crate::api::AppState;
use crate::api::auth::Access;
use crate::api::error::ApiError;
use crate::api::extract::ApiQuery;
use crate::audit::{AuditQuery, AuditRecord};
use axum::Json;
use axum::extract::State;
use axum::http::Method;
use axum::routing::get;
use schemars::JsonSchema;
use serde::Deserialize;

/// The routes of this module.
pub const ROUTES: &[Route] = &[Route {
    method: Method::GET,
    path: "/api/v1/audit",
    operation_id: "listAudit",
    tag: "audit",
    summary: "The audit trail: every mutating request (refusals included: 401, 403, the \
              interlock's 409) with its time, actor (token name), client address, request, \
              status and outcome; newest first",
    access: Access::Observer,
    path_params: &[],
    query: Some(inline::<AuditListQuery>),
    body: None,
    replies: &[ok(schema::<Items<AuditRecord>>)],
    handler: || get(list),
}];

/// `?since_ms=&until_ms=&actor=&limit=&offset=` of `GET /api/v1/audit`.
#[derive(Debug, Clone, Default, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct AuditListQuery {
    /// Only records at or after this time (ms since 1970).
    #[schemars(range(min = 0, max = i64::MAX))]
    #[serde(default, deserialize_with = "crate::api::whole::query")]
    pub since_ms: Option<u64>,
    /// Only records before this time (ms since 1970).
    #[schemars(range(min = 0, max = i64::MAX))]
    #[serde(default, deserialize_with = "crate::api::whole::query")]
    pub until_ms: Option<u64>,
    /// Only this actor's records (a token's name, `anonymous`, `loopback`, `gcs:<address>`).
    #[serde(default)]
    pub actor: Option<String>,
    /// Most items to return.
    #[schemars(range(min = 1, max = MAX_PAGE), extend("default" = super::DEFAULT_PAGE))]
    #[serde(default, deserialize_with = "crate::api::whole::query")]
    pub limit: Option<u32>,
    /// Items to skip.
    #[schemars(range(min = 0, max = u32::MAX), extend("default" = 0))]
    #[serde(default, deserialize_with = "crate::api::whole::query")]
    pub offset: Option<u32>,
}

/// `GET /api/v1/audit`.
pub async fn list(
    State(state): State<AppState>,
    ApiQuery(q): ApiQuery<AuditListQuery>,
) -> Result<Json<Items<AuditRecord>>, ApiError> {
    let page = PageQuery {
        limit: q.limit,
        offset: q.offset,
    }
    .page()?;
    let query = AuditQuery {
        since_ms: q.since_ms,
        until_ms: q.until_ms,
        actor: q.actor,
        page,
    };
    let items = state.store().audit(query).await?;
    Ok(Json(Items { items }))
}
