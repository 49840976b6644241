// The dashboard: live telemetry over the websocket, and the plan -> fly -> abort workflow over
// the REST API. No build step, no dependencies.

import { adoptTokenFromFragment, call, setToken, token } from "./api.js";
import { View } from "./canvas.js";
import { TelemetrySocket } from "./telemetry.js";
import * as ui from "./views.js";

const $ = (id) => document.getElementById(id);
const CONE_HISTORY = 200;

const state = {
  frame: null,
  frames: 0,
  plan: null, // the PlanRecord drawn and flown
  planOfMission: null, // mission id whose plan was fetched
  limits: { coneDelta: 0.05, coneFailsafe: -0.05, maxTension: 0.2 * 9.80665 },
  coneHistory: [],
  drawQueued: false,
};

const views = [new View($("view-top"), [0, 1]), new View($("view-side"), [0, 2])];

function draw() {
  state.drawQueued = false;
  for (const v of views) v.draw(state.frame, state.plan && state.plan.plan);
}

function queueDraw() {
  if (!state.drawQueued) {
    state.drawQueued = true;
    requestAnimationFrame(draw);
  }
}

function report(title) {
  return (err) => {
    ui.showError(title, err);
    if (err.status === 401) $("token-input").focus();
  };
}

// ---- telemetry ----

function onFrame(frame) {
  state.frame = frame;
  state.frames += 1;
  $("frame-count").textContent = String(state.frames);
  $("gateway-time").textContent = ui.fmt(frame.time_s, 1);
  ui.renderVehicles(frame.vehicles);
  ui.renderMission(frame.mission);
  state.coneHistory.push(frame.payload ? frame.payload.cone_margin : null);
  if (state.coneHistory.length > CONE_HISTORY) state.coneHistory.shift();
  ui.renderPayload(frame.payload, state.limits, state.coneHistory);
  const m = frame.mission;
  $("abort").disabled = !m || frame.mission_final === true;
  if (m && m.id !== state.planOfMission) {
    state.planOfMission = m.id;
    showPlanOfMission(m.id);
  }
  queueDraw();
}

function onSocketState(s, detail) {
  const pill = $("ws-state");
  pill.dataset.state = s;
  pill.textContent = `telemetry: ${detail}`;
}

async function showPlanOfMission(missionId) {
  try {
    const mission = await call("GET", `/api/v1/missions/${encodeURIComponent(missionId)}`);
    if (!state.plan || state.plan.id !== mission.plan_id) {
      state.plan = await call("GET", `/api/v1/plans/${encodeURIComponent(mission.plan_id)}`);
      ui.renderPlan(state.plan);
      queueDraw();
    }
  } catch {
    // A mission started elsewhere (not through this API) has no stored plan: nothing to draw.
  }
}

const socket = new TelemetrySocket(onFrame, onSocketState);

// ---- configuration and examples ----

async function loadConfig() {
  try {
    const c = await call("GET", "/api/v1/config");
    state.limits = {
      coneDelta: c.limits.cone_delta,
      coneFailsafe: c.failsafe.min_cone_margin,
      maxTension: c.limits.max_tension_n,
    };
    for (const v of views) v.setWorkspace(c.workspace.min_m, c.workspace.max_m);
    $("cone-delta").textContent = ui.fmt(state.limits.coneDelta, 3);
    $("cone-failsafe").textContent = ui.fmt(state.limits.coneFailsafe, 3);
    $("lambda-max").textContent = ui.fmt(state.limits.maxTension, 2);
    if (!$("samples").value) $("samples").value = c.planner.samples;
    if (!$("seed").value) $("seed").value = c.planner.seed;
    queueDraw();
  } catch (e) {
    report("Cannot read the configuration")(e);
  }
}

async function loadExamples() {
  const select = $("example");
  try {
    const list = await call("GET", "/api/v1/examples");
    const options = list.items.map((e) => {
      const o = document.createElement("option");
      o.value = e.name;
      o.textContent = `${e.name} (${e.waypoints} waypoints)`;
      return o;
    });
    select.replaceChildren(...options);
  } catch (e) {
    const o = document.createElement("option");
    o.value = "";
    o.textContent = "(unavailable)";
    select.replaceChildren(o);
    if (e.status !== 401) report("Cannot list the examples")(e);
  }
}

