//! Bearer-token authentication and the roles.
//!
//! Tokens, each with a name and roles ([`Role`]):
//! - named tokens of `api.tokens` and `api.tokens_file`, stored as `sha256:<hex>` of the secret;
//! - the legacy `api.token`, else the environment variable named by `api.token_env`: named
//!   `api.token` or `$VAR`, with the roles operator and safety (so a setup from before roles keeps
//!   every right it had).
//!
//! Each route has an [`Access`] class, the role it needs:
//! - [`Access::Public`]: the dashboard's files, `GET /api/v1/health`, `GET /api/v1/openapi.json`;
//! - [`Access::Observer`]: every other GET, `POST /api/v1/solve/*` and the telemetry websocket:
//!   any valid token; with `api.open_reads_on_loopback` also a client without a token whose
//!   address and `Host` header are both loopback (the `Host` check keeps DNS-rebinding pages out);
//! - [`Access::Operator`]: trajectories, plans, missions, aborts, the team's land and resume, one
//!   vehicle's commands (a *forced* vehicle command needs [`Role::Safety`] as well);
//! - [`Access::Safety`]: the emergency stop.
//!
//! No or a wrong token: 401. A valid token without the role: 403 naming the role. With no token
//! configured, every request that needs one is refused with 401 and a message saying how to set
//! one: the API never runs open by accident.
//!
//! Hashing: SHA-256 of the presented token, compared in constant time (`subtle`) with every
//! configured hash (no early exit, so the timing tells nothing about which or how many hashes
//! matched in part). A slow password hash (argon2) buys nothing here: tokens are long random
//! secrets (`skyhook token new` makes 256-bit ones), so the SHA-256 preimage is out of reach, and
//! a slow hash per request would hand any client a CPU lever.
//!
//! Browsers cannot set headers on a websocket, so the telemetry endpoint also takes the token as
//! a subprotocol: the client offers [`WS_PROTOCOL`] and `bearer.<token as base64url>`, and the
//! server selects [`WS_PROTOCOL`].

use super::error::ApiError;
use crate::config::{ApiConfig, ApiToken, ConfigError, Role, TOKEN_HASH_PREFIX};
use axum::extract::ConnectInfo;
use axum::http::request::Parts;
use axum::http::{HeaderMap, header};
use base64::Engine;
use base64::engine::general_purpose::URL_SAFE_NO_PAD;
use sha2::{Digest, Sha256};
use std::net::{IpAddr, SocketAddr};
use subtle::ConstantTimeEq;

/// The telemetry websocket's subprotocol.
pub const WS_PROTOCOL: &str = "skyhook.telemetry.v1";

/// Prefix of the subprotocol carrying the token (base64url, no padding) on a websocket upgrade.
pub const WS_BEARER_PREFIX: &str = "bearer.";

/// Least token length (characters), as `api.token` is validated.
pub const MIN_TOKEN_LEN: usize = 16;

/// The actor name of a loopback client reading without a token (`api.open_reads_on_loopback`).
pub const LOOPBACK_ACTOR: &str = "loopback";

/// The actor name of a request that presented no valid token.
pub const ANONYMOUS_ACTOR: &str = "anonymous";

/// Who may call a route: the role it needs; the OpenAPI document writes it as
/// `x-skyhook-access` in these names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Access {
    /// Anyone.
    Public,
    /// Any valid token (and loopback clients when `api.open_reads_on_loopback` is set).
    Observer,
    /// A token with the operator role.
    Operator,
    /// A token with the safety role.
    Safety,
}

impl Access {
    /// True when a request of this class may need a token.
    pub fn needs_token(self) -> bool {
        self != Access::Public
    }

    /// The role it needs (`None` for public routes).
    pub fn role(self) -> Option<Role> {
        match self {
            Access::Public => None,
            Access::Observer => Some(Role::Observer),
            Access::Operator => Some(Role::Operator),
            Access::Safety => Some(Role::Safety),
        }
    }
}

/// The roles a token holds; every token holds [`Role::Observer`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Grants {
    operator: bool,
    safety: bool,
}

impl Grants {
    /// The grants of `roles`.
    pub fn of(roles: &[Role]) -> Grants {
        Grants {
            operator: roles.contains(&Role::Operator),
            safety: roles.contains(&Role::Safety),
        }
    }

    /// Whether they include `role`.
    pub fn has(self, role: Role) -> bool {
        match role {
            Role::Observer => true,
            Role::Operator => self.operator,
            Role::Safety => self.safety,
        }
    }

