// The dashboard: live telemetry over the websocket (3D scene, charts, vehicles, mission), past
// missions replayed from their recorded tracks, and the plan -> preview -> fly -> abort
// workflow over the REST API. Team size, limits and defaults come from GET /api/v1/config.
// No build step; three.js and uPlot are vendored under /static/vendor/.

import { adoptTokenFromFragment, call, download, setToken, token } from "./api.js";
import { ChartSet, missionCharts, planCharts } from "./charts.js";
import { createScene } from "./scene.js";
import { TelemetrySocket } from "./telemetry.js";
import * as ui from "./views.js";

const $ = (id) => document.getElementById(id);
/** The rolling window of the live charts while a mission flies (s). */
const LIVE_WINDOW_S = 60;
/** Most live samples kept (an hour at 20 Hz). */
const MAX_LIVE_SAMPLES = 72000;
/** Most samples asked of a replayed track. */
const REPLAY_POINTS = 3000;
/** Replay playback: period of the timer (ms). */
const PLAY_PERIOD_MS = 50;
/** While a mission flies, the missions table is refreshed this often (ms). */
const MISSIONS_REFRESH_MS = 5000;
/** Period of polling a plan job until it is done (ms). */
const PLAN_POLL_MS = 200;

const state = {
  config: null,
  team: 0,
  limits: { coneDelta: 0.05, coneFailsafe: -0.05, maxTension: 0.2 * 9.80665 },
  frame: null,
  frames: 0,
  plan: null, // the done plan job shown (just planned, or the flying mission's)
  planJob: null, // id of the plan job being waited for
  planOfMission: null, // mission id whose plan was fetched
  live: { missionId: null, phase: null, t0: null, lastStepT: null, final: false, samples: [] },
  replay: null, // { mission, track, plan, index, t0, timer }
  missions: [],
  charts: null,
  planCharts: null,
  focused: false, // the 3D preset has been pointed at the team
};

const scene = createScene($("scene3d"));

function report(title) {
  return (err) => {
    ui.showError(title, err);
    if (err.status === 401) $("token-input").focus();
  };
}

// ---- what the scene draws ----

/** Robot and payload paths of a PlanRecord, for the scene. */
function planPaths(record) {
  if (!record) return null;
  const w = record.plan.waypoints;
  return {
    robots: Array.from({ length: state.team }, (_, i) => w.map((x) => x.robots[i])),
    payload: w.map((x) => x.pose.position),
  };
}

/** The scene's state from a live telemetry frame. */
function sceneOfFrame(f) {
  const vehicles = f.vehicles || [];
  return {
    robots: vehicles.map((v, i) => (f.robots_m && f.robots_m[i]) || v.position_m || null),
    attitudes: vehicles.map((v) => v.attitude_rad),
    goals: f.robot_goals_m,
    attachments: f.payload_attachments_m,
    tensions: f.payload && f.payload.tensions_n,
    payloadCom: f.payload && f.payload.measured && f.payload.measured.position,
    trail: true,
  };
}

/** The scene's state from a sample of a recorded track (`TrackPoint`). */
function sceneOfSample(p) {
  return {
    robots: p.robots_m,
    attitudes: p.attitudes_rad,
    goals: p.goals_m,
    attachments: p.payload_attachments_m,
    tensions: p.tensions_n,
    payloadCom: p.payload && p.payload.position,
    trail: false,
  };
}

// ---- live telemetry ----

/** What the charts need of a control step: the step and the setpoints beside it. */
function liveSample(f) {
  return { ...f.step, setpoints: f.setpoints };
}

function onMissionChange(m) {
  state.live = { missionId: m ? m.id : null, phase: null, t0: null, lastStepT: null, final: false, samples: [] };
  if (!state.replay) {
    if (state.charts) state.charts.clear();
    scene.clearTrails();
  }
  refreshMissions();
  if (m) loadLiveHistory(m.id);
}

/**
 * Fills the live charts with what the mission recorded before this page saw it (its track so
 * far): the charts then hold the whole mission, however late the page was opened.
 */
