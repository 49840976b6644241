//! Bearer-token authentication.
//!
//! The token comes from `api.token`, else from the environment variable named by
//! `api.token_env`. Each route has an [`Access`] class:
//! - [`Access::Public`]: the dashboard's files, `GET /api/v1/health`, `GET /api/v1/openapi.json`;
//! - [`Access::Read`]: the other GETs; they need the token, except that with
//!   `api.open_reads_on_loopback` a client whose address and `Host` header are both loopback may
//!   read without one (the `Host` check keeps DNS-rebinding pages out);
//! - [`Access::Operate`]: every POST and the telemetry websocket: always the token.
//!
//! With no token configured, every request that needs one is refused with 401 and a message
//! saying how to set one: the API never runs open by accident. Tokens are compared in constant
//! time.
//!
//! Browsers cannot set headers on a websocket, so the telemetry endpoint also takes the token as
//! a subprotocol: the client offers [`WS_PROTOCOL`] and `bearer.<token as base64url>`, and the
//! server selects [`WS_PROTOCOL`].

use super::error::ApiError;
use crate::config::ApiConfig;
use axum::extract::ConnectInfo;
use axum::http::request::Parts;
use axum::http::{HeaderMap, header};
use base64::Engine;
use base64::engine::general_purpose::URL_SAFE_NO_PAD;
use std::net::{IpAddr, SocketAddr};
use subtle::ConstantTimeEq;

/// The telemetry websocket's subprotocol.
pub const WS_PROTOCOL: &str = "skyhook.telemetry.v1";

/// Prefix of the subprotocol carrying the token (base64url, no padding) on a websocket upgrade.
pub const WS_BEARER_PREFIX: &str = "bearer.";

/// Least token length (characters), as `api.token` is validated.
pub const MIN_TOKEN_LEN: usize = 16;

/// Who may call a route; the OpenAPI document writes it as `x-skyhook-access` in these names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Access {
    /// Anyone.
    Public,
    /// Token holders, and loopback clients when `api.open_reads_on_loopback` is set.
    Read,
    /// Token holders only.
    Operate,
}

impl Access {
    /// True when a request of this class may need the token.
    pub fn needs_token(self) -> bool {
        self != Access::Public
    }
}

/// Where the token came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum TokenSource {
    /// `api.token` in the configuration.
    Config,
    /// The environment variable of that name.
    Env(String),
    /// Nowhere: requests that need a token are refused.
    None,
}

/// A token from the environment that cannot be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("environment variable `{var}` (api.token_env): {reason}")]
pub struct AuthError {
    /// The variable.
    pub var: String,
    /// What is wrong with its value.
    pub reason: String,
}

/// The API's authentication policy.
#[derive(Clone)]
pub struct Auth {
    token: Option<Vec<u8>>,
    source: TokenSource,
    env_var: String,
    open_reads_on_loopback: bool,
}

impl std::fmt::Debug for Auth {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Auth")
            .field("source", &self.source)
            .field("open_reads_on_loopback", &self.open_reads_on_loopback)
            .finish_non_exhaustive()
    }
}

impl Auth {
    /// The policy of `api`, reading the process environment for `api.token_env`.
    pub fn from_config(api: &ApiConfig) -> Result<Auth, AuthError> {
        Auth::from_config_and_env(api, |name| std::env::var(name).ok())
    }

    /// The policy of `api`, with `env` looking up environment variables.
    pub fn from_config_and_env(
        api: &ApiConfig,
        env: impl Fn(&str) -> Option<String>,
    ) -> Result<Auth, AuthError> {
        let (token, source) = match (&api.token, env(&api.token_env)) {
            (Some(t), _) => (Some(t.clone().into_bytes()), TokenSource::Config),
            (None, Some(t)) => {
                let reason = if t.len() < MIN_TOKEN_LEN {
                    Some(format!("must be at least {MIN_TOKEN_LEN} characters"))
                } else if !t.bytes().all(|b| b.is_ascii_graphic()) {
                    Some("must be printable ASCII without spaces".to_string())
                } else {
                    None
                };
                if let Some(reason) = reason {
                    return Err(AuthError {
                        var: api.token_env.clone(),
                        reason,
                    });
                }
                (
                    Some(t.into_bytes()),
                    TokenSource::Env(api.token_env.clone()),
                )
            }
            (None, None) => (None, TokenSource::None),
        };
        Ok(Auth {
            token,
            source,
            env_var: api.token_env.clone(),
            open_reads_on_loopback: api.open_reads_on_loopback,
        })
    }

