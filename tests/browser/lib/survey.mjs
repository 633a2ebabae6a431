// Helpers of the survey's browser tests (survey*.test.mjs): waiting for a face to be shown,
// rating it, reading where things are on screen, and axe-core scans.
import assert from 'node:assert/strict';
import fs from 'node:fs';
import path from 'node:path';
import { getJson } from './harness.mjs';

// Waits for a face to be shown (painted, input open) and returns its id.
export async function shownFace(page, timeout = 30000) {
  await page.waitForFunction(() => {
    const img = document.getElementById('face-image');
    return img && img.dataset.faceId && img.complete && img.naturalWidth > 0 &&
      document.getElementById('face-waiting').classList.contains('hidden') &&
      document.getElementById('rating-form').dataset.input === 'open';
  }, null, { timeout });
  return page.$eval('#face-image', (img) => img.dataset.faceId);
}

export async function rate(page, quality, intent) {
  await page.click('#quality-buttons button[data-quality="' + quality + '"]');
  await page.click('#intent-buttons button[data-intent="' + intent + '"]');
  await page.click('#submit-rating');
}

// A fresh tablet for `participant` (nothing stored from earlier tests), optionally with
// extra URL parameters ("&prefetch=0").
export async function freshParticipant(page, base, participant, extra = '') {
  await page.goto(base + '/survey/');
  await page.evaluate(() => localStorage.clear());
  await page.goto(base + '/survey/?participant_id=' + encodeURIComponent(participant) + extra);
}

// The viewport-relative boxes of the elements named by `selectors` (null when not rendered).
export async function boxes(page, selectors) {
  return page.evaluate((sels) => {
    const out = {};
    for (const [name, sel] of Object.entries(sels)) {
      const e = document.querySelector(sel);
      const r = e && e.getClientRects().length ? e.getBoundingClientRect() : null;
      out[name] = r ? { x: r.x, y: r.y, width: r.width, height: r.height, bottom: r.bottom, right: r.right } : null;
    }
    return out;
  }, selectors);
}

// Asserts that each box lies wholly inside the viewport.
export function assertInViewport(all, viewport, what) {
  for (const [name, b] of Object.entries(all)) {
    assert.ok(b, what + ': ' + name + ' is not rendered');
    assert.ok(b.y >= -0.5 && b.x >= -0.5 && b.bottom <= viewport.height + 0.5 && b.right <= viewport.width + 0.5,
      what + ': ' + name + ' ' + JSON.stringify(b) + ' is not inside the ' + viewport.width + '×' + viewport.height + ' viewport');
  }
}

// The drawn size of the face: the image box scaled by object-fit: contain.
export async function drawnFace(page) {
  return page.$eval('#face-image', (img) => {
    const r = img.getBoundingClientRect();
    const s = Math.min(r.width / img.naturalWidth, r.height / img.naturalHeight);
    return { width: Math.round(img.naturalWidth * s), height: Math.round(img.naturalHeight * s) };
  });
}

// Sum of n over every face, from the API.
export async function totalRatings(base) {
  const r = await getJson(base + '/v1/faces');
  assert.equal(r.status, 200, 'GET /v1/faces → ' + r.status);
  return r.body.faces.reduce((sum, f) => sum + f.n, 0);
}

// ---- axe-core ---------------------------------------------------------------------------
function axeSource() {
  const dirs = [process.env.SMILED_BROWSER_NODE_MODULES, path.resolve(path.dirname(new URL(import.meta.url).pathname), '..', 'node_modules')].filter(Boolean);
  for (const dir of dirs) {
    const file = path.join(dir, 'axe-core', 'axe.min.js');
    if (fs.existsSync(file)) return file;
  }
  throw new Error('axe-core is not installed (browser.setup runs npm ci); looked in ' + dirs.join(', '));
}

// Injects axe-core (from node_modules) with page.addScriptTag. The page's CSP allows only
// its own origin's scripts, so the file is served at a same-origin URL by page.route.
export async function injectAxe(page, base) {
  const file = axeSource();
  await page.route(base + '/__axe/axe.min.js', (route) => route.fulfill({
    status: 200, contentType: 'text/javascript; charset=utf-8', body: fs.readFileSync(file, 'utf8'),
  }));
  await page.addScriptTag({ url: base + '/__axe/axe.min.js' });
  await page.waitForFunction(() => typeof window.axe === 'object' && typeof window.axe.run === 'function');
}

// Runs axe (WCAG 2.0/2.1 A and AA rules) on the page; returns {version, counts by impact,
// violations [{id, impact, help, nodes, targets}]}.
export async function runAxe(page) {
  return page.evaluate(async () => {
    const r = await window.axe.run(document, { runOnly: { type: 'tag', values: ['wcag2a', 'wcag2aa', 'wcag21a', 'wcag21aa', 'best-practice'] } });
    const counts = { critical: 0, serious: 0, moderate: 0, minor: 0 };
    for (const v of r.violations) counts[v.impact] = (counts[v.impact] || 0) + v.nodes.length;
    return {
      version: window.axe.version,
      counts,
      passes: r.passes.length,
      passed: r.passes.map((p) => p.id),
      violations: r.violations.map((v) => ({ id: v.id, impact: v.impact, help: v.help, nodes: v.nodes.length, targets: v.nodes.slice(0, 3).map((n) => n.target.join(' ')) })),
    };
  });
}

// Taps "retry now" if the status bar still offers it. The page's own retry timer may have
// started sending already (the button then hides itself), so a click that waited for the
// button would wait for nothing.
export async function retryNowIfOffered(page) {
  await page.evaluate(() => {
    const retry = document.getElementById('retry-now');
    if (!retry.classList.contains('hidden')) retry.click();
  });
}
