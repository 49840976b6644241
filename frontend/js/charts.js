// Signals against time with uPlot: one `.chart` per plot in a container, fed samples one at a
// time (live telemetry) or all at once (a replayed mission's track, a plan's waypoints).
//
// A sample is what the station records per control step (`TrackRecord`: errors, tensions,
// cone coordinates, setpoints...); `missionCharts` maps it to the plotted values in one place,
// for the live frames and the replays alike.

import uPlot from "../vendor/uplot/uPlot.esm.js";
import { robotColour } from "./colours.js";

/** Most points kept per chart (an hour at 20 Hz). */
const MAX_POINTS = 72000;
const CHART_HEIGHT_PX = 170;
const LIMIT_STROKE = "#c62828";
const THRESHOLD_STROKE = "#b35900";

function robotSeries(team, prefix) {
  return Array.from({ length: team }, (_, i) => ({ label: `${prefix} ${i + 1}`, stroke: robotColour(i) }));
}

function limitSeries(label, stroke) {
  return { label, stroke, dash: [6, 4], width: 1, limit: true };
}

function perRobot(team, values) {
  return Array.from({ length: team }, (_, i) => (values && Number.isFinite(values[i]) ? values[i] : null));
}

function value(x) {
  return Number.isFinite(x) ? x : null;
}

/**
 * The mission charts (the errors are those of the paper report: cross-track and along-track per
 * robot, the payload against the equilibrium of the planned configuration). `limits`: { maxTension (N, lambda_max), coneDelta (the planner's
 * threshold), coneFailsafe (the team failsafe's) }. Each chart: id, title, y unit, its series
 * after x, and `values(sample)` giving one value per series.
 */
export function missionCharts(team, limits) {
  return [
    {
      id: "robot-error",
      title: "Robot error (m): cross-track, along-track dashed",
      series: [
        ...robotSeries(team, "robot"),
        ...robotSeries(team, "along").map((x) => ({ ...x, dash: [4, 3], width: 1 })),
      ],
      values: (s) => [
        ...perRobot(team, s.errors && s.errors.robot_m),
        ...perRobot(team, s.errors && s.errors.robot_along_track_m),
      ],
    },
    {
      id: "payload-com-error",
      title: "Payload CoM error (m)",
      series: [{ label: "CoM", stroke: "#5a5a6e" }],
      values: (s) => [value(s.errors && s.errors.payload_com_m)],
    },
    {
      id: "payload-orientation-error",
      title: "Payload orientation error (deg)",
      series: [{ label: "orientation", stroke: "#7a3cd6" }],
      values: (s) => [value(s.errors && s.errors.payload_orientation_deg)],
    },
    {
      id: "tensions",
      title: "Cable tensions (N)",
      series: [...robotSeries(team, "cable"), limitSeries("λmax", LIMIT_STROKE)],
      values: (s) => [...perRobot(team, s.tensions_n), limits.maxTension],
    },
    {
      id: "cone",
      title: "Cone coordinates, smallest per cable",
      series: [
        ...robotSeries(team, "cable"),
        limitSeries("planner δ", THRESHOLD_STROKE),
        limitSeries("failsafe", LIMIT_STROKE),
      ],
      values: (s) => [...perRobot(team, s.cone_min), limits.coneDelta, limits.coneFailsafe],
    },
    {
      id: "setpoint-rate",
      title: "Setpoint rate per vehicle (Hz)",
      series: robotSeries(team, "vehicle"),
      values: (s) => perRobot(team, (s.setpoints || []).map((p) => p && p.rate_hz)),
    },
  ];
}

/** The plan preview charts, per waypoint of a `Plan`. */
export function planCharts(team, limits) {
  return [
    {
      id: "plan-cone",
      title: "Cone margin per waypoint",
      series: [{ label: "cone margin", stroke: "#1f6feb" }, limitSeries("planner δ", THRESHOLD_STROKE)],
      values: (w) => [value(w.cone_margin), limits.coneDelta],
    },
    {
      id: "plan-tensions",
      title: "Cable tensions per waypoint (N)",
      series: [...robotSeries(team, "cable"), limitSeries("λmax", LIMIT_STROKE)],
      values: (w) => [...perRobot(team, w.tensions), limits.maxTension],
    },
    {
      id: "plan-frequency",
      title: "Lowest natural frequency per waypoint (Hz)",
      series: [{ label: "lowest", stroke: "#3c9d4e" }],
      values: (w) => [value(Math.min(...(w.natural_frequencies_hz || [NaN])))],
    },
  ];
}

/** A vertical line at `chartSet.marker` (the replay's time). */
function markerPlugin(chartSet) {
  return {
    hooks: {
      draw: [
        (u) => {
          const t = chartSet.marker;
          if (t == null) return;
          const x = u.valToPos(t, "x", true);
          const ctx = u.ctx;
          ctx.save();
          ctx.strokeStyle = "#7a3cd6";
          ctx.lineWidth = 2;
          ctx.beginPath();
          ctx.moveTo(x, u.bbox.top);
          ctx.lineTo(x, u.bbox.top + u.bbox.height);
          ctx.stroke();
          ctx.restore();
        },
      ],
    },
  };
}