    /// True when a token is configured.
    pub fn token_configured(&self) -> bool {
        self.token.is_some()
    }

    /// Where the token came from.
    pub fn source(&self) -> &TokenSource {
        &self.source
    }

    /// Whether loopback clients may read without a token.
    pub fn open_reads_on_loopback(&self) -> bool {
        self.open_reads_on_loopback
    }

    /// Decides whether the request in `parts` may call a route of class `access`.
    pub fn check(&self, access: Access, parts: &Parts) -> Result<(), ApiError> {
        if access == Access::Public {
            return Ok(());
        }
        match presented_token(&parts.headers)? {
            Some(presented) => match &self.token {
                Some(token) if bool::from(token.as_slice().ct_eq(presented.as_slice())) => Ok(()),
                Some(_) => Err(ApiError::unauthorized("the bearer token is wrong")),
                None => Err(self.no_token_configured()),
            },
            None if access == Access::Read
                && self.open_reads_on_loopback
                && is_loopback_request(parts) =>
            {
                Ok(())
            }
            None if self.token.is_none() => Err(self.no_token_configured()),
            None => Err(ApiError::unauthorized(
                "this endpoint needs the header `Authorization: Bearer <token>`",
            )),
        }
    }

    fn no_token_configured(&self) -> ApiError {
        ApiError::unauthorized(format!(
            "no API token is configured, so this endpoint is closed: set `api.token` in the \
             configuration or the environment variable `{}` (at least {MIN_TOKEN_LEN} printable \
             characters) and restart",
            self.env_var
        ))
    }
}

/// The token of `Authorization: Bearer <token>`, or of a `bearer.<base64url>` websocket
/// subprotocol on an upgrade request.
fn presented_token(headers: &HeaderMap) -> Result<Option<Vec<u8>>, ApiError> {
    if let Some(value) = headers.get(header::AUTHORIZATION) {
        let text = value.to_str().unwrap_or("");
        let (scheme, token) = text.split_once(' ').unwrap_or((text, ""));
        let token = token.trim();
        if !scheme.eq_ignore_ascii_case("bearer") || token.is_empty() {
            return Err(ApiError::unauthorized(
                "the Authorization header must be `Bearer <token>`",
            ));
        }
        return Ok(Some(token.as_bytes().to_vec()));
    }
    let upgrade = headers
        .get(header::UPGRADE)
        .is_some_and(|v| v.as_bytes().eq_ignore_ascii_case(b"websocket"));
    if !upgrade {
        return Ok(None);
    }
    for value in headers.get_all(header::SEC_WEBSOCKET_PROTOCOL) {
        for proto in value.to_str().unwrap_or("").split(',') {
            if let Some(encoded) = proto.trim().strip_prefix(WS_BEARER_PREFIX) {
                return URL_SAFE_NO_PAD.decode(encoded).map(Some).map_err(|_| {
                    ApiError::unauthorized(format!(
                        "the `{WS_BEARER_PREFIX}` subprotocol must carry the token as base64url"
                    ))
                });
            }
        }
    }
    Ok(None)
}

fn is_loopback_ip(ip: IpAddr) -> bool {
    ip.to_canonical().is_loopback()
}

/// True when both the peer address and the `Host` header are loopback.
fn is_loopback_request(parts: &Parts) -> bool {
    let peer = parts
        .extensions
        .get::<ConnectInfo<SocketAddr>>()
        .is_some_and(|ConnectInfo(addr)| is_loopback_ip(addr.ip()));
    let host = parts
        .headers
        .get(header::HOST)
        .and_then(|v| v.to_str().ok())
        .is_some_and(is_loopback_host);
    peer && host
}

/// `localhost`, `127.x.y.z`, `[::1]`, with or without a port.
fn is_loopback_host(host: &str) -> bool {
    let name = if let Some(rest) = host.strip_prefix('[') {
        rest.split(']').next().unwrap_or("")
    } else {
        host.rsplit_once(':').map_or(host, |(name, _)| name)
    };
    name.eq_ignore_ascii_case("localhost") || name.parse::<IpAddr>().is_ok_and(is_loopback_ip)
}

