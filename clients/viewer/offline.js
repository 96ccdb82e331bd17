// Offline mode: a .glb written by `speechmesh synth` (the mean face, D morph targets, one animation of
// the morph weights) played with an AnimationMixer. With audio, the animation time is the audio element's
// currentTime, so picture and sound cannot drift apart; without, a clock that loops the clip.

import * as THREE from "three";
import { GLTFLoader } from "three/addons/loaders/GLTFLoader.js";
import { faceMaterial, lipCentre, dist } from "./face.js";

export class OfflineFace {
  // data: the glb's bytes (ArrayBuffer); lips: {upper, lower} vertex indices or null (no mouth plot).
  static async load(data, lips) {
    let gltf;
    try { gltf = await new GLTFLoader().parseAsync(data, ""); }
    catch (e) { throw new Error(`not a readable glb: ${e.message ?? e}`); }
    let mesh = null;
    gltf.scene.traverse(o => { if (!mesh && o.isMesh && o.morphTargetInfluences) mesh = o; });
    if (!mesh) throw new Error("the glb has no mesh with morph targets");
    // speechmesh's exporter names the landmarks in the mesh's extras; ?upper=&lower= override them.
    const marks = mesh.userData?.speechmesh_landmarks;
    if (!lips && marks && Number.isInteger(marks.upper_lip) && Number.isInteger(marks.lower_lip))
      lips = { upper: marks.upper_lip, lower: marks.lower_lip };
    return new OfflineFace(gltf, mesh, lips);
  }

  constructor(gltf, mesh, lips) {
    this.root = gltf.scene;
    this.mesh = mesh;
    const g = mesh.geometry;
    if (!g.attributes.normal) g.computeVertexNormals();  // smooth base normals (glbs without NORMAL)
    mesh.material = faceMaterial();
    this.base = g.attributes.position;
    this.targets = g.morphAttributes.position ?? [];
    this.relative = g.morphTargetsRelative;
    const N = this.base.count;
    this.lips = lips && lips.upper < N && lips.lower < N ? lips : null;
    this.lipError = lips && !this.lips ? `?upper/?lower out of range (the glb has ${N} vertices)` : null;

    this.clip = gltf.animations[0] ?? null;
    this.duration = this.clip ? this.clip.duration : 0;
    this.mixer = new THREE.AnimationMixer(this.root);
    if (this.clip) this.mixer.clipAction(this.clip).play();
    this.curve = this.lips && this.clip ? this.openingCurve() : null;
    this.audio = null;
    this.clockStart = null;  // performance.now() at animation time 0 while playing without audio
    this.pausedAt = 0;
    this.time = -1;
  }

  // Mouth centre for the close-up: between the lips when known, else a guess (the front-most vertex a
  // third of the way up the face, where a mouth usually is). Returns {centre, width, approx}.
  mouth() {
    const p = this.base.array;
    if (this.lips) return { centre: lipCentre(p, this.lips.upper, this.lips.lower), width: null, approx: false };
    const box = new THREE.Box3().setFromBufferAttribute(this.base);
    const size = box.getSize(new THREE.Vector3());
    const cx = (box.min.x + box.max.x) / 2, cy = box.min.y + 0.33 * size.y;
    let best = -1;
    for (let i = 0; i < this.base.count; ++i)
      if (Math.abs(p[3 * i] - cx) < 0.06 * size.x && Math.abs(p[3 * i + 1] - cy) < 0.05 * size.y &&
          (best < 0 || p[3 * i + 2] > p[3 * best + 2])) best = i;
    const centre = best >= 0 ? new THREE.Vector3(p[3 * best], p[3 * best + 1], p[3 * best + 2])
                             : new THREE.Vector3(cx, cy, box.max.z);
    return { centre, width: null, approx: true };
  }

  setAudio(url) {
    if (this.audio) { this.audio.pause(); this.audio.removeAttribute("src"); }
    this.audio = url ? new Audio(url) : null;
    if (this.audio) this.audio.preload = "auto";
  }

  get playing() { return this.audio ? !this.audio.paused : this.clockStart !== null; }

  // Resolves to an error text when the browser refused to play (autoplay policy), else null.
  async play() {
    if (this.audio) {
      if (this.audio.ended) this.audio.currentTime = 0;
      try { await this.audio.play(); return null; }
      catch (e) { return `audio did not start (${e.name}): press play`; }
    }
    this.clockStart = performance.now() - this.pausedAt * 1000;
    return null;
  }

  pause() {
    if (this.audio) { this.audio.pause(); return; }
    if (this.clockStart !== null) this.pausedAt = this.currentTime();
    this.clockStart = null;
  }

  currentTime() {
    if (this.audio) return this.audio.currentTime;
    if (this.clockStart === null) return this.pausedAt;
    return this.duration ? ((performance.now() - this.clockStart) / 1000) % this.duration : 0;
  }

  // Poses the mesh at the current time; returns true when it changed.
  update() {
    const t = Math.min(this.currentTime(), Math.max(0, this.duration - 1e-6));
    if (t === this.time) return false;
    this.time = t;
    this.mixer.setTime(t);
    return true;
  }

  // Poses the mesh with these morph weights (for tests), stopping playback.
  setWeights(w) {
    this.pause();
    const inf = this.mesh.morphTargetInfluences;
    if (w.length !== inf.length) throw new Error(`expected ${inf.length} weights, got ${w.length}`);
    for (let k = 0; k < inf.length; ++k) inf[k] = w[k];
    this.time = -1;
  }

  // The mouth opening at every key of the clip (50 fps for speechmesh's glbs): {t, v}, so the plot shows
  // every frame however fast the page renders.
  openingCurve() {
    const t = this.clip.tracks[0]?.times ?? [];
    const v = new Float32Array(t.length);
    for (let k = 0; k < t.length; ++k) { this.mixer.setTime(t[k]); v[k] = this.mouthOpening(); }
    this.mixer.setTime(0);
    return { t, v };
  }

  // Distance between the lip vertices in the morphed mesh (cm), or null without ?upper/?lower.
  mouthOpening() {
    if (!this.lips) return null;
    const a = this.morphed(this.lips.upper), b = this.morphed(this.lips.lower);
    return dist(a, 0, b, 0);
  }

  morphed(i) {
    const inf = this.mesh.morphTargetInfluences, p = this.base.array, out = [p[3 * i], p[3 * i + 1], p[3 * i + 2]];
    for (let k = 0; k < this.targets.length; ++k) {
      const d = this.targets[k].array;
      for (let c = 0; c < 3; ++c) out[c] += inf[k] * (this.relative ? d[3 * i + c] : d[3 * i + c] - p[3 * i + c]);
    }
    return out;
  }

  dispose() {
    this.setAudio(null);
    this.mixer.stopAllAction();
    this.mesh.geometry.dispose();
    this.mesh.material.dispose();
  }
}