    /// The roles held, least first.
    pub fn roles(self) -> Vec<Role> {
        Role::ALL.into_iter().filter(|r| self.has(*r)).collect()
    }
}

/// Who made a request that passed the check: put in the request's extensions by the router's
/// guard, so a handler can ask for a further role ([`Caller::require`]) and the audit trail can
/// name the actor.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Caller {
    /// The token's name ([`LOOPBACK_ACTOR`] for a loopback read without one).
    pub name: String,
    /// Its roles.
    pub grants: Grants,
}

impl Caller {
    /// `Ok` when the caller holds `role`, else 403 naming it and what the caller holds.
    pub fn require(&self, role: Role, what: &str) -> Result<(), ApiError> {
        if self.grants.has(role) {
            return Ok(());
        }
        let held: Vec<&str> = self.grants.roles().iter().map(|r| r.name()).collect();
        Err(ApiError::forbidden(format!(
            "{what} needs the `{}` role; token `{}` has {}",
            role.name(),
            self.name,
            held.join(", ")
        )))
    }
}

/// Where the legacy token came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum TokenSource {
    /// `api.token` in the configuration.
    Config,
    /// The environment variable of that name.
    Env(String),
    /// Nowhere.
    None,
}

/// A token configuration that cannot be used (found at start).
#[derive(Debug, thiserror::Error)]
pub enum AuthError {
    /// The token from the environment is unusable.
    #[error("environment variable `{var}` (api.token_env): {reason}")]
    Env {
        /// The variable.
        var: String,
        /// What is wrong with its value.
        reason: String,
    },
    /// `api.tokens_file` is unreadable or invalid, or names a token that `api.tokens` names too.
    #[error(transparent)]
    Tokens(#[from] ConfigError),
}

/// One accepted token: its name, its hash and its roles.
#[derive(Clone)]
struct Entry {
    name: String,
    sha256: [u8; 32],
    grants: Grants,
}

/// The API's authentication policy.
#[derive(Clone)]
pub struct Auth {
    entries: Vec<Entry>,
    source: TokenSource,
    env_var: String,
    open_reads_on_loopback: bool,
}

impl std::fmt::Debug for Auth {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let names: Vec<&str> = self.entries.iter().map(|e| e.name.as_str()).collect();
        f.debug_struct("Auth")
            .field("tokens", &names)
            .field("source", &self.source)
            .field("open_reads_on_loopback", &self.open_reads_on_loopback)
            .finish_non_exhaustive()
    }
}

/// The SHA-256 of `token`'s bytes.
fn sha256(token: &[u8]) -> [u8; 32] {
    Sha256::digest(token).into()
}

/// `sha256:` and the lower-case hex of the SHA-256 of `token`: what `api.tokens[].hash` holds.
pub fn hash_token(token: &str) -> String {
    let mut out = String::from(TOKEN_HASH_PREFIX);
    for b in sha256(token.as_bytes()) {
        out.push_str(&format!("{b:02x}"));
    }
    out
}

/// The 32 bytes of a checked `sha256:<64 hex>` (see [`crate::config::check_tokens`]).
fn parse_hash(hash: &str) -> Option<[u8; 32]> {
    let hex = hash.strip_prefix(TOKEN_HASH_PREFIX)?;
    let mut out = [0u8; 32];
    if hex.len() != 64 {
        return None;
    }
    for (i, byte) in out.iter_mut().enumerate() {
        *byte = u8::from_str_radix(hex.get(2 * i..2 * i + 2)?, 16).ok()?;
    }
    Some(out)
}

/// Checks the legacy token from the environment as `api.token` is checked.
fn check_env_token(var: &str, t: &str) -> Result<(), AuthError> {
    let reason = if t.len() < MIN_TOKEN_LEN {
        format!("must be at least {MIN_TOKEN_LEN} characters")
    } else if !t.bytes().all(|b| b.is_ascii_graphic()) {
        "must be printable ASCII without spaces".to_string()
    } else {
        return Ok(());
    };
    Err(AuthError::Env {
        var: var.to_string(),
        reason,
    })
}

impl Auth {
    /// The policy of `api`, reading the process environment for `api.token_env` and the file
    /// `api.tokens_file`.
    pub fn from_config(api: &ApiConfig) -> Result<Auth, AuthError> {
        Auth::from_config_and_env(api, |name| std::env::var(name).ok())
    }

