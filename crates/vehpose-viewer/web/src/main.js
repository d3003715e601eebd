// The browser side of `vehpose view`: one three.js scene of a forecast sample (ground truth,
// each model's forecast, the observed history and the vehicles' boxes), a timeline and the
// sample's errors. Data come either inline (`vehpose view --out FILE.html`, a
// <script id="vehpose-data"> element) or from the binary's server (`api/index.json`,
// `api/sample/K.json`). World coordinates are metres with z up, as in SPEC §1.

import * as THREE from 'three';
import { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';

const $ = (id) => document.getElementById(id);

/** Where the samples come from: the page itself or the server beside it. */
function dataSource() {
  const inline = $('vehpose-data');
  if (inline && inline.textContent.trim().length > 0) {
    const all = JSON.parse(inline.textContent);
    return {
      index: async () => all.meta,
      sample: async (k) => all.samples[k],
    };
  }
  const cache = new Map();
  const get = async (url) => {
    const r = await fetch(url);
    if (!r.ok) throw new Error(`${url}: ${r.status} ${await r.text()}`);
    return r.json();
  };
  return {
    index: () => get('api/index.json'),
    sample: (k) => {
      if (!cache.has(k)) cache.set(k, get(`api/sample/${k}.json`));
      return cache.get(k);
    },
  };
}

// ---------------------------------------------------------------------------------------
// Scene objects

const UP = new THREE.Vector3(0, 1, 0);
const BONE_RADIUS = 0.028;
const JOINT_RADIUS = 0.042;
const boneGeometry = new THREE.CylinderGeometry(1, 1, 1, 10, 1);
const jointGeometry = new THREE.SphereGeometry(1, 12, 8);

/** One 15-joint body: bones as cylinders, joints as spheres, in one flat colour. */
class Body {
  constructor(scene, bones, color, opacity = 1) {
    const material = new THREE.MeshBasicMaterial({
      color,
      transparent: opacity < 1,
      opacity,
      depthWrite: opacity >= 1,
    });
    this.bones = bones;
    this.boneMesh = new THREE.InstancedMesh(boneGeometry, material, bones.length);
    this.jointMesh = new THREE.InstancedMesh(jointGeometry, material, 15);
    this.boneMesh.frustumCulled = false;
    this.jointMesh.frustumCulled = false;
    this.group = new THREE.Group();
    this.group.add(this.boneMesh, this.jointMesh);
    scene.add(this.group);
  }

  /** Places the body at one pose `[15][3]` (metres). */
  setPose(pose) {
    const m = new THREE.Matrix4();
    const q = new THREE.Quaternion();
    const a = new THREE.Vector3();
    const b = new THREE.Vector3();
    const mid = new THREE.Vector3();
    const dir = new THREE.Vector3();
    const s = new THREE.Vector3();
    this.bones.forEach(([i, j], n) => {
      a.fromArray(pose[i]);
      b.fromArray(pose[j]);
      dir.subVectors(b, a);
      const len = dir.length();
      mid.addVectors(a, b).multiplyScalar(0.5);
      q.setFromUnitVectors(UP, len > 1e-9 ? dir.divideScalar(len) : UP);
      s.set(BONE_RADIUS, len, BONE_RADIUS);
      m.compose(mid, q, s);
      this.boneMesh.setMatrixAt(n, m);
    });
    q.identity();
    s.setScalar(JOINT_RADIUS);
    for (let j = 0; j < 15; j++) {
      a.fromArray(pose[j]);
      m.compose(a, q, s);
      this.jointMesh.setMatrixAt(j, m);
    }
    this.boneMesh.instanceMatrix.needsUpdate = true;
    this.jointMesh.instanceMatrix.needsUpdate = true;
  }

  set visible(v) {
    this.group.visible = v;
  }

  dispose(scene) {
    scene.remove(this.group);
    this.boneMesh.material.dispose();
    this.boneMesh.dispose();
    this.jointMesh.dispose();
  }
}

/** One vehicle: its 12 edges in black and faint faces, moved frame by frame. */
class VehicleBox {
  constructor(scene, edges, faces) {
    this.edges = edges;
    this.faces = faces;
    this.linePositions = new Float32Array(edges.length * 6);
    const lg = new THREE.BufferGeometry();
    lg.setAttribute('position', new THREE.BufferAttribute(this.linePositions, 3));
    this.lines = new THREE.LineSegments(lg, new THREE.LineBasicMaterial({ color: 0x000000 }));
    this.facePositions = new Float32Array(faces.length * 6 * 3);
    const fg = new THREE.BufferGeometry();
    fg.setAttribute('position', new THREE.BufferAttribute(this.facePositions, 3));
    this.faceMesh = new THREE.Mesh(
      fg,
      new THREE.MeshBasicMaterial({
        color: 0x202020,
        transparent: true,
        opacity: 0.18,
        side: THREE.DoubleSide,
        depthWrite: false,
      }),
    );
    for (const o of [this.lines, this.faceMesh]) o.frustumCulled = false;
    this.group = new THREE.Group();
    this.group.add(this.faceMesh, this.lines);
    scene.add(this.group);
  }

  /** Places the box at 8 corners `[8][3]` (SPEC §1 order). */
  setCorners(c) {
    this.edges.forEach(([i, j], n) => {
      this.linePositions.set(c[i], n * 6);
      this.linePositions.set(c[j], n * 6 + 3);
    });
    this.faces.forEach(([i, j, k, l], n) => {
      for (const [t, v] of [i, j, k, i, k, l].entries()) this.facePositions.set(c[v], n * 18 + t * 3);
    });
    this.lines.geometry.attributes.position.needsUpdate = true;
    this.faceMesh.geometry.attributes.position.needsUpdate = true;
  }

  /** Colours the edges and faces (a vehicle at risk of the forecast). */
  setColor(color) {
    this.lines.material.color.set(color);
    this.faceMesh.material.color.set(color);
  }

  set visible(v) {
    this.group.visible = v;
  }

  dispose(scene) {
    scene.remove(this.group);
    for (const o of [this.lines, this.faceMesh]) {
      o.geometry.dispose();
      o.material.dispose();
    }
  }
}

/** The closest approach of a forecast body to a vehicle (a stream sample's risk): a ball at
 * the body's closest point, in the risk colour when the pair is flagged, grey otherwise. */
class RiskMarker {
  constructor(scene, risk, color) {
    this.risk = risk;
    this.mesh = new THREE.Mesh(jointGeometry, new THREE.MeshBasicMaterial({ color: risk.flagged ? color : 0x808080 }));
    this.mesh.scale.setScalar(0.13);
    this.mesh.position.set(...risk.point);
    this.mesh.frustumCulled = false;
    scene.add(this.mesh);
  }

  set visible(v) {
    this.mesh.visible = v;
  }

  dispose(scene) {
    scene.remove(this.mesh);
    this.mesh.material.dispose();
  }
}

/** A polyline of root positions (a trajectory), drawn up to a given number of points. */
class Trail {
  constructor(scene, points, color, opacity = 1) {
    const g = new THREE.BufferGeometry().setFromPoints(points.map((p) => new THREE.Vector3(...p)));
    this.line = new THREE.Line(
      g,
      new THREE.LineBasicMaterial({ color, transparent: opacity < 1, opacity }),
    );
    this.line.frustumCulled = false;
    this.count = points.length;
    scene.add(this.line);
  }

  /** Shows the first `n` points. */
  upTo(n) {
    this.line.geometry.setDrawRange(0, Math.max(0, Math.min(n, this.count)));
  }

  set visible(v) {
    this.line.visible = v;
  }

  dispose(scene) {
    scene.remove(this.line);
    this.line.geometry.dispose();
    this.line.material.dispose();
  }
}

/** A ground grid of 1 m cells over `size` metres in the z = 0 plane, made of one segment
 * per cell edge (not GridHelper's long lines, which software WebGL drops once an end is
 * behind the camera), with the axes through the centre drawn darker. */
function groundGrid(size) {
  const half = size / 2;
  const light = [];
  const dark = [];
  for (let i = -half; i <= half; i++) {
    for (let j = -half; j < half; j++) {
      const into = i === 0 ? dark : light;
      into.push(i, j, 0, i, j + 1, 0, j, i, 0, j + 1, i, 0);
    }
  }
  const group = new THREE.Group();
  for (const [v, color] of [
    [light, 0xe0e0e0],
    [dark, 0xb0b0b0],
  ]) {
    const g = new THREE.BufferGeometry();
    g.setAttribute('position', new THREE.Float32BufferAttribute(v, 3));
    group.add(new THREE.LineSegments(g, new THREE.LineBasicMaterial({ color })));
  }
  return group;
}

// ---------------------------------------------------------------------------------------
// The viewer

class Viewer {
  constructor(source, meta) {
    this.source = source;
    this.meta = meta;
    this.k = 0;
    this.frame = 0;
    this.playing = true;
    this.speed = 1;
    this.show = { truth: true, models: meta.models.map(() => true), vehicles: true, history: true, risks: true };
    this.objects = null;
    this.clock = 0;

    const canvas = $('view');
    this.renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(window.devicePixelRatio || 1);
    this.renderer.setClearColor(0xffffff, 1);
    this.scene = new THREE.Scene();
    this.camera = new THREE.PerspectiveCamera(45, 1, 0.05, 500);
    this.camera.up.set(0, 0, 1);
    this.controls = new OrbitControls(this.camera, canvas);
    this.controls.enableDamping = true;
    this.grid = null;
    window.addEventListener('resize', () => this.resize());
    this.resize();
    this.buildControls();
  }

  get T() {
    return this.meta.t_in + this.meta.t_out;
  }

  resize() {
    const canvas = this.renderer.domElement;
    const w = canvas.clientWidth || window.innerWidth;
    const h = canvas.clientHeight || window.innerHeight;
    this.renderer.setSize(w, h, false);
    this.camera.aspect = w / Math.max(h, 1);
    // Centre the scene in the part of the window that the panel leaves free.
    const panel = $('panel');
    const pw = w > 2.2 * panel.offsetWidth ? panel.offsetWidth + 20 : 0;
    if (pw > 0) this.camera.setViewOffset(w + pw, h, 0, 0, w, h);
    else this.camera.clearViewOffset();
    this.camera.updateProjectionMatrix();
  }

  /** The panel: sample stepping, play / pause, time slider, speed, toggles, legend. */
  buildControls() {
    const m = this.meta;
    $('title').textContent = m.title;
    $('subtitle').textContent = `${m.split === 'stream' ? 'stream output' : `${m.split} split`} · ${m.condition} · ${m.fps} Hz · ${m.t_in} observed + ${m.t_out} forecast frames · grid 1 m`;
    const select = $('sample');
    m.samples.forEach((s, k) => {
      const o = document.createElement('option');
      o.value = String(k);
      // Each entry says each model's JPE at the last horizon, to pick samples by.
      const last = m.horizons[m.horizons.length - 1] - 1;
      const jpe = s.errors.map((e) => `${e.model} ${e.jpe_mm[last].toFixed(0)}`).join(' / ');
      o.textContent = `${k + 1}/${m.samples.length} · ${jpe} mm · ${s.title}`;
      select.appendChild(o);
    });
    select.addEventListener('change', () => this.load(Number(select.value)));
    $('prev').addEventListener('click', () => this.step(-1));
    $('next').addEventListener('click', () => this.step(1));
    $('play').addEventListener('click', () => this.setPlaying(!this.playing));
    const slider = $('time');
    slider.max = String(this.T - 1);
    slider.addEventListener('input', () => {
      this.setPlaying(false);
      this.setFrame(Number(slider.value));
    });
    $('speed').addEventListener('change', (e) => {
      this.speed = Number(e.target.value);
    });
    $('reset').addEventListener('click', () => this.frameCamera(false));
    $('top').addEventListener('click', () => this.frameCamera(true));

    const toggles = $('toggles');
    const toggle = (label, color, get, set) => {
      const l = document.createElement('label');
      const c = document.createElement('input');
      c.type = 'checkbox';
      c.checked = get();
      c.addEventListener('change', () => {
        set(c.checked);
        this.apply();
      });
      const sw = document.createElement('span');
      sw.className = 'swatch';
      sw.style.background = color;
      l.append(c, sw, document.createTextNode(label));
      toggles.appendChild(l);
    };
    toggle(m.truth.name, m.truth.color, () => this.show.truth, (v) => (this.show.truth = v));
    m.models.forEach((model, i) =>
      toggle(model.name, model.color, () => this.show.models[i], (v) => (this.show.models[i] = v)),
    );
    toggle('vehicles', '#000000', () => this.show.vehicles, (v) => (this.show.vehicles = v));
    toggle('observed history', '#9a9a9a', () => this.show.history, (v) => (this.show.history = v));
    if (m.risk_color) {
      toggle('closest approach (flagged)', m.risk_color, () => this.show.risks, (v) => (this.show.risks = v));
    }

    // Buttons and check boxes give the focus back, so that the keys below keep their
    // meaning (space on a focused button would click it as well).
    $('panel').addEventListener('click', (e) => {
      const t = e.target;
      if (t instanceof HTMLButtonElement || (t instanceof HTMLInputElement && t.type === 'checkbox')) t.blur();
    });
    window.addEventListener('keydown', (e) => {
      const t = e.target;
      if (t instanceof HTMLSelectElement) return;
      // A focused slider steps itself with the arrows (and then pauses, as on a drag).
      if (t instanceof HTMLInputElement && t.type === 'range' && e.key.startsWith('Arrow')) return;
      if (e.key === ' ') {
        this.setPlaying(!this.playing);
        e.preventDefault();
      } else if (e.key === 'ArrowRight') {
        this.setPlaying(false);
        this.setFrame(Math.min(this.frame + 1, this.T - 1));
      } else if (e.key === 'ArrowLeft') {
        this.setPlaying(false);
        this.setFrame(Math.max(this.frame - 1, 0));
      } else if (e.key === 'n' || e.key === 'PageDown') {
        this.step(1);
      } else if (e.key === 'p' || e.key === 'PageUp') {
        this.step(-1);
      }
    });
  }

  step(d) {
    const n = this.meta.samples.length;
    this.load((this.k + d + n) % n);
  }

  setPlaying(p) {
    this.playing = p;
    $('play').textContent = p ? '❚❚ pause' : '▶ play';
  }

  /** Loads sample `k` (its position in the list) and rebuilds the scene objects. */
  async load(k) {
    $('status').textContent = 'loading…';
    document.body.dataset.ready = '0';
    const sample = await this.source.sample(k);
    this.k = k;
    $('sample').value = String(k);
    if (this.objects) this.disposeObjects();
    this.sample = sample;
    const m = this.meta;
    const persons = sample.truth.length;
    const truthColor = new THREE.Color(m.truth.color);
    const o = { truth: [], models: [], ghosts: [], vehicles: [], vehicleTrails: [], trails: [], modelTrails: [], risks: [] };
    for (let p = 0; p < persons; p++) {
      o.truth.push(new Body(this.scene, m.bones, truthColor));
      // Faded history: every few observed frames, in the truth colour.
      const every = Math.max(1, Math.round(m.t_in / 4));
      for (let t = 0; t < m.t_in - 1; t += every) {
        const g = new Body(this.scene, m.bones, truthColor, 0.22);
        g.setPose(sample.observed[p][t]);
        g.t = t;
        o.ghosts.push(g);
      }
      const root = (pose) => pose[0];
      const truthPath = [...sample.observed[p].map(root), ...sample.truth[p].map(root)];
      o.trails.push(new Trail(this.scene, truthPath, truthColor));
    }
    sample.forecasts.forEach((f, i) => {
      const color = new THREE.Color(m.models[i].color);
      o.models.push(f.map(() => new Body(this.scene, m.bones, color)));
      o.modelTrails.push(
        f.map((track, p) => {
          const last = sample.observed[p][m.t_in - 1][0];
          return new Trail(this.scene, [last, ...track.map((pose) => pose[0])], color);
        }),
      );
    });
    for (const track of sample.vehicles) {
      o.vehicles.push(new VehicleBox(this.scene, m.box_edges, m.box_faces));
      // The path of the box's bottom centre, drawn up to the shown frame.
      const path = track.map((c) => {
        const mid = [0, 1, 2, 3].map((i) => c[i]);
        return [0, 1, 2].map((a) => mid.reduce((sum, p) => sum + p[a], 0) / 4);
      });
      o.vehicleTrails.push(new Trail(this.scene, path, 0x000000, 0.45));
    }
    // A stream sample's risks: per vehicle the pair that comes closest, its box in the risk
    // colour when flagged, and the body's closest point marked.
    const closest = new Map();
    for (const r of sample.risks || []) {
      const w = closest.get(r.vehicle);
      if (!w || r.distance_m < w.distance_m) closest.set(r.vehicle, r);
    }
    for (const [k, r] of closest) {
      if (r.flagged) o.vehicles[k].setColor(m.risk_color);
      o.risks.push(new RiskMarker(this.scene, r, m.risk_color));
    }
    this.objects = o;
    this.placeGround();
    this.frameCamera(false);
    this.showErrors();
    this.setFrame(this.frame);
    $('status').textContent = `sample ${k + 1} of ${m.samples.length}`;
    this.renderer.render(this.scene, this.camera);
    document.body.dataset.ready = '1';
    document.body.dataset.sample = String(k);
  }

  disposeObjects() {
    const o = this.objects;
    for (const x of [
      ...o.truth,
      ...o.ghosts,
      ...o.vehicles,
      ...o.vehicleTrails,
      ...o.trails,
      ...o.models.flat(),
      ...o.modelTrails.flat(),
      ...o.risks,
    ]) {
      x.dispose(this.scene);
    }
    this.objects = null;
  }

  /** Every true pose of the sample, for framing and the ground height. */
  allPoints() {
    const s = this.sample;
    return [...s.observed.flat(), ...s.truth.flat()].flat();
  }

  placeGround() {
    if (this.grid) {
      this.scene.remove(this.grid);
      this.grid.traverse((o) => {
        o.geometry?.dispose();
        o.material?.dispose();
      });
    }
    const pts = this.allPoints();
    const zmin = Math.min(...pts.map((p) => p[2]));
    const c = this.centre();
    this.grid = groundGrid(60);
    this.grid.position.set(Math.round(c.x), Math.round(c.y), zmin - 0.02);
    this.scene.add(this.grid);
  }

  centre() {
    const s = this.sample;
    const last = s.observed.map((track) => track[track.length - 1][0]);
    const c = new THREE.Vector3();
    for (const r of last) c.add(new THREE.Vector3(...r));
    return c.divideScalar(Math.max(last.length, 1));
  }

  /** Points the camera at the pedestrians and their vehicles at the last observed frame:
   * a three-quarter view from above, or straight down. */
  frameCamera(top) {
    const s = this.sample;
    const f = this.meta.t_in - 1;
    const pts = [...s.observed.map((track) => track[f]).flat(), ...s.vehicles.map((v) => v[Math.min(f, v.length - 1)]).flat()];
    const box = new THREE.Box3().setFromPoints(pts.map((p) => new THREE.Vector3(...p)));
    const sphere = box.getBoundingSphere(new THREE.Sphere());
    const people = new THREE.Box3().setFromPoints(s.observed.map((track) => track[f]).flat().map((p) => new THREE.Vector3(...p)));
    const around = people.getBoundingSphere(new THREE.Sphere());
    // Close on the pedestrians, with the nearest vehicle (mostly) in view if it is within ~10 m.
    const target = this.centre().lerp(sphere.center, 0.1);
    const nearest = Math.min(
      ...s.vehicles.map((v) => {
        const c = v[Math.min(f, v.length - 1)];
        const mid = c.reduce((a, p) => a.add(new THREE.Vector3(...p)), new THREE.Vector3()).divideScalar(c.length);
        return Math.hypot(mid.x - target.x, mid.y - target.y);
      }),
    );
    const r = Math.min(Math.max(around.radius + 1.5, Number.isFinite(nearest) ? 0.75 * nearest + 2 : 0, 3), 10);
    target.z = people.min.z + 0.9;
    const dist = (1.15 * r) / Math.sin((this.camera.fov * Math.PI) / 360);
    this.controls.target.copy(target);
    if (top) {
      this.camera.position.set(target.x, target.y - 0.001 * dist, target.z + dist);
    } else {
      const el = (38 * Math.PI) / 180;
      const az = (-125 * Math.PI) / 180;
      this.camera.position.set(
        target.x + dist * Math.cos(el) * Math.cos(az),
        target.y + dist * Math.cos(el) * Math.sin(az),
        target.z + dist * Math.sin(el),
      );
    }
    this.controls.update();
  }

  /** Shows window frame `f` (0 … T−1; the forecast starts at `t_in`). */
  setFrame(f) {
    this.frame = f;
    $('time').value = String(f);
    const m = this.meta;
    const s = this.sample;
    if (!s) return;
    const future = f >= m.t_in;
    const h = f - m.t_in; // 0-based future frame
    const o = this.objects;
    o.truth.forEach((b, p) => b.setPose(future ? s.truth[p][h] : s.observed[p][f]));
    o.models.forEach((bodies, i) =>
      bodies.forEach((b, p) => {
        if (future) b.setPose(s.forecasts[i][p][h]);
      }),
    );
    o.vehicles.forEach((v, k) => {
      const track = s.vehicles[k];
      v.setCorners(track[Math.min(f, track.length - 1)]);
    });
    o.trails.forEach((t) => t.upTo(f + 1));
    o.vehicleTrails.forEach((t) => t.upTo(f + 1));
    o.modelTrails.forEach((ts) => ts.forEach((t) => t.upTo(future ? h + 2 : 0)));
    const sec = (f - (m.t_in - 1)) / m.fps;
    $('clock').textContent =
      `frame ${f + 1}/${this.T} · t = ${sec >= 0 ? '+' : '−'}${Math.abs(sec).toFixed(2)} s ${future ? '(forecast)' : '(observed)'}`;
    this.apply();
    this.showNow(future ? h : -1);
  }

  /** Applies the toggles to what the current frame shows. */
  apply() {
    const o = this.objects;
    if (!o) return;
    const future = this.frame >= this.meta.t_in;
    o.truth.forEach((b) => (b.visible = this.show.truth));
    o.trails.forEach((t) => (t.visible = this.show.truth && this.show.history));
    o.ghosts.forEach((g) => (g.visible = this.show.history && g.t <= this.frame));
    o.models.forEach((bodies, i) => bodies.forEach((b) => (b.visible = future && this.show.models[i])));
    o.modelTrails.forEach((ts, i) => ts.forEach((t) => (t.visible = future && this.show.models[i])));
    o.vehicles.forEach((v) => (v.visible = this.show.vehicles));
    o.vehicleTrails.forEach((t) => (t.visible = this.show.vehicles));
    o.risks.forEach((r) => (r.visible = future && this.show.risks));
  }

  /** Which layers are drawn now (for tests and scripts). */
  visibleLayers() {
    const o = this.objects;
    return {
      truth: o.truth.some((b) => b.group.visible),
      models: o.models.map((bodies) => bodies.some((b) => b.group.visible)),
      vehicles: o.vehicles.some((v) => v.group.visible),
      // Stream output only: the closest-approach markers.
      ...(this.meta.risk_color ? { risks: o.risks.some((r) => r.mesh.visible) } : {}),
      history: o.ghosts.some((g) => g.group.visible) || o.trails.some((t) => t.line.visible),
    };
  }

  /** The camera seen from its target: distance (m), azimuth and elevation (degrees). */
  cameraState() {
    const d = new THREE.Vector3().subVectors(this.camera.position, this.controls.target);
    const distance = d.length();
    return {
      distance,
      azimuth: (Math.atan2(d.y, d.x) * 180) / Math.PI,
      elevation: (Math.asin(d.z / Math.max(distance, 1e-9)) * 180) / Math.PI,
    };
  }

  /** The sample's errors: JPE / APE / FDE at the horizons and their mean, per model. */
  showErrors() {
    const m = this.meta;
    const e = m.samples[this.k].errors;
    const hs = m.horizons;
    const head = hs.map((h) => `<th>${(h / m.fps).toFixed(1)} s</th>`).join('');
    let html = `<table><tr><th>JPE mm</th>${head}<th>mean</th><th>now</th></tr>`;
    e.forEach((row, i) => {
      const cells = hs.map((h) => `<td>${row.jpe_mm[h - 1].toFixed(0)}</td>`).join('');
      const mean = hs.reduce((a, h) => a + row.jpe_mm[h - 1], 0) / hs.length;
      html += `<tr><td><span class="swatch" style="background:${m.models[i].color}"></span>${row.model}</td>${cells}<td>${mean.toFixed(0)}</td><td id="now-${i}">–</td></tr>`;
    });
    html += '</table>';
    const last = hs[hs.length - 1] - 1;
    const fde = e.map((row) => `${row.model} ${row.fde_mm[last].toFixed(0)}`).join(' · ');
    const ape = e.map((row) => `${row.model} ${row.ape_mm[last].toFixed(0)}`).join(' · ');
    html += `<div class="small">at ${(hs[hs.length - 1] / m.fps).toFixed(1)} s — APE mm: ${ape}; FDE mm: ${fde}</div>`;
    const risks = [...(this.sample.risks || [])].sort((a, b) => a.distance_m - b.distance_m);
    if (risks.length > 0) {
      html += '<table><tr><th>closest approach</th><th>m</th><th>in s</th><th></th></tr>';
      for (const r of risks) {
        const flag = r.flagged ? `<span class="swatch" style="background:${m.risk_color}"></span>flagged` : '';
        html += `<tr><td>pedestrian ${r.pedestrian + 1} · vehicle ${r.vehicle + 1}</td><td>${r.distance_m.toFixed(2)}</td><td>${r.time_s.toFixed(1)}</td><td>${flag}</td></tr>`;
      }
      html += '</table>';
    }
    $('errors').innerHTML = html;
  }

  /** The JPE of each model at the shown future frame `h` (0-based; −1 while observing). */
  showNow(h) {
    const e = this.meta.samples[this.k].errors;
    e.forEach((row, i) => {
      const cell = $(`now-${i}`);
      if (cell) cell.textContent = h >= 0 ? row.jpe_mm[h].toFixed(0) : '–';
    });
  }

  /** The render loop: advances the time while playing (fps × speed). */
  run() {
    let prev = performance.now();
    const tick = (now) => {
      const dt = (now - prev) / 1000;
      prev = now;
      if (this.playing && this.sample) {
        this.clock += dt * this.meta.fps * this.speed;
        if (this.clock >= 1) {
          const steps = Math.floor(this.clock);
          this.clock -= steps;
          // Hold the last frame for half a second before looping.
          const hold = Math.round(this.meta.fps / 2);
          this.tickCount = ((this.tickCount ?? this.frame) + steps) % (this.T + hold);
          this.setFrame(Math.min(this.tickCount, this.T - 1));
        }
      }
      this.controls.update();
      this.renderer.render(this.scene, this.camera);
      requestAnimationFrame(tick);
    };
    requestAnimationFrame(tick);
  }
}

async function main() {
  const source = dataSource();
  try {
    const meta = await source.index();
    if (!meta.samples || meta.samples.length === 0) throw new Error('the viewer was given no samples');
    const viewer = new Viewer(source, meta);
    const q = new URLSearchParams(window.location.search);
    const k = Math.min(Math.max(Number(q.get('sample') ?? 0) || 0, 0), meta.samples.length - 1);
    if (q.has('frame')) viewer.frame = Math.min(Math.max(Number(q.get('frame')) || 0, 0), viewer.T - 1);
    viewer.tickCount = viewer.frame;
    if (q.get('play') === '0') viewer.setPlaying(false);
    // `panel=0` hides the panel, for pictures of the scene alone.
    if (q.get('panel') === '0') {
      $('panel').style.display = 'none';
      viewer.resize();
    }
    await viewer.load(k);
    if (q.get('view') === 'top') viewer.frameCamera(true);
    viewer.run();
    window.vehposeViewer = viewer;
  } catch (err) {
    $('status').textContent = `error: ${err.message}`;
    document.body.dataset.ready = 'error';
    throw err;
  }
}

main();
