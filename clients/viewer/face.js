// The 3D view: one WebGL canvas with the whole face (orbit camera) and a mouth close-up drawn as a
// picture-in-picture viewport in its bottom-right corner. Knows nothing about sockets or files: it is
// given a mesh (live: built here from the daemon's model; offline: the glb's) and the mouth centre.

import * as THREE from "three";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";

const PIP_FRACTION = 0.3;  // close-up width as a fraction of the canvas width
const PIP_ASPECT = 4 / 3;
const PIP_MARGIN = 8;      // CSS pixels

export const faceMaterial = () => new THREE.MeshStandardMaterial({
  color: 0xd8a488, roughness: 0.62, metalness: 0.0, side: THREE.DoubleSide,
});

// Reads n float32 little-endian values from a msgpack bin (a Uint8Array that may be an unaligned view).
function floats(bin, n, what) {
  if (!(bin instanceof Uint8Array) || bin.byteLength !== 4 * n)
    throw new Error(`model: ${what} has ${bin?.byteLength ?? "no"} bytes, expected ${4 * n}`);
  const view = new DataView(bin.buffer, bin.byteOffset, bin.byteLength);
  const out = new Float32Array(n);
  for (let i = 0; i < n; ++i) out[i] = view.getFloat32(4 * i, true);
  return out;
}

// The live face: a BufferGeometry from the model's mean and faces whose positions are recomputed on the
// CPU from each frame's coefficients (vertex = mean + basis @ coeffs), normals too.
export class LiveFace {
  constructor(model) {
    const N = model.vertices, D = model.D;
    if (!Number.isInteger(N) || N <= 0 || !Number.isInteger(D) || D <= 0)
      throw new Error(`model: bad sizes (vertices=${N}, D=${D})`);
    this.N = N; this.D = D;
    this.mean = floats(model.mean, 3 * N, "mean");
    this.basis = floats(model.basis, 3 * N * D, "basis");
    const faceBin = model.faces;
    if (!(faceBin instanceof Uint8Array) || faceBin.byteLength % 12 !== 0)
      throw new Error("model: faces is not an F x 3 int32 array");
    const fv = new DataView(faceBin.buffer, faceBin.byteOffset, faceBin.byteLength);
    // A model without faces (a landmark model, trained on a video's tracked points) is drawn as lines:
    // the 68-point layout's contour, brows, nose, eyes and lips; any other as points.
    this.lines = faceBin.byteLength === 0;
    // The units of its lip distance: a landmark model's are inter-ocular distances, a mesh's centimetres.
    this.units = this.lines ? "IOD" : "cm";
    const index = this.lines ? landmarkEdges(N) : new Uint32Array(faceBin.byteLength / 4);
    for (let i = 0; i < index.length && !this.lines; ++i) {
      const k = fv.getInt32(4 * i, true);
      if (k < 0 || k >= N) throw new Error(`model: face index ${k} out of range (vertices=${N})`);
      index[i] = k;
    }
    const lm = model.landmarks ?? {};
    this.upper = lm.upper_lip; this.lower = lm.lower_lip;
    if (!(this.upper >= 0 && this.upper < N && this.lower >= 0 && this.lower < N))
      throw new Error("model: landmarks upper_lip/lower_lip missing or out of range");
    this.mouthWidth = lm.mouth_left >= 0 && lm.mouth_right >= 0 && lm.mouth_left < N && lm.mouth_right < N
      ? dist(this.mean, lm.mouth_left, this.mean, lm.mouth_right) : null;

    this.positions = new THREE.BufferAttribute(new Float32Array(this.mean), 3);
    this.positions.setUsage(THREE.DynamicDrawUsage);
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute("position", this.positions);
    if (index) geometry.setIndex(new THREE.BufferAttribute(index, 1));
    if (!this.lines) geometry.computeVertexNormals();
    geometry.computeBoundingSphere();
    if (!this.lines) this.mesh = new THREE.Mesh(geometry, faceMaterial());
    else if (index) this.mesh = new THREE.LineSegments(geometry, new THREE.LineBasicMaterial({ color: 0xf0c8a8 }));
    else this.mesh = new THREE.Points(geometry, new THREE.PointsMaterial({ color: 0xf0c8a8, size: 3, sizeAttenuation: false }));
    this.lip = new Float32Array(6);
  }

