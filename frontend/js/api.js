// The REST side of the operator API: the token, and fetch() with errors as ApiError.

const TOKEN_KEY = "skyhook.token";

/** The saved bearer token, or "". */
export function token() {
  return localStorage.getItem(TOKEN_KEY) || "";
}

/** Saves (or, when empty, forgets) the bearer token. */
export function setToken(value) {
  const t = (value || "").trim();
  if (t) localStorage.setItem(TOKEN_KEY, t);
  else localStorage.removeItem(TOKEN_KEY);
}

/**
 * Takes a token handed over in the URL fragment (`#token=...`, as `skyhook demo` prints it),
 * saves it and removes it from the address bar (fragments never reach the server's logs).
 */
export function adoptTokenFromFragment() {
  const params = new URLSearchParams(location.hash.replace(/^#/, ""));
  const t = params.get("token");
  if (t) {
    setToken(t);
    history.replaceState(null, "", location.pathname + location.search);
  }
}

/** An error answer of the API: HTTP status, code, message and the offending field. */
export class ApiError extends Error {
  constructor(status, code, message, field, details) {
    super(message);
    this.status = status;
    this.code = code;
    this.field = field || null;
    this.details = details || null;
  }
}

/** Calls the API; resolves to the JSON answer, rejects with an ApiError. */
export async function call(method, path, body) {
  const headers = { Accept: "application/json" };
  const t = token();
  if (t) headers.Authorization = `Bearer ${t}`;
  const init = { method, headers };
  if (body !== undefined) {
    headers["Content-Type"] = "application/json";
    init.body = typeof body === "string" ? body : JSON.stringify(body);
  }
  let response;
  try {
    response = await fetch(path, init);
  } catch (e) {
    throw new ApiError(0, "network", `cannot reach the ground station: ${e.message}`);
  }
  const text = await response.text();
  let json = null;
  try {
    json = text ? JSON.parse(text) : null;
  } catch {
    json = null;
  }
  if (!response.ok) {
    const err = json && json.error;
    if (err) throw new ApiError(response.status, err.code, err.message, err.field, err.details);
    throw new ApiError(response.status, "http", `${response.status} ${response.statusText}`);
  }
  return json;
}

/** The subprotocol that carries the token on the telemetry websocket: bearer.<base64url>. */
export function bearerProtocol(t) {
  const bytes = new TextEncoder().encode(t);
  let bin = "";
  for (const b of bytes) bin += String.fromCharCode(b);
  return "bearer." + btoa(bin).replace(/\+/g, "-").replace(/\//g, "_").replace(/=+$/, "");
}

/**
 * Downloads `path` (with the token) and hands it to the browser as the file `filename`: a plain
 * link cannot carry the bearer token.
 */
export async function download(path, filename) {
  const headers = {};
  const t = token();
  if (t) headers.Authorization = `Bearer ${t}`;
  let response;
  try {
    response = await fetch(path, { headers });
  } catch (e) {
    throw new ApiError(0, "network", `cannot reach the ground station: ${e.message}`);
  }
  if (!response.ok) {
    let err = null;
    try {
      err = (await response.json()).error;
    } catch {
      err = null;
    }
    if (err) throw new ApiError(response.status, err.code, err.message, err.field, err.details);
    throw new ApiError(response.status, "http", `${response.status} ${response.statusText}`);
  }
  const url = URL.createObjectURL(await response.blob());
  const a = document.createElement("a");
  a.href = url;
  a.download = filename;
  document.body.appendChild(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 10000);
}