/** Binary search: the first index with xs[k] >= t. */
function lowerBound(xs, t) {
  let lo = 0;
  let hi = xs.length;
  while (lo < hi) {
    const mid = (lo + hi) >> 1;
    if (xs[mid] < t) lo = mid + 1;
    else hi = mid;
  }
  return lo;
}

/** A set of charts in `container` sharing one x axis. */
export class ChartSet {
  /**
   * @param {HTMLElement} container
   * @param {object[]} specs from `missionCharts` or `planCharts`
   * @param {string} xLabel the x axis ("t (s)", "waypoint")
   */
  constructor(container, specs, xLabel) {
    this.container = container;
    this.specs = specs;
    this.xLabel = xLabel;
    this.marker = null;
    this.window = null;
    this.queued = false;
    this.build();
    new ResizeObserver(() => this.resize()).observe(container);
  }

  build() {
    for (const c of this.charts || []) c.plot.destroy();
    this.container.replaceChildren();
    this.x = [];
    this.charts = this.specs.map((spec) => {
      const el = document.createElement("div");
      el.className = "chart";
      el.dataset.chart = spec.id;
      el.dataset.points = "0";
      this.container.appendChild(el);
      const opts = {
        title: spec.title,
        width: Math.max(el.clientWidth, 200),
        height: CHART_HEIGHT_PX,
        scales: { x: { time: false } },
        series: [
          { label: this.xLabel, value: (u, v) => (v == null ? "–" : v.toFixed(1)) },
          ...spec.series.map((s) => ({
            label: s.label,
            stroke: s.stroke,
            width: s.width || 1.5,
            dash: s.dash,
            points: { show: false },
            value: (u, v) => (v == null ? "–" : v.toFixed(3)),
          })),
        ],
        axes: [
          // Waypoints are whole numbers; times take uPlot's own steps.
          { label: this.xLabel, size: 36, labelSize: 14, incrs: this.xLabel === "waypoint" ? [1, 2, 5, 10, 20, 50, 100] : undefined },
          { size: 48 },
        ],
        legend: { live: true },
        cursor: { drag: { x: false, y: false } },
        plugins: [markerPlugin(this)],
      };
      const columns = spec.series.map(() => []);
      const plot = new uPlot(opts, [[], ...columns.map(() => [])], el);
      return { spec, el, plot, columns };
    });
  }

  /** Forgets every point. */
  clear() {
    this.x = [];
    for (const c of this.charts) c.columns = c.spec.series.map(() => []);
    this.marker = null;
    this.queueRender();
  }

  /** Appends one sample at `x`. */
  push(x, sample) {
    this.x.push(x);
    for (const c of this.charts) {
      const v = c.spec.values(sample);
      c.columns.forEach((col, k) => col.push(v[k] ?? null));
    }
    if (this.x.length > MAX_POINTS) {
      const drop = this.x.length - MAX_POINTS;
      this.x.splice(0, drop);
      for (const c of this.charts) for (const col of c.columns) col.splice(0, drop);
    }
    this.queueRender();
  }

  /** Replaces everything with `samples`, `xOf(sample, k)` giving each one's x. */
  set(samples, xOf) {
    this.clear();
    samples.forEach((s, k) => {
      this.x.push(xOf(s, k));
      for (const c of this.charts) {
        const v = c.spec.values(s);
        c.columns.forEach((col, j) => col.push(v[j] ?? null));
      }
    });
    this.queueRender();
  }

  /** Shows only the last `seconds` of x (a rolling window), or everything with null. */
  setWindow(seconds) {
    this.window = seconds;
    this.queueRender();
  }

  /** The replay's time (a vertical line), or null. */
  setMarker(x) {
    this.marker = x;
    for (const c of this.charts) c.plot.redraw(false, false);
  }

  /** The last x, or null. */
  lastX() {
    return this.x.length ? this.x[this.x.length - 1] : null;
  }

  queueRender() {
    if (this.queued) return;
    this.queued = true;
    requestAnimationFrame(() => {
      this.queued = false;
      this.render();
    });
  }

  render() {
    let from = 0;
    const last = this.lastX();
    if (this.window != null && last != null) from = lowerBound(this.x, last - this.window);
    const xs = this.x.slice(from);
    for (const c of this.charts) {
      const data = [xs, ...c.columns.map((col) => col.slice(from))];
      c.plot.setData(data);
      // Points of the signals (not of the constant limit lines), for the page's tests.
      const points = c.columns
        .filter((_, k) => !c.spec.series[k].limit)
        .reduce((n, col) => n + col.slice(from).filter((v) => v != null).length, 0);
      c.el.dataset.points = String(points);
    }
  }

  resize() {
    for (const c of this.charts) {
      const w = Math.max(c.el.clientWidth, 200);
      if (Math.abs(w - c.plot.width) > 1) c.plot.setSize({ width: w, height: CHART_HEIGHT_PX });
    }
  }
}
