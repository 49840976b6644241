// The team in 3D (three.js, world frame W with z up, metres): floor grid and workspace box,
// vehicles with their heading, cables coloured by tension (grey when slack, red near
// lambda_max), the measured payload and its desired ghost, the planned robot and payload paths,
// fading trails; orbit / zoom with the mouse and top / side / 3D presets.
//
// The scene draws a `SceneState` (see `update`), whatever it comes from: a live telemetry frame,
// a replayed track sample or a planned waypoint. It renders on demand (new data, camera moves).

import * as THREE from "../vendor/three/three.module.js";
import { OrbitControls } from "../vendor/three/addons/controls/OrbitControls.js";
import { robotColour } from "./colours.js";

const BACKGROUND = 0xf7f8fa;
const DESIRED = 0x7a3cd6;
const MEASURED = 0x5a5a6e;
const SLACK = 0xb8bec6;
/** A cable whose tension is not known (no mission computing it). */
const UNKNOWN = 0x4a5560;
/** A cable below this share of lambda_max is drawn slack (grey). */
const SLACK_SHARE = 0.02;
/** Points per trail (at the telemetry rate: about 15 s at 20 Hz). */
const TRAIL_POINTS = 300;
const CABLE_RADIUS_M = 0.01;

/** The colour of a cable at `tension` (N) against `lambdaMax` (N): light grey when slack, then
 * green through yellow to red at lambda_max; dark slate when the tension is not known. */
export function cableColour(tension, lambdaMax) {
  if (!Number.isFinite(tension) || !(lambdaMax > 0)) return new THREE.Color(UNKNOWN);
  const c = new THREE.Color(SLACK);
  const share = tension / lambdaMax;
  if (share < SLACK_SHARE) return c;
  const hue = (1 - Math.min(share, 1)) * (130 / 360);
  return c.setHSL(hue, 0.75, 0.42);
}

function v3(p) {
  return new THREE.Vector3(p[0], p[1], p[2]);
}

/** A line through `points` (world, m) as a reusable geometry of `capacity` points. */
class Polyline {
  constructor(capacity, material) {
    this.capacity = capacity;
    this.positions = new Float32Array(capacity * 3);
    this.geometry = new THREE.BufferGeometry();
    this.geometry.setAttribute("position", new THREE.BufferAttribute(this.positions, 3));
    this.geometry.setDrawRange(0, 0);
    this.line = new THREE.Line(this.geometry, material);
    this.line.frustumCulled = false;
  }

  set(points) {
    const n = Math.min(points.length, this.capacity);
    for (let k = 0; k < n; k++) this.positions.set(points[k], 3 * k);
    this.geometry.attributes.position.needsUpdate = true;
    this.geometry.setDrawRange(0, n);
    if (this.line.material.isLineDashedMaterial) this.line.computeLineDistances();
  }
}

/** A trail that fades from `colour` to the background, newest point brightest. */
class Trail {
  constructor(colour) {
    this.points = [];
    this.line = new Polyline(TRAIL_POINTS, new THREE.LineBasicMaterial({ vertexColors: true }));
    this.colours = new Float32Array(TRAIL_POINTS * 3);
    this.line.geometry.setAttribute("color", new THREE.BufferAttribute(this.colours, 3));
    this.colour = new THREE.Color(colour);
    this.background = new THREE.Color(BACKGROUND);
  }

  push(p) {
    const last = this.points[this.points.length - 1];
    if (last && Math.hypot(p[0] - last[0], p[1] - last[1], p[2] - last[2]) < 1e-4) return;
    this.points.push(p);
    if (this.points.length > TRAIL_POINTS) this.points.shift();
    this.redraw();
  }

  set(points) {
    this.points = points.slice(-TRAIL_POINTS);
    this.redraw();
  }

  clear() {
    this.points = [];
    this.redraw();
  }

  redraw() {
    const n = this.points.length;
    const c = new THREE.Color();
    for (let k = 0; k < n; k++) {
      c.copy(this.background).lerp(this.colour, n > 1 ? k / (n - 1) : 1);
      this.colours.set([c.r, c.g, c.b], 3 * k);
    }
    this.line.geometry.attributes.color.needsUpdate = true;
    this.line.set(this.points);
  }
}

