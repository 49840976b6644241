// DOM rendering of telemetry, missions and plans. Text goes in with textContent only.

import { robotColour } from "./colours.js";

const $ = (id) => document.getElementById(id);

/** A number with `digits` decimals, or an en dash when missing. */
export function fmt(x, digits = 2) {
  return typeof x === "number" && Number.isFinite(x) ? x.toFixed(digits) : "–";
}

function cell(row, text, className) {
  const td = document.createElement("td");
  td.textContent = text;
  if (className) td.className = className;
  row.appendChild(td);
  return td;
}

const DEG = 180 / Math.PI;

function triple(v, digits, scale = 1) {
  return v ? v.map((x) => fmt(x * scale, digits)).join(" ") : "–";
}

/** A landed state as the vehicle reports it in EXTENDED_SYS_STATE, or an en dash. */
function landed(state) {
  return state ? state.replace(/_/g, " ") : "–";
}

/**
 * The vehicle table: the registry (VehicleState[]) and what the station commands each vehicle
 * (the frame's `setpoints`: last commanded attitude and thrust, setpoint rate).
 */
export function renderVehicles(vehicles, setpoints) {
  const body = $("vehicles").tBodies[0];
  const rows = (vehicles || []).map((v, i) => {
    const tr = document.createElement("tr");
    tr.dataset.systemId = String(v.system_id);
    const index = cell(tr, String(v.index + 1));
    index.className = "robot-index";
    index.style.color = robotColour(v.index);
    cell(tr, String(v.system_id), "num");
    const link = cell(tr, "");
    const pill = document.createElement("span");
    pill.className = "pill";
    pill.dataset.link = v.link;
    pill.textContent = v.link;
    link.appendChild(pill);
    cell(tr, v.armed ? "armed" : "disarmed");
    cell(tr, v.mode_name || "–");
    cell(tr, landed(v.landed_state)).dataset.field = "landed";
    // Percent when the vehicle reports it (the voltage otherwise): keeps the table narrow.
    const battery =
      v.battery_percent != null
        ? `${fmt(v.battery_percent, 0)} %`
        : v.battery_v == null
          ? "–"
          : `${fmt(v.battery_v, 1)} V`;
    cell(tr, battery, "num");
    cell(tr, `${fmt(v.loss_percent, 1)} %`, "num");
    cell(tr, triple(v.position_m, 2), "num");
    cell(tr, triple(v.attitude_rad, 1, DEG), "num");
    const sp = (setpoints || [])[i] || null;
    const cmd = sp && sp.commanded;
    const commanded = cmd ? `${triple(cmd.attitude_rad, 1, DEG)}, ${fmt(cmd.thrust * 100, 0)} %` : "–";
    cell(tr, commanded, "num").dataset.field = "commanded";
    cell(tr, sp ? `${fmt(sp.rate_hz, 1)} Hz` : "–", "num");
    const status = cell(tr, v.status_text || "–", "status");
    status.title = v.status_text || "";
    return tr;
  });
  if (rows.length === 0) {
    const tr = document.createElement("tr");
    tr.className = "empty";
    const td = cell(tr, "no vehicles");
    td.colSpan = 13;
    rows.push(tr);
  }
  body.replaceChildren(...rows);
}

/**
 * The ground stations attached through `[gcs] forward` (the frame's `gcs`: GcsStatus[]): what
 * each was sent and sent, and its commands taken and refused (per kind in the cell's title).
 */