/// A fresh random token (256 bits as 43 base64url characters), e.g. for `skyhook demo`.
pub fn generate_token() -> Result<String, getrandom::Error> {
    let mut bytes = [0u8; 32];
    getrandom::fill(&mut bytes)?;
    Ok(URL_SAFE_NO_PAD.encode(bytes))
}

/// The subprotocol that carries `token` on a websocket upgrade (what the dashboard offers).
pub fn ws_bearer_protocol(token: &str) -> String {
    format!(
        "{WS_BEARER_PREFIX}{}",
        URL_SAFE_NO_PAD.encode(token.as_bytes())
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::http::Request;

    fn parts(headers: &[(&str, &str)], peer: Option<&str>) -> Parts {
        let mut b = Request::builder().uri("/api/v1/vehicles");
        for (k, v) in headers {
            b = b.header(*k, *v);
        }
        let (mut p, ()) = b.body(()).unwrap().into_parts();
        if let Some(peer) = peer {
            p.extensions
                .insert(ConnectInfo(peer.parse::<SocketAddr>().unwrap()));
        }
        p
    }

    fn api(token: Option<&str>, open: bool) -> ApiConfig {
        ApiConfig {
            token: token.map(str::to_string),
            open_reads_on_loopback: open,
            ..ApiConfig::default()
        }
    }

    const TOKEN: &str = "0123456789abcdef-token";

    #[test]
    fn bearer_header_and_websocket_subprotocol() {
        let auth = Auth::from_config_and_env(&api(Some(TOKEN), false), |_| None).unwrap();
        let good = format!("Bearer {TOKEN}");
        assert!(
            auth.check(Access::Operate, &parts(&[("authorization", &good)], None))
                .is_ok()
        );
        for bad in ["Bearer nope-nope-nope-nope", "Basic abc", "Bearer"] {
            let e = auth
                .check(Access::Operate, &parts(&[("authorization", bad)], None))
                .unwrap_err();
            assert_eq!(e.status().as_u16(), 401, "{bad}");
        }
        let proto = format!("{WS_PROTOCOL}, {}", ws_bearer_protocol(TOKEN));
        let ws = [("upgrade", "websocket"), ("sec-websocket-protocol", &proto)];
        assert!(auth.check(Access::Operate, &parts(&ws, None)).is_ok());
        // The subprotocol counts only on upgrades.
        let plain = [("sec-websocket-protocol", proto.as_str())];
        assert!(auth.check(Access::Operate, &parts(&plain, None)).is_err());
    }

    #[test]
    fn loopback_reads_need_loopback_peer_and_host() {
        let auth = Auth::from_config_and_env(&api(None, true), |_| None).unwrap();
        let ok = parts(&[("host", "127.0.0.1:8080")], Some("127.0.0.1:5000"));
        assert!(auth.check(Access::Read, &ok).is_ok());
        assert!(
            auth.check(
                Access::Read,
                &parts(&[("host", "[::1]:8080")], Some("[::1]:5000"))
            )
            .is_ok()
        );
        // DNS rebinding: loopback peer, foreign Host.
        let rebound = parts(&[("host", "evil.example:8080")], Some("127.0.0.1:5000"));
        assert!(auth.check(Access::Read, &rebound).is_err());
        // A remote peer.
        let remote = parts(&[("host", "127.0.0.1:8080")], Some("192.0.2.7:5000"));
        assert!(auth.check(Access::Read, &remote).is_err());
        // Never for operations; and without a token the message says how to set one.
        let e = auth.check(Access::Operate, &ok).unwrap_err();
        assert!(e.message().contains("SKYHOOK_TOKEN"), "{e}");
        assert!(auth.check(Access::Public, &remote).is_ok());
    }

    #[test]
    fn token_from_the_environment_is_checked() {
        let cfg = api(None, false);
        let auth =
            Auth::from_config_and_env(&cfg, |k| (k == "SKYHOOK_TOKEN").then(|| TOKEN.to_string()))
                .unwrap();
        assert_eq!(auth.source(), &TokenSource::Env("SKYHOOK_TOKEN".into()));
        let e = Auth::from_config_and_env(&cfg, |_| Some("short".into())).unwrap_err();
        assert_eq!(e.var, "SKYHOOK_TOKEN");
        let t = generate_token().unwrap();
        assert_eq!(t.len(), 43);
        assert_ne!(t, generate_token().unwrap());
    }
}