/** One quadrotor: body, four rotors, a heading arrow along body x. */
function vehicleModel(colour) {
  const g = new THREE.Group();
  // A Hummingbird-class frame: 0.34 m between opposite rotors, 0.2 m propellers.
  const body = new THREE.Mesh(
    new THREE.BoxGeometry(0.14, 0.14, 0.05),
    new THREE.MeshBasicMaterial({ color: colour }),
  );
  g.add(body);
  const dark = new THREE.MeshBasicMaterial({ color: 0x3a3f47 });
  for (const [x, y] of [[1, 1], [1, -1], [-1, 1], [-1, -1]]) {
    const rotor = new THREE.Mesh(new THREE.TorusGeometry(0.1, 0.01, 6, 24), dark);
    rotor.position.set(0.12 * x, 0.12 * y, 0.03);
    g.add(rotor);
    const arm = new THREE.Mesh(new THREE.BoxGeometry(0.17, 0.015, 0.015), dark);
    arm.position.set(0.06 * x, 0.06 * y, 0.02);
    arm.rotation.z = Math.atan2(y, x);
    g.add(arm);
  }
  const heading = new THREE.ArrowHelper(new THREE.Vector3(1, 0, 0), new THREE.Vector3(0, 0, 0.04), 0.38, colour, 0.1, 0.06);
  g.add(heading);
  g.visible = false;
  return g;
}

/** A unit cylinder along y, placed and scaled between two points by `placeCable`. */
function cableModel() {
  const geometry = new THREE.CylinderGeometry(CABLE_RADIUS_M, CABLE_RADIUS_M, 1, 8);
  const mesh = new THREE.Mesh(geometry, new THREE.MeshBasicMaterial({ color: SLACK }));
  mesh.visible = false;
  return mesh;
}

const Y = new THREE.Vector3(0, 1, 0);

function placeCable(mesh, a, b) {
  const pa = v3(a);
  const d = v3(b).sub(pa);
  const length = d.length();
  if (!(length > 1e-6)) {
    mesh.visible = false;
    return;
  }
  mesh.position.copy(pa).addScaledVector(d, 0.5);
  mesh.quaternion.setFromUnitVectors(Y, d.normalize());
  mesh.scale.set(1, length, 1);
  mesh.visible = true;
}

/** The payload plate: a filled triangle with an outline (solid, or dashed for the ghost). */
class Plate {
  constructor(colour, opacity, dashed) {
    this.group = new THREE.Group();
    this.fillPositions = new Float32Array(9);
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute("position", new THREE.BufferAttribute(this.fillPositions, 3));
    this.fill = new THREE.Mesh(
      geometry,
      new THREE.MeshBasicMaterial({ color: colour, transparent: true, opacity, side: THREE.DoubleSide, depthWrite: false }),
    );
    this.fill.frustumCulled = false;
    const material = dashed
      ? new THREE.LineDashedMaterial({ color: colour, dashSize: 0.05, gapSize: 0.035 })
      : new THREE.LineBasicMaterial({ color: colour });
    this.outline = new Polyline(4, material);
    this.group.add(this.fill, this.outline.line);
    this.group.visible = false;
  }

  set(corners) {
    if (!corners) {
      this.group.visible = false;
      return;
    }
    corners.forEach((c, i) => this.fillPositions.set(c, 3 * i));
    this.fill.geometry.attributes.position.needsUpdate = true;
    this.fill.geometry.computeBoundingSphere();
    this.outline.set([...corners, corners[0]]);
    this.group.visible = true;
  }
}

export class Scene3D {
  /**
   * @param {HTMLElement} container the element that holds the WebGL canvas (#scene3d)
   */
  constructor(container) {
    this.container = container;
    this.renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(window.devicePixelRatio || 1);
    this.renderer.setClearColor(BACKGROUND, 1);
    container.appendChild(this.renderer.domElement);

    this.scene = new THREE.Scene();
    this.camera = new THREE.PerspectiveCamera(40, 1, 0.05, 100);
    this.camera.up.set(0, 0, 1);
    this.controls = new OrbitControls(this.camera, this.renderer.domElement);
    this.controls.addEventListener("change", () => this.requestRender());

    this.scene.add(new THREE.AxesHelper(0.3));
    this.floor = new THREE.Group();
    this.scene.add(this.floor);
    this.forgetTeam();
    this.payloadTrail = new Trail(MEASURED);
    this.scene.add(this.payloadTrail.line.line);
    this.measured = new Plate(MEASURED, 0.55, false);
    this.desired = new Plate(DESIRED, 0.12, true);
    this.scene.add(this.measured.group, this.desired.group);
    this.plannedPayload = new Polyline(4096, new THREE.LineDashedMaterial({ color: DESIRED, dashSize: 0.06, gapSize: 0.04 }));
    this.scene.add(this.plannedPayload.line);

    this.lambdaMax = 1;
    this.setWorkspace([-3.35, -2.2, 0], [3.35, 2.2, 2.75]);

    this.preset("orbit");
    new ResizeObserver(() => this.resize()).observe(container);
    this.resize();
  }