  // Coordinate j of the vertex positions for coeffs c.
  coord(j, c) {
    let s = this.mean[j];
    const row = j * this.D;
    for (let k = 0; k < this.D; ++k) s += this.basis[row + k] * c[k];
    return s;
  }

  // Distance between the upper_lip and lower_lip vertices for coeffs c (model units, cm); cheap.
  mouthOpening(c) {
    for (let i = 0; i < 3; ++i) {
      this.lip[i] = this.coord(3 * this.upper + i, c);
      this.lip[3 + i] = this.coord(3 * this.lower + i, c);
    }
    return Math.hypot(this.lip[0] - this.lip[3], this.lip[1] - this.lip[4], this.lip[2] - this.lip[5]);
  }

  apply(c) {
    const p = this.positions.array;
    for (let j = 0; j < p.length; ++j) p[j] = this.coord(j, c);
    this.positions.needsUpdate = true;
    if (!this.lines) this.mesh.geometry.computeVertexNormals();
    this.mesh.geometry.computeBoundingSphere();
  }

  mouthCentre() { return lipCentre(this.mean, this.upper, this.lower); }

  dispose() { this.mesh.geometry.dispose(); this.mesh.material.dispose(); }
}

// The line segments of the 68-point layout (dlib / iBUG: jaw 0-16, brows 17-21 and 22-26, nose 27-30 and
// 31-35, eyes 36-41 and 42-47, outer lips 48-59, inner lips 60-67; closed loops for the eyes and lips),
// as index pairs; null for another vertex count.
export function landmarkEdges(n) {
  if (n !== 68) return null;
  const pairs = [];
  const run = (a, b, loop) => {
    for (let i = a; i < b; ++i) pairs.push(i, i + 1);
    if (loop) pairs.push(b, a);
  };
  run(0, 16); run(17, 21); run(22, 26); run(27, 30); run(31, 35);
  run(36, 41, true); run(42, 47, true); run(48, 59, true); run(60, 67, true);
  return new Uint32Array(pairs);
}

// A blendshape model's face (its frames are named weights, ARKit's: jawOpen, mouthClose, ...): a
// schematic face, drawn as lines, whose mouth follows the weights as core/face/mouth_channels.h reads
// them back: the lips apart by o = jawOpen - mouthClose + mouthLowerDown, the jaw dropped by jawOpen,
// the mouth narrowed by funnel + pucker and widened by stretch. Units: cm of a face 14 cm wide.
export class BlendshapeFace {
  constructor(model) {
    const N = model.vertices, D = model.D;
    if (!Number.isInteger(N) || N <= 0 || !Number.isInteger(D) || D <= 0)
      throw new Error(`model: bad sizes (vertices=${N}, D=${D})`);
    if (!Array.isArray(model.channels) || model.channels.length !== N)
      throw new Error("model: a blendshape model names one channel a vertex");
    this.N = N; this.D = D;
    this.mean = floats(model.mean, 3 * N, "mean");
    this.basis = floats(model.basis, 3 * N * D, "basis");
    const lm = model.landmarks ?? {};
    this.upper = lm.upper_lip; this.lower = lm.lower_lip;  // the lip channels: jawOpen, mouthClose
    if (!(this.upper >= 0 && this.upper < N && this.lower >= 0 && this.lower < N))
      throw new Error("model: landmarks upper_lip/lower_lip (its lip channels) missing or out of range");
    const index = name => model.channels.indexOf(name);
    this.ch = {
      jaw: index("jawOpen"), close: index("mouthClose"), funnel: index("mouthFunnel"), pucker: index("mouthPucker"),
      lowerL: index("mouthLowerDownLeft"), lowerR: index("mouthLowerDownRight"),
      stretchL: index("mouthStretchLeft"), stretchR: index("mouthStretchRight"),
    };
    this.mouthWidth = 5.0;
    this.units = "weight";  // of its lip distance, |jawOpen - mouthClose|
    this.segments = 24;  // per lip curve
    const curves = 5;    // upper outer, upper inner, lower inner, lower outer, chin
    const fixed = faceOutline();
    this.fixedCount = fixed.length / 3;
    const n = this.fixedCount + curves * (this.segments + 1);
    this.positions = new THREE.BufferAttribute(new Float32Array(3 * n), 3);
    this.positions.setUsage(THREE.DynamicDrawUsage);
    this.positions.array.set(fixed);
    const pairs = [];
    for (let i = 0; i + 1 < this.fixedCount; i += 2) pairs.push(i, i + 1);  // the outline: pairs as written
    for (let c = 0; c < curves; ++c) {
      const base = this.fixedCount + c * (this.segments + 1);
      for (let k = 0; k < this.segments; ++k) pairs.push(base + k, base + k + 1);
    }
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute("position", this.positions);
    geometry.setIndex(new THREE.BufferAttribute(new Uint32Array(pairs), 1));
    this.mesh = new THREE.LineSegments(geometry, new THREE.LineBasicMaterial({ color: 0xf0c8a8 }));
    this.apply(new Float32Array(D));
  }