async function loadLiveHistory(missionId) {
  let track;
  try {
    track = await call("GET", `/api/v1/missions/${encodeURIComponent(missionId)}/track?max_points=${REPLAY_POINTS}`);
  } catch {
    return; // nothing recorded yet (or a mission from elsewhere): the live steps will do
  }
  const live = state.live;
  if (live.missionId !== missionId || !track.samples.length) return;
  const seen = live.samples.length ? live.samples[0].t : Infinity;
  const before = track.samples.filter((p) => p.t_s < seen).map((p) => ({ t: p.t_s, sample: p }));
  live.samples = [...before, ...live.samples];
  live.t0 = live.samples[0].t;
  if (!state.replay && state.charts) showLiveCharts();
}

function onFrame(frame) {
  state.frame = frame;
  state.frames += 1;
  $("frame-count").textContent = String(state.frames);
  $("gateway-time").textContent = ui.fmt(frame.time_s, 1);
  ui.renderVehicles(frame.vehicles, frame.setpoints);
  ui.renderGcs(frame.gcs);
  ui.renderMission(frame.mission);
  ui.renderPayload(frame.payload, state.limits, state.team);
  const m = frame.mission;
  $("abort").disabled = !m || frame.mission_final === true;
  const holding = !!m && m.phase === "holding";
  $("team-resume").disabled = !holding;
  $("team-land").disabled = !holding;
  if ((m ? m.id : null) !== state.live.missionId) onMissionChange(m);
  if (m && m.phase !== state.live.phase) {
    state.live.phase = m.phase;
    refreshMissions();
  }
  recordLiveStep(frame);
  if (m && frame.mission_final && !state.live.final) {
    state.live.final = true;
    refreshMissions();
  }
  if (!state.replay && state.charts) state.charts.setWindow(state.live.final ? null : LIVE_WINDOW_S);
  if (m && m.id !== state.planOfMission) {
    state.planOfMission = m.id;
    showPlanOfMission(m.id);
  }
  if (!state.replay) {
    const view = sceneOfFrame(frame);
    if (!state.focused && !state.plan && view.robots.some((q) => q)) {
      state.focused = true;
      scene.focus(view.robots);
    }
    scene.update(view);
  }
}

/** Appends the frame's control step to the live charts (once per step). */
function recordLiveStep(frame) {
  const step = frame.step;
  const live = state.live;
  if (!step || step.t_s === live.lastStepT) return;
  live.lastStepT = step.t_s;
  if (live.t0 == null) live.t0 = step.t_s;
  const sample = { t: step.t_s, sample: liveSample(frame) };
  live.samples.push(sample);
  if (live.samples.length > MAX_LIVE_SAMPLES) live.samples.shift();
  if (!state.replay && state.charts) state.charts.push(sample.t - live.t0, sample.sample);
}

function onSocketState(s, detail) {
  const pill = $("ws-state");
  pill.dataset.state = s;
  pill.textContent = `telemetry: ${detail}`;
}

async function showPlanOfMission(missionId) {
  try {
    const mission = await call("GET", `/api/v1/missions/${encodeURIComponent(missionId)}`);
    // A recovery (the team found airborne and landed) flies no plan.
    if (mission.plan_id === null) return;
    if (!state.plan || state.plan.id !== mission.plan_id) {
      showPlan(await call("GET", `/api/v1/plans/${encodeURIComponent(mission.plan_id)}`));
    }
  } catch {
    // A mission started elsewhere (not through this API) has no stored plan: nothing to draw.
  }
}

/** Shows a plan: its summary, its paths in the scene (unless replaying) and its preview charts. */
function showPlan(record) {
  state.plan = record;
  ui.renderPlan(record);
  if (!state.replay) {
    const paths = planPaths(record);
    scene.setPlan(paths);
    if (paths) scene.focus([...paths.robots.flat(), ...paths.payload]);
  }
  if (state.planCharts && record) state.planCharts.set(record.plan.waypoints, (w, k) => k);
}

const socket = new TelemetrySocket(onFrame, onSocketState);

// ---- configuration and examples ----