  /** Empties the per-vehicle model lists (the scene's objects are the caller's to remove). */
  forgetTeam() {
    this.vehicles = [];
    this.drops = [];
    this.cables = [];
    this.goals = [];
    this.trails = [];
    this.plannedRobots = [];
  }

  /** Builds the models of a team of `n` vehicles (the configuration's team). */
  setTeam(n) {
    if (n === this.vehicles.length) return;
    for (const o of [...this.vehicles, ...this.cables, ...this.goals]) this.scene.remove(o);
    for (const t of this.trails) this.scene.remove(t.line.line);
    for (const p of [...this.plannedRobots, ...this.drops]) this.scene.remove(p.line);
    this.forgetTeam();
    for (let i = 0; i < n; i++) {
      const colour = robotColour(i);
      const vehicle = vehicleModel(colour);
      const cable = cableModel();
      const goal = new THREE.Mesh(
        new THREE.SphereGeometry(0.05, 12, 8),
        new THREE.MeshBasicMaterial({ color: colour, wireframe: true }),
      );
      goal.visible = false;
      const drop = new Polyline(2, new THREE.LineBasicMaterial({ color: 0xb3bac3 }));
      this.drops.push(drop);
      const trail = new Trail(colour);
      const planned = new Polyline(4096, new THREE.LineDashedMaterial({ color: colour, dashSize: 0.05, gapSize: 0.04, transparent: true, opacity: 0.7 }));
      this.vehicles.push(vehicle);
      this.cables.push(cable);
      this.goals.push(goal);
      this.trails.push(trail);
      this.plannedRobots.push(planned);
      this.scene.add(vehicle, cable, goal, trail.line.line, planned.line, drop.line);
    }
    this.requestRender();
  }

  /** lambda_max (N): the top of the cables' colour scale. */
  setLambdaMax(n) {
    this.lambdaMax = n;
  }

  /** The floor grid (0.5 m) and the workspace box, `min` to `max` (m, world). */
  setWorkspace(min, max) {
    this.min = min;
    this.max = max;
    this.floor.clear();
    const size = Math.ceil(Math.max(max[0] - min[0], max[1] - min[1]) + 1);
    const grid = new THREE.GridHelper(size, size * 2, 0xc4cad2, 0xe1e5ea);
    grid.rotation.x = Math.PI / 2;
    grid.position.set((min[0] + max[0]) / 2, (min[1] + max[1]) / 2, 0);
    this.floor.add(grid);
    const box = new THREE.Box3(v3(min), v3(max));
    this.floor.add(new THREE.Box3Helper(box, 0x8a939e));
    this.center = box.getCenter(new THREE.Vector3());
    this.radius = box.getSize(new THREE.Vector3()).length() / 2;
    this.controls.target.copy(this.center);
    this.preset(this.view || "orbit");
  }

  /** Points the 3D preset at `points` (m, world): the team or a plan. Until then it looks at
   * the workspace. */
  focus(points) {
    const ps = points.filter((p) => p && p.every(Number.isFinite)).map(v3);
    if (!ps.length) return;
    const sphere = new THREE.Sphere().setFromPoints(ps);
    this.focusSphere = sphere;
    if (this.view === "orbit") this.preset("orbit");
  }

  /** Camera presets: "orbit" (three-quarter view of the team or plan), "top" (the workspace
   * from above), "side" (the workspace along +y). */
  preset(name) {
    this.view = name;
    const w = this.center || new THREE.Vector3();
    const r = this.radius || 4;
    let target = w;
    if (name === "top") this.camera.position.set(w.x, w.y - 1e-3, w.z + r * 2.6);
    else if (name === "side") this.camera.position.set(w.x, w.y - r * 2.6, w.z);
    else {
      const f = this.focusSphere;
      target = f ? f.center : w;
      const d = f ? Math.max(2.6, 2.4 * f.radius) : r * 1.9;
      this.camera.position.set(target.x - d * 0.55, target.y - d * 0.75, target.z + d * 0.45);
    }
    this.controls.target.copy(target);
    this.controls.update();
    this.requestRender();
  }

