// DOM rendering of telemetry, missions and plans. Text goes in with textContent only.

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

/** The vehicle table from the registry (VehicleState[]). */
export function renderVehicles(vehicles) {
  const body = $("vehicles").tBodies[0];
  const rows = (vehicles || []).map((v) => {
    const tr = document.createElement("tr");
    tr.dataset.systemId = String(v.system_id);
    cell(tr, String(v.index + 1));
    cell(tr, String(v.system_id), "num");
    const link = cell(tr, "");
    const pill = document.createElement("span");
    pill.className = "pill";
    pill.dataset.link = v.link;
    pill.textContent = v.link;
    link.appendChild(pill);
    cell(tr, v.armed ? "armed" : "disarmed");
    cell(tr, v.mode_name || "–");
    // Percent when the vehicle reports it (the voltage otherwise): keeps the table narrow.
    const battery =
      v.battery_percent != null
        ? `${fmt(v.battery_percent, 0)} %`
        : v.battery_v == null
          ? "–"
          : `${fmt(v.battery_v, 1)} V`;
    cell(tr, battery, "num");
    cell(tr, `${fmt(v.loss_percent, 1)} %`, "num");
    return tr;
  });
  if (rows.length === 0) {
    const tr = document.createElement("tr");
    tr.className = "empty";
    const td = cell(tr, "no vehicles");
    td.colSpan = 7;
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

/** The payload panel: cone margin with its thresholds, tensions against lambda_max. */
export function renderPayload(payload, limits, history) {
  const margin = payload ? payload.cone_margin : null;
  const value = $("cone-margin");
  value.textContent = fmt(margin, 3);
  value.classList.toggle("warn", margin != null && margin < limits.coneDelta);
  value.classList.toggle("bad", margin != null && margin < limits.coneFailsafe);
  drawSparkline($("cone-history"), history, limits);
  const tensions = (payload && payload.tensions_n) || [null, null, null];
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

function drawSparkline(canvas, history, limits) {
  const dpr = window.devicePixelRatio || 1;
  const w = canvas.clientWidth || 160;
  const h = canvas.clientHeight || 36;
  canvas.width = Math.round(w * dpr);
  canvas.height = Math.round(h * dpr);
  const g = canvas.getContext("2d");
  g.setTransform(dpr, 0, 0, dpr, 0, 0);
  g.clearRect(0, 0, w, h);
  const values = history.filter((x) => Number.isFinite(x));
  const lo = Math.min(limits.coneFailsafe, ...values, 0);
  const hi = Math.max(limits.coneDelta * 2, ...values);
  const y = (v) => h - 2 - ((v - lo) / (hi - lo || 1)) * (h - 4);
  g.strokeStyle = "#b35900";
  g.setLineDash([3, 3]);
  g.beginPath();
  g.moveTo(0, y(limits.coneDelta));
  g.lineTo(w, y(limits.coneDelta));
  g.stroke();
  g.strokeStyle = "#c62828";
  g.beginPath();
  g.moveTo(0, y(limits.coneFailsafe));
  g.lineTo(w, y(limits.coneFailsafe));
  g.stroke();
  g.setLineDash([]);
  g.strokeStyle = "#1f6feb";
  g.beginPath();
  history.forEach((v, i) => {
    if (!Number.isFinite(v)) return;
    const x = (i / Math.max(history.length - 1, 1)) * w;
    if (i === 0) g.moveTo(x, y(v));
    else g.lineTo(x, y(v));
  });
  g.stroke();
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