async function loadConfig() {
  try {
    const c = await call("GET", "/api/v1/config");
    state.config = c;
    state.team = c.network.vehicles.length;
    state.limits = {
      coneDelta: c.limits.cone_delta,
      coneFailsafe: c.failsafe.min_cone_margin,
      maxTension: c.limits.max_tension_n,
    };
    $("team-size").textContent = String(state.team);
    fillVehicleSelector(c.network.vehicles);
    scene.setTeam(state.team);
    scene.setLambdaMax(state.limits.maxTension);
    scene.setWorkspace(c.workspace.min_m, c.workspace.max_m);
    buildCharts();
    $("cone-delta").textContent = ui.fmt(state.limits.coneDelta, 3);
    $("cone-failsafe").textContent = ui.fmt(state.limits.coneFailsafe, 3);
    $("lambda-max").textContent = ui.fmt(state.limits.maxTension, 2);
    if (!$("samples").value) $("samples").value = c.planner.samples;
    if (!$("seed").value) $("seed").value = c.planner.seed;
    if (state.plan) showPlan(state.plan);
  } catch (e) {
    report("Cannot read the configuration")(e);
  }
}

function buildCharts() {
  state.charts = new ChartSet($("charts"), missionCharts(state.team, state.limits), "t (s)");
  state.planCharts = new ChartSet($("plan-charts"), planCharts(state.team, state.limits), "waypoint");
  showLiveCharts();
}

