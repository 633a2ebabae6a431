// smiled web pages: shared helpers (no framework, no build step).
// - auth: an optional bearer token from ?token= (then kept in localStorage and removed from
//   the address bar) or from localStorage, sent as "Authorization: Bearer" on API calls;
// - api(): fetch + JSON, throwing ApiError with the problem+json details on failure;
// - svg(): builds SVG elements; fmt(): number formatting.
'use strict';

(function (global) {
  const TOKEN_KEY = 'smiled.token';

  function safeStorage() {
    try {
      const k = '__smiled_probe__';
      global.localStorage.setItem(k, k);
      global.localStorage.removeItem(k);
      return global.localStorage;
    } catch (e) {
      // Private mode or storage disabled: keep things in memory for this page's life.
      const mem = new Map();
      return {
        getItem: (k) => (mem.has(k) ? mem.get(k) : null),
        setItem: (k, v) => mem.set(k, String(v)),
        removeItem: (k) => mem.delete(k),
      };
    }
  }
  const storage = safeStorage();

  function initToken() {
    const url = new URL(global.location.href);
    const fromQuery = url.searchParams.get('token');
    if (fromQuery !== null) {
      if (fromQuery === '') storage.removeItem(TOKEN_KEY);
      else storage.setItem(TOKEN_KEY, fromQuery);
      url.searchParams.delete('token');
      global.history.replaceState(null, '', url.pathname + url.search + url.hash);
    }
    return storage.getItem(TOKEN_KEY) || '';
  }
  let token = initToken();

  class ApiError extends Error {
    constructor(status, problem, message) {
      super(message);
      this.name = 'ApiError';
      this.status = status;        // HTTP status, 0 for a network failure
      this.problem = problem || null;
      this.retryAfter = null;      // seconds of a Retry-After header, if any
    }
    get network() { return this.status === 0; }
  }

  // fetch() a JSON API. Resolves to {status, body, headers}; rejects with ApiError on a
  // network failure or a non-2xx answer. A 204 resolves with body null. A GET answered
  // 503 with Retry-After (server busy) is retried after that delay (at most 5 s), up to
  // options.retries times (default 4 for GET, 0 otherwise).
  async function api(path, options) {
    const retries = options && options.retries !== undefined
      ? options.retries : ((options && options.method && options.method !== 'GET') ? 0 : 4);
    for (let attempt = 0; ; ++attempt) {
      try {
        return await apiOnce(path, options);
      } catch (e) {
        const after = e.status === 503 && typeof e.retryAfter === 'number' ? e.retryAfter : null;
        if (after === null || attempt >= retries) throw e;
        await new Promise((resolve) => setTimeout(resolve, Math.min(after, 5) * 1000));
      }
    }
  }

  async function apiOnce(path, options) {
    const opts = Object.assign({ method: 'GET' }, options || {});
    delete opts.retries;
    const headers = new Headers(opts.headers || {});
    headers.set('Accept', 'application/json');
    if (token) headers.set('Authorization', 'Bearer ' + token);
    if (opts.json !== undefined) {
      headers.set('Content-Type', 'application/json');
      opts.body = JSON.stringify(opts.json);
      delete opts.json;
    }
    opts.headers = headers;
    opts.cache = 'no-store';
    let res;
    try {
      res = await fetch(path, opts);
    } catch (e) {
      throw new ApiError(0, null, 'network error: ' + (e && e.message ? e.message : e));
    }
    let body = null;
    const text = res.status === 204 ? '' : await res.text();
    if (text) {
      try { body = JSON.parse(text); } catch (e) { body = null; }
    }
    if (!res.ok) {
      const detail = body && (body.detail || body.title);
      const err = new ApiError(res.status, body, 'HTTP ' + res.status + (detail ? ': ' + detail : ''));
      const after = Number.parseInt(res.headers.get('Retry-After') || '', 10);
      err.retryAfter = Number.isFinite(after) && after >= 0 ? after : null;
      throw err;
    }
    return { status: res.status, body: body, headers: res.headers };
  }

  const SVG_NS = 'http://www.w3.org/2000/svg';
  // svg('circle', {cx: 1, cy: 2, r: 3}, [children]) → an SVG element.
  function svg(tag, attrs, children) {
    const el = document.createElementNS(SVG_NS, tag);
    for (const [k, v] of Object.entries(attrs || {})) {
      if (v !== undefined && v !== null) el.setAttribute(k, String(v));
    }
    for (const c of children || []) {
      if (c === null || c === undefined) continue;
      el.appendChild(typeof c === 'string' ? document.createTextNode(c) : c);
    }
    return el;
  }

  // el('td', {class: 'num'}, ['1.0']) → an HTML element (text children are escaped).
  function el(tag, attrs, children) {
    const e = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs || {})) {
      if (v === undefined || v === null || v === false) continue;
      if (k === 'class') e.className = v;
      else if (k === 'text') e.textContent = v;
      else e.setAttribute(k, v === true ? '' : String(v));
    }
    for (const c of children || []) {
      if (c === null || c === undefined) continue;
      e.appendChild(typeof c === 'string' || typeof c === 'number'
        ? document.createTextNode(String(c)) : c);
    }
    return e;
  }

  function fmt(x, digits) {
    if (x === null || x === undefined || Number.isNaN(x)) return '–';
    if (typeof x !== 'number') return String(x);
    const d = digits === undefined ? 3 : digits;
    if (x !== 0 && (Math.abs(x) < Math.pow(10, -d) || Math.abs(x) >= 1e6)) {
      return x.toExponential(Math.max(1, d - 1));
    }
    return x.toFixed(d);
  }

  // A p-value as text: exact small values in scientific notation, "< 1e-300" at underflow.
  function fmtP(p) {
    if (p === null || p === undefined) return '–';
    if (p === 0) return '< 1e-300';
    if (p < 1e-4) return p.toExponential(2);
    return p.toFixed(4);
  }

  // The image URL of a facial-space point (server/render/face_svg).
  function renderUrl(features, extra) {
    const q = new URLSearchParams({
      lip_corner_angle: String(features.lip_corner_angle),
      lip_corner_extension: String(features.lip_corner_extension),
      dental_show: String(features.dental_show),
    });
    for (const [k, v] of Object.entries(extra || {})) q.set(k, String(v));
    return '/v1/render.svg?' + q.toString();
  }

  global.Smiled = {
    storage: storage,
    api: api,
    ApiError: ApiError,
    svg: svg,
    el: el,
    fmt: fmt,
    fmtP: fmtP,
    renderUrl: renderUrl,
    get token() { return token; },
    setToken(t) {
      token = t || '';
      if (token) storage.setItem(TOKEN_KEY, token); else storage.removeItem(TOKEN_KEY);
    },
  };
})(window);