  weight(k, c) {
    if (k < 0) return 0;
    let s = this.mean[3 * k];
    const row = 3 * k * this.D;
    for (let d = 0; d < this.D; ++d) s += this.basis[row + d] * c[d];
    return s;
  }

  // |jawOpen - mouthClose|: the model's own lip distance (what the daemon's closure rule closes).
  mouthOpening(c) { return Math.abs(this.weight(this.upper, c) - this.weight(this.lower, c)); }

  apply(c) {
    const w = k => Math.min(1, Math.max(0, this.weight(k, c)));
    const j = w(this.ch.jaw);
    const lower = 0.5 * (w(this.ch.lowerL) + w(this.ch.lowerR));
    const o = Math.min(1, Math.max(0, j - w(this.ch.close) + lower));
    const r = Math.min(1, w(this.ch.funnel) + w(this.ch.pucker));
    const st = 0.5 * (w(this.ch.stretchL) + w(this.ch.stretchR));
    const half = 0.5 * this.mouthWidth * (1 + 0.25 * st - 0.35 * r);
    const gap = 1.6 * o, drop = 1.2 * j, y0 = -3.2;  // the mouth's centre, cm below the face's middle
    const p = this.positions.array;
    let at = 3 * this.fixedCount;
    const curve = (lift, yc, roundness) => {
      for (let k = 0; k <= this.segments; ++k) {
        const t = -1 + 2 * k / this.segments;  // corner to corner
        const bow = Math.pow(1 - t * t, roundness);
        p[at++] = half * t; p[at++] = yc + lift * bow; p[at++] = 0;
      }
    };
    curve(0.55, y0 + 0.5 * gap, 0.8);    // upper lip, outer
    curve(0.05, y0 + 0.5 * gap, 0.5);    // upper lip, inner
    curve(-0.05 - 0.4 * drop, y0 - 0.5 * gap, 0.5);  // lower lip, inner
    curve(-0.6 - 0.4 * drop, y0 - 0.5 * gap, 0.8);   // lower lip, outer
    curve(-0.8, y0 - 2.3 - drop, 1.0);               // chin
    this.positions.needsUpdate = true;
    this.mesh.geometry.computeBoundingSphere();
  }

  mouthCentre() { return new THREE.Vector3(0, -3.2, 0); }

  dispose() { this.mesh.geometry.dispose(); this.mesh.material.dispose(); }
}

// The still part of the schematic face (head, brows, eyes, nose) as line-segment pairs, cm.
function faceOutline() {
  const out = [];
  const seg = (a, b) => out.push(a[0], a[1], 0, b[0], b[1], 0);
  const ellipse = (cx, cy, rx, ry, n, from = 0, to = 2 * Math.PI) => {
    for (let k = 0; k < n; ++k) {
      const a = from + (to - from) * k / n, b = from + (to - from) * (k + 1) / n;
      seg([cx + rx * Math.cos(a), cy + ry * Math.sin(a)], [cx + rx * Math.cos(b), cy + ry * Math.sin(b)]);
    }
  };
  ellipse(0, 0, 7, 9.5, 48, 0.15 * Math.PI, 0.85 * Math.PI);          // forehead
  ellipse(0, 0.5, 7, 10, 48, 1.05 * Math.PI, 1.95 * Math.PI);         // cheeks and jaw line
  ellipse(-2.6, 2.2, 1.3, 0.55, 16); ellipse(2.6, 2.2, 1.3, 0.55, 16);  // eyes
  seg([-3.8, 3.6], [-1.4, 3.9]); seg([1.4, 3.9], [3.8, 3.6]);         // brows
  seg([0, 2.0], [-0.5, -0.8]); seg([-0.5, -0.8], [0.6, -0.9]);        // nose
  return out;
}