function showLiveCharts() {
  const samples = state.live.samples;
  const t0 = state.live.t0 || 0;
  state.charts.set(
    samples.map((s) => s.sample),
    (_, k) => samples[k].t - t0,
  );
  state.charts.setWindow(state.live.final ? null : LIVE_WINDOW_S);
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

// ---- missions and replay ----

async function refreshMissions() {
  try {
    const list = await call("GET", "/api/v1/missions?limit=100");
    state.missions = list.items;
    ui.renderMissions(state.missions, state.replay && state.replay.mission.id, openReplay);
  } catch (e) {
    if (e.status !== 401) report("Cannot list the missions")(e);
  }
}

async function openReplay(mission) {
  try {
    const [track, plan] = await Promise.all([
      call("GET", `/api/v1/missions/${encodeURIComponent(mission.id)}/track?max_points=${REPLAY_POINTS}`),
      mission.plan_id === null
        ? Promise.resolve(null)
        : call("GET", `/api/v1/plans/${encodeURIComponent(mission.plan_id)}`).catch(() => null),
    ]);
    stopPlaying();
    const samples = track.samples;
    state.replay = { mission, track, plan, index: 0, t0: samples.length ? samples[0].t_s : 0, timer: null };
    setMode("replay");
    ui.renderMissions(state.missions, mission.id, openReplay);
    const paths = planPaths(plan);
    scene.setPlan(paths);
    if (paths) scene.focus([...paths.robots.flat(), ...paths.payload]);
    else if (samples.length) scene.focus(samples[0].robots_m);
    state.charts.set(samples, (s) => s.t_s - state.replay.t0);
    state.charts.setWindow(null);
    const slider = $("replay");
    slider.max = String(Math.max(samples.length - 1, 0));
    slider.value = "0";
    slider.disabled = samples.length === 0;
    $("replay-play").disabled = samples.length === 0;
    $("replay-live").disabled = false;
    $("replay-tlog").disabled = false;
    showReplayAt(0);
    ui.clearError();
  } catch (e) {
    report(`Cannot replay mission ${mission.id}`)(e);
  }
}

/** Shows sample `k` of the replayed track: the scene, the trails up to it, the charts' marker. */
function showReplayAt(k) {
  const r = state.replay;
  if (!r) return;
  const samples = r.track.samples;
  if (!samples.length) {
    $("replay-time").textContent = "no samples recorded";
    return;
  }
  r.index = Math.max(0, Math.min(k, samples.length - 1));
  const p = samples[r.index];
  const upTo = samples.slice(0, r.index + 1);
  scene.setTrails(
    Array.from({ length: state.team }, (_, i) => upTo.map((s) => s.robots_m[i])),
    upTo.map((s) => s.payload.position),
  );
  scene.update(sceneOfSample(p));
  const x = p.t_s - r.t0;
  state.charts.setMarker(x);
  $("scene3d").dataset.replayIndex = String(r.index);
  $("replay-time").textContent = `t = ${ui.fmt(x, 1)} s, s = ${ui.fmt(p.progress_s, 2)} (${p.phase})`;
}

function stopPlaying() {
  const r = state.replay;
  if (r && r.timer) {
    clearInterval(r.timer);
    r.timer = null;
  }
  $("replay-play").textContent = "Play";
}

/** Plays the replay in real time from the slider's position. */
function togglePlay() {
  const r = state.replay;
  if (!r) return;
  if (r.timer) {
    stopPlaying();
    return;
  }
  $("replay-play").textContent = "Pause";
  const samples = r.track.samples;
  let t = samples[r.index].t_s;
  r.timer = setInterval(() => {
    t += PLAY_PERIOD_MS / 1000;
    let k = r.index;
    while (k + 1 < samples.length && samples[k + 1].t_s <= t) k++;
    $("replay").value = String(k);
    showReplayAt(k);
    if (k >= samples.length - 1) stopPlaying();
  }, PLAY_PERIOD_MS);
}

function backToLive() {
  stopPlaying();
  state.replay = null;
  setMode("live");
  $("replay").disabled = true;
  $("replay-play").disabled = true;
  $("replay-live").disabled = true;
  $("replay-tlog").disabled = true;
  $("replay-time").textContent = "–";
  delete $("scene3d").dataset.replayIndex;
  ui.renderMissions(state.missions, null, openReplay);
  scene.setPlan(planPaths(state.plan));
  scene.clearTrails();
  state.charts.setMarker(null);
  showLiveCharts();
  if (state.frame) scene.update(sceneOfFrame(state.frame));
}

function setMode(mode) {
  $("scene3d").dataset.mode = mode;
  const pill = $("mode-pill");
  pill.dataset.mode = mode;
  pill.textContent = mode === "replay" ? `replay: ${state.replay.mission.id}` : "live";
}

async function downloadTlog() {
  const r = state.replay;
  if (!r) return;
  try {
    await download(`/api/v1/missions/${encodeURIComponent(r.mission.id)}/tlog`, `${r.mission.id}.tlog`);
  } catch (e) {
    report("Cannot download the tlog")(e);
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
    const job = await waitForPlan(await call("POST", "/api/v1/plans", request));
    if (job.status === "done") {
      showPlan(job);
      ui.clearError();
      $("fly").disabled = false;
    } else if (job.status === "failed") {
      report(job.error.code === "infeasible" ? "No feasible plan" : "Planning failed")(job.error);
    } else {
      ui.showError("Plan cancelled", new Error(`plan ${job.id} was cancelled`));
    }
  } catch (e) {
    report("Cannot plan")(e);
  } finally {
    state.planJob = null;
    $("plan-cancel").hidden = true;
    button.disabled = false;
    button.textContent = "Upload & plan";
  }
}

/** Polls a plan job (queued or running) until it is final, showing its progress; the final job. */
async function waitForPlan(job) {
  state.planJob = job.id;
  $("plan-cancel").hidden = false;
  for (;;) {
    ui.renderPlanJob(job);
    if (job.status !== "queued" && job.status !== "running") return job;
    await new Promise((resolve) => setTimeout(resolve, PLAN_POLL_MS));
    job = await call("GET", `/api/v1/plans/${encodeURIComponent(job.id)}`);
  }
}

/** Cancels the plan job being waited for (the poll then sees it cancelled). */
async function cancelPlan() {
  if (!state.planJob) return;
  try {
    await call("DELETE", `/api/v1/plans/${encodeURIComponent(state.planJob)}`);
  } catch (e) {
    if (e.status !== 409) report("Cannot cancel the plan")(e);
  }
}

async function fly() {
  if (!state.plan) return;
  try {
    const mission = await call("POST", "/api/v1/missions", { plan_id: state.plan.id });
    state.planOfMission = mission.id;
    ui.renderMission(mission.status);
    ui.clearError();
    if (state.replay) backToLive();
    refreshMissions();
  } catch (e) {
    report("Cannot start the mission")(e);
  }
}

/** Fills the vehicle selector of the command bar from the configuration's team. */
function fillVehicleSelector(vehicles) {
  const select = $("vehicle-command-target");
  const options = vehicles.map((v, i) => {
    const o = document.createElement("option");
    o.value = String(v.system_id);
    o.textContent = `${i + 1} (system ${v.system_id})`;
    return o;
  });
  select.replaceChildren(...options);
}

/**
 * Sends an operator command to the selected vehicle after a confirmation. When the interlock
 * refuses it (409: the team is airborne and tied to its payload), asks again before forcing it.
 */
async function commandVehicle(command) {
  const systemId = $("vehicle-command-target").value;
  if (!systemId) return;
  const result = $("vehicle-command-result");
  if (!confirm(`Send ${command} to vehicle ${systemId}?`)) return;
  const path = `/api/v1/vehicles/${encodeURIComponent(systemId)}/command`;
  const send = (force) => call("POST", path, { command, force });
  result.textContent = `${command} to vehicle ${systemId}: waiting for its acknowledgement...`;
  try {
    let answer;
    try {
      answer = await send(false);
    } catch (e) {
      const interlock = e.status === 409 && /force/.test(e.message);
      if (!interlock || !confirm(`${e.message}\n\nForce ${command} on vehicle ${systemId}?`)) throw e;
      answer = await send(true);
    }
    const detail = answer.outcome === "denied" ? ` (MAV_RESULT ${answer.result})`
      : answer.outcome === "timed_out" ? ` after ${answer.attempts} attempts` : "";
    result.textContent = `${command} to vehicle ${systemId}: ${answer.outcome.replace(/_/g, " ")}${detail}`;
    result.dataset.outcome = answer.outcome;
    ui.clearError();
  } catch (e) {
    result.textContent = `${command} to vehicle ${systemId}: not sent`;
    result.dataset.outcome = "refused";
    report(`Cannot send ${command}`)(e);
  }
}

/** Resume or land a team the mission holds in the air, after a confirmation. */
async function commandTeam(command) {
  const m = state.frame && state.frame.mission;
  const result = $("team-command-result");
  const what = command === "land" ? "set the payload down where it is and land" : "resume the mission";
  if (!m || !confirm(`Holding: ${what}?`)) return;
  try {
    const answer = await call("POST", `/api/v1/team/${command}`);
    result.textContent = `${command}: taken by mission ${answer.mission}`;
    result.dataset.outcome = "accepted";
    ui.clearError();
  } catch (e) {
    result.textContent = `${command}: refused`;
    result.dataset.outcome = "refused";
    report(`Cannot ${command}`)(e);
  }
}

/**
 * The emergency stop: flight termination to every armed vehicle. Asks twice, the second time
 * for the word itself, since the team falls.
 */
async function terminateTeam() {
  const result = $("team-command-result");
  if (!confirm("EMERGENCY STOP: every motor stops and the team falls. Continue?")) return;
  const typed = prompt("Type TERMINATE to send flight termination to every armed vehicle");
  if (typed !== "TERMINATE") {
    result.textContent = "emergency stop: not sent";
    return;
  }
  try {
    const answer = await call("POST", "/api/v1/team/terminate", { confirm: true });
    const parts = answer.vehicles.map((v) =>
      `${v.system_id}: ${v.status === "sent" ? v.outcome.replace(/_/g, " ") : v.status.replace(/_/g, " ")}`);
    result.textContent = `emergency stop: ${parts.join(", ")}`;
    result.dataset.outcome = "terminated";
    ui.clearError();
  } catch (e) {
    result.textContent = "emergency stop: not sent";
    report("Cannot terminate")(e);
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
  refreshMissions();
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
  $("plan-cancel").addEventListener("click", cancelPlan);
  $("fly").addEventListener("click", fly);
  $("abort").addEventListener("click", abort);
  $("team-resume").addEventListener("click", () => commandTeam("resume"));
  $("team-land").addEventListener("click", () => commandTeam("land"));
  $("team-terminate").addEventListener("click", terminateTeam);
  for (const b of document.querySelectorAll("#vehicle-command button[data-command]")) {
    b.addEventListener("click", () => commandVehicle(b.dataset.command));
  }
  $("missions-refresh").addEventListener("click", refreshMissions);
  $("replay").addEventListener("input", (e) => {
    stopPlaying();
    showReplayAt(Number(e.target.value));
  });
  $("replay-play").addEventListener("click", togglePlay);
  $("replay-live").addEventListener("click", backToLive);
  $("replay-tlog").addEventListener("click", downloadTlog);
  for (const b of document.querySelectorAll("[data-preset]")) {
    b.addEventListener("click", () => scene.preset(b.dataset.preset));
  }
  ui.renderPayload(null, state.limits, state.team);
  setInterval(() => {
    if (state.live.missionId && !state.live.final) refreshMissions();
  }, MISSIONS_REFRESH_MS);
  socket.connect();
  loadConfig();
  loadExamples();
  refreshMissions();
}

init();