  /** Planned robot paths (`robots[i]` a list of points) and the payload's (list of points), or
   * null to clear them. */
  setPlan(plan) {
    this.plannedRobots.forEach((line, i) => line.set(plan ? plan.robots[i] || [] : []));
    this.plannedPayload.set(plan ? plan.payload : []);
    this.requestRender();
  }

  /** Forgets the trails (a new mission, or a replay starts). */
  clearTrails() {
    for (const t of this.trails) t.clear();
    this.payloadTrail.clear();
    this.requestRender();
  }

  /** Sets the trails from whole histories (replay): `robots[i]` and `payload` lists of points. */
  setTrails(robots, payload) {
    this.trails.forEach((t, i) => t.set(robots[i] || []));
    this.payloadTrail.set(payload || []);
    this.requestRender();
  }

  /**
   * Draws one state of the team:
   * - `robots[i]`: position (m) or null; `attitudes[i]`: [roll, pitch, yaw] (rad) or null;
   * - `goals[i]`: the law's goal (m) or null;
   * - `attachments`: { measured, desired } triangles (three points, m) or null;
   * - `tensions[i]` (N) or null; `payloadCom`: the payload's centre of mass (m) or null;
   * - `trail`: true to extend the trails with this state.
   */
  update(s) {
    this.vehicles.forEach((vehicle, i) => {
      const q = s.robots[i];
      vehicle.visible = !!q;
      // A line down to the floor: where the vehicle is, seen in perspective.
      this.drops[i].set(q ? [q, [q[0], q[1], 0]] : []);
      if (!q) return;
      vehicle.position.set(q[0], q[1], q[2]);
      const a = (s.attitudes && s.attitudes[i]) || [0, 0, 0];
      vehicle.rotation.set(a[0], a[1], a[2], "ZYX");
      if (s.trail) this.trails[i].push(q);
    });
    const measured = s.attachments && s.attachments.measured;
    this.cables.forEach((cable, i) => {
      const q = s.robots[i];
      if (!q || !measured || !measured[i]) {
        cable.visible = false;
        return;
      }
      placeCable(cable, q, measured[i]);
      const t = s.tensions ? s.tensions[i] : null;
      cable.material.color.copy(cableColour(t, this.lambdaMax));
    });
    this.goals.forEach((goal, i) => {
      const g = s.goals && s.goals[i];
      goal.visible = !!g;
      if (g) goal.position.set(g[0], g[1], g[2]);
    });
    this.measured.set(measured || null);
    this.desired.set((s.attachments && s.attachments.desired) || null);
    if (s.trail && s.payloadCom) this.payloadTrail.push(s.payloadCom);
    this.requestRender();
  }

  resize() {
    const w = this.container.clientWidth || 600;
    const h = this.container.clientHeight || 400;
    this.renderer.setSize(w, h, false);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    this.requestRender();
  }

  requestRender() {
    if (this.queued) return;
    this.queued = true;
    requestAnimationFrame(() => {
      this.queued = false;
      this.renderer.render(this.scene, this.camera);
      this.container.dataset.frames = String(Number(this.container.dataset.frames || 0) + 1);
    });
  }
}

/** Stands in for the scene when the browser has no WebGL: the rest of the dashboard works. */
class NoScene {
  setTeam() {}
  setLambdaMax() {}
  setWorkspace() {}
  focus() {}
  preset() {}
  setPlan() {}
  clearTrails() {}
  setTrails() {}
  update() {}
}

/** The 3D scene in `container`, or, without WebGL, a note there and a scene that draws nothing. */
export function createScene(container) {
  try {
    const scene = new Scene3D(container);
    container.dataset.webgl = "yes";
    return scene;
  } catch (e) {
    container.dataset.webgl = "unavailable";
    const note = document.createElement("p");
    note.className = "muted small";
    note.textContent = `The 3D view needs WebGL, which this browser does not offer (${e.message || e}).`;
    container.replaceChildren(note);
    return new NoScene();
  }
}
