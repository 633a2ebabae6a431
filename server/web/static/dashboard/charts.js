// A very small SVG charting helper for the dashboard: linear scales with "nice" ticks and a
// framed plot area with axes, grid and labels. Everything else is drawn by the caller.
'use strict';

(function (global) {
  const S = global.Smiled;

  function niceStep(span, count) {
    const raw = span / Math.max(1, count);
    const mag = Math.pow(10, Math.floor(Math.log10(raw)));
    const norm = raw / mag;
    const step = norm < 1.5 ? 1 : norm < 3 ? 2 : norm < 7 ? 5 : 10;
    return step * mag;
  }

  // linear([d0, d1], [r0, r1]) → f(x) with f.ticks(n), f.domain.
  function linear(domain, range) {
    let [d0, d1] = domain;
    if (!(Number.isFinite(d0) && Number.isFinite(d1))) { d0 = 0; d1 = 1; }
    if (d0 === d1) { d0 -= 0.5; d1 += 0.5; }
    const [r0, r1] = range;
    const f = (x) => r0 + ((x - d0) / (d1 - d0)) * (r1 - r0);
    f.domain = [d0, d1];
    f.ticks = (n) => {
      const step = niceStep(d1 - d0, n || 5);
      const out = [];
      for (let v = Math.ceil(d0 / step) * step; v <= d1 + step * 1e-9; v += step) {
        out.push(Math.abs(v) < step * 1e-9 ? 0 : v);
      }
      return out;
    };
    f.step = (n) => niceStep(d1 - d0, n || 5);
    return f;
  }

  // Pads [min, max] of `values` by `frac` on both sides (never empty).
  function extent(values, frac, fallback) {
    const v = values.filter((x) => Number.isFinite(x));
    if (v.length === 0) return fallback || [0, 1];
    let lo = Math.min(...v);
    let hi = Math.max(...v);
    if (lo === hi) { lo -= 0.5; hi += 0.5; }
    const pad = (hi - lo) * (frac === undefined ? 0.05 : frac);
    return [lo - pad, hi + pad];
  }

  function tickText(v, step) {
    const digits = Math.max(0, Math.min(6, -Math.floor(Math.log10(step) + 1e-9)));
    return v.toFixed(digits);
  }

  // frame({width, height, margin:{l,r,t,b}, xDomain, yDomain, xLabel, yLabel, xTicks, yTicks,
  //        xTickFormat, title}) → {svg, plot, x, y, width, height}
  function frame(o) {
    const W = o.width || 640;
    const H = o.height || 320;
    const m = Object.assign({ l: 52, r: 14, t: 12, b: 42 }, o.margin || {});
    const x = linear(o.xDomain, [m.l, W - m.r]);
    const y = linear(o.yDomain, [H - m.b, m.t]);
    const svg = S.svg('svg', { viewBox: '0 0 ' + W + ' ' + H, width: W, height: H, role: 'img', 'aria-label': o.title || '' });
    if (o.title) svg.appendChild(S.svg('title', {}, [o.title]));
    const grid = S.svg('g', { class: 'grid' });
    const axes = S.svg('g', { class: 'axis' });
    const yStep = y.step(o.yTicks || 5);
    for (const t of y.ticks(o.yTicks || 5)) {
      grid.appendChild(S.svg('line', { x1: m.l, x2: W - m.r, y1: y(t), y2: y(t) }));
      axes.appendChild(S.svg('text', { x: m.l - 6, y: y(t) + 4, 'text-anchor': 'end' }, [tickText(t, yStep)]));
    }
    if (o.xTicks !== 0) {
      const xStep = x.step(o.xTicks || 6);
      for (const t of x.ticks(o.xTicks || 6)) {
        axes.appendChild(S.svg('line', { x1: x(t), x2: x(t), y1: H - m.b, y2: H - m.b + 4 }));
        const label = o.xTickFormat ? o.xTickFormat(t) : tickText(t, xStep);
        axes.appendChild(S.svg('text', { x: x(t), y: H - m.b + 16, 'text-anchor': 'middle' }, [label]));
      }
    }
    axes.appendChild(S.svg('path', { d: 'M' + m.l + ' ' + m.t + 'V' + (H - m.b) + 'H' + (W - m.r), fill: 'none' }));
    if (o.xLabel) axes.appendChild(S.svg('text', { x: (m.l + W - m.r) / 2, y: H - 6, 'text-anchor': 'middle' }, [o.xLabel]));
    if (o.yLabel) {
      axes.appendChild(S.svg('text', { x: 12, y: (m.t + H - m.b) / 2, 'text-anchor': 'middle', transform: 'rotate(-90 12 ' + (m.t + H - m.b) / 2 + ')' }, [o.yLabel]));
    }
    svg.appendChild(grid);
    svg.appendChild(axes);
    const plot = S.svg('g', { class: 'plot' });
    svg.appendChild(plot);
    return { svg: svg, plot: plot, x: x, y: y, width: W, height: H, margin: m };
  }

  // Bin colours (index → colour), matching the .sw-N swatches of dashboard.css.
  const PALETTE = ['#4c78a8', '#59a14f', '#f28e2b', '#e15759', '#b07aa1', '#76b7b2', '#edc948', '#9c755f'];
  function binColour(i) { return PALETTE[((i % PALETTE.length) + PALETTE.length) % PALETTE.length]; }

  global.Charts = { linear: linear, extent: extent, frame: frame, binColour: binColour };
})(window);