export function renderGcs(list) {
  const body = $("gcs").tBodies[0];
  const rows = (list || []).map((g) => {
    const tr = document.createElement("tr");
    tr.dataset.gcs = g.address;
    cell(tr, g.address);
    for (const n of [g.frames_forwarded, g.frames_received, g.frames_rejected, g.rate_limited, g.queue_dropped]) {
      cell(tr, String(n), "num");
    }
    const kinds = g.kinds || [];
    const sum = (key) => kinds.reduce((a, k) => a + (k[key] || 0), 0);
    const per = (key) =>
      kinds
        .filter((k) => k[key] > 0)
        .map((k) => `${k.kind.replace(/_/g, " ")}: ${k[key]}`)
        .join(", ");
    const taken = cell(tr, String(sum("taken")), "num");
    taken.dataset.field = "taken";
    taken.title = per("taken");
    const refused = cell(tr, String(sum("refused")), "num");
    refused.dataset.field = "refused";
    refused.title = per("refused");
    if (sum("refused") > 0) refused.classList.add("warn");
    return tr;
  });
  if (rows.length === 0) {
    const tr = document.createElement("tr");
    tr.className = "empty";
    cell(tr, "none attached").colSpan = 8;
    rows.push(tr);
  }
  body.replaceChildren(...rows);
}

/** The mission panel from a MissionStatus (or null). */
export function renderMission(m) {
  const phase = $("mission-phase");
  phase.textContent = m ? m.phase : "none";
  phase.dataset.phase = m ? m.phase : "none";
  $("mission-id").textContent = m ? m.id : "–";
  const end = m ? Math.max(m.waypoints - 1, 0) : 0;
  const progress = $("mission-progress");
  progress.max = Math.max(end, 1);
  progress.value = m ? Math.min(m.progress_s, end) : 0;
  $("mission-progress-text").textContent = m ? `s = ${fmt(m.progress_s, 2)} / ${end}` : "–";
  $("mission-reason").textContent = (m && m.hold_reason && m.hold_reason.text) || "–";
  const lost = m ? m.tlog_write_errors : 0;
  $("mission-tlog").textContent =
    ((m && m.tlog) || "–") + (lost ? ` (${lost} frames not written)` : "");
  const k = (m && m.metrics) || {};
  $("m-robot").textContent = fmt(k.robot_rms_m, 3);
  $("m-along").textContent = fmt(k.robot_along_track_rms_m, 3);
  $("m-com").textContent = fmt(k.payload_com_rms_m, 3);
  $("m-orient").textContent = fmt(k.payload_orientation_rms_deg, 2);
  $("m-cone").textContent = fmt(k.min_cone_margin, 3);
  $("m-tension").textContent = fmt(k.max_tension_n, 2);
  $("m-duration").textContent = fmt(k.duration_s, 1);
  $("m-rate").textContent =
    k.setpoint_hz && k.setpoint_hz.length ? k.setpoint_hz.map((x) => fmt(x, 1)).join(" / ") : "–";
  const events = ((m && m.events) || []).slice(-8).map((e) => {
    const li = document.createElement("li");
    li.textContent = `${fmt(e.t_s, 1)} s: ${e.event.text}`;
    return li;
  });
  $("mission-events").replaceChildren(...events);
}

/** The payload panel: cone margin with its thresholds, the `team`'s cable tensions against
 * lambda_max. */
export function renderPayload(payload, limits, team) {
  const margin = payload ? payload.cone_margin : null;
  const value = $("cone-margin");
  value.textContent = fmt(margin, 3);
  value.classList.toggle("warn", margin != null && margin < limits.coneDelta);
  value.classList.toggle("bad", margin != null && margin < limits.coneFailsafe);
  const tensions = (payload && payload.tensions_n) || Array(team).fill(null);
  const bars = tensions.map((t, i) => {
    const row = document.createElement("div");
    row.className = "bar";
    const label = document.createElement("span");
    label.textContent = `cable ${i + 1}`;
    const track = document.createElement("div");
    track.className = "track";
    const fill = document.createElement("div");
    fill.className = "fill";
    const share = t == null || !limits.maxTension ? 0 : t / limits.maxTension;
    fill.style.width = `${Math.max(0, Math.min(share, 1)) * 100}%`;
    if (share > 1) fill.classList.add("bad");
    else if (share > 0.85) fill.classList.add("warn");
    track.appendChild(fill);
    const num = document.createElement("span");
    num.className = "num";
    num.textContent = `${fmt(t, 2)} N`;
    row.append(label, track, num);
    return row;
  });
  $("tensions").replaceChildren(...bars);
}

