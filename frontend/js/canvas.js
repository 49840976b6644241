// The top (x-y) and side (x-z) views: workspace, planned robot paths, robots and their goals,
// cables, and the payload triangle measured and desired. World frame, metres, z up.

const ROBOT_COLOURS = ["#d1495b", "#2e86ab", "#3c9d4e"];
const MEASURED_FILL = "rgba(90, 90, 110, 0.35)";
const DESIRED = "#7a3cd6";

export class View {
  /**
   * @param {HTMLCanvasElement} canvas
   * @param {[number, number]} axes world axes drawn horizontally and vertically (0 = x, 1 = y, 2 = z)
   */
  constructor(canvas, axes) {
    this.canvas = canvas;
    this.axes = axes;
    this.bounds = { min: [-3.35, -2.2, 0], max: [3.35, 2.2, 2.75] };
  }

  setWorkspace(min, max) {
    this.bounds = { min, max };
  }

  /** Fits the workspace into the canvas, keeping metres square. */
  layout() {
    const dpr = window.devicePixelRatio || 1;
    const w = this.canvas.clientWidth || 400;
    const h = this.canvas.clientHeight || 300;
    this.canvas.width = Math.round(w * dpr);
    this.canvas.height = Math.round(h * dpr);
    const g = this.canvas.getContext("2d");
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    const [a, b] = this.axes;
    const { min, max } = this.bounds;
    const pad = 28;
    const scale = Math.min((w - 2 * pad) / (max[a] - min[a]), (h - 2 * pad) / (max[b] - min[b]));
    const ox = (w - scale * (max[a] - min[a])) / 2;
    const oy = (h - scale * (max[b] - min[b])) / 2;
    this.px = (p) => [ox + (p[a] - min[a]) * scale, h - oy - (p[b] - min[b]) * scale];
    this.w = w;
    this.h = h;
    return g;
  }

  /** Draws one frame (TelemetryFrame or null) and the planned robot paths (or null). */
  draw(frame, plan) {
    const g = this.layout();
    g.clearRect(0, 0, this.w, this.h);
    this.drawWorkspace(g);
    if (plan) this.drawPlan(g, plan);
    if (!frame) return;
    const att = frame.payload_attachments_m || {};
    if (att.desired) this.triangle(g, att.desired, null, DESIRED, [6, 4]);
    if (att.measured) this.triangle(g, att.measured, MEASURED_FILL, "#444", []);
    (frame.robot_goals_m || []).forEach((q, i) => {
      if (q) this.circle(g, q, 6, null, ROBOT_COLOURS[i % 3], 2);
    });
    (frame.robots_m || []).forEach((q, i) => {
      if (!q) return;
      if (att.measured) this.line(g, q, att.measured[i], "#555", 1.2, []);
      this.circle(g, q, 7, ROBOT_COLOURS[i % 3], "#fff", 1.5);
      const [x, y] = this.px(q);
      g.fillStyle = "#fff";
      g.font = "bold 9px system-ui, sans-serif";
      g.textAlign = "center";
      g.textBaseline = "middle";
      g.fillText(String(i + 1), x, y);
    });
  }

  drawWorkspace(g) {
    const [a, b] = this.axes;
    const { min, max } = this.bounds;
    g.strokeStyle = "#e3e6ea";
    g.lineWidth = 1;
    g.fillStyle = "#68717d";
    g.font = "10px system-ui, sans-serif";
    for (let v = Math.ceil(min[a] * 2) / 2; v <= max[a]; v += 0.5) {
      const p = [0, 0, 0];
      p[a] = v;
      p[b] = min[b];
      const q = p.slice();
      q[b] = max[b];
      this.line(g, p, q, Number.isInteger(v) ? "#d3d8de" : "#eceef1", 1, []);
      if (Number.isInteger(v)) {
        const [x, y] = this.px(p);
        g.textAlign = "center";
        g.textBaseline = "top";
        g.fillText(String(v), x, y + 3);
      }
    }
    for (let v = Math.ceil(min[b] * 2) / 2; v <= max[b]; v += 0.5) {
      const p = [0, 0, 0];
      p[a] = min[a];
      p[b] = v;
      const q = p.slice();
      q[a] = max[a];
      this.line(g, p, q, Number.isInteger(v) ? "#d3d8de" : "#eceef1", 1, []);
      if (Number.isInteger(v)) {
        const [x, y] = this.px(p);
        g.textAlign = "right";
        g.textBaseline = "middle";
        g.fillText(String(v), x - 4, y);
      }
    }
    const lo = [0, 0, 0];
    const hi = [0, 0, 0];
    lo[a] = min[a];
    lo[b] = min[b];
    hi[a] = max[a];
    hi[b] = max[b];
    const [x0, y0] = this.px(lo);
    const [x1, y1] = this.px(hi);
    g.strokeStyle = "#9aa3ad";
    g.strokeRect(x0, y1, x1 - x0, y0 - y1);
  }

  drawPlan(g, plan) {
    for (let i = 0; i < 3; i++) {
      g.strokeStyle = ROBOT_COLOURS[i];
      g.globalAlpha = 0.45;
      g.setLineDash([2, 3]);
      g.lineWidth = 1.2;
      g.beginPath();
      plan.waypoints.forEach((w, k) => {
        const [x, y] = this.px(w.robots[i]);
        if (k === 0) g.moveTo(x, y);
        else g.lineTo(x, y);
      });
      g.stroke();
      g.setLineDash([]);
      g.globalAlpha = 1;
    }
  }

  line(g, p, q, colour, width, dash) {
    const [x0, y0] = this.px(p);
    const [x1, y1] = this.px(q);
    g.strokeStyle = colour;
    g.lineWidth = width;
    g.setLineDash(dash);
    g.beginPath();
    g.moveTo(x0, y0);
    g.lineTo(x1, y1);
    g.stroke();
    g.setLineDash([]);
  }

  circle(g, p, r, fill, stroke, width) {
    const [x, y] = this.px(p);
    g.beginPath();
    g.arc(x, y, r, 0, 2 * Math.PI);
    if (fill) {
      g.fillStyle = fill;
      g.fill();
    }
    if (stroke) {
      g.strokeStyle = stroke;
      g.lineWidth = width;
      g.stroke();
    }
  }

  triangle(g, corners, fill, stroke, dash) {
    g.beginPath();
    corners.forEach((c, i) => {
      const [x, y] = this.px(c);
      if (i === 0) g.moveTo(x, y);
      else g.lineTo(x, y);
    });
    g.closePath();
    if (fill) {
      g.fillStyle = fill;
      g.fill();
    }
    g.strokeStyle = stroke;
    g.lineWidth = 1.5;
    g.setLineDash(dash);
    g.stroke();
    g.setLineDash([]);
  }
}