export function dist(a, i, b, j) {
  return Math.hypot(a[3 * i] - b[3 * j], a[3 * i + 1] - b[3 * j + 1], a[3 * i + 2] - b[3 * j + 2]);
}

export function lipCentre(pos, upper, lower) {
  return new THREE.Vector3(
    (pos[3 * upper] + pos[3 * lower]) / 2,
    (pos[3 * upper + 1] + pos[3 * lower + 1]) / 2,
    (pos[3 * upper + 2] + pos[3 * lower + 2]) / 2);
}

export class FaceView {
  constructor(container) {
    this.container = container;
    this.renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(window.devicePixelRatio);
    this.renderer.toneMapping = THREE.ACESFilmicToneMapping;
    this.renderer.setClearColor(0x1d2229);
    container.appendChild(this.renderer.domElement);
    this.canvas = this.renderer.domElement;

    this.scene = new THREE.Scene();
    this.scene.add(new THREE.HemisphereLight(0xf4f1ff, 0x40302a, 0.7));
    this.key = new THREE.DirectionalLight(0xfff4e8, 2.6);
    this.fill = new THREE.DirectionalLight(0xc8d8ff, 0.7);
    this.rim = new THREE.DirectionalLight(0xffffff, 0.8);
    this.scene.add(this.key, this.fill, this.rim);

    this.camera = new THREE.PerspectiveCamera(30, 1, 0.1, 1000);
    this.mouthCamera = new THREE.PerspectiveCamera(30, PIP_ASPECT, 0.1, 1000);
    this.controls = new OrbitControls(this.camera, this.canvas);
    this.controls.addEventListener("change", () => { this.dirty = true; });

    this.mesh = null;
    this.pip = true;
    this.dirty = true;
    this.pipFrame = document.createElement("div");  // a border and label drawn over the close-up
    this.pipFrame.className = "pip-frame";
    this.pipFrame.dataset.label = "mouth";
    container.appendChild(this.pipFrame);
    new ResizeObserver(() => this.resize()).observe(container);
    this.resize();
  }

  resize() {
    const w = Math.max(1, this.container.clientWidth), h = Math.max(1, this.container.clientHeight);
    this.renderer.setSize(w, h);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    const r = this.pipRect();
    Object.assign(this.pipFrame.style, { left: `${r.x}px`, top: `${r.y}px`, width: `${r.width}px`,
      height: `${r.height}px`, display: this.pip && this.mesh ? "block" : "none" });
    this.dirty = true;
  }

  // The close-up viewport in CSS pixels of the canvas, origin top-left.
  pipRect() {
    const w = this.canvas.clientWidth, h = this.canvas.clientHeight;
    const width = Math.round(Math.min(w * PIP_FRACTION, (h * 0.45) * PIP_ASPECT));
    const height = Math.round(width / PIP_ASPECT);
    return { x: w - width - PIP_MARGIN, y: h - height - PIP_MARGIN, width, height };
  }

  setPip(on) { this.pip = on; this.resize(); }

  setPipLabel(text) { this.pipFrame.dataset.label = text; }