// ---- plan, fly, abort ----

async function loadExample() {
  const name = $("example").value;
  if (!name) return;
  try {
    const t = await call("GET", `/api/v1/examples/${encodeURIComponent(name)}`);
    $("trajectory").value = JSON.stringify({ name, ...t }, null, 1);
    ui.clearError();
  } catch (e) {
    report("Cannot load the example")(e);
  }
}

function loadFile(event) {
  const file = event.target.files[0];
  if (!file) return;
  const reader = new FileReader();
  reader.onload = () => {
    $("trajectory").value = String(reader.result);
    ui.clearError();
  };
  reader.onerror = () => ui.showError("Cannot read the file", reader.error || new Error(file.name));
  reader.readAsText(file);
}

function number(id, label) {
  const raw = $(id).value.trim();
  if (raw === "") return undefined;
  const n = Number(raw);
  if (!Number.isInteger(n) || n < 0) {
    throw Object.assign(new Error(`${label} must be a whole number ≥ 0`), { field: id });
  }
  return n;
}

async function planTrajectory() {
  const text = $("trajectory").value.trim();
  if (!text) {
    ui.showError("Nothing to plan", new Error("load an example or paste a trajectory first"));
    return;
  }
  try {
    JSON.parse(text);
  } catch (e) {
    ui.showError("The trajectory is not JSON", e);
    return;
  }
  const button = $("plan");
  button.disabled = true;
  button.textContent = "Planning…";
  try {
    const request = { metric: $("metric").value };
    const samples = number("samples", "samples");
    const seed = number("seed", "seed");
    if (samples !== undefined) request.samples = samples;
    if (seed !== undefined) request.seed = seed;
    const trajectory = await call("POST", "/api/v1/trajectories", text);
    request.trajectory_id = trajectory.id;
    state.plan = await call("POST", "/api/v1/plans", request);
    ui.renderPlan(state.plan);
    ui.clearError();
    $("fly").disabled = false;
    queueDraw();
  } catch (e) {
    report(e.code === "infeasible" ? "No feasible plan" : "Cannot plan")(e);
  } finally {
    button.disabled = false;
    button.textContent = "Upload & plan";
  }
}

async function fly() {
  if (!state.plan) return;
  try {
    const mission = await call("POST", "/api/v1/missions", { plan_id: state.plan.id });
    state.planOfMission = mission.id;
    ui.renderMission(mission.status);
    ui.clearError();
  } catch (e) {
    report("Cannot start the mission")(e);
  }
}

async function abort() {
  const m = state.frame && state.frame.mission;
  if (!m) return;
  try {
    await call("POST", `/api/v1/missions/${encodeURIComponent(m.id)}/abort`);
    ui.clearError();
  } catch (e) {
    report("Cannot abort")(e);
  }
}

// ---- wiring ----

function saveToken(event) {
  event.preventDefault();
  setToken($("token-input").value);
  $("token-input").value = "";
  $("token-input").placeholder = token() ? "token saved" : "Bearer token";
  ui.clearError();
  socket.connect();
  loadConfig();
  loadExamples();
}

function init() {
  adoptTokenFromFragment();
  $("token-input").placeholder = token() ? "token saved" : "Bearer token";
  $("token-form").addEventListener("submit", saveToken);
  $("token-clear").addEventListener("click", () => {
    setToken("");
    $("token-input").placeholder = "Bearer token";
    socket.connect();
  });
  $("error-close").addEventListener("click", ui.clearError);
  $("example-load").addEventListener("click", loadExample);
  $("file").addEventListener("change", loadFile);
  $("plan").addEventListener("click", planTrajectory);
  $("fly").addEventListener("click", fly);
  $("abort").addEventListener("click", abort);
  window.addEventListener("resize", queueDraw);
  ui.renderPayload(null, state.limits, state.coneHistory);
  queueDraw();
  socket.connect();
  loadConfig();
  loadExamples();
}

init();
