//! The operator API, tested against a test double of the gateway's `MissionControl`
//! (tests/support): router tests with `oneshot` for every endpoint and error class, the
//! OpenAPI document against the real routes, restart persistence over TCP, the HTTP server's
//! connection limits and timeouts, the telemetry websocket, the recorded track and tlog of
//! a mission, and plans as jobs (cancel, queue limit, turns, interrupted by a restart).

#[path = "../support/mod.rs"]
mod support;

mod audit;
mod http_limits;
mod openapi;
mod plan_jobs;
mod restart;
mod roles;
mod router;
mod team;
mod telemetry_ws_double;
mod track;
mod vehicles;
