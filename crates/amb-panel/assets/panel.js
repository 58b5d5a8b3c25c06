// AMB panel: the page's script. Plain JS + canvas 2D, no dependencies.
//
// Data flow: WebSocket /ws -> handlers (parse, push rows into typed-array
// ring buffers, update DOM attributes and small texts) -> one
// requestAnimationFrame per frame at most redraws what is dirty.
'use strict';

(() => {
  // ------------------------------------------------------------ constants
  const TRAIL_S = 0.5;          // orbit trail, s of plant time
  const TRACE_S = 2.0;          // strip charts, s of plant time
  const MAX_EVENTS = 500;       // event log entries kept
  const SPECTRUM_MIN_MS = 150;  // spectrum recomputed at most this often
  const TEXT_MIN_MS = 200;      // legends/readouts refreshed at most this often
  const BACKOFF_MIN_MS = 500;
  const BACKOFF_MAX_MS = 10000;
  const DEFAULT_AXES = ['x1', 'y1', 'x2', 'y2', 'z'];
  const AXIS_COLORS = { x1: '#4fc3f7', y1: '#9ccc65', x2: '#ffb74d', y2: '#f06292', z: '#b39ddb' };
  const SPARE_COLORS = ['#4dd0e1', '#fff176', '#a1887f', '#90a4ae', '#e57373'];
  const TDB_NAMES = ['tdb1', 'tdb2', 'tdb_axial'];
  const COUNT_OK = new Set(['steps', 'samples', 'ctrl_samples', 'retunes', 'ctrl_retunes']);
  const C = {
    grid: '#22303a', axis: '#3a4a56', text: '#8a9aa5', textHi: '#dfe7ec',
    clearance: '#ef5350', spectrum: '#4fc3f7', bar: '#4f8fb8', peak: '#ffd54f',
  };

  const $ = (id) => document.getElementById(id);
  const body = document.body;

  // --------------------------------------------------------------- state
  const S = {
    hello: null,
    source: '',
    connected: false,
    rateHz: 10000,           // plant rate
    telemHz: 1000,           // rows per second (rate / decimation)
    axes: DEFAULT_AXES.slice(),
    idx: { x1: 0, y1: 1, x2: 2, y2: 3, z: 4 },
    clearanceUm: NaN,
    axialClearanceUm: NaN,
    signals: [],
    tunables: new Map(),     // key -> {key, unit, min, max, value}
    params: {},              // key -> value (latest params message)
    plantState: null,
    lastRow: null,
    samples: 0,              // rows received since load
    ctrl: null,
    hist: {},                // wakeup_us / loop_latency_us
    runEnded: null,
    duration: null,
    position: null,
    playing: false,
  };
  const dirty = { plant: true, hist: true, spectrum: true, text: true };

  // ----------------------------------------------------------- ring buffer
  class Ring {
    constructor(cap, nDisp, nCoil, nTdb) {
      this.cap = cap;
      this.t = new Float64Array(cap);
      this.disp = Array.from({ length: nDisp }, () => new Float64Array(cap));
      this.coil = Array.from({ length: nCoil }, () => new Float64Array(cap));
      this.tdb = Array.from({ length: nTdb }, () => new Float64Array(cap));
      this.flags = new Uint8Array(cap); // 1 amplifiers off, 2 contact
      this.head = 0;   // next write slot
      this.count = 0;
    }
    clear() { this.head = 0; this.count = 0; }
    // physical slot of logical index i (0 = oldest)
    slot(i) { let s = this.head - this.count + i; if (s < 0) s += this.cap; return s; }
    lastT() { return this.count ? this.t[this.slot(this.count - 1)] : NaN; }
    push(t, disp, coil, tdb, flags) {
      const h = this.head;
      this.t[h] = t;
      fill(this.disp, h, disp);
      fill(this.coil, h, coil);
      fill(this.tdb, h, tdb);
      this.flags[h] = flags;
      this.head = (h + 1) % this.cap;
      if (this.count < this.cap) this.count++;
    }
    // first logical index with t >= t0 (times are increasing: the ring is
    // cleared on any jump back)
    lowerBound(t0) {
      let lo = 0, hi = this.count;
      while (lo < hi) {
        const mid = (lo + hi) >> 1;
        if (this.t[this.slot(mid)] < t0) lo = mid + 1; else hi = mid;
      }
      return lo;
    }
  }
  function fill(chans, h, vals) {
    for (let i = 0; i < chans.length; i++) {
      const v = vals && i < vals.length ? vals[i] : NaN;
      chans[i][h] = (v === null || v === undefined) ? NaN : +v;
    }
  }
  let ring = new Ring(4096, 5, 10, 3);

  function nextPow2(n) { let p = 1; while (p < n) p <<= 1; return p; }

  // ------------------------------------------------------------ formatting
  function fmtNum(v, sig = 6) {
    if (v === null || v === undefined || Number.isNaN(v)) return '—';
    if (!Number.isFinite(v)) return v > 0 ? '+Inf' : '-Inf';
    const a = Math.abs(v);
    if (a !== 0 && (a >= 1e6 || a < 1e-3)) return trimExp(v.toExponential(Math.max(0, sig - 3)));
    return String(+v.toPrecision(sig));
  }
  function trimExp(s) { return s.replace(/\.?0+e/, 'e').replace('e+', 'e'); }
  function fixed(v, d) { return (v === null || v === undefined || Number.isNaN(v)) ? '—' : v.toFixed(d); }
  function signed(v, d) { if (!Number.isFinite(v)) return '—'; const s = v.toFixed(d); return v >= 0 ? '+' + s : s; }
  function tickDecimals(step) { return Math.max(0, Math.min(6, -Math.floor(Math.log10(step) + 1e-9))); }
  function niceStep(range, target) {
    if (!(range > 0)) return 1;
    const raw = range / target;
    const p = Math.pow(10, Math.floor(Math.log10(raw)));
    const m = raw / p;
    return (m < 1.5 ? 1 : m < 3 ? 2 : m < 7 ? 5 : 10) * p;
  }
  function ticks(lo, hi, target) {
    const st = niceStep(hi - lo, target);
    const out = [];
    for (let v = Math.ceil(lo / st - 1e-9) * st; v <= hi + st * 1e-9; v += st) out.push(Math.abs(v) < st * 1e-9 ? 0 : v);
    return { v: out, d: tickDecimals(st) };
  }
  function fmtCount(n) {
    if (n >= 1e9) return +(n / 1e9).toPrecision(3) + 'G';
    if (n >= 1e6) return +(n / 1e6).toPrecision(3) + 'M';
    if (n >= 1e3) return +(n / 1e3).toPrecision(3) + 'k';
    return String(n);
  }
  function fmtUs(us) {
    if (!Number.isFinite(us)) return '—';
    if (us >= 1000) return +(us / 1000).toPrecision(3) + ' ms';
    return +us.toPrecision(3) + ' µs';
  }
  function fmtLe(le) {
    if (le === null || le === undefined || !Number.isFinite(+le)) return '∞';
    le = +le;
    if (le >= 1e6) return +(le / 1e6).toPrecision(3) + 'M';
    if (le >= 1e3) return +(le / 1e3).toPrecision(3) + 'k';
    return String(+le.toPrecision(3));
  }
  function setText(el, s) { if (el && el.textContent !== s) el.textContent = s; }
  function setAttr(el, k, v) { if (el && el.getAttribute(k) !== v) el.setAttribute(k, v); }

  // ------------------------------------------------------- signal mapping
  // A signal name -> {get: (logical index) -> value in display unit, unit, scale}
  function signalUnit(name) {
    const m = /_([a-z]+)$/i.exec(name);
    const u = m ? m[1].toLowerCase() : '';
    switch (u) {
      case 'm': return { unit: 'µm', scale: 1e6 };
      case 'a': return { unit: 'A', scale: 1 };
      case 'n': return { unit: 'N', scale: 1 };
      case 'v': return { unit: 'V', scale: 1 };
      case 's': return { unit: 's', scale: 1 };
      case 'hz': return { unit: 'Hz', scale: 1 };
      default: return { unit: u, scale: 1 };
    }
  }
  function signalChannel(name) {
    const n = name.toLowerCase();
    const axes = S.axes;
    let m = /^disp_([a-z0-9]+)_m$/.exec(n);
    if (m && axes.indexOf(m[1]) >= 0) return { arr: ring.disp[axes.indexOf(m[1])], ...signalUnit(n) };
    m = /^coil_([a-z0-9]+?)_?(pos|neg|plus|minus|p|n)_a$/.exec(n);
    if (m && axes.indexOf(m[1]) >= 0) {
      const neg = m[2] === 'neg' || m[2] === 'minus' || m[2] === 'n';
      return { arr: ring.coil[axes.indexOf(m[1]) * 2 + (neg ? 1 : 0)], ...signalUnit(n) };
    }
    if (/tdb/.test(n)) {
      let k = -1;
      if (/axial|_z_|tdb_?z|tdb3/.test(n)) k = 2;
      else if (/tdb_?1|bearing_?1/.test(n)) k = 0;
      else if (/tdb_?2|bearing_?2/.test(n)) k = 1;
      if (k >= 0) return { arr: ring.tdb[k], ...signalUnit(n) };
    }
    return null;
  }

  // ------------------------------------------------------------- canvases
  const canvases = {};
  const sizes = new Map();
  const ro = new ResizeObserver((entries) => {
    for (const e of entries) {
      const r = e.contentRect;
      sizes.set(e.target, { w: r.width, h: r.height });
    }
    dirty.plant = dirty.hist = dirty.spectrum = true;
    schedule();
  });
  function prep(canvas) {
    let sz = sizes.get(canvas);
    if (!sz) { const r = canvas.getBoundingClientRect(); sz = { w: r.width, h: r.height }; sizes.set(canvas, sz); }
    const dpr = window.devicePixelRatio || 1;
    const W = Math.max(1, Math.round(sz.w * dpr)), H = Math.max(1, Math.round(sz.h * dpr));
    if (canvas.width !== W || canvas.height !== H) { canvas.width = W; canvas.height = H; }
    const ctx = canvas.getContext('2d');
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.clearRect(0, 0, sz.w, sz.h);
    ctx.font = '10px "DejaVu Sans", system-ui, sans-serif';
    ctx.lineJoin = 'round';
    return { ctx, w: sz.w, h: sz.h };
  }
  function frameBox(ctx, x0, y0, x1, y1) {
    ctx.strokeStyle = C.axis; ctx.lineWidth = 1; ctx.setLineDash([]);
    ctx.strokeRect(x0 + 0.5, y0 + 0.5, x1 - x0, y1 - y0);
  }
  function noData(ctx, w, h, msg) {
    ctx.fillStyle = C.text; ctx.textAlign = 'center'; ctx.textBaseline = 'middle';
    ctx.fillText(msg, w / 2, h / 2);
  }

  // autoscale with hysteresis: grows at once, shrinks when far too big
  class AutoRange {
    constructor(minSpan, includeZero) { this.minSpan = minSpan; this.zero = includeZero; this.lo = NaN; this.hi = NaN; }
    reset() { this.lo = this.hi = NaN; }
    update(lo, hi) {
      if (!Number.isFinite(lo) || !Number.isFinite(hi)) return;
      if (this.zero) { lo = Math.min(lo, 0); hi = Math.max(hi, 0); }
      let span = hi - lo;
      if (span < this.minSpan) { const c = (lo + hi) / 2; lo = c - this.minSpan / 2; hi = c + this.minSpan / 2; span = this.minSpan; }
      const cur = this.hi - this.lo;
      const inside = lo >= this.lo && hi <= this.hi;
      if (Number.isFinite(cur) && inside && cur < 2.5 * span) return;
      const pad = 0.1 * span;
      const st = niceStep(span + 2 * pad, 5);
      this.lo = Math.floor((lo - pad) / st) * st;
      this.hi = Math.ceil((hi + pad) / st) * st;
    }
  }
  const dispRange = new AutoRange(2, true);     // µm
  const currRange = new AutoRange(0.2, false);  // A

  // --------------------------------------------------------------- orbits
  const orbitZoom = { 'orbit-amb1': false, 'orbit-amb2': false };

  function drawOrbit(canvas, ix, iy, lx, ly) {
    const { ctx, w, h } = prep(canvas);
    const ml = 30, mb = 22, mt = 6, mr = 6;
    const side = Math.max(10, Math.min(w - ml - mr, h - mt - mb));
    const x0 = ml + (w - ml - mr - side) / 2, y0 = mt + (h - mt - mb - side) / 2;
    const cx = x0 + side / 2, cy = y0 + side / 2;
    const clr = S.clearanceUm;
    const n = ring.count;
    const i0 = n ? ring.lowerBound(ring.lastT() - TRAIL_S) : 0;
    const X = ring.disp[ix], Y = ring.disp[iy];

    // range: the clearance circle with a margin, or (zoomed) the trail
    let R = Number.isFinite(clr) && clr > 0 ? clr * 1.15 : 150;
    if (orbitZoom[canvas.id] && n > i0) {
      let m = 0;
      for (let i = i0; i < n; i++) {
        const s = ring.slot(i);
        const a = Math.max(Math.abs(X[s] * 1e6), Math.abs(Y[s] * 1e6));
        if (a > m) m = a;
      }
      const st = niceStep(m * 1.3, 2);
      R = Math.max(0.5, Math.ceil((m * 1.25) / st) * st);
    }
    const k = side / (2 * R);
    const px = (um) => cx + um * k;
    const py = (um) => cy - um * k;

    // grid and ticks
    const tk = ticks(-R, R, 4);
    ctx.lineWidth = 1; ctx.strokeStyle = C.grid; ctx.fillStyle = C.text;
    ctx.beginPath();
    for (const v of tk.v) {
      const X0 = Math.round(px(v)) + 0.5, Y0 = Math.round(py(v)) + 0.5;
      ctx.moveTo(X0, y0); ctx.lineTo(X0, y0 + side);
      ctx.moveTo(x0, Y0); ctx.lineTo(x0 + side, Y0);
    }
    ctx.stroke();
    ctx.textAlign = 'center'; ctx.textBaseline = 'top';
    for (const v of tk.v) ctx.fillText(v.toFixed(tk.d), px(v), y0 + side + 2);
    ctx.textAlign = 'right'; ctx.textBaseline = 'middle';
    for (const v of tk.v) ctx.fillText(v.toFixed(tk.d), x0 - 3, py(v));
    frameBox(ctx, x0, y0, x0 + side, y0 + side);
    // axis names
    ctx.fillStyle = C.textHi;
    ctx.textAlign = 'right'; ctx.textBaseline = 'bottom';
    ctx.fillText(lx + ' [µm]', x0 + side - 3, y0 + side - 2);
    ctx.save(); ctx.translate(x0 + 11, y0 + 3); ctx.rotate(-Math.PI / 2);
    ctx.textAlign = 'right'; ctx.textBaseline = 'middle';
    ctx.fillText(ly + ' [µm]', 0, 0); ctx.restore();

    // clearance circle
    ctx.save();
    ctx.beginPath(); ctx.rect(x0, y0, side, side); ctx.clip();
    if (Number.isFinite(clr) && clr > 0) {
      const contact = S.lastRow && (S.lastRow.flags & 2);
      ctx.beginPath(); ctx.arc(cx, cy, clr * k, 0, 2 * Math.PI);
      if (contact) { ctx.fillStyle = 'rgba(229,57,53,0.12)'; ctx.fill(); }
      ctx.setLineDash([5, 4]); ctx.strokeStyle = C.clearance; ctx.lineWidth = 1.5; ctx.stroke(); ctx.setLineDash([]);
      // half clearance: the levitation band
      ctx.beginPath(); ctx.arc(cx, cy, clr * k / 2, 0, 2 * Math.PI);
      ctx.setLineDash([2, 4]); ctx.strokeStyle = 'rgba(239,83,80,0.35)'; ctx.lineWidth = 1; ctx.stroke(); ctx.setLineDash([]);
      const a = -Math.PI / 4, lr = clr * k;
      const tx = cx + lr * Math.cos(a) + 3, ty = cy + lr * Math.sin(a) - 3;
      ctx.fillStyle = C.clearance; ctx.textAlign = 'left'; ctx.textBaseline = 'bottom';
      const lbl = 'clearance ' + fmtNum(clr, 4) + ' µm';
      if (lr < side * 0.9) ctx.fillText(lbl, Math.min(tx, x0 + side - ctx.measureText(lbl).width - 3), Math.max(ty, y0 + 12));
      else { ctx.textAlign = 'left'; ctx.textBaseline = 'top'; ctx.fillText(lbl + ' (off scale)', x0 + 4, y0 + 3); }
    }
    // centre cross
    ctx.strokeStyle = C.axis; ctx.lineWidth = 1;
    ctx.beginPath(); ctx.moveTo(cx - 5, cy); ctx.lineTo(cx + 5, cy); ctx.moveTo(cx, cy - 5); ctx.lineTo(cx, cy + 5); ctx.stroke();

    if (n > i0) {
      // fading trail: older chunks fainter
      const m = n - i0, K = Math.min(12, m);
      ctx.lineWidth = 1; ctx.strokeStyle = '#4fc3f7';
      for (let c = 0; c < K; c++) {
        const a = i0 + Math.floor((c * m) / K), b = i0 + Math.floor(((c + 1) * m) / K);
        ctx.globalAlpha = 0.08 + 0.85 * ((c + 1) / K) * ((c + 1) / K);
        ctx.beginPath();
        let first = true;
        for (let i = Math.max(i0, a - 1); i < b; i++) {
          const s = ring.slot(i);
          const xv = X[s] * 1e6, yv = Y[s] * 1e6;
          if (!Number.isFinite(xv) || !Number.isFinite(yv)) { first = true; continue; }
          if (first) { ctx.moveTo(px(xv), py(yv)); first = false; } else ctx.lineTo(px(xv), py(yv));
        }
        ctx.stroke();
      }
      ctx.globalAlpha = 1;
      const s = ring.slot(n - 1);
      const xv = X[s] * 1e6, yv = Y[s] * 1e6;
      if (Number.isFinite(xv) && Number.isFinite(yv)) {
        ctx.beginPath(); ctx.arc(px(xv), py(yv), 4, 0, 2 * Math.PI);
        ctx.fillStyle = '#ffffff'; ctx.fill();
        ctx.lineWidth = 2; ctx.strokeStyle = '#ff7043'; ctx.stroke();
      }
    } else {
      ctx.fillStyle = C.text; ctx.textAlign = 'center'; ctx.textBaseline = 'middle';
      ctx.fillText('no data', cx, cy + 16);
    }
    ctx.restore();
    ctx.fillStyle = C.text; ctx.textAlign = 'left'; ctx.textBaseline = 'top';
    ctx.fillText(orbitZoom[canvas.id] ? 'zoom: orbit' : 'zoom: clearance', x0 + 4, y0 + side - 14);
  }

  // ---------------------------------------------------------- strip charts
  function drawTrace(canvas, chans, scale, range, unit, styleOf) {
    const { ctx, w, h } = prep(canvas);
    const ml = 44, mr = 8, mt = 6, mb = 20;
    const x0 = ml, x1 = w - mr, y0 = mt, y1 = h - mb;
    const n = ring.count;
    if (!n) { frameBox(ctx, x0, y0, x1, y1); noData(ctx, w, h, 'waiting for data'); return; }
    const tEnd = ring.lastT(), tStart = tEnd - TRACE_S;
    const i0 = Math.max(0, ring.lowerBound(tStart) - 1);
    // range over the visible window
    let lo = Infinity, hi = -Infinity;
    for (const arr of chans) {
      for (let i = i0; i < n; i++) {
        const v = arr[ring.slot(i)];
        if (v < lo) lo = v;
        if (v > hi) hi = v;
      }
    }
    range.update(lo * scale, hi * scale);
    const ylo = Number.isFinite(range.lo) ? range.lo : -1, yhi = Number.isFinite(range.hi) ? range.hi : 1;
    const mapX = (t) => x0 + ((t - tStart) / TRACE_S) * (x1 - x0);
    const mapY = (v) => y1 - ((v - ylo) / (yhi - ylo)) * (y1 - y0);

    // grid
    const ty = ticks(ylo, yhi, 5);
    const tstep = niceStep(TRACE_S, 5);
    ctx.strokeStyle = C.grid; ctx.lineWidth = 1; ctx.beginPath();
    for (const v of ty.v) { const Y = Math.round(mapY(v)) + 0.5; ctx.moveTo(x0, Y); ctx.lineTo(x1, Y); }
    const tt = [];
    for (let t = Math.ceil(tStart / tstep) * tstep; t <= tEnd + 1e-9; t += tstep) tt.push(t);
    for (const t of tt) { const X = Math.round(mapX(t)) + 0.5; ctx.moveTo(X, y0); ctx.lineTo(X, y1); }
    ctx.stroke();
    if (ylo < 0 && yhi > 0) { ctx.strokeStyle = C.axis; ctx.beginPath(); const Y = Math.round(mapY(0)) + 0.5; ctx.moveTo(x0, Y); ctx.lineTo(x1, Y); ctx.stroke(); }
    ctx.fillStyle = C.text; ctx.textAlign = 'right'; ctx.textBaseline = 'middle';
    for (const v of ty.v) ctx.fillText(v.toFixed(ty.d), x0 - 4, mapY(v));
    ctx.textAlign = 'center'; ctx.textBaseline = 'top';
    const td = tickDecimals(tstep);
    for (const t of tt) if (mapX(t) < x1 - 40) ctx.fillText(t.toFixed(td), mapX(t), y1 + 3);
    ctx.textAlign = 'right'; ctx.fillStyle = C.textHi;
    ctx.fillText('t [s]', x1, y1 + 3);
    ctx.save(); ctx.translate(10, (y0 + y1) / 2); ctx.rotate(-Math.PI / 2);
    ctx.textAlign = 'center'; ctx.textBaseline = 'middle'; ctx.fillText('[' + unit + ']', 0, 0); ctx.restore();
    frameBox(ctx, x0, y0, x1, y1);

    // series: min/max per pixel column when dense
    ctx.save(); ctx.beginPath(); ctx.rect(x0, y0, x1 - x0, y1 - y0); ctx.clip();
    const dense = (n - i0) > 2 * (x1 - x0);
    for (let c = 0; c < chans.length; c++) {
      const arr = chans[c];
      const st = styleOf(c);
      ctx.strokeStyle = st.color; ctx.lineWidth = st.width || 1.2; ctx.setLineDash(st.dash || []);
      ctx.globalAlpha = st.alpha || 1;
      ctx.beginPath();
      let started = false;
      if (!dense) {
        for (let i = i0; i < n; i++) {
          const s = ring.slot(i), v = arr[s];
          if (!Number.isFinite(v)) { started = false; continue; }
          const X = mapX(ring.t[s]), Y = mapY(v * scale);
          if (!started) { ctx.moveTo(X, Y); started = true; } else ctx.lineTo(X, Y);
        }
      } else {
        let col = -1e9, fst = 0, mn = 0, mx = 0, lst = 0;
        const flush = () => {
          if (col === -1e9) return;
          const Yf = mapY(fst * scale), Yn = mapY(mn * scale), Yx = mapY(mx * scale), Yl = mapY(lst * scale);
          if (!started) { ctx.moveTo(col, Yf); started = true; } else ctx.lineTo(col, Yf);
          if (fst <= lst) { ctx.lineTo(col, Yn); ctx.lineTo(col, Yx); } else { ctx.lineTo(col, Yx); ctx.lineTo(col, Yn); }
          ctx.lineTo(col, Yl);
        };
        for (let i = i0; i < n; i++) {
          const s = ring.slot(i), v = arr[s];
          if (!Number.isFinite(v)) continue;
          const X = Math.floor(mapX(ring.t[s]));
          if (X !== col) { flush(); col = X; fst = mn = mx = lst = v; }
          else { if (v < mn) mn = v; if (v > mx) mx = v; lst = v; }
        }
        flush();
      }
      ctx.stroke();
    }
    ctx.restore();
    ctx.setLineDash([]); ctx.globalAlpha = 1;
  }
  function axisColor(a, i) { return AXIS_COLORS[a] || SPARE_COLORS[i % SPARE_COLORS.length]; }

  // -------------------------------------------------------------- spectrum
  const fftCache = new Map();
  function fftPlan(N) {
    let p = fftCache.get(N);
    if (p) return p;
    const rev = new Uint32Array(N);
    const bits = Math.log2(N);
    for (let i = 0; i < N; i++) {
      let r = 0;
      for (let b = 0; b < bits; b++) r |= ((i >> b) & 1) << (bits - 1 - b);
      rev[i] = r;
    }
    const cos = new Float64Array(N / 2), sin = new Float64Array(N / 2);
    for (let i = 0; i < N / 2; i++) { cos[i] = Math.cos((2 * Math.PI * i) / N); sin[i] = -Math.sin((2 * Math.PI * i) / N); }
    const win = new Float64Array(N);
    let wsum = 0;
    for (let i = 0; i < N; i++) { win[i] = 0.5 - 0.5 * Math.cos((2 * Math.PI * i) / (N - 1)); wsum += win[i]; }
    p = { N, rev, cos, sin, win, wsum, re: new Float64Array(N), im: new Float64Array(N), amp: new Float64Array(N / 2 + 1) };
    fftCache.set(N, p);
    return p;
  }
  function fft(p) { // in place on p.re/p.im, radix-2 DIT
    const { N, rev, cos, sin, re, im } = p;
    for (let i = 0; i < N; i++) {
      const j = rev[i];
      if (j > i) { let t = re[i]; re[i] = re[j]; re[j] = t; t = im[i]; im[i] = im[j]; im[j] = t; }
    }
    for (let size = 2; size <= N; size <<= 1) {
      const half = size >> 1, step = N / size;
      for (let s = 0; s < N; s += size) {
        for (let k = 0; k < half; k++) {
          const wr = cos[k * step], wi = sin[k * step];
          const a = s + k, b = a + half;
          const xr = re[b] * wr - im[b] * wi, xi = re[b] * wi + im[b] * wr;
          re[b] = re[a] - xr; im[b] = im[a] - xi;
          re[a] += xr; im[a] += xi;
        }
      }
    }
  }
  const spec = { N: 0, amp: null, fs: 0, peakHz: NaN, peakAmp: NaN, unit: '', name: '', lastMs: 0, msg: 'no signal' };
  function computeSpectrum() {
    const name = selSpectrum.value;
    spec.name = name;
    const ch = name ? signalChannel(name) : null;
    const canvas = canvases.spectrum;
    if (!ch) { spec.N = 0; spec.msg = name ? 'signal not in telemetry' : 'no signal'; setAttr(canvas, 'data-peak-hz', ''); setAttr(canvas, 'data-n', '0'); return; }
    const avail = ring.count;
    const N = avail >= 2048 ? 2048 : avail >= 1024 ? 1024 : 0;
    if (!N) {
      spec.N = 0; spec.msg = 'collecting ' + avail + ' / 1024 samples';
      setAttr(canvas, 'data-peak-hz', ''); setAttr(canvas, 'data-n', '0');
      setText($('spectrum-info'), 'Hann · N 1024 or 2048');
      return;
    }
    const p = fftPlan(N);
    const start = avail - N;
    let mean = 0, cnt = 0;
    for (let i = 0; i < N; i++) { const v = ch.arr[ring.slot(start + i)]; if (Number.isFinite(v)) { mean += v; cnt++; } }
    mean = cnt ? mean / cnt : 0;
    for (let i = 0; i < N; i++) {
      let v = ch.arr[ring.slot(start + i)];
      if (!Number.isFinite(v)) v = mean;
      p.re[i] = (v - mean) * ch.scale * p.win[i];
      p.im[i] = 0;
    }
    fft(p);
    // single-sided amplitude spectrum: a sine of amplitude A reads A
    const amp = p.amp;
    for (let k = 0; k <= N / 2; k++) {
      const m = Math.hypot(p.re[k], p.im[k]) / p.wsum;
      amp[k] = (k === 0 || k === N / 2) ? m : 2 * m;
    }
    const fs = S.telemHz;
    const df = fs / N;
    // the largest local peak above 1 Hz, refined by a parabola on log amplitude
    let best = -1;
    for (let k = 1; k < N / 2; k++) {
      if (k * df <= 1) continue;
      if (amp[k] >= amp[k - 1] && amp[k] >= amp[k + 1] && (best < 0 || amp[k] > amp[best])) best = k;
    }
    spec.N = N; spec.amp = amp; spec.fs = fs; spec.unit = ch.unit;
    if (best > 0 && amp[best] > 0) {
      const a = Math.log(amp[best - 1] || 1e-300), b = Math.log(amp[best]), c = Math.log(amp[best + 1] || 1e-300);
      const den = a - 2 * b + c;
      let d = den !== 0 ? 0.5 * (a - c) / den : 0;
      if (!Number.isFinite(d) || Math.abs(d) > 0.5) d = 0;
      spec.peakHz = (best + d) * df;
      spec.peakAmp = amp[best];
      setAttr(canvas, 'data-peak-hz', spec.peakHz.toFixed(3));
    } else {
      spec.peakHz = NaN; spec.peakAmp = NaN;
      setAttr(canvas, 'data-peak-hz', '');
    }
    setAttr(canvas, 'data-n', String(N));
    setText($('spectrum-info'), 'Hann · N ' + N + ' · Δf ' + df.toFixed(3) + ' Hz');
  }
  function drawSpectrum() {
    const canvas = canvases.spectrum;
    const { ctx, w, h } = prep(canvas);
    const ml = 52, mr = 10, mt = 8, mb = 22;
    const x0 = ml, x1 = w - mr, y0 = mt, y1 = h - mb;
    if (!spec.N) { frameBox(ctx, x0, y0, x1, y1); noData(ctx, w, h, spec.msg); return; }
    const amp = spec.amp, N = spec.N, fmax = spec.fs / 2;
    let mx = 0;
    for (let k = 1; k <= N / 2; k++) if (amp[k] > mx) mx = amp[k];
    if (!(mx > 0)) mx = 1;
    const top = Math.ceil(Math.log10(mx) + 0.05);
    const bot = top - 5;
    const mapX = (f) => x0 + (f / fmax) * (x1 - x0);
    const mapY = (a) => { const l = a > 0 ? Math.log10(a) : bot; return y1 - ((Math.max(bot, l) - bot) / (top - bot)) * (y1 - y0); };
    // grid: decades, Hz ticks
    ctx.strokeStyle = C.grid; ctx.lineWidth = 1; ctx.beginPath();
    for (let e = bot; e <= top; e++) { const Y = Math.round(mapY(Math.pow(10, e))) + 0.5; ctx.moveTo(x0, Y); ctx.lineTo(x1, Y); }
    const tf = ticks(0, fmax, 8);
    for (const f of tf.v) { const X = Math.round(mapX(f)) + 0.5; ctx.moveTo(X, y0); ctx.lineTo(X, y1); }
    ctx.stroke();
    ctx.fillStyle = C.text; ctx.textAlign = 'right'; ctx.textBaseline = 'middle';
    for (let e = bot; e <= top; e++) ctx.fillText('1e' + e, x0 - 4, mapY(Math.pow(10, e)));
    ctx.textAlign = 'center'; ctx.textBaseline = 'top';
    for (const f of tf.v) if (mapX(f) < x1 - 48) ctx.fillText(f.toFixed(tf.d), mapX(f), y1 + 3);
    ctx.fillStyle = C.textHi; ctx.textAlign = 'right'; ctx.fillText('f [Hz]', x1, y1 + 3);
    ctx.save(); ctx.translate(10, (y0 + y1) / 2); ctx.rotate(-Math.PI / 2);
    ctx.textAlign = 'center'; ctx.textBaseline = 'middle'; ctx.fillText('amplitude [' + spec.unit + ']', 0, 0); ctx.restore();
    frameBox(ctx, x0, y0, x1, y1);
    // curve: max per pixel column
    ctx.save(); ctx.beginPath(); ctx.rect(x0, y0, x1 - x0, y1 - y0); ctx.clip();
    ctx.strokeStyle = C.spectrum; ctx.lineWidth = 1.2; ctx.beginPath();
    let col = -1, cmax = 0, started = false;
    const emit = () => { if (col < 0) return; const Y = mapY(cmax); if (!started) { ctx.moveTo(col, Y); started = true; } else ctx.lineTo(col, Y); };
    for (let k = 1; k <= N / 2; k++) {
      const X = Math.round(mapX((k * spec.fs) / N));
      if (X !== col) { emit(); col = X; cmax = amp[k]; } else if (amp[k] > cmax) cmax = amp[k];
    }
    emit();
    ctx.stroke();
    if (Number.isFinite(spec.peakHz)) {
      const X = mapX(spec.peakHz), Y = mapY(spec.peakAmp);
      ctx.strokeStyle = C.peak; ctx.setLineDash([3, 3]); ctx.beginPath(); ctx.moveTo(X, y0); ctx.lineTo(X, y1); ctx.stroke(); ctx.setLineDash([]);
      ctx.fillStyle = C.peak; ctx.beginPath(); ctx.arc(X, Y, 3, 0, 2 * Math.PI); ctx.fill();
      const lbl = 'peak ' + spec.peakHz.toFixed(2) + ' Hz, ' + fmtNum(spec.peakAmp, 3) + ' ' + spec.unit;
      const tw = ctx.measureText(lbl).width;
      ctx.textAlign = 'left'; ctx.textBaseline = 'top';
      ctx.fillText(lbl, Math.min(X + 5, x1 - tw - 4), y0 + 3);
    }
    ctx.restore();
  }

  // ------------------------------------------------------------ histograms
  // Buckets from the server are cumulative (Prometheus le); a list that is
  // not non-decreasing is taken as per-bucket counts.
  function histBuckets(hh) {
    const le = (hh && hh.le) || [], counts = (hh && hh.counts) || [];
    const n = Math.min(le.length, counts.length);
    let mono = true;
    for (let i = 1; i < n; i++) if (+counts[i] < +counts[i - 1]) { mono = false; break; }
    const per = new Array(n), cum = new Array(n);
    let acc = 0;
    for (let i = 0; i < n; i++) {
      const c = +counts[i] || 0;
      if (mono) { per[i] = c - (i ? +counts[i - 1] || 0 : 0); cum[i] = c; }
      else { acc += c; per[i] = c; cum[i] = acc; }
    }
    const bounds = le.slice(0, n).map((v) => (v === null || v === undefined || v === '+Inf' || v === 'Inf') ? Infinity : +v);
    return { bounds, per, cum, total: n ? cum[n - 1] : 0 };
  }
  function histQuantile(b, q) {
    const { bounds, cum, total } = b;
    if (!(total > 0)) return { v: NaN, above: false };
    const rank = q * total;
    for (let i = 0; i < bounds.length; i++) {
      if (cum[i] >= rank) {
        if (!Number.isFinite(bounds[i])) return { v: i ? bounds[i - 1] : NaN, above: true };
        const lo = i ? bounds[i - 1] : 0, hi = bounds[i];
        const below = i ? cum[i - 1] : 0, inb = cum[i] - below;
        const f = inb > 0 ? (rank - below) / inb : 1;
        return { v: lo + (hi - lo) * f, above: false, i, f };
      }
    }
    return { v: NaN, above: false };
  }
  function drawHist(canvas, statsEl, hh, label) {
    const { ctx, w, h } = prep(canvas);
    const ml = 40, mr = 4, mt = 6, mb = 16;
    const x0 = ml, x1 = w - mr, y0 = mt, y1 = h - mb;
    const b = histBuckets(hh);
    const n = b.bounds.length;
    if (!n) { frameBox(ctx, x0, y0, x1, y1); noData(ctx, w, h, 'no histogram'); setText(statsEl, label + ': —'); return; }
    let mx = 1;
    for (const c of b.per) if (c > mx) mx = c;
    const top = Math.max(1, Math.ceil(Math.log10(mx + 1)));
    const mapY = (c) => y1 - (c > 0 ? (Math.log10(c) + 0.3) / (top + 0.3) : 0) * (y1 - y0);
    // grid: decades of count
    ctx.strokeStyle = C.grid; ctx.lineWidth = 1; ctx.beginPath();
    ctx.fillStyle = C.text; ctx.textAlign = 'right'; ctx.textBaseline = 'middle';
    for (let e = 0; e <= top; e++) {
      const Y = Math.round(mapY(Math.pow(10, e))) + 0.5;
      ctx.moveTo(x0, Y); ctx.lineTo(x1, Y);
    }
    ctx.stroke();
    for (let e = 0; e <= top; e++) ctx.fillText(fmtCount(Math.pow(10, e)), x0 - 3, mapY(Math.pow(10, e)));
    const bw = (x1 - x0) / n;
    const p50 = histQuantile(b, 0.5), p99 = histQuantile(b, 0.99);
    for (let i = 0; i < n; i++) {
      const c = b.per[i];
      const bx = x0 + i * bw;
      if (c > 0) {
        const Y = mapY(c);
        ctx.fillStyle = Number.isFinite(b.bounds[i]) ? C.bar : '#b85a4f';
        ctx.fillRect(bx + 1, Y, Math.max(1, bw - 2), y1 - Y);
      }
    }
    ctx.fillStyle = C.text; ctx.textAlign = 'center'; ctx.textBaseline = 'top';
    const every = bw < 14 ? 2 : 1;
    for (let i = 0; i < n; i++) {
      if (i % every && i !== n - 1) continue;
      ctx.fillText(Number.isFinite(b.bounds[i]) ? fmtLe(b.bounds[i]) : '∞', x0 + (i + 0.5) * bw, y1 + 2);
    }
    ctx.save(); ctx.translate(7, (y0 + y1) / 2); ctx.rotate(-Math.PI / 2);
    ctx.textAlign = 'center'; ctx.textBaseline = 'middle'; ctx.fillStyle = C.text; ctx.fillText('count', 0, 0); ctx.restore();
    // quantile markers at their place inside the bucket
    const mark = (q, name, col) => {
      if (!Number.isFinite(q.v) || q.i === undefined) return;
      const X = x0 + (q.i + q.f) * bw;
      ctx.strokeStyle = col; ctx.setLineDash([3, 2]); ctx.beginPath(); ctx.moveTo(X, y0); ctx.lineTo(X, y1); ctx.stroke(); ctx.setLineDash([]);
      ctx.fillStyle = col; ctx.textAlign = 'left'; ctx.textBaseline = 'top'; ctx.fillText(name, Math.min(X + 2, x1 - 22), y0 + (name === 'p99' ? 12 : 1));
    };
    mark(p50, 'p50', '#9ccc65');
    mark(p99, 'p99', '#ffb74d');
    frameBox(ctx, x0, y0, x1, y1);
    const qs = (q) => (q.above ? '> ' : '≈ ') + fmtUs(q.v);
    setText(statsEl, 'p50 ' + qs(p50) + ' · p99 ' + qs(p99));
    ctx.fillStyle = C.text; ctx.textAlign = 'right'; ctx.textBaseline = 'top';
    ctx.fillText('n = ' + fmtCount(b.total), x1 - 3, y0 + 2);
    setAttr(canvas, 'data-p50-us', Number.isFinite(p50.v) ? p50.v.toFixed(3) : '');
    setAttr(canvas, 'data-p99-us', Number.isFinite(p99.v) ? p99.v.toFixed(3) : '');
    setAttr(canvas, 'data-total', String(b.total));
  }

  // ------------------------------------------------------- text refreshers
  function buildLegends() {
    const ld = $('legend-disp'), lc = $('legend-current');
    ld.textContent = ''; lc.textContent = '';
    S.axes.forEach((a, i) => {
      const sp = document.createElement('span');
      sp.innerHTML = '<i class="sw"></i>' + a + ' <b class="v" id="lgd-' + i + '">—</b>';
      sp.title = 'disp_' + a + ', µm';
      sp.querySelector('.sw').style.borderColor = axisColor(a, i);
      ld.appendChild(sp);
      const sc = document.createElement('span');
      sc.innerHTML = '<i class="sw"></i><i class="sw neg"></i>' + a + '<br><b class="v" id="lgc-' + i + '">—</b>';
      sc.title = a + ' coils pos / neg, A';
      sc.querySelectorAll('.sw').forEach((e) => { e.style.borderColor = axisColor(a, i); });
      lc.appendChild(sc);
    });
    const tb = $('ctrl-axes').tBodies[0];
    tb.textContent = '';
    S.axes.forEach((a, i) => {
      const tr = document.createElement('tr');
      tr.innerHTML = '<td>' + a + '</td><td></td><td></td><td></td><td></td>';
      tr.firstChild.style.color = axisColor(a, i);
      tb.appendChild(tr);
    });
  }
  function refreshText() {
    const r = S.lastRow;
    if (r) {
      setText($('plant-time'), r.t.toFixed(3) + ' s');
      S.axes.forEach((a, i) => {
        const d = r.disp[i], p = r.coil[2 * i], q = r.coil[2 * i + 1];
        setText($('lgd-' + i), signed(d * 1e6, 1) + ' µm');
        setText($('lgc-' + i), fixed(p, 3) + '/' + fixed(q, 3) + ' A');
      });
      orbitReadout('orbit-amb1-readout', r.disp[S.idx.x1], r.disp[S.idx.y1]);
      orbitReadout('orbit-amb2-readout', r.disp[S.idx.x2], r.disp[S.idx.y2]);
    }
    const c = S.ctrl;
    if (c) {
      const tb = $('ctrl-axes').tBodies[0];
      S.axes.forEach((a, i) => {
        const tr = tb.rows[i];
        if (!tr) return;
        const g = (arr, f) => (Array.isArray(arr) && arr[i] !== null && arr[i] !== undefined ? f(+arr[i]) : '—');
        setText(tr.cells[1], g(c.setpoint_m, (v) => signed(v * 1e6, 2)));
        setText(tr.cells[2], g(c.control_a, (v) => signed(v, 3)));
        setText(tr.cells[3], g(c.integral_a, (v) => signed(v, 3)));
        setText(tr.cells[4], g(c.bias_a, (v) => fixed(v, 3)));
      });
      setText($('ctrl-tick'), c.tick !== undefined && c.tick !== null ? 'tick ' + c.tick : '');
    }
  }
  function orbitReadout(id, x, y) {
    const xu = x * 1e6, yu = y * 1e6, r = Math.hypot(xu, yu);
    const d = Math.max(Math.abs(xu), Math.abs(yu)) >= 100 ? 1 : 2;
    let s = 'x ' + signed(xu, d) + ' y ' + signed(yu, d) + ' r ' + fixed(r, d) + ' µm';
    if (Number.isFinite(S.clearanceUm) && S.clearanceUm > 0 && Number.isFinite(r)) s += ' (' + Math.round((100 * r) / S.clearanceUm) + ' % clr)';
    setText($(id), s);
  }

  // ------------------------------------------------------------- rendering
  let rafPending = false, lastSpecMs = 0, lastTextMs = 0, laterTimer = 0;
  function schedule() {
    if (!rafPending) { rafPending = true; requestAnimationFrame(frame); }
  }
  function later(ms) {
    if (laterTimer) return;
    laterTimer = setTimeout(() => { laterTimer = 0; schedule(); }, ms);
  }
  // draw-time statistics, for a look from the console: ambPanel.stats
  const stats = { frames: 0, messages: 0, ms: { orbits: 0, traces: 0, spectrum: 0, hist: 0, text: 0 } };
  const timed = (k, f) => { const t = performance.now(); f(); stats.ms[k] += performance.now() - t; };
  function frame(now) {
    rafPending = false;
    stats.frames++;
    try {
      if (dirty.plant) {
        dirty.plant = false;
        timed('orbits', () => {
          drawOrbit(canvases.orbit1, S.idx.x1, S.idx.y1, 'x1', 'y1');
          drawOrbit(canvases.orbit2, S.idx.x2, S.idx.y2, 'x2', 'y2');
        });
        timed('traces', () => {
          drawTrace(canvases.disp, ring.disp, 1e6, dispRange, 'µm', (c) => ({ color: axisColor(S.axes[c], c), width: 1 }));
          drawTrace(canvases.current, ring.coil, 1, currRange, 'A', (c) => {
            const a = S.axes[c >> 1];
            return (c & 1) ? { color: axisColor(a, c >> 1), width: 1, alpha: 0.5 } : { color: axisColor(a, c >> 1), width: 1 };
          });
        });
      }
      if (dirty.spectrum) {
        if (now - lastSpecMs >= SPECTRUM_MIN_MS) {
          dirty.spectrum = false; lastSpecMs = now;
          timed('spectrum', () => { computeSpectrum(); drawSpectrum(); });
        } else later(SPECTRUM_MIN_MS - (now - lastSpecMs) + 1);
      }
      if (dirty.hist) {
        dirty.hist = false;
        timed('hist', () => {
          drawHist(canvases.histWake, $('hist-wakeup-stats'), S.hist.wakeup_us, 'wake-up');
          drawHist(canvases.histLoop, $('hist-loop-stats'), S.hist.loop_latency_us, 'loop');
        });
      }
      if (dirty.text) {
        if (now - lastTextMs >= TEXT_MIN_MS) { dirty.text = false; lastTextMs = now; timed('text', refreshText); }
        else later(TEXT_MIN_MS - (now - lastTextMs) + 1);
      }
    } catch (e) {
      console.error('panel: draw failed', e);
    }
  }

  // ------------------------------------------------------ message handlers
  function onHello(m) {
    S.hello = m;
    S.source = m.source === 'file' ? 'file' : 'live';
    S.rateHz = +m.rate_hz > 0 ? +m.rate_hz : 10000;
    const dec = +m.decimation > 0 ? +m.decimation : 1;
    S.telemHz = S.rateHz / dec;
    S.axes = Array.isArray(m.axes) && m.axes.length ? m.axes.map(String) : DEFAULT_AXES.slice();
    for (const a of ['x1', 'y1', 'x2', 'y2', 'z']) {
      const i = S.axes.indexOf(a);
      S.idx[a] = i >= 0 ? i : DEFAULT_AXES.indexOf(a);
    }
    S.clearanceUm = Number.isFinite(+m.radial_clearance_m) && m.radial_clearance_m !== null ? m.radial_clearance_m * 1e6 : NaN;
    S.axialClearanceUm = Number.isFinite(+m.axial_clearance_m) && m.axial_clearance_m !== null ? m.axial_clearance_m * 1e6 : NaN;
    S.signals = Array.isArray(m.signals) ? m.signals.map(String) : [];
    S.duration = Number.isFinite(+m.duration_s) && m.duration_s !== null ? +m.duration_s : null;
    S.runEnded = null;
    // ring: at least 3 s of telemetry, a power of two, 4096 .. 65536 rows
    const cap = Math.min(65536, Math.max(4096, nextPow2(Math.ceil(S.telemHz * 3))));
    ring = new Ring(cap, S.axes.length, 2 * S.axes.length, 3);
    S.lastRow = null;
    S.plantState = null;
    S.ctrl = null;
    renderLevitation();
    setText($('ctrl-state'), '—');
    setAttr($('ctrl-state'), 'data-state', '');
    dispRange.reset(); currRange.reset();

    body.dataset.source = S.source;
    body.dataset.runEnded = 'false';
    $('run-ended').hidden = true;
    setText($('instance'), m.instance ? String(m.instance) : '—');
    setText($('source-badge'), S.source);
    $('file-name-wrap').hidden = !m.file;
    setText($('file-name'), m.file ? String(m.file) : '');
    $('file-name').title = m.file ? String(m.file) : '';
    setText($('rate'), fmtNum(S.rateHz, 6) + ' Hz ÷ ' + dec + ' = ' + fmtNum(S.telemHz, 6) + ' Hz');
    document.title = 'AMB panel · ' + (m.instance || '') + (S.source === 'file' ? ' · file' : '');
    const clr = Number.isFinite(S.clearanceUm) ? S.clearanceUm.toFixed(4) : '';
    setAttr(canvases.orbit1, 'data-clearance-um', clr);
    setAttr(canvases.orbit2, 'data-clearance-um', clr);

    // spectrum signals
    const prevSig = selSpectrum.value;
    selSpectrum.textContent = '';
    for (const name of S.signals) {
      const o = document.createElement('option');
      o.value = name;
      const u = signalUnit(name).unit;
      o.textContent = name + (u ? ' [' + u + ']' : '');
      selSpectrum.appendChild(o);
    }
    if (prevSig && S.signals.indexOf(prevSig) >= 0) selSpectrum.value = prevSig;

    // tunables, grouped by axis (the segment after "axis.") or first segment
    S.tunables.clear();
    const prevKey = selKey.value;
    selKey.textContent = '';
    const groups = new Map();
    for (const t of Array.isArray(m.tunables) ? m.tunables : []) {
      if (!t || typeof t.key !== 'string') continue;
      S.tunables.set(t.key, t);
      if (t.value !== undefined && t.value !== null) S.params[t.key] = t.value;
      const parts = t.key.split('.');
      const g = parts[0] === 'axis' && parts.length > 2 ? 'axis ' + parts[1] : parts.length > 1 ? parts[0] : 'general';
      let og = groups.get(g);
      if (!og) { og = document.createElement('optgroup'); og.label = g; groups.set(g, og); selKey.appendChild(og); }
      const o = document.createElement('option');
      o.value = t.key;
      const short = parts[0] === 'axis' && parts.length > 2 ? parts.slice(2).join('.') : parts.slice(1).join('.') || t.key;
      const pre = parts[0] === 'axis' && parts.length > 2 ? parts[1] + ' · ' : '';
      o.textContent = pre + short + (t.unit ? ' [' + t.unit + ']' : '') + '   ' + fmtNum(+t.min, 4) + ' … ' + fmtNum(+t.max, 4);
      o.title = t.key;
      og.appendChild(o);
    }
    if (prevKey && S.tunables.has(prevKey)) selKey.value = prevKey;
    tuneDirty = false;
    showTuneKey();

    // mode
    const file = S.source === 'file';
    $('filebar').hidden = !file;
    for (const id of ['tune-key', 'tune-value', 'tune-apply', 'drop-trigger']) $(id).disabled = file;
    setText($('tune-note'), file ? 'recording: read only' : '');
    if (file) {
      if (S.duration !== null) slider.max = String(S.duration);
      updatePosition();
    }
    buildLegends();
    setConnected(true);
    backoff = BACKOFF_MIN_MS;
    dirty.plant = dirty.spectrum = dirty.hist = dirty.text = true;
    schedule();
  }

  function onPlant(m) {
    const rows = Array.isArray(m.rows) ? m.rows : [];
    const nA = S.axes.length;
    let last = null, lastT = NaN, lastFlags = 0;
    for (const r of rows) {
      if (!r) continue;
      let t = +r.time_s;
      if (!Number.isFinite(t) && Number.isFinite(+r.tick)) t = +r.tick / S.rateHz;
      if (!Number.isFinite(t)) continue;
      const lt = ring.lastT();
      // seek, loop or restart: time went back or jumped ahead -> new trace
      if (ring.count && (t < lt - 1e-9 || t > lt + Math.max(0.25, 50 / S.telemHz))) { ring.clear(); dispRange.reset(); currRange.reset(); }
      const flags = (r.amplifiers_off ? 1 : 0) | (r.contact ? 2 : 0);
      ring.push(t, r.disp_m, r.coil_a, r.tdb_force_n, flags);
      S.samples++;
      last = r; lastT = t; lastFlags = flags;
    }
    if (last) S.lastRow = { t: lastT, tick: last.tick, disp: arr(last.disp_m, nA), coil: arr(last.coil_a, 2 * nA), flags: lastFlags };
    if (m.state && typeof m.state === 'object') S.plantState = m.state;
    if (m.counters && typeof m.counters === 'object') updateCounters(m.counters, '', $('counters-plant'));
    if (m.hist && typeof m.hist === 'object') {
      for (const k of Object.keys(m.hist)) S.hist[k] = m.hist[k];
      dirty.hist = true;
    }
    if (last) {
      // the orbits' attributes follow every batch (tests read them)
      const r = S.lastRow;
      const put = (c, ix, iy) => {
        c.setAttribute('data-x-um', (r.disp[ix] * 1e6).toFixed(4));
        c.setAttribute('data-y-um', (r.disp[iy] * 1e6).toFixed(4));
        c.setAttribute('data-samples', String(S.samples));
      };
      put(canvases.orbit1, S.idx.x1, S.idx.y1);
      put(canvases.orbit2, S.idx.x2, S.idx.y2);
      dirty.plant = dirty.spectrum = dirty.text = true;
    }
    renderLevitation();
    schedule();
  }
  function arr(a, n) {
    const out = new Array(n);
    for (let i = 0; i < n; i++) out[i] = Array.isArray(a) && a[i] !== null && a[i] !== undefined ? +a[i] : NaN;
    return out;
  }
  function renderLevitation() {
    const st = S.plantState;
    let s = null;
    if (st) {
      if (st.amplifiers_off) s = 'amplifiers off';
      else if (st.contact) s = 'touchdown';
      else if (st.levitated) s = 'levitated';
      else s = 'not levitated';
    }
    const el = $('levitation-state');
    setText(el, s || '—');
    setAttr(el, 'data-state', s || '');
  }

  function onCtrl(m) {
    S.ctrl = m;
    const el = $('ctrl-state');
    const st = m.state !== undefined && m.state !== null ? String(m.state) : '';
    setText(el, st || '—');
    setAttr(el, 'data-state', st);
    if (m.counters && typeof m.counters === 'object') updateCounters(m.counters, 'ctrl_', $('counters-ctrl'));
    dirty.text = true;
    schedule();
  }

  const counterRows = new Map(); // name -> {tr, td, value}
  function updateCounters(obj, prefix, tbody) {
    for (const k of Object.keys(obj)) {
      const name = prefix + k;
      const v = obj[k];
      let row = counterRows.get(name);
      if (!row) {
        const tr = document.createElement('tr');
        tr.setAttribute('data-name', name);
        const tl = document.createElement('td');
        tl.textContent = k.replace(/_/g, ' ');
        tl.title = name;
        const td = document.createElement('td');
        td.className = 'value';
        tr.appendChild(tl); tr.appendChild(td);
        tbody.appendChild(tr);
        row = { tr, td, value: undefined, timer: 0 };
        counterRows.set(name, row);
      }
      if (row.value !== v) {
        const grew = typeof row.value === 'number' && typeof v === 'number' && v > row.value;
        row.value = v;
        row.td.textContent = v === null || v === undefined ? '—' : String(v);
        const bad = !COUNT_OK.has(name) && typeof v === 'number' && v > 0;
        row.tr.classList.toggle('warn', bad);
        if (bad && grew) {
          row.tr.classList.add('bump');
          clearTimeout(row.timer);
          row.timer = setTimeout(() => row.tr.classList.remove('bump'), 700);
        }
      }
    }
  }

  const eventLog = () => $('event-log');
  let eventCount = 0;
  function onEvent(m) {
    const li = document.createElement('li');
    const kind = m.kind !== undefined && m.kind !== null ? String(m.kind) : '';
    li.setAttribute('data-kind', kind);
    li.setAttribute('data-source', m.source !== undefined && m.source !== null ? String(m.source) : '');
    if (m.key !== undefined && m.key !== null) li.setAttribute('data-key', String(m.key));
    if (m.old !== undefined && m.old !== null) li.setAttribute('data-old', String(m.old));
    if (m.new !== undefined && m.new !== null) li.setAttribute('data-new', String(m.new));
    if (m.tick !== undefined && m.tick !== null) li.setAttribute('data-tick', String(m.tick));
    const has = (v) => v !== undefined && v !== null && v !== '';
    let t = has(m.time_s) ? +m.time_s : NaN;
    if (!Number.isFinite(t) && has(m.tick) && Number.isFinite(+m.tick)) t = +m.tick / S.rateHz;
    if (m.time_s !== undefined && m.time_s !== null) li.setAttribute('data-time-s', String(m.time_s));
    const sp = (cls, txt) => { const e = document.createElement('span'); e.className = cls; e.textContent = txt; li.appendChild(e); return e; };
    sp('t', Number.isFinite(t) ? t.toFixed(3) + ' s' : '—');
    sp('src', li.getAttribute('data-source'));
    sp('kind', kind.replace(/_/g, ' '));
    if (m.key !== undefined && m.key !== null) {
      const tu = S.tunables.get(String(m.key));
      const u = tu && tu.unit ? ' ' + tu.unit : '';
      sp('chg', String(m.key) + ': ' + fmtNum(m.old === null || m.old === undefined ? NaN : +m.old) + ' → ' + fmtNum(m.new === null || m.new === undefined ? NaN : +m.new) + u);
    }
    const txt = sp('txt', m.text !== undefined && m.text !== null ? String(m.text) : '');
    txt.title = txt.textContent;
    li.title = new Date().toLocaleTimeString() + ' (received)';
    const ul = eventLog();
    ul.insertBefore(li, ul.firstChild);
    while (ul.childElementCount > MAX_EVENTS) ul.removeChild(ul.lastElementChild);
    eventCount++;
    setText($('event-count'), ul.childElementCount + (eventCount > ul.childElementCount ? ' shown of ' + eventCount : ''));
    if (kind === 'run_end') showRunEnd(m.text);
  }

  function onParams(m) {
    if (m.values && typeof m.values === 'object') {
      for (const k of Object.keys(m.values)) S.params[k] = m.values[k];
      showTuneKey();
    }
  }

  // the text is the server's message as sent; the tick mark comes from the CSS
  function status(el, ok, text, tick) {
    el.textContent = text;
    el.title = text + (tick !== undefined && tick !== null ? ' (tick ' + tick + ')' : '');
    if (tick !== undefined && tick !== null) el.setAttribute('data-tick', String(tick)); else el.removeAttribute('data-tick');
    el.setAttribute('data-ok', ok ? 'true' : 'false');
    el.removeAttribute('data-pending');
    el.setAttribute('data-seq', String((+el.getAttribute('data-seq') || 0) + 1));
  }
  function onTuneResult(m) {
    const msg = m.message !== undefined && m.message !== null ? String(m.message) : (m.ok ? 'applied' : 'refused');
    status($('tune-status'), !!m.ok, msg, m.tick);
    tuneDirty = false;
    showTuneKey();
  }
  function onTriggerResult(m) {
    const msg = m.message !== undefined && m.message !== null ? String(m.message) : (m.ok ? 'saved' : 'failed');
    status($('trigger-status'), !!m.ok, msg);
  }
  function showRunEnd(text) {
    S.runEnded = text || 'run ended';
    body.dataset.runEnded = 'true';
    const b = $('run-ended');
    b.hidden = false;
    b.textContent = 'Run ended' + (text ? ': ' + text : '');
  }

  // ------------------------------------------------------------ tuning UI
  let tuneDirty = false;
  function showTuneKey() {
    const key = selKey.value;
    const t = S.tunables.get(key);
    const cur = key in S.params ? S.params[key] : (t ? t.value : undefined);
    setText($('tune-unit'), t && t.unit ? t.unit : '');
    setText($('tune-range'), t
      ? 'range ' + fmtNum(+t.min) + ' … ' + fmtNum(+t.max) + (t.unit ? ' ' + t.unit : '') + ' · now ' + (cur === undefined || cur === null ? '—' : fmtNum(+cur, 8) + (t.unit ? ' ' + t.unit : ''))
      : (S.tunables.size ? '—' : 'no tunables'));
    const inp = $('tune-value');
    if (!tuneDirty && document.activeElement !== inp) {
      const s = cur === undefined || cur === null ? '' : String(cur);
      if (inp.value !== s) inp.value = s;
    }
  }
  function applyTune(ev) {
    if (ev) ev.preventDefault();
    const st = $('tune-status');
    if (S.source === 'file') return;
    const key = selKey.value;
    const raw = $('tune-value').value.trim().replace(/,/g, '.');
    const v = Number(raw);
    if (!key) { status(st, false, 'no parameter selected'); return; }
    if (raw === '' || !Number.isFinite(v)) { status(st, false, 'not a number: "' + raw + '"'); return; }
    if (!send({ type: 'tune', set: { [key]: v } })) { status(st, false, 'not connected'); return; }
    st.setAttribute('data-pending', 'true');
    st.textContent = 'sent ' + key + ' = ' + v + ' …';
  }

  // -------------------------------------------------------------- file UI
  let userSeek = null;  // {t, ms}: the slider follows the user until the server catches up
  let seekTimer = 0, lastSeekSent = NaN, lastSeekMs = 0;
  function onPosition(m) {
    if (Number.isFinite(+m.duration_s) && m.duration_s !== null) S.duration = +m.duration_s;
    if (Number.isFinite(+m.time_s)) S.position = +m.time_s;
    if (typeof m.playing === 'boolean') S.playing = m.playing;
    if (userSeek && (Math.abs(S.position - userSeek.t) < 0.5 || performance.now() - userSeek.ms > 1500)) userSeek = null;
    slider.setAttribute('data-position-s', S.position === null ? '' : S.position.toFixed(3));
    slider.setAttribute('data-position-seq', String((+slider.getAttribute('data-position-seq') || 0) + 1));
    updatePosition();
  }
  function updatePosition() {
    if (S.duration !== null && +slider.max !== S.duration) slider.max = String(S.duration);
    const dragging = !!userSeek || (document.activeElement === slider && sliderDown);
    if (!dragging && S.position !== null) slider.value = String(S.position);
    const shown = dragging ? +slider.value : S.position;
    setText($('time-display'), fixed(shown === null ? 0 : shown, 3) + ' s / ' + fixed(S.duration === null ? NaN : S.duration, 3) + ' s');
    const pb = $('play');
    pb.setAttribute('data-playing', S.playing ? 'true' : 'false');
    setText(pb, S.playing ? '❚❚ pause' : '▶ play');
  }
  let sliderDown = false;
  function seekNow() {
    clearTimeout(seekTimer); seekTimer = 0;
    const t = +slider.value;
    const now = performance.now();
    // input then change for the same place: one seek
    if (t === lastSeekSent && now - lastSeekMs < 1000) return;
    lastSeekSent = t; lastSeekMs = now;
    send({ type: 'seek', time_s: t });
  }
  function onSliderInput() {
    userSeek = { t: +slider.value, ms: performance.now() };
    updatePosition();
    if (!seekTimer) seekTimer = setTimeout(seekNow, 120);
  }
  function onSliderChange() {
    userSeek = { t: +slider.value, ms: performance.now() };
    seekNow();
    updatePosition();
  }

  // ------------------------------------------------------------ WebSocket
  let ws = null, backoff = BACKOFF_MIN_MS, reconnectTimer = 0;
  function setConnected(on) {
    S.connected = on;
    body.dataset.connected = on ? 'true' : 'false';
    setText($('conn'), on ? 'connected' : 'disconnected');
  }
  function send(obj) {
    if (!ws || ws.readyState !== WebSocket.OPEN) return false;
    ws.send(JSON.stringify(obj));
    return true;
  }
  function connect() {
    reconnectTimer = 0;
    const url = (location.protocol === 'https:' ? 'wss://' : 'ws://') + location.host + '/ws';
    let sock;
    try { sock = new WebSocket(url); } catch (e) { console.warn('panel: websocket', e); retry(); return; }
    ws = sock;
    setText($('conn'), 'connecting…');
    sock.onmessage = (e) => {
      if (sock !== ws) return;
      let m;
      try { m = JSON.parse(e.data); } catch (err) { console.warn('panel: bad frame', err); return; }
      if (!m || typeof m !== 'object') return;
      stats.messages++;
      try { dispatch(m); } catch (err) { console.error('panel: handling ' + m.type + ' failed', err); }
    };
    sock.onclose = () => {
      if (sock !== ws) return;
      ws = null;
      setConnected(false);
      retry();
    };
    sock.onerror = () => { /* onclose follows */ };
  }
  function retry() {
    if (reconnectTimer) return;
    const d = Math.round(backoff * (0.85 + 0.3 * Math.random()));
    backoff = Math.min(BACKOFF_MAX_MS, backoff * 2);
    setText($('conn'), 'disconnected · retry in ' + (d / 1000).toFixed(1) + ' s');
    reconnectTimer = setTimeout(connect, d);
  }
  function dispatch(m) {
    switch (m.type) {
      case 'hello': onHello(m); break;
      case 'plant': onPlant(m); break;
      case 'ctrl': onCtrl(m); break;
      case 'event': onEvent(m); break;
      case 'params': onParams(m); break;
      case 'tune_result': onTuneResult(m); break;
      case 'trigger_result': onTriggerResult(m); break;
      case 'position': onPosition(m); break;
      case 'run_end': showRunEnd(m.message); break;
      default: break; // unknown types are ignored (newer server)
    }
  }

  // ------------------------------------------------------------------ init
  let selSpectrum, selKey, slider;
  function init() {
    canvases.orbit1 = $('orbit-amb1');
    canvases.orbit2 = $('orbit-amb2');
    canvases.disp = $('trace-disp');
    canvases.current = $('trace-current');
    canvases.spectrum = $('spectrum');
    canvases.histWake = $('hist-wakeup');
    canvases.histLoop = $('hist-loop');
    for (const k of Object.keys(canvases)) ro.observe(canvases[k]);
    selSpectrum = $('spectrum-signal');
    selKey = $('tune-key');
    slider = $('time-slider');

    selSpectrum.addEventListener('change', () => { dirty.spectrum = true; lastSpecMs = 0; schedule(); });
    selKey.addEventListener('change', () => { tuneDirty = false; showTuneKey(); });
    const inp = $('tune-value');
    inp.addEventListener('input', () => { tuneDirty = true; });
    inp.addEventListener('blur', () => { if (!tuneDirty) showTuneKey(); });
    inp.addEventListener('keydown', (e) => { if (e.key === 'Escape') { tuneDirty = false; inp.blur(); showTuneKey(); } });
    $('tune-form').addEventListener('submit', applyTune);
    $('drop-trigger').addEventListener('click', () => {
      if (S.source === 'file') return;
      const st = $('trigger-status');
      if (!send({ type: 'trigger' })) { status(st, false, 'not connected'); return; }
      st.setAttribute('data-pending', 'true');
      st.textContent = 'requested …';
    });
    slider.addEventListener('pointerdown', () => { sliderDown = true; });
    window.addEventListener('pointerup', () => { sliderDown = false; });
    slider.addEventListener('input', onSliderInput);
    slider.addEventListener('change', onSliderChange);
    $('play').addEventListener('click', () => {
      const want = !S.playing;
      if (send({ type: want ? 'play' : 'pause' })) { S.playing = want; updatePosition(); }
    });
    for (const id of ['orbit-amb1', 'orbit-amb2']) {
      $(id).addEventListener('click', () => { orbitZoom[id] = !orbitZoom[id]; dirty.plant = true; schedule(); });
    }
    buildLegends();
    window.ambPanel = { stats, state: S };
    schedule();
    connect();
  }
  if (document.readyState === 'loading') document.addEventListener('DOMContentLoaded', init);
  else init();
})();
