//! The audit trail: who asked the station for what, from where, and what came of it.
//!
//! - [`AuditEntry`]: one record to write — the time (ms since 1970), the actor (a token's name,
//!   [`crate::api::auth::ANONYMOUS_ACTOR`] for a request without a valid token,
//!   [`crate::api::auth::LOOPBACK_ACTOR`], or `gcs:<address>` for what a stock ground station
//!   sends through the station's forward: [`gcs_actor`]), the client's address, the request
//!   (`METHOD /path?query`), its body when small ([`MAX_AUDIT_BODY_BYTES`]), the HTTP status and
//!   the outcome (the error's message for a refusal: 401, 403, the interlock's 409, ...).
//! - [`record`]: the hook that writes one (the API's audit layer calls it for every mutating
//!   request; a GCS forward can call it with [`gcs_actor`]). A failed write is logged, never
//!   turned into a failed command: the command already happened.
//! - [`AuditRecord`] / [`AuditQuery`]: what `GET /api/v1/audit` answers and takes (newest first,
//!   filtered by time and actor, paginated).
//!
//! The records live in the store's `audit` table (schema 5), so they survive restarts and a
//! kill -9 like the rest of the store (WAL, `synchronous = FULL`).

use crate::store::{Page, Store};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::net::SocketAddr;

/// Largest request body kept word for word in a record (bytes); a longer one is recorded by its
/// size only (a trajectory upload, say).
pub const MAX_AUDIT_BODY_BYTES: usize = 2048;

/// The actor name of commands a stock ground station sends through the station's forward.
pub fn gcs_actor(addr: SocketAddr) -> String {
    format!("gcs:{addr}")
}

/// One record to write.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AuditEntry {
    /// When (ms since 1970).
    pub time_ms: u64,
    /// Who: a token's name, `anonymous`, `loopback`, or `gcs:<address>`.
    pub actor: String,
    /// The client's address (`ip:port`), or `unknown`.
    pub client: String,
    /// What: `METHOD /path?query` for an API request, or the command's name.
    pub request: String,
    /// The request's body (UTF-8, at most [`MAX_AUDIT_BODY_BYTES`]) or a note of its size.
    pub body: Option<String>,
    /// The HTTP status answered (for a GCS command: its MAV_RESULT mapped as the lead decides).
    pub status: u16,
    /// `ok`, or the error's message.
    pub outcome: String,
}

/// A stored record, as `GET /api/v1/audit` answers it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct AuditRecord {
    /// Its sequence number (increasing with time of writing).
    pub seq: i64,
    /// When (ms since 1970).
    pub time_ms: u64,
    /// When (RFC 3339, UTC).
    pub time: String,
    /// Who: a token's name, `anonymous`, `loopback`, or `gcs:<address>`.
    pub actor: String,
    /// The client's address.
    pub client: String,
    /// `METHOD /path?query`, or the command's name.
    pub request: String,
    /// The request's body when small, or a note of its size.
    pub body: Option<String>,
    /// The HTTP status answered.
    pub status: u16,
    /// `ok`, or the error's message.
    pub outcome: String,
}

/// Which records to list: newest first, from `since_ms` (inclusive) to `until_ms` (exclusive),
/// by one actor, a page of them.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AuditQuery {
    /// Earliest time (ms since 1970), inclusive.
    pub since_ms: Option<u64>,
    /// Latest time (ms since 1970), exclusive.
    pub until_ms: Option<u64>,
    /// Only this actor's records.
    pub actor: Option<String>,
    /// The page.
    pub page: Page,
}

/// Writes `entry` to the store's audit trail; a failure is logged (with the entry) and
/// swallowed: the request it records has already been answered or the command sent.
pub async fn record(store: &Store, entry: AuditEntry) {
    let copy = (entry.actor.clone(), entry.request.clone(), entry.status);
    if let Err(e) = store.insert_audit(entry).await {
        tracing::error!(actor = %copy.0, request = %copy.1, status = copy.2,
            "cannot write the audit record: {e}");
    }
}

/// `body` as a record keeps it: the UTF-8 text up to [`MAX_AUDIT_BODY_BYTES`], else a note.
pub fn body_note(body: &[u8]) -> Option<String> {
    if body.is_empty() {
        return None;
    }
    match std::str::from_utf8(body) {
        Ok(text) if body.len() <= MAX_AUDIT_BODY_BYTES => Some(text.to_string()),
        Ok(_) => Some(format!("<{} bytes>", body.len())),
        Err(_) => Some(format!("<{} bytes, not UTF-8>", body.len())),
    }
}