  // Shows mesh (replacing the previous one). mouth: the mouth centre (Vector3); mouthWidth: cm or null.
  // The camera is framed when reframe is true or nothing was shown before.
  setMesh(mesh, mouth, mouthWidth, reframe) {
    if (this.mesh) this.scene.remove(this.mesh);
    this.mesh = mesh;
    if (!mesh) { this.resize(); return; }
    this.scene.add(mesh);
    const box = new THREE.Box3().setFromObject(mesh);
    const size = box.getSize(new THREE.Vector3()), centre = box.getCenter(new THREE.Vector3());
    const radius = Math.max(size.x, size.y, size.z) / 2 || 1;
    if (reframe || !this.framed) {
      const fov = THREE.MathUtils.degToRad(this.camera.fov);
      const d = 1.25 * radius / Math.sin(fov / 2);
      this.camera.position.set(centre.x + 0.25 * d, centre.y + 0.08 * d, centre.z + 0.96 * d);
      this.camera.near = d / 50; this.camera.far = d * 20;
      this.camera.updateProjectionMatrix();
      this.controls.target.copy(centre);
      this.controls.update();
      this.framed = true;
    }
    // Lights in the camera-independent frame of the face: +y up, +z towards the viewer.
    this.key.position.set(centre.x - 1.6 * radius, centre.y + 1.4 * radius, centre.z + 2 * radius);
    this.fill.position.set(centre.x + 2.5 * radius, centre.y - 0.3 * radius, centre.z + 1.5 * radius);
    this.rim.position.set(centre.x, centre.y + radius, centre.z - 3 * radius);
    this.key.target.position.copy(centre); this.fill.target.position.copy(centre);
    this.rim.target.position.copy(centre);
    this.scene.add(this.key.target, this.fill.target, this.rim.target);

    // Close-up straight from the front, centred on the mouth, about 1.8 mouth widths across.
    const width = 1.8 * (mouthWidth ?? 0.38 * size.x);
    const height = width / PIP_ASPECT;
    this.mouth = mouth.clone();
    this.mouthSize = { width, height };
    const fov = this.mouthCamera.fov * Math.PI / 180;
    const d = height / 2 / Math.tan(fov / 2);
    this.mouthCamera.position.set(mouth.x, mouth.y, mouth.z + d);
    this.mouthCamera.near = d / 10; this.mouthCamera.far = d + 2 * radius;
    this.mouthCamera.lookAt(mouth);
    this.mouthCamera.updateProjectionMatrix();
    this.resize();
  }

  render() {
    const r = this.renderer, w = this.canvas.clientWidth, h = this.canvas.clientHeight;
    r.setScissorTest(false);
    r.setViewport(0, 0, w, h);
    r.render(this.scene, this.camera);
    if (this.pip && this.mesh) {
      const p = this.pipRect();
      const y = h - p.y - p.height;  // WebGL viewports count from the bottom
      r.setScissorTest(true);
      r.setScissor(p.x, y, p.width, p.height);
      r.setViewport(p.x, y, p.width, p.height);
      r.render(this.scene, this.mouthCamera);
      r.setScissorTest(false);
    }
    this.dirty = false;
  }

  // The mouth region in the canvas: the close-up when shown, else the lips' neighbourhood in the main
  // view. {x, y, width, height} in canvas (drawing buffer) pixels, origin top-left, plus css: the same
  // rectangle in CSS pixels of the page (for a screenshot clip).
  mouthRect() {
    if (!this.mesh) return null;
    const s = this.canvas.width / Math.max(1, this.canvas.clientWidth);
    let r;
    if (this.pip && this.mesh) {
      const p = this.pipRect();
      r = { x: p.x + 2, y: p.y + 2, width: p.width - 4, height: p.height - 4 };  // inside the border
    } else {
      const m = this.mouth, hw = this.mouthSize.width / 2, hh = this.mouthSize.height / 2;
      const corners = [[-1, -1], [1, -1], [-1, 1], [1, 1]].map(([sx, sy]) =>
        new THREE.Vector3(m.x + sx * hw, m.y + sy * hh, m.z).project(this.camera));
      const w = this.canvas.clientWidth, h = this.canvas.clientHeight;
      const xs = corners.map(v => (v.x + 1) / 2 * w), ys = corners.map(v => (1 - v.y) / 2 * h);
      const x = Math.min(...xs), y = Math.min(...ys);
      r = { x, y, width: Math.max(...xs) - x, height: Math.max(...ys) - y };
    }
    const b = this.canvas.getBoundingClientRect();
    const round = v => Math.round(v * s);
    return { x: round(r.x), y: round(r.y), width: round(r.width), height: round(r.height),
      css: { x: b.left + r.x, y: b.top + r.y, width: r.width, height: r.height } };
  }
}