    /// The policy of `api`, with `env` looking up environment variables.
    pub fn from_config_and_env(
        api: &ApiConfig,
        env: impl Fn(&str) -> Option<String>,
    ) -> Result<Auth, AuthError> {
        let mut entries = Vec::new();
        let source = Self::legacy_entry(api, env, &mut entries)?;
        let mut named: Vec<ApiToken> = api.tokens.clone();
        if let Some(path) = &api.tokens_file {
            let from_file = crate::config::load_tokens_file(path)?;
            for t in &from_file {
                if named.iter().any(|n| n.name == t.name) {
                    return Err(ConfigError::invalid(
                        format!("api.tokens_file ({path})"),
                        format!("token name `{}` is also in api.tokens", t.name),
                    )
                    .into());
                }
            }
            named.extend(from_file);
        }
        for (i, t) in named.iter().enumerate() {
            let sha256 = parse_hash(&t.hash).ok_or_else(|| {
                ConfigError::invalid(format!("api.tokens[{i}].hash"), "not a sha256 hash")
            })?;
            entries.push(Entry {
                name: t.name.clone(),
                sha256,
                grants: Grants::of(&t.roles),
            });
        }
        Ok(Auth {
            entries,
            source,
            env_var: api.token_env.clone(),
            open_reads_on_loopback: api.open_reads_on_loopback,
        })
    }

    /// Adds the legacy token (`api.token`, else `$api.token_env`) as operator and safety.
    fn legacy_entry(
        api: &ApiConfig,
        env: impl Fn(&str) -> Option<String>,
        entries: &mut Vec<Entry>,
    ) -> Result<TokenSource, AuthError> {
        let (token, name, source) = match (&api.token, env(&api.token_env)) {
            (Some(t), _) => (t.clone(), "api.token".to_string(), TokenSource::Config),
            (None, Some(t)) => {
                check_env_token(&api.token_env, &t)?;
                let var = api.token_env.clone();
                (t, format!("${var}"), TokenSource::Env(var))
            }
            (None, None) => return Ok(TokenSource::None),
        };
        entries.push(Entry {
            name,
            sha256: sha256(token.as_bytes()),
            grants: Grants::of(&[Role::Operator, Role::Safety]),
        });
        Ok(source)
    }

    /// True when any token is configured.
    pub fn token_configured(&self) -> bool {
        !self.entries.is_empty()
    }

    /// Where the legacy token came from.
    pub fn source(&self) -> &TokenSource {
        &self.source
    }

    /// The names of the accepted tokens, legacy first.
    pub fn token_names(&self) -> Vec<&str> {
        self.entries.iter().map(|e| e.name.as_str()).collect()
    }

    /// Whether loopback clients may read without a token.
    pub fn open_reads_on_loopback(&self) -> bool {
        self.open_reads_on_loopback
    }

    /// The token that `presented` is, compared in constant time with every configured hash.
    fn identify(&self, presented: &[u8]) -> Option<&Entry> {
        let digest = sha256(presented);
        let mut found = None;
        for entry in &self.entries {
            if bool::from(entry.sha256.ct_eq(&digest)) {
                found = Some(entry);
            }
        }
        found
    }

    /// Decides whether the request in `parts` may call a route of class `access`: the caller,
    /// or 401 (no or a wrong token) or 403 (a valid token without the role).
    pub fn check(&self, access: Access, parts: &Parts) -> Result<Caller, ApiError> {
        let Some(role) = access.role() else {
            return Ok(Caller {
                name: ANONYMOUS_ACTOR.to_string(),
                grants: Grants::default(),
            });
        };
        let caller = match presented_token(&parts.headers)? {
            Some(presented) => match self.identify(&presented) {
                Some(entry) => Caller {
                    name: entry.name.clone(),
                    grants: entry.grants,
                },
                None if self.entries.is_empty() => return Err(self.no_token_configured()),
                None => return Err(ApiError::unauthorized("the bearer token is wrong")),
            },
            None if role == Role::Observer
                && self.open_reads_on_loopback
                && is_loopback_request(parts) =>
            {
                Caller {
                    name: LOOPBACK_ACTOR.to_string(),
                    grants: Grants::default(),
                }
            }
            None if self.entries.is_empty() => return Err(self.no_token_configured()),
            None => {
                return Err(ApiError::unauthorized(
                    "this endpoint needs the header `Authorization: Bearer <token>`",
                ));
            }
        };
        caller.require(role, &format!("{} {}", parts.method, parts.uri.path()))?;
        Ok(caller)
    }

