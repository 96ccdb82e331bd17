// A scrolling plot (canvas 2D) of the mouth opening over the last few seconds, with a tick at every
// frame the daemon closed for a p, b or m (its closure weight > 0: the lips held shut there; only when the
// stream's labels are known). Time is the stream's (media time live, animation time offline): the plot
// moves when frames arrive, and is cleared when time goes back.

const WINDOW_S = 5;
const CAPACITY = 1024;  // > WINDOW_S * 50 fps, with room for faster streams

export class MouthPlot {
  constructor(canvas) {
    this.canvas = canvas;
    this.ctx = canvas.getContext("2d");
    this.t = new Float64Array(CAPACITY);
    this.v = new Float32Array(CAPACITY);
    this.mark = new Uint8Array(CAPACITY);
    this.start = 0; this.count = 0;
    this.note = "";
    this.units = "cm";
    this.dirty = true;
  }

  // The units of the values (the model's: cm, IOD, weight).
  setUnits(units) { if (units !== this.units) { this.units = units; this.dirty = true; } }

  clear(note = "") { this.start = 0; this.count = 0; this.note = note; this.dirty = true; }

  // t: seconds; value: in this.units; closure: the frame's bilabial closure weight (> 0 at a p/b/m), or undefined.
  push(t, value, closure) {
    if (this.count && t < this.t[(this.start + this.count - 1) % CAPACITY]) this.clear();
    const i = (this.start + this.count) % CAPACITY;
    this.t[i] = t; this.v[i] = value; this.mark[i] = closure > 0 ? 1 : 0;
    if (this.count < CAPACITY) ++this.count; else this.start = (this.start + 1) % CAPACITY;
    this.note = "";
    this.dirty = true;
  }

  draw() {
    const c = this.canvas, ctx = this.ctx, dpr = window.devicePixelRatio || 1;
    const w = c.clientWidth, h = c.clientHeight;
    if (c.width !== Math.round(w * dpr) || c.height !== Math.round(h * dpr)) {
      c.width = Math.round(w * dpr); c.height = Math.round(h * dpr);
    }
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.clearRect(0, 0, w, h);
    const left = 58, right = 10, top = 10, bottom = 18;
    const pw = w - left - right, ph = h - top - bottom;
    const at = k => (this.start + k) % CAPACITY;
    const tEnd = this.count ? this.t[at(this.count - 1)] : WINDOW_S;
    const tStart = tEnd - WINDOW_S;
    let vmax = 0.5;
    for (let k = 0; k < this.count; ++k) if (this.t[at(k)] >= tStart) vmax = Math.max(vmax, this.v[at(k)]);
    vmax = Math.ceil(vmax * 2) / 2;  // a round half-centimetre
    const x = t => left + (t - tStart) / WINDOW_S * pw;
    const y = v => top + ph - v / vmax * ph;

    ctx.font = "11px system-ui, sans-serif";
    ctx.fillStyle = "#8b95a3"; ctx.strokeStyle = "#39414c"; ctx.lineWidth = 1;
    ctx.textAlign = "right"; ctx.textBaseline = "middle";
    for (const v of [0, vmax / 2, vmax]) {
      ctx.beginPath(); ctx.moveTo(left, y(v) + 0.5); ctx.lineTo(left + pw, y(v) + 0.5); ctx.stroke();
      ctx.fillText(`${v.toFixed(v === 0 ? 0 : 2)} ${this.units}`, left - 4, y(v));
    }
    ctx.textAlign = "center"; ctx.textBaseline = "top";
    for (let s = Math.ceil(tStart); s <= tEnd; ++s) if (s >= 0) ctx.fillText(`${s} s`, x(s), top + ph + 3);

    ctx.strokeStyle = "#e8734a"; ctx.lineWidth = 1.5;  // p/b/m ticks
    ctx.beginPath();
    for (let k = 0; k < this.count; ++k) {
      const i = at(k);
      if (this.mark[i] && this.t[i] >= tStart) { ctx.moveTo(x(this.t[i]), top); ctx.lineTo(x(this.t[i]), top + 10); }
    }
    ctx.stroke();

    ctx.strokeStyle = "#6cc3ff"; ctx.lineWidth = 1.5;
    ctx.beginPath();
    let first = true;
    for (let k = 0; k < this.count; ++k) {
      const i = at(k);
      if (this.t[i] < tStart) continue;
      if (first) ctx.moveTo(x(this.t[i]), y(this.v[i])); else ctx.lineTo(x(this.t[i]), y(this.v[i]));
      first = false;
    }
    ctx.stroke();

    ctx.textAlign = "left"; ctx.fillStyle = "#8b95a3";
    ctx.fillText("mouth opening (upper_lip to lower_lip); ticks: p/b/m closures", left + 4, top + 14);
    if (this.note) { ctx.textAlign = "center"; ctx.fillText(this.note, left + pw / 2, top + ph / 2); }
    this.dirty = false;
  }
}