/** The plan summary from a PlanRecord. */
export function renderPlan(record) {
  const box = $("plan-summary");
  if (!record) {
    box.hidden = true;
    return;
  }
  const p = record.plan;
  const t = p.totals;
  box.hidden = false;
  $("plan-id").textContent = record.id;
  $("plan-waypoints").textContent = `${p.waypoints.length} (${p.metric}, ${p.samples_per_waypoint} samples, seed ${p.seed})`;
  $("plan-length").textContent = `${fmt(t.total_path_length, 2)} m (${t.path_length.map((x) => fmt(x, 2)).join(" / ")})`;
  $("plan-cone").textContent = fmt(t.min_cone_margin, 3);
  $("plan-freq").textContent = `${fmt(t.min_natural_frequency_hz, 2)} Hz`;
  $("plan-tension").textContent = `${fmt(t.max_tension, 2)} N`;
}

/** A plan job's status and progress bar (GET /api/v1/plans/{id}). */
export function renderPlanJob(job) {
  $("plan-job").hidden = false;
  $("plan-progress").value = job.progress;
  const percent = `${Math.round(job.progress * 100)} %`;
  $("plan-job-text").textContent = `plan ${job.id}: ${job.status} (${percent})`;
}

function shortTime(iso) {
  const d = new Date(iso);
  return Number.isNaN(d.getTime()) ? iso : d.toLocaleString();
}

/**
 * The missions table (Mission[] from GET /api/v1/missions, newest first): one row per mission,
 * `selected` marked, a click on a row calls `onOpen(mission)`.
 */
export function renderMissions(missions, selected, onOpen) {
  const body = $("missions").tBodies[0];
  const rows = missions.map((m) => {
    const tr = document.createElement("tr");
    tr.dataset.missionId = m.id;
    tr.dataset.phase = m.status.phase;
    if (m.id === selected) tr.classList.add("selected");
    const k = m.status.metrics || {};
    cell(tr, m.id, "mono");
    const phase = cell(tr, "");
    const pill = document.createElement("span");
    pill.className = "pill";
    pill.dataset.phase = m.status.phase;
    pill.textContent = m.live && !m.final ? `${m.status.phase} (live)` : m.status.phase;
    phase.appendChild(pill);
    cell(tr, shortTime(m.created_at));
    cell(tr, fmt(k.duration_s, 1), "num");
    cell(tr, fmt(k.robot_rms_m, 3), "num");
    cell(tr, fmt(k.robot_along_track_rms_m, 3), "num");
    cell(tr, fmt(k.payload_com_rms_m, 3), "num");
    cell(tr, fmt(k.payload_orientation_rms_deg, 2), "num");
    cell(tr, fmt(k.min_cone_margin, 3), "num");
    cell(tr, fmt(k.max_tension_n, 2), "num");
    cell(tr, (k.setpoint_hz || []).map((x) => fmt(x, 1)).join(" / ") || "–", "num");
    tr.addEventListener("click", () => onOpen(m));
    return tr;
  });
  if (rows.length === 0) {
    const tr = document.createElement("tr");
    tr.className = "empty";
    cell(tr, "no missions yet").colSpan = 11;
    rows.push(tr);
  }
  body.replaceChildren(...rows);
}

/** Shows an error to the operator, with the field it is about. */
export function showError(title, err) {
  $("error-title").textContent = title;
  $("error-message").textContent = err.message || String(err);
  const field = $("error-field");
  field.hidden = !err.field;
  field.textContent = err.field ? `field: ${err.field}` : "";
  $("error").hidden = false;
}

export function clearError() {
  $("error").hidden = true;
}
