// The dashboard: the published model at a glance, refreshed when a new version appears.
//
// API used (DESIGN §6 plus the shapes documented in the issue-9 report):
//   GET /v1/model/versions                 → {"versions":[...], "training":{...}}: polled; before
//                                            the first model it says why, without a 503
//   GET /v1/model                          → the model (fetched when the current version changes)
//   GET /v1/model/calibration              → LOO diagnostics per face (perception.js)
//   POST /v1/predict                       → the heat map's grid (perception.js)
//   GET /v1/faces                          → {"faces":[{id, features, n, mean, sd, se, status, bin}]}
//   GET /v1/model/tradeoff?level=L         → {"level","points":[{"m","precision","variety"}],"auto_m"}
//   GET /v1/smiles?level=L&count=&seed=    → {"points":[{features}], "acceptance_rate", ...}
//   GET /v1/render.svg?...                 → face images
// When the page is ready, <body data-state="ready" data-model-version="V"> (tests wait on it).
'use strict';

(function () {
  const S = window.Smiled;
  const C = window.Charts;
  const P = window.Perception;
  const $ = (id) => document.getElementById(id);
  const POLL_MS = 4000;
  const SAMPLE_COUNT = 150;
  const SAMPLE_SEED = 20170202;
  const GALLERY = 6;
  const FEATURES = [
    { key: 'lip_corner_angle', label: 'lip corner angle (°)' },
    { key: 'lip_corner_extension', label: 'lip corner extension (IPD)' },
    { key: 'dental_show', label: 'dental show (IPD)' },
  ];

  const MAX_BACKOFF_MS = 30000;
  const state = { version: undefined, model: null, faces: [], polls: 0, rendering: false, failures: 0, levelData: null, heat: null };

  // The drawing width of a chart container (charts are drawn at their pixel size, so text
  // is the size the CSS says at every viewport width).
  function widthOf(el, fallback, min) {
    const w = el && el.clientWidth ? Math.floor(el.clientWidth) : fallback;
    return Math.max(min || 260, w);
  }

  function setLive(cls, text) {
    $('live-dot').className = 'dot ' + cls;
    $('live-text').textContent = text;
  }

  function banner(kind, text) {
    const b = $('banner');
    if (!text) { b.classList.add('hidden'); return; }
    b.className = 'banner ' + kind;
    b.textContent = text;
  }

  function levelsOf(model) {
    return (model && Array.isArray(model.bins) ? model.bins : []).map((b, i) => ({
      label: b.label, index: Number.isInteger(b.index) ? b.index : i,
    }));
  }

  function binIndexByLabel(model) {
    const m = new Map();
    for (const l of levelsOf(model)) m.set(l.label, l.index);
    return m;
  }

  function table(headers, rows, opts) {
    const thead = S.el('thead', {}, [S.el('tr', {}, headers.map((h) =>
      S.el('th', { class: h.num ? 'num' : null }, [h.label])))]);
    const tbody = S.el('tbody', {}, rows.map((r) => S.el('tr', {}, r.map((cell, i) => {
      if (cell instanceof Node) return S.el('td', { class: headers[i].num ? 'num' : null }, [cell]);
      return S.el('td', { class: headers[i].num ? 'num' : null }, [cell === undefined || cell === null ? '–' : String(cell)]);
    }))));
    return S.el('table', { class: (opts && opts.class) || null }, [thead, tbody]);
  }

  function empty(text) { return S.el('div', { class: 'empty' }, [text]); }

  // ---- counts ---------------------------------------------------------------------------
  function renderCounts(model, faces) {
    const cards = [];
    const card = (k, v) => S.el('div', { class: 'card' }, [S.el('div', { class: 'v' }, [String(v)]), S.el('div', { class: 'k' }, [k])]);
    const d = (model && model.data) || {};
    cards.push(card('faces', d.faces !== undefined ? d.faces : faces.length));
    cards.push(card('faces used', d.used !== undefined ? d.used : faces.filter((f) => f.status === 'used').length));
    cards.push(card('responses', d.responses !== undefined ? d.responses : faces.reduce((a, f) => a + (f.n || 0), 0)));
    // DESIGN §12: the stimuli the adaptive survey created, and the ratings each kind got.
    const adaptive = faces.filter(isAdaptive);
    if (adaptive.length > 0) {
      const sum = (list) => list.reduce((a, f) => a + (f.n || 0), 0);
      cards.push(card('adaptive faces', adaptive.length));
      cards.push(card('ratings: sweep faces', sum(faces.filter((f) => !isAdaptive(f)))));
      cards.push(card('ratings: adaptive faces', sum(adaptive)));
    }
    cards.push(card('bins (k)', model ? levelsOf(model).length : '–'));
    cards.push(card('model version', model ? model.version : '–'));
    const r = model && model.pvl && model.pvl.defaults ? model.pvl.defaults.r : null;
    cards.push(card('PVL radius r', r !== null && r !== undefined ? S.fmt(r, 4) : '–'));
    $('counts').replaceChildren(...cards);
  }

  // ---- Figure 4: face means ± se by bin -------------------------------------------------
  function renderFaces(model, faces) {
    const byLabel = binIndexByLabel(model);
    const rated = faces.filter((f) => Number.isFinite(f.mean)).sort((a, b) => a.mean - b.mean || (a.id < b.id ? -1 : 1));
    const legend = levelsOf(model).map((l) => S.el('span', {}, [S.el('span', { class: 'sw sw-' + (l.index % 8) }), l.label]));
    legend.push(S.el('span', {}, [S.el('span', { class: 'sw hollow' }), 'pending / excluded']));
    $('bin-legend').replaceChildren(...legend);
    if (rated.length === 0) {
      $('faces-chart').replaceChildren(empty('No face has ratings yet.'));
      return;
    }
    const ys = [];
    for (const f of rated) { ys.push(f.mean - (f.se || 0), f.mean + (f.se || 0)); }
    const yDomain = C.extent(ys, 0.06);
    const W = widthOf($('faces-chart'), 1180);
    const fr = C.frame({
      width: W, height: W < 600 ? 300 : 340, xDomain: [-0.8, rated.length - 0.2], yDomain: yDomain, xTicks: 0,
      xLabel: 'faces, sorted by mean rating (' + rated.length + ')', yLabel: 'mean smile quality',
      title: 'Mean smile quality of each face with standard errors, coloured by bin',
    });
    // Bin boundaries: between the upper bound of a bin and the lower bound of the next.
    const bins = (model && model.bins) || [];
    for (let i = 0; i + 1 < bins.length; i++) {
      const cut = (bins[i].upper + bins[i + 1].lower) / 2;
      if (!Number.isFinite(cut)) continue;
      fr.plot.appendChild(S.svg('line', { x1: fr.margin.l, x2: fr.width - fr.margin.r, y1: fr.y(cut), y2: fr.y(cut), stroke: '#9a948b', 'stroke-dasharray': '4 4' }));
    }
    for (let i = 0; i < bins.length; i++) {
      if (!Number.isFinite(bins[i].mean)) continue;
      fr.plot.appendChild(S.svg('text', { x: fr.width - fr.margin.r - 4, y: fr.y(bins[i].mean) + 4, 'text-anchor': 'end', class: 'chart-text bin-label bin-text-' + (i % 8) }, [bins[i].label]));
    }
    rated.forEach((f, i) => {
      const used = f.status === 'used' && f.bin !== null && f.bin !== undefined && byLabel.has(f.bin);
      const colour = used ? C.binColour(byLabel.get(f.bin)) : '#9a948b';
      const x = fr.x(i);
      const g = S.svg('g', { class: 'face-point', 'data-face-id': f.id, 'data-bin': used ? f.bin : '' });
      if (Number.isFinite(f.se)) {
        g.appendChild(S.svg('line', { x1: x, x2: x, y1: fr.y(f.mean - f.se), y2: fr.y(f.mean + f.se), stroke: colour, 'stroke-width': 1.5 }));
      }
      g.appendChild(S.svg('circle', { cx: x, cy: fr.y(f.mean), r: W < 600 ? 2.6 : 4, fill: used ? colour : '#ffffff', stroke: colour, 'stroke-width': 1.5 }));
      g.appendChild(S.svg('title', {}, [f.id + ': mean ' + S.fmt(f.mean, 2) + ' ± ' + S.fmt(f.se, 3) + ' (n ' + f.n + ') · ' + (used ? f.bin : f.status)]));
      fr.plot.appendChild(g);
    });
    $('faces-chart').replaceChildren(fr.svg);
  }

  // ---- tables ---------------------------------------------------------------------------
  function renderTables(model) {
    const a = model.anova || {};
    const msb = a.ms_between !== undefined ? a.ms_between : (a.ss_between / a.df_between);
    const msw = a.ms_within !== undefined ? a.ms_within : (a.ss_within / a.df_within);
    $('anova-table').replaceChildren(table(
      [{ label: 'source' }, { label: 'SS', num: true }, { label: 'df', num: true }, { label: 'MS', num: true }, { label: 'F', num: true }, { label: 'p', num: true }],
      [
        ['between bins', S.fmt(a.ss_between, 3), a.df_between, S.fmt(msb, 3), S.fmt(a.f, 2), S.fmtP(a.p)],
        ['within bins', S.fmt(a.ss_within, 3), a.df_within, S.fmt(msw, 4), '', ''],
        ['total', S.fmt((a.ss_between || 0) + (a.ss_within || 0), 3), (a.df_between || 0) + (a.df_within || 0), '', '', ''],
      ], { class: 'anova' }));

    const bins = model.bins || [];
    $('bins-table').replaceChildren(table(
      [{ label: 'bin' }, { label: 'lower', num: true }, { label: 'upper', num: true }, { label: 'mean', num: true }, { label: 'faces', num: true }],
      bins.map((b, i) => [
        S.el('span', {}, [S.el('span', { class: 'sw sw-' + (i % 8) }), ' ' + b.label]),
        S.fmt(b.lower, 2), S.fmt(b.upper, 2), S.fmt(b.mean, 2), Array.isArray(b.faces) ? b.faces.length : '–',
      ]), { class: 'bins' }));

    const ph = model.posthoc || {};
    const order = new Map(bins.map((b, i) => [b.label, i]));
    $('posthoc-title').textContent = 'Post-hoc pairwise tests' + (ph.method ? ' (' + ph.method + ')' : '');
    const pairs = Array.isArray(ph.pairs) ? ph.pairs : [];
    $('posthoc-table').replaceChildren(pairs.length === 0 ? empty('No pairs.') : table(
      [{ label: 'bin a' }, { label: 'bin b' }, { label: 'adjacent' }, { label: 'mean diff', num: true }, { label: 'q', num: true }, { label: 'adjusted p', num: true }, { label: 'significant' }],
      pairs.map((p) => [
        p.a, p.b, Math.abs((order.get(p.a) ?? -9) - (order.get(p.b) ?? 9)) === 1 ? 'yes' : '',
        S.fmt(p.diff, 3), S.fmt(p.q, 2), S.fmtP(p.p_adj),
        S.el('span', { class: p.significant ? 'sig-yes' : 'sig-no' }, [p.significant ? 'yes' : 'no']),
      ]), { class: 'posthoc' }));

    const ex = Array.isArray(model.excluded) ? model.excluded : [];
    $('excluded').textContent = ex.length === 0 ? 'No face was excluded as an outlier.'
      : 'Excluded as outliers: ' + ex.map((e) => e.id + ' (se ' + S.fmt(e.se, 3) + (e.reason ? ', ' + e.reason : '') + ')').join(', ');

    const pvl = model.pvl || {};
    const d = pvl.defaults || {};
    const levels = pvl.levels || {};
    $('pvl-table').replaceChildren(table(
      [{ label: 'level' }, { label: 'positives', num: true }, { label: 'kept', num: true }, { label: 'm', num: true }, { label: 'r', num: true }, { label: 'n', num: true }, { label: 't', num: true }, { label: 'kept faces (margin order)' }],
      levelsOf(model).map((l) => {
        const lv = levels[l.label] || {};
        const p = Object.assign({}, d, lv.params || {}, { m: levelM(model, lv) });
        return [l.label, Array.isArray(lv.positives) ? lv.positives.length : '–', Array.isArray(lv.kept) ? lv.kept.length : '–',
          p.m, S.fmt(p.r, 4) + (p.r_rule ? ' (' + p.r_rule + ')' : ''), p.n, p.t, Array.isArray(lv.kept) ? lv.kept.join(' ') : ''];
      }), { class: 'compact' }));
  }

  // ---- Figures 6–7: precision and variety over m, the floor, estimated precision --------
  // What a level's curve says about the served default (issue 18 item 8): why there is no
  // auto m, and whether the default setting is served below the precision floor.
  // The m a level keeps at the defaults: pvl.levels[label].m (the default rule grows it with
  // the level's positives), else pvl.defaults.m (documents before the rule).
  function levelM(model, lv) {
    if (Number.isInteger(lv.m)) return lv.m;
    return Object.assign({}, (model.pvl && model.pvl.defaults) || {}, lv.params || {}).m;
  }

  function levelVerdict(level, body, model) {
    const pts = (body && Array.isArray(body.points) ? body.points : []);
    const floor = Number.isFinite(body && body.precision_floor) ? body.precision_floor : 0.9;
    const lv = (model.pvl && model.pvl.levels && model.pvl.levels[level]) || {};
    const m = levelM(model, lv);
    const at = pts.find((p) => p.m === m);
    const best = pts.filter((p) => Number.isFinite(p.precision)).sort((a, b) => b.precision - a.precision || a.m - b.m)[0];
    const perc = model.perception && model.perception.available && model.perception.levels ? model.perception.levels[level] : null;
    const served = perc && perc.pvl && perc.pvl.estimated_precision ? perc.pvl.estimated_precision : null;
    return {
      floor: floor, m: m, holdout: at && Number.isFinite(at.precision) ? at.precision : null, best: best || null,
      served: served, c: model.perception && model.perception.min_confidence,
      below: !!(at && Number.isFinite(at.precision) && at.precision < floor),
      servedBelow: !!(served && Number.isFinite(served.value) && served.value < floor),
    };
  }

  // A standard error as text: three decimals, or two significant digits when smaller.
  function fmtSe(se) {
    return Number.isFinite(se) && se > 0 && se < 0.001 ? se.toPrecision(2) : S.fmt(se, 3);
  }

  function noAutoReason(v) {
    if (!v.best) return 'no auto m: no m gives a hold-one-out precision (no positive predicted).';
    return 'no auto m: hold-one-out precision stays below the ' + S.fmt(v.floor, 2) + ' floor at every m (best ' +
      S.fmt(v.best.precision, 2) + ' at m = ' + v.best.m + ').';
  }

  function tradeoffChart(fig, level, index, body, model) {
    const pts = (body && Array.isArray(body.points) ? body.points : []).filter((p) => Number.isFinite(p.m)).sort((a, b) => a.m - b.m);
    const v = levelVerdict(level, body, model);
    const autoText = Number.isFinite(body.auto_m) ? 'auto m = ' + body.auto_m : 'no auto m';
    const estText = Number.isFinite(body.auto_m_estimated) ? ' · by estimated precision: ' + body.auto_m_estimated : '';
    fig.replaceChildren(S.el('figcaption', {}, [level + ' · ' + autoText + estText]));
    if (pts.length === 0) { fig.appendChild(empty('No trade-off points.')); return; }
    const est = (p) => (p.estimated && p.estimated.estimated_precision ? p.estimated.estimated_precision.value : NaN);
    const vmax = Math.max(1e-9, ...pts.map((p) => (Number.isFinite(p.variety) ? p.variety : 0))) * 1.1;
    const W = widthOf(fig, 360, 260);
    const fr = C.frame({
      width: W, height: Math.round(W * 0.66), margin: { l: 44, r: 50, t: 10, b: 40 },
      xDomain: [Math.min(...pts.map((p) => p.m)) - 0.5, Math.max(...pts.map((p) => p.m)) + 0.5], yDomain: [0, 1],
      xLabel: 'm (positives kept)', yLabel: 'precision', title: 'Precision and variety over m for ' + level, xTicks: W < 340 ? 4 : 6,
    });
    const vy = (x) => fr.y(x / vmax);
    const axis = S.svg('g', { class: 'axis' });
    const vs = C.linear([0, vmax], [0, 1]);
    const vdigits = Math.max(0, Math.ceil(-Math.log10(vs.step(4)) - 1e-9));
    for (const t of vs.ticks(4)) {
      axis.appendChild(S.svg('text', { x: fr.width - fr.margin.r + 6, y: vy(t) + 4, 'text-anchor': 'start' }, [t.toFixed(vdigits)]));
    }
    const midY = (fr.margin.t + fr.height - fr.margin.b) / 2;
    axis.appendChild(S.svg('text', { x: fr.width - 8, y: midY, 'text-anchor': 'middle', transform: 'rotate(90 ' + (fr.width - 8) + ' ' + midY + ')' }, ['variety']));
    fr.svg.appendChild(axis);
    // The precision floor of m = auto.
    fr.plot.appendChild(S.svg('line', { x1: fr.margin.l, x2: fr.width - fr.margin.r, y1: fr.y(v.floor), y2: fr.y(v.floor), stroke: '#c53030', 'stroke-width': 1.2, 'stroke-dasharray': '2 3', class: 'precision-floor' }));
    fr.plot.appendChild(S.svg('text', { class: 'chart-text floor-label', x: fr.margin.l + 4, y: fr.y(v.floor) - 4 }, ['floor ' + S.fmt(v.floor, 2)]));
    const colour = C.binColour(index);
    const line = (get, map, attrs) => {
      let d = '';
      for (const p of pts) {
        const y = get(p);
        if (!Number.isFinite(y)) continue;
        d += (d ? 'L' : 'M') + fr.x(p.m).toFixed(2) + ' ' + map(y).toFixed(2);
      }
      if (d) fr.plot.appendChild(S.svg('path', Object.assign({ d: d, fill: 'none' }, attrs)));
    };
    line((p) => p.precision, fr.y, { stroke: colour, 'stroke-width': 2.2, class: 'precision-line' });
    line(est, fr.y, { stroke: colour, 'stroke-width': 2, 'stroke-dasharray': '1 3', 'stroke-linecap': 'round', class: 'estimated-line' });
    line((p) => p.variety, vy, { stroke: '#5d574f', 'stroke-width': 1.8, 'stroke-dasharray': '5 3', class: 'variety-line' });
    for (const p of pts) {
      const tip = 'm ' + p.m + ': hold-one-out precision ' + S.fmt(p.precision, 3) + ', estimated ' + S.fmt(est(p), 3) + ', variety ' + S.fmt(p.variety, 4);
      if (Number.isFinite(p.precision)) fr.plot.appendChild(S.svg('circle', { cx: fr.x(p.m), cy: fr.y(p.precision), r: 3, fill: colour }, [S.svg('title', {}, [tip])]));
      if (Number.isFinite(p.variety)) fr.plot.appendChild(S.svg('rect', { x: fr.x(p.m) - 2.5, y: vy(p.variety) - 2.5, width: 5, height: 5, fill: '#5d574f' }));
    }
    if (Number.isFinite(body.auto_m)) {
      fr.plot.appendChild(S.svg('line', { x1: fr.x(body.auto_m), x2: fr.x(body.auto_m), y1: fr.margin.t, y2: fr.height - fr.margin.b, stroke: '#23201c', 'stroke-dasharray': '3 3', class: 'auto-m' }));
    }
    fig.appendChild(fr.svg);
    if (!Number.isFinite(body.auto_m)) fig.appendChild(S.el('p', { class: 'no-auto-m' }, [noAutoReason(v)]));
    if (v.below) {
      const est2 = v.served ? ' The default call (region pvl, c = ' + S.fmt(v.c, 2) + ') has an estimated precision of ' +
        S.fmt(v.served.value, 2) + ' ± ' + fmtSe(v.served.se) + (v.servedBelow ? ', also below the floor.' : '.') : '';
      fig.appendChild(S.el('p', { class: 'flag below-floor', role: 'note' }, ['Served below the floor: the default m = ' + v.m +
        ' has a hold-one-out precision of ' + S.fmt(v.holdout, 2) + ' < ' + S.fmt(v.floor, 2) + '.' + est2]));
    } else if (v.servedBelow) {
      fig.appendChild(S.el('p', { class: 'flag below-floor', role: 'note' }, ['Served below the floor: the default call has an estimated precision of ' +
        S.fmt(v.served.value, 2) + ' ± ' + fmtSe(v.served.se) + ' < ' + S.fmt(v.floor, 2) + '.']));
    }
  }

  // Estimated precision per level (the model document's perception section), beside the
  // trade-off curves: the report's setting (c = 0), the default call and region=perception.
  function renderPrecisionTable(model, data) {
    const p = model.perception;
    const root = $('precision-table');
    if (!p || !p.available || !p.levels) {
      root.replaceChildren(empty('No perception model in this version' + (p && p.note ? ': ' + p.note : '') + '.'));
      return;
    }
    const c = S.fmt(p.min_confidence, 2);
    const est = (e) => (e && e.estimated_precision && Number.isFinite(e.estimated_precision.value)
      ? S.el('span', { class: 'nowrap' }, [S.fmt(e.estimated_precision.value, 3) + ' ± ' + fmtSe(e.estimated_precision.se)]) : '–');
    const rows = levelsOf(model).map((l, i) => {
      const lv = p.levels[l.label] || {};
      const t = data && data.tradeoffs[i] && data.tradeoffs[i].body;
      const v = t ? levelVerdict(l.label, t, model) : null;
      const flag = v && v.servedBelow ? S.el('span', { class: 'sig-no' }, ['below floor'])
        : v && v.below ? S.el('span', { class: 'sig-no nowrap' }, ['LOO below floor']) : (v ? S.el('span', { class: 'sig-yes' }, ['ok']) : '–');
      return [S.el('span', { class: 'nowrap' }, [S.el('span', { class: 'sw sw-' + (l.index % 8) }), ' ' + l.label]),
        v && v.holdout !== null ? S.fmt(v.holdout, 3) : '–', est(lv.report), est(lv.pvl), est(lv.perception),
        lv.pvl ? S.fmt(lv.pvl.variety, 4) : '–', flag];
    });
    root.replaceChildren(S.el('div', { class: 'scroll', tabindex: '0', role: 'region', 'aria-label': 'Estimated precision per level' }, [table(
      [{ label: 'level' }, { label: 'hold-one-out, m ' + S.fmt(model.pvl && model.pvl.defaults ? model.pvl.defaults.m : null, 0), num: true },
        { label: 'report, c 0', num: true }, { label: 'default, c ' + c, num: true }, { label: 'perception, c ' + c, num: true },
        { label: 'variety', num: true }, { label: 'served' }], rows, { class: 'compact precision' })]));
  }

  // A stimulus the adaptive survey created (label "adaptive" or "adaptive ...", DESIGN §12).
  function isAdaptive(f) {
    return typeof f.label === 'string' && (f.label === 'adaptive' || f.label.startsWith('adaptive '));
  }

  // ---- samples: scatter in facial space and the gallery ---------------------------------
  function scatterCharts(root, samples, faces) {
    const figs = [0, 1, 2].map(() => S.el('figure', { class: 'scatter' }));
    root.replaceChildren(...figs);
    let n = 0;
    const pairs = [[0, 1], [0, 2], [1, 2]];
    const all = (k) => {
      const v = faces.map((f) => f.features && f.features[k]);
      for (const s of samples) for (const p of s.points) v.push(p[k]);
      return v;
    };
    for (const [a, b] of pairs) {
      const fa = FEATURES[a];
      const fb = FEATURES[b];
      const fig = figs[n++];
      const W = widthOf(fig, 380, 260);
      const fr = C.frame({
        width: W, height: Math.round(W * 0.78), margin: { l: 50, r: 12, t: 10, b: 40 },
        xDomain: C.extent(all(fa.key), 0.06), yDomain: C.extent(all(fb.key), 0.06),
        xLabel: fa.label, yLabel: fb.label, title: fb.label + ' against ' + fa.label,
      });
      for (const f of faces) {
        if (!f.features) continue;
        const x = fr.x(f.features[fa.key]);
        const y = fr.y(f.features[fb.key]);
        if (isAdaptive(f)) {  // a diamond: a stimulus the adaptive survey placed
          fr.plot.appendChild(S.svg('path', {
            class: 'adaptive-face', 'data-face': f.id, fill: 'none', stroke: '#5a4fcf', 'stroke-width': 1.4,
            d: 'M' + x + ' ' + (y - 4) + 'l4 4l-4 4l-4 -4z',
          }));
          continue;
        }
        fr.plot.appendChild(S.svg('path', { d: 'M' + (x - 3) + ' ' + y + 'h6M' + x + ' ' + (y - 3) + 'v6', stroke: '#b5aea4', 'stroke-width': 1.2 }));
      }
      samples.forEach((s) => {
        const g = S.svg('g', { class: 'samples', 'data-level': s.level, fill: C.binColour(s.index), 'fill-opacity': 0.55 });
        for (const p of s.points) g.appendChild(S.svg('circle', { cx: fr.x(p[fa.key]).toFixed(2), cy: fr.y(p[fb.key]).toFixed(2), r: 2.6 }));
        fr.plot.appendChild(g);
      });
      fig.replaceChildren(S.el('figcaption', {}, [fa.label.split(' (')[0] + ' × ' + fb.label.split(' (')[0]]), fr.svg);
    }
  }

  function galleryRow(level, index, result) {
    const row = S.el('div', { class: 'gallery-row', 'data-level': level });
    const info = result.error ? result.error
      : (Number.isFinite(result.acceptance) ? 'acceptance ' + S.fmt(result.acceptance * 100, 1) + ' %' : '');
    row.appendChild(S.el('div', {}, [S.el('h3', {}, [S.el('span', { class: 'sw sw-' + (index % 8) }), ' ' + level]), S.el('div', { class: 'muted' }, [info])]));
    const facesEl = S.el('div', { class: 'gallery-faces' });
    if (result.points.length === 0) facesEl.appendChild(empty(result.error ? 'No samples.' : 'The sampler returned no points.'));
    for (const p of result.points.slice(0, GALLERY)) {
      const caption = S.fmt(p.lip_corner_angle, 1) + '° · ' + S.fmt(p.lip_corner_extension, 2) + ' · ' + S.fmt(p.dental_show, 2);
      const img = S.el('img', { alt: level + ' smile: ' + caption, width: 112, height: 140, src: S.renderUrl(p, { size: 224 }) });
      facesEl.appendChild(S.el('figure', {}, [img, S.el('figcaption', {}, [caption])]));
    }
    row.appendChild(facesEl);
    return row;
  }

  async function loadLevelData(model) {
    const levels = levelsOf(model);
    const q = (l) => encodeURIComponent(l.label);
    const smiles = levels.map((l) => S.api('/v1/smiles?level=' + q(l) + '&count=' + SAMPLE_COUNT + '&seed=' + SAMPLE_SEED + '&model_version=' + model.version)
      .then((r) => ({ points: Array.isArray(r.body && r.body.points) ? r.body.points : [], acceptance: r.body && r.body.acceptance_rate }))
      .catch((e) => ({ points: [], error: e.message })));
    // One curve after the other: the server computes one uncached curve at a time (a
    // parallel request would get 503 and wait for its Retry-After anyway).
    const tradeoffs = [];
    for (const l of levels) {
      tradeoffs.push(await S.api('/v1/model/tradeoff?level=' + q(l) + '&model_version=' + model.version)
        .then((r) => ({ body: r.body })).catch((e) => ({ error: e.message })));
    }
    return { levels: levels, tradeoffs: tradeoffs, smiles: await Promise.all(smiles) };
  }

  // Draws the width-dependent charts of the level data (again on a resize).
  function drawLevelCharts(data, faces) {
    const { levels, tradeoffs, smiles } = data;
    const figs = levels.map((l) => S.el('figure', { class: 'tradeoff', 'data-level': l.label }));
    $('tradeoff-charts').replaceChildren(...figs);
    levels.forEach((l, i) => {
      if (tradeoffs[i].error) {
        figs[i].replaceChildren(S.el('figcaption', {}, [l.label]), empty('Unavailable: ' + tradeoffs[i].error));
      } else {
        tradeoffChart(figs[i], l.label, l.index, tradeoffs[i].body, state.model);
      }
    });
    const samples = levels.map((l, i) => ({ level: l.label, index: l.index, points: smiles[i].points }));
    scatterCharts($('samples-charts'), samples, faces);
  }

  function renderLevelData(data, faces) {
    const { levels, smiles } = data;
    state.levelData = data;
    drawLevelCharts(data, faces);
    renderPrecisionTable(state.model, data);
    $('samples-legend').replaceChildren(...levels.map((l, i) => S.el('span', {}, [S.el('span', { class: 'sw sw-' + (l.index % 8) }), l.label + ' (' + smiles[i].points.length + ')'])),
      S.el('span', { class: 'muted' }, ['+ stimulus faces, \u25c7 adaptive stimuli']));
    $('gallery').replaceChildren(...levels.map((l, i) => galleryRow(l.label, l.index, smiles[i])));
  }

  // ---- perception views (perception.js) ------------------------------------------------
  async function renderPerception(model) {
    const p = model.perception;
    if (!p || !p.available) {
      const why = 'No perception model in this version' + (p && p.note ? ': ' + p.note : '') + '.';
      $('heatmap').replaceChildren(empty(why));
      $('calibration-chart').replaceChildren(empty(why));
      state.heat = null;
      return;
    }
    state.heat = new P.HeatMap($('heatmap'), model, state.faces);
    const heat = state.heat.update();
    const cal = S.api('/v1/model/calibration?model_version=' + model.version)
      .then((r) => P.calibrationChart($('calibration-chart'), r.body, model))
      .catch((e) => $('calibration-chart').replaceChildren(empty('Unavailable: ' + e.message)));
    await Promise.all([heat, cal]);
    state.calibration = null;
  }

  function clearModelViews(message) {
    for (const id of ['anova-table', 'bins-table', 'posthoc-table', 'tradeoff-charts', 'samples-charts', 'gallery', 'pvl-table',
      'precision-table', 'heatmap', 'calibration-chart']) {
      $(id).replaceChildren(empty(message));
    }
    $('excluded').textContent = '';
    $('samples-legend').replaceChildren();
    state.levelData = null;
    state.heat = null;
  }

  // ---- refresh loop ---------------------------------------------------------------------
  async function loadFaces() {
    try {
      const r = await S.api('/v1/faces', { retries: 0 });
      state.faces = Array.isArray(r.body && r.body.faces) ? r.body.faces : [];
    } catch (e) {
      // Keep the last list; the banner reports connectivity.
    }
  }

  async function renderAll() {
    state.rendering = true;
    try {
      await loadFaces();
      const model = state.model;
      renderCounts(model, state.faces);
      renderFaces(model, state.faces);
      if (model) {
        $('model-meta').textContent = 'model version ' + model.version + (model.created_at ? ' · published ' + model.created_at : '') +
          (model.fingerprint ? ' · data ' + String(model.fingerprint).slice(0, 12) : '');
        renderTables(model);
        renderPrecisionTable(model, null);
        await Promise.all([renderPerception(model), loadLevelData(model).then((d) => renderLevelData(d, state.faces))]);
        document.body.dataset.modelVersion = String(model.version);
      } else {
        $('model-meta').textContent = 'no model published yet';
        delete document.body.dataset.modelVersion;
      }
      document.body.dataset.state = 'ready';
    } finally {
      state.rendering = false;
    }
  }

  // Why there is no model, from the trainer's status (GET /v1/model/versions' "training"
  // or a no-model problem's): one sentence, never the server's prefix twice.
  function noModelReason(training, problem) {
    const a = training && training.last_attempt;
    let why = a && a.reason ? String(a.reason) : '';
    if (!why && problem && problem.detail) why = String(problem.detail);
    why = why.replace(/^no model (has been )?published( yet)?[:.]?\s*/i, '').trim().replace(/\.$/, '');
    if (training && (training.state === 'running' || training.state === 'scheduled')) {
      why = (why ? why + '; ' : '') + 'training is ' + training.state;
    }
    return why || 'the trainer has not published one';
  }

  function showNoModel(reason) {
    setLive('warn', 'no model · checked ' + new Date().toLocaleTimeString());
    banner('warn', 'No model published yet: ' + reason + '. The page updates by itself when one is.');
    $('model-meta').textContent = 'no model published yet';
  }

  // One poll; returns the delay before the next one (Retry-After when the server sends one,
  // a growing back-off when it cannot be reached).
  async function poll() {
    let current = null;
    let training = null;
    try {
      const r = await S.api('/v1/model/versions', { retries: 0 });
      const list = Array.isArray(r.body && r.body.versions) ? r.body.versions : [];
      const cur = list.find((v) => v.current);
      current = cur ? cur.version : null;
      training = r.body && r.body.training;
    } catch (e) {
      if (e.status === 404 || e.status === 405) current = undefined;  // no list here: ask the model
      else return failed(e);
    }
    state.failures = 0;
    if (current === null) {
      showNoModel(noModelReason(training, null));
      return changed(null, null);
    }
    if (current !== undefined && current === state.version) return steady();
    let model;
    try {
      model = (await S.api('/v1/model', { retries: 0 })).body;
    } catch (e) {
      if (e.status === 503 && e.problem && /no-model/.test(e.problem.type || '')) {
        showNoModel(noModelReason(e.problem.training, e.problem));
        await changed(null, null);
        return Math.max(POLL_MS, (e.retryAfter || 0) * 1000);
      }
      return failed(e);
    }
    setLive('ok', 'live · checked ' + new Date().toLocaleTimeString());
    banner(null, '');
    return changed(model.version, model);
  }

  async function changed(version, model) {
    if (version !== state.version) {
      state.version = version;
      state.model = model;
      if (model) { banner(null, ''); setLive('ok', 'live · checked ' + new Date().toLocaleTimeString()); }
      clearModelViews(model ? 'Loading…' : 'No model yet.');
      await renderAll();
    } else {
      await steady();
    }
    return POLL_MS;
  }

  async function steady() {
    if (state.model) setLive('ok', 'live · checked ' + new Date().toLocaleTimeString());
    if (++state.polls % 5 === 0) {
      // New ratings move the means between model versions: refresh the faces now and then.
      await loadFaces();
      renderCounts(state.model, state.faces);
      renderFaces(state.model, state.faces);
    }
    return POLL_MS;
  }

  function failed(e) {
    state.failures++;
    setLive('bad', e.status === 0 ? 'server unreachable' : 'error ' + e.status);
    const delay = Math.min(MAX_BACKOFF_MS, Math.max(POLL_MS * Math.pow(2, state.failures - 1), (e.retryAfter || 0) * 1000));
    banner('bad', 'Cannot load the model: ' + e.message + '. Trying again in ' + Math.round(delay / 1000) + ' s.');
    return delay;
  }

  async function loop() {
    let delay = POLL_MS;
    try { delay = await poll(); } catch (e) { setLive('bad', 'error'); banner('bad', String(e && e.message ? e.message : e)); }
    setTimeout(loop, delay);
  }

  // Charts are drawn at their pixel width: draw them again when it changes.
  let lastWidth = window.innerWidth;
  let resizeTimer = null;
  window.addEventListener('resize', () => {
    clearTimeout(resizeTimer);
    resizeTimer = setTimeout(() => {
      if (window.innerWidth === lastWidth || state.rendering) return;
      lastWidth = window.innerWidth;
      renderFaces(state.model, state.faces);
      if (state.levelData) drawLevelCharts(state.levelData, state.faces);
      if (state.heat) state.heat.draw();
    }, 200);
  });

  loop();
})();