    /// The actor of the request in `parts` for the audit trail: the name of the token it
    /// presents, [`ANONYMOUS_ACTOR`] for none or a wrong one, [`LOOPBACK_ACTOR`] for a loopback
    /// client without one when loopback reads are open.
    pub fn actor(&self, parts: &Parts) -> String {
        match presented_token(&parts.headers) {
            Ok(Some(presented)) => self
                .identify(&presented)
                .map_or(ANONYMOUS_ACTOR.to_string(), |e| e.name.clone()),
            Ok(None) if self.open_reads_on_loopback && is_loopback_request(parts) => {
                LOOPBACK_ACTOR.to_string()
            }
            _ => ANONYMOUS_ACTOR.to_string(),
        }
    }

    fn no_token_configured(&self) -> ApiError {
        ApiError::unauthorized(format!(
            "no API token is configured, so this endpoint is closed: set `api.token` or \
             `[[api.tokens]]` in the configuration or the environment variable `{}` (at least \
             {MIN_TOKEN_LEN} printable characters) and restart",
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
            auth.check(Access::Operator, &parts(&[("authorization", &good)], None))
                .is_ok()
        );
        for bad in ["Bearer nope-nope-nope-nope", "Basic abc", "Bearer"] {
            let e = auth
                .check(Access::Operator, &parts(&[("authorization", bad)], None))
                .unwrap_err();
            assert_eq!(e.status().as_u16(), 401, "{bad}");
        }
        let proto = format!("{WS_PROTOCOL}, {}", ws_bearer_protocol(TOKEN));
        let ws = [("upgrade", "websocket"), ("sec-websocket-protocol", &proto)];
        assert!(auth.check(Access::Operator, &parts(&ws, None)).is_ok());
        // The subprotocol counts only on upgrades.
        let plain = [("sec-websocket-protocol", proto.as_str())];
        assert!(auth.check(Access::Operator, &parts(&plain, None)).is_err());
    }

    #[test]
    fn loopback_reads_need_loopback_peer_and_host() {
        let auth = Auth::from_config_and_env(&api(None, true), |_| None).unwrap();
        let ok = parts(&[("host", "127.0.0.1:8080")], Some("127.0.0.1:5000"));
        assert!(auth.check(Access::Observer, &ok).is_ok());
        assert!(
            auth.check(
                Access::Observer,
                &parts(&[("host", "[::1]:8080")], Some("[::1]:5000"))
            )
            .is_ok()
        );
        // DNS rebinding: loopback peer, foreign Host.
        let rebound = parts(&[("host", "evil.example:8080")], Some("127.0.0.1:5000"));
        assert!(auth.check(Access::Observer, &rebound).is_err());
        // A remote peer.
        let remote = parts(&[("host", "127.0.0.1:8080")], Some("192.0.2.7:5000"));
        assert!(auth.check(Access::Observer, &remote).is_err());
        // Never for operations; and without a token the message says how to set one.
        let e = auth.check(Access::Operator, &ok).unwrap_err();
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
        assert!(
            matches!(&e, AuthError::Env { var, .. } if var == "SKYHOOK_TOKEN"),
            "{e}"
        );
        let t = generate_token().unwrap();
        assert_eq!(t.len(), 43);
        assert_ne!(t, generate_token().unwrap());
    }

    fn named(name: &str, roles: &[Role], secret: &str) -> ApiToken {
        ApiToken {
            name: name.to_string(),
            roles: roles.to_vec(),
            hash: hash_token(secret),
        }
    }

    fn bearer(secret: &str) -> Parts {
        parts(&[("authorization", &format!("Bearer {secret}"))], None)
    }

    #[test]
    fn named_tokens_get_their_roles_and_403_names_the_missing_one() {
        let cfg = ApiConfig {
            tokens: vec![
                named("watcher", &[Role::Observer], "watcher-secret-0123456789"),
                named("pilot", &[Role::Operator], "pilot-secret-0123456789ab"),
                named("officer", &[Role::Safety], "officer-secret-0123456789"),
            ],
            ..api(Some(TOKEN), false)
        };
        crate::config::check_tokens(&cfg.tokens, "api.tokens").unwrap();
        let auth = Auth::from_config_and_env(&cfg, |_| None).unwrap();
        let cases = [
            ("watcher-secret-0123456789", [true, false, false]),
            ("pilot-secret-0123456789ab", [true, true, false]),
            ("officer-secret-0123456789", [true, false, true]),
            (TOKEN, [true, true, true]),
        ];
        let classes = [Access::Observer, Access::Operator, Access::Safety];
        for (secret, allowed) in cases {
            for (access, ok) in classes.into_iter().zip(allowed) {
                match auth.check(access, &bearer(secret)) {
                    Ok(c) => assert!(ok, "{secret} {access:?} let in as {}", c.name),
                    Err(e) => {
                        assert!(!ok, "{secret} {access:?}: {e}");
                        assert_eq!(e.status().as_u16(), 403);
                        let role = access.role().unwrap().name();
                        assert!(e.message().contains(&format!("`{role}`")), "{e}");
                    }
                }
            }
        }
        let c = auth.check(Access::Observer, &bearer(TOKEN)).unwrap();
        assert_eq!(c.name, "api.token");
        let e = auth
            .check(Access::Observer, &bearer("pilot-secret-0123456789aX"))
            .unwrap_err();
        assert_eq!(e.status().as_u16(), 401);
    }

    #[test]
    fn hashes_are_sha256_hex_and_parse_back() {
        // SHA-256("abc"), FIPS 180-2 appendix B.1.
        assert_eq!(
            hash_token("abc"),
            "sha256:ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
        let h = hash_token("x");
        assert_eq!(parse_hash(&h), Some(sha256(b"x")));
        assert_eq!(parse_hash("sha256:zz"), None);
        assert_eq!(parse_hash(&h.replace("sha256:", "md5:")), None);
    }

    #[test]
    fn bad_named_tokens_are_refused_naming_the_field() {
        let good = named("a", &[Role::Operator], "s");
        for (tokens, field, words) in [
            (
                vec![good.clone(), good.clone()],
                "api.tokens[1].name",
                "twice",
            ),
            (
                vec![ApiToken {
                    name: "a b".into(),
                    ..good.clone()
                }],
                "api.tokens[0].name",
                "letters",
            ),
            (
                vec![ApiToken {
                    roles: vec![],
                    ..good.clone()
                }],
                "api.tokens[0].roles",
                "at least one",
            ),
            (
                vec![ApiToken {
                    hash: "deadbeef".into(),
                    ..good.clone()
                }],
                "api.tokens[0].hash",
                "sha256:",
            ),
            (
                vec![ApiToken {
                    hash: "sha256:ABCD".into(),
                    ..good.clone()
                }],
                "api.tokens[0].hash",
                "64",
            ),
        ] {
            let e = crate::config::check_tokens(&tokens, "api.tokens").unwrap_err();
            assert_eq!(e.field(), Some(field), "{e}");
            assert!(e.to_string().contains(words), "{e}");
        }
    }

    #[test]
    fn a_tokens_file_is_read_and_checked() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("tokens.toml");
        let write = |text: &str| std::fs::write(&path, text).unwrap();
        let p = path.display().to_string();
        let cfg = ApiConfig {
            tokens_file: Some(p.clone()),
            tokens: vec![named(
                "pilot",
                &[Role::Operator],
                "pilot-secret-0123456789ab",
            )],
            ..ApiConfig::default()
        };
        write(&format!(
            "[[tokens]]\nname = \"officer\"\nroles = [\"safety\"]\nhash = \"{}\"\n",
            hash_token("officer-secret-0123456789")
        ));
        let auth = Auth::from_config_and_env(&cfg, |_| None).unwrap();
        assert_eq!(auth.token_names(), ["pilot", "officer"]);
        assert!(
            auth.check(Access::Safety, &bearer("officer-secret-0123456789"))
                .is_ok()
        );
        // An unknown role: the parser's message, with the file and the line.
        write("[[tokens]]\nname = \"x\"\nroles = [\"pilot\"]\nhash = \"sha256:00\"\n");
        let e = Auth::from_config_and_env(&cfg, |_| None)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("api.tokens_file") && e.contains("pilot") && e.contains("line 3"),
            "{e}"
        );
        // The same name in the file and the configuration.
        write(&format!(
            "[[tokens]]\nname = \"pilot\"\nroles = [\"observer\"]\nhash = \"{}\"\n",
            hash_token("y")
        ));
        let e = Auth::from_config_and_env(&cfg, |_| None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("`pilot` is also in api.tokens"), "{e}");
        // A missing file.
        std::fs::remove_file(&path).unwrap();
        let e = Auth::from_config_and_env(&cfg, |_| None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("cannot read"), "{e}");
    }
}
