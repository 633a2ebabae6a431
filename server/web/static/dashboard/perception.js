// The dashboard's perception-model views (DESIGN §11, issue 13 item 4):
// - a heat map of the predicted quality over lip corner angle × extension at a chosen dental
//   show (POST /v1/predict, one batch of GRID × GRID cell centres), with the level
//   boundaries as contours and the outline of confidence(x, level) ≥ c for a chosen level;
// - the leave-one-out calibration plot (GET /v1/model/calibration): observed face means
//   against their LOO predictions with 90 % intervals;
// - contour() is marching squares over a grid of values (pure; exported for the tests).
'use strict';

(function (global) {
  const S = global.Smiled;
  const C = global.Charts;
  const GRID = 30;  // 30 × 30 = 900 points: one POST /v1/predict (≤ 1,000)

  // Marching squares: segments [[x0, y0, x1, y1], ...] in grid coordinates (column i,
  // row j, fractional) where `values` (rows × cols, row-major) crosses `level`. Saddles are
  // split by the cell's mean. Pure.
  function contour(values, cols, rows, level) {
    const out = [];
    const v = (i, j) => values[j * cols + i];
    const lerp = (a, b) => (a === b ? 0.5 : (level - a) / (b - a));
    for (let j = 0; j + 1 < rows; j++) {
      for (let i = 0; i + 1 < cols; i++) {
        const a = v(i, j), b = v(i + 1, j), c = v(i + 1, j + 1), d = v(i, j + 1);
        if (![a, b, c, d].every(Number.isFinite)) continue;
        const code = (a >= level ? 8 : 0) | (b >= level ? 4 : 0) | (c >= level ? 2 : 0) | (d >= level ? 1 : 0);
        if (code === 0 || code === 15) continue;
        const top = [i + lerp(a, b), j];
        const right = [i + 1, j + lerp(b, c)];
        const bottom = [i + lerp(d, c), j + 1];
        const left = [i, j + lerp(a, d)];
        const seg = (p, q) => out.push([p[0], p[1], q[0], q[1]]);
        const centreAbove = (a + b + c + d) / 4 >= level;
        switch (code) {
          case 1: case 14: seg(left, bottom); break;
          case 2: case 13: seg(bottom, right); break;
          case 3: case 12: seg(left, right); break;
          case 4: case 11: seg(top, right); break;
          case 6: case 9: seg(top, bottom); break;
          case 7: case 8: seg(left, top); break;
          case 5: if (centreAbove) { seg(left, top); seg(bottom, right); } else { seg(left, bottom); seg(top, right); } break;
          case 10: if (centreAbove) { seg(left, bottom); seg(top, right); } else { seg(left, top); seg(bottom, right); } break;
          default: break;
        }
      }
    }
    return out;
  }

  // A sequential colour scale (viridis stops) for t in [0, 1].
  const STOPS = [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]];
  function colour(t) {
    const x = Math.min(1, Math.max(0, Number.isFinite(t) ? t : 0)) * (STOPS.length - 1);
    const k = Math.min(STOPS.length - 2, Math.floor(x));
    const f = x - k;
    const c = STOPS[k].map((s, n) => Math.round(s + (STOPS[k + 1][n] - s) * f));
    return 'rgb(' + c.join(',') + ')';
  }

  function featureRange(model, key, faces) {
    const sc = model.scaling || {};
    const lo = sc.lower && sc.lower[key];
    const hi = sc.upper && sc.upper[key];
    if (Number.isFinite(lo) && Number.isFinite(hi) && hi > lo) return [lo, hi];
    return C.extent(faces.map((f) => f.features && f.features[key]), 0);
  }

  // The rating-scale domain of the colour scale: the bins' face means, padded.
  function qualityDomain(model) {
    const bins = model.bins || [];
    const lo = Math.min(...bins.map((b) => b.lower).filter(Number.isFinite));
    const hi = Math.max(...bins.map((b) => b.upper).filter(Number.isFinite));
    return Number.isFinite(lo) && Number.isFinite(hi) && hi > lo ? [lo, hi] : [1, 7];
  }

  // ---- the heat map ---------------------------------------------------------------------
  class HeatMap {
    constructor(root, model, faces) {
      this.root = root;
      this.model = model;
      this.faces = faces;
      this.labels = (model.bins || []).map((b) => b.label);
      const p = model.perception || {};
      this.c = Number.isFinite(p.min_confidence) ? p.min_confidence : 0.9;
      this.boundaries = Array.isArray(p.boundaries) ? p.boundaries : [];
      this.ax = featureRange(model, 'lip_corner_angle', faces);
      this.ex = featureRange(model, 'lip_corner_extension', faces);
      this.ds = featureRange(model, 'dental_show', faces);
      this.cache = new Map();
      this.seq = 0;
      this.level = this.labels.length > 2 ? this.labels[Math.floor(this.labels.length / 2)] : this.labels[0];
      this.dental = this.middleDental();
      this.build();
    }

    middleDental() {
      const v = this.faces.map((f) => f.features && f.features.dental_show).filter(Number.isFinite).sort((a, b) => a - b);
      const m = v.length ? v[Math.floor(v.length / 2)] : (this.ds[0] + this.ds[1]) / 2;
      return Math.round(m * 100) / 100;
    }

    build() {
      const step = Math.max(0.01, Math.round((this.ds[1] - this.ds[0]) / 50 * 100) / 100);
      this.slider = S.el('input', { type: 'range', id: 'heat-dental', min: this.ds[0], max: this.ds[1], step: step, value: this.dental });
      this.sliderOut = S.el('output', { id: 'heat-dental-value', for: 'heat-dental', class: 'num' }, [S.fmt(this.dental, 2)]);
      this.select = S.el('select', { id: 'heat-level' }, this.labels.map((l) => S.el('option', { value: l, selected: l === this.level }, [l])));
      const controls = S.el('div', { class: 'controls' }, [
        S.el('label', { for: 'heat-dental' }, ['dental show (IPD)']), this.slider, this.sliderOut,
        S.el('label', { for: 'heat-level' }, ['outline: confidence ≥ ' + S.fmt(this.c, 2) + ' for']), this.select,
      ]);
      this.figure = S.el('figure', { class: 'heat' });
      this.status = S.el('div', { class: 'muted', id: 'heat-status', 'aria-live': 'polite' });
      this.root.replaceChildren(controls, this.figure, this.status);
      let timer = null;
      this.slider.addEventListener('input', () => {
        this.dental = Number(this.slider.value);
        this.sliderOut.textContent = S.fmt(this.dental, 2);
        clearTimeout(timer);
        timer = setTimeout(() => this.update(), 120);
      });
      this.select.addEventListener('change', () => { this.level = this.select.value; this.draw(); });
    }

    points() {
      const pts = [];
      for (let j = 0; j < GRID; j++) {
        for (let i = 0; i < GRID; i++) {
          pts.push({
            lip_corner_angle: this.ax[0] + (i + 0.5) * (this.ax[1] - this.ax[0]) / GRID,
            lip_corner_extension: this.ex[0] + (j + 0.5) * (this.ex[1] - this.ex[0]) / GRID,
            dental_show: this.dental,
          });
        }
      }
      return pts;
    }

    async update() {
      const key = this.dental.toFixed(4);
      const seq = ++this.seq;
      if (!this.cache.has(key)) {
        this.status.textContent = 'Predicting ' + GRID * GRID + ' points…';
        try {
          const r = await S.api('/v1/predict?model_version=' + this.model.version, { method: 'POST', json: { points: this.points() } });
          this.cache.set(key, r.body.predictions);
        } catch (e) {
          if (seq === this.seq) this.status.textContent = 'Prediction unavailable: ' + e.message;
          return;
        }
      }
      if (seq !== this.seq) return;
      this.predictions = this.cache.get(key);
      this.draw();
    }

    draw() {
      const preds = this.predictions;
      if (!Array.isArray(preds) || preds.length !== GRID * GRID) return;
      const W = Math.max(280, Math.min(720, Math.floor(this.figure.clientWidth || 600)));
      const H = Math.round(W * 0.72);
      const fr = C.frame({
        width: W, height: H, margin: { l: 52, r: 12, t: 10, b: 44 }, xDomain: this.ax, yDomain: this.ex,
        xLabel: 'lip corner angle (°)', yLabel: 'lip corner extension (IPD)', xTicks: W < 400 ? 4 : 6,
        title: 'Predicted smile quality over lip corner angle and extension at dental show ' + S.fmt(this.dental, 2),
      });
      const q = qualityDomain(this.model);
      const means = preds.map((p) => p.quality && p.quality.mean);
      const cw = (fr.x(this.ax[1]) - fr.x(this.ax[0])) / GRID;
      const ch = (fr.y(this.ex[0]) - fr.y(this.ex[1])) / GRID;
      const cells = S.svg('g', { class: 'heat-cells' });
      preds.forEach((p, n) => {
        const i = n % GRID, j = Math.floor(n / GRID);
        cells.appendChild(S.svg('rect', {
          x: (fr.x(this.ax[0]) + i * cw).toFixed(2), y: (fr.y(this.ex[0]) - (j + 1) * ch).toFixed(2),
          width: (cw + 0.5).toFixed(2), height: (ch + 0.5).toFixed(2), fill: colour((means[n] - q[0]) / (q[1] - q[0])),
          'data-mean': Number.isFinite(means[n]) ? means[n].toFixed(3) : '',
        }));
      });
      fr.plot.appendChild(cells);
      // Grid coordinates (cell centres) → pixels.
      const gx = (i) => fr.x(this.ax[0]) + (i + 0.5) * cw;
      const gy = (j) => fr.y(this.ex[0]) - (j + 0.5) * ch;
      const path = (segs) => segs.map((s) => 'M' + gx(s[0]).toFixed(1) + ' ' + gy(s[1]).toFixed(1) + 'L' + gx(s[2]).toFixed(1) + ' ' + gy(s[3]).toFixed(1)).join('');
      this.boundaries.forEach((b, k) => {
        const segs = contour(means, GRID, GRID, b);
        if (segs.length) fr.plot.appendChild(S.svg('path', { d: path(segs), class: 'level-contour', 'data-boundary': k, fill: 'none', stroke: '#ffffff', 'stroke-width': 1.6, 'stroke-dasharray': '5 3' }));
      });
      const li = this.labels.indexOf(this.level);
      const conf = preds.map((p) => (p.confidence ? p.confidence[this.level] : NaN));
      const confident = conf.filter((c) => c >= this.c).length;
      const outline = contour(conf, GRID, GRID, this.c);
      if (outline.length) {
        fr.plot.appendChild(S.svg('path', { d: path(outline), class: 'confidence-outline', fill: 'none', stroke: '#000000', 'stroke-width': 3.2 }));
        fr.plot.appendChild(S.svg('path', { d: path(outline), fill: 'none', stroke: C.binColour(li), 'stroke-width': 1.6 }));
      }
      // Stimulus faces near this dental show, as small crosses.
      const tol = (this.ds[1] - this.ds[0]) / 10;
      for (const f of this.faces) {
        if (!f.features || Math.abs(f.features.dental_show - this.dental) > tol) continue;
        const x = fr.x(f.features.lip_corner_angle), y = fr.y(f.features.lip_corner_extension);
        fr.plot.appendChild(S.svg('path', { d: 'M' + (x - 3) + ' ' + y + 'h6M' + x + ' ' + (y - 3) + 'v6', stroke: '#ffffff', 'stroke-width': 1.4, class: 'heat-face' }));
      }
      const finite = means.filter(Number.isFinite);
      const lo = Math.min(...finite), hi = Math.max(...finite);
      this.figure.dataset.meanMin = lo.toFixed(3);
      this.figure.dataset.meanMax = hi.toFixed(3);
      this.figure.dataset.dental = String(this.dental);
      this.figure.dataset.level = this.level;
      this.figure.dataset.confidentCells = String(confident);
      this.figure.replaceChildren(fr.svg, this.legend(q));
      this.status.textContent = 'Predicted quality ' + S.fmt(lo, 2) + '–' + S.fmt(hi, 2) + ' at dental show ' + S.fmt(this.dental, 2) +
        ' · ' + confident + ' of ' + GRID * GRID + ' cells have confidence ≥ ' + S.fmt(this.c, 2) + ' for ' + this.level + '.';
      this.root.dataset.state = 'ready';
    }

    legend(q) {
      const W = 300, H = 44;
      const svg = S.svg('svg', { viewBox: '0 0 ' + W + ' ' + H, width: W, height: H, class: 'heat-legend', role: 'img', 'aria-label': 'Colour scale of predicted quality' });
      const defs = S.svg('defs', {}, [S.svg('linearGradient', { id: 'heat-gradient' },
        [0, 0.25, 0.5, 0.75, 1].map((t) => S.svg('stop', { offset: t, 'stop-color': colour(t) })))]);
      svg.appendChild(defs);
      svg.appendChild(S.svg('rect', { x: 8, y: 4, width: W - 16, height: 12, fill: 'url(#heat-gradient)' }));
      const x = C.linear(q, [8, W - 8]);
      for (const t of x.ticks(5)) svg.appendChild(S.svg('text', { class: 'chart-text', x: x(t), y: 32, 'text-anchor': 'middle' }, [S.fmt(t, 1)]));
      return S.el('div', { class: 'heat-key' }, [svg, S.el('span', { class: 'muted' }, [
        'predicted mean quality; dashed white: level boundaries ' + this.boundaries.map((b) => S.fmt(b, 2)).join(', ') +
        '; solid outline: confidence ≥ ' + S.fmt(this.c, 2) + ' for the chosen level; white crosses: faces near this dental show'])]);
    }
  }

  // ---- the calibration plot -------------------------------------------------------------
  function calibrationChart(root, body, model) {
    const rows = (body && Array.isArray(body.faces) ? body.faces : []).filter((f) => Number.isFinite(f.loo && f.loo.mean) && Number.isFinite(f.observed && f.observed.mean));
    if (rows.length === 0) { root.replaceChildren(S.el('div', { class: 'empty' }, ['No faces to calibrate.'])); return; }
    const byLabel = new Map((model.bins || []).map((b, i) => [b.label, i]));
    const all = [];
    for (const f of rows) all.push(f.loo.lower90, f.loo.upper90, f.observed.mean);
    const dom = C.extent(all, 0.04);
    const W = Math.max(280, Math.min(560, Math.floor(root.clientWidth || 480)));
    const fr = C.frame({
      width: W, height: W, margin: { l: 52, r: 12, t: 10, b: 44 }, xDomain: dom, yDomain: dom,
      xLabel: 'leave-one-out predicted mean', yLabel: 'observed mean rating', xTicks: W < 400 ? 4 : 6,
      title: 'Observed face means against their leave-one-out predictions with 90 % intervals',
    });
    fr.plot.appendChild(S.svg('line', { x1: fr.x(dom[0]), y1: fr.y(dom[0]), x2: fr.x(dom[1]), y2: fr.y(dom[1]), stroke: '#9a948b', 'stroke-dasharray': '4 4', class: 'identity' }));
    for (const f of rows) {
      const col = byLabel.has(f.bin) ? C.binColour(byLabel.get(f.bin)) : '#6b655d';
      const y = fr.y(f.observed.mean);
      const g = S.svg('g', { class: 'calibration-point', 'data-face-id': f.id, 'data-inside': f.inside90 ? '1' : '0' });
      g.appendChild(S.svg('line', { x1: fr.x(f.loo.lower90), x2: fr.x(f.loo.upper90), y1: y, y2: y, stroke: col, 'stroke-width': 1.4, 'stroke-opacity': 0.75 }));
      g.appendChild(S.svg('circle', { cx: fr.x(f.loo.mean), cy: y, r: 3.6, fill: f.inside90 ? col : '#ffffff', stroke: col, 'stroke-width': 1.5 }));
      g.appendChild(S.svg('title', {}, [f.id + ': observed ' + S.fmt(f.observed.mean, 2) + ', LOO ' + S.fmt(f.loo.mean, 2) + ' [' + S.fmt(f.loo.lower90, 2) + ', ' + S.fmt(f.loo.upper90, 2) + ']']));
      fr.plot.appendChild(g);
    }
    const inside = rows.filter((f) => f.inside90).length;
    root.replaceChildren(fr.svg, S.el('p', { class: 'muted', id: 'calibration-summary' }, [
      'LOO RMSE ' + S.fmt(body.rmse, 3) + ' · ' + inside + ' of ' + rows.length + ' faces (' + S.fmt(100 * body.coverage90, 1) +
      ' %) inside their 90 % interval (well calibrated: about 90 %). Hollow: outside.']));
    root.dataset.state = 'ready';
  }

  global.Perception = { contour: contour, colour: colour, HeatMap: HeatMap, calibrationChart: calibrationChart, GRID: GRID };
})(window);
