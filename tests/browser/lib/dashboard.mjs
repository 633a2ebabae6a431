// Helpers of the dashboard browser tests: axe-core scans and layout measurements.
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const here = path.dirname(fileURLToPath(import.meta.url));

function axeFile() {
  const dirs = [process.env.SMILED_BROWSER_NODE_MODULES, path.resolve(here, '..', 'node_modules')].filter(Boolean);
  for (const dir of dirs) {
    const file = path.join(dir, 'axe-core', 'axe.min.js');
    if (fs.existsSync(file)) return file;
  }
  throw new Error('axe-core is not installed (browser.setup runs npm ci); looked in ' + dirs.join(', '));
}

// Injects axe-core from node_modules, served at a same-origin URL through page.route (the
// pages' Content-Security-Policy allows only their own origin's scripts).
export async function injectAxe(page, base) {
  const source = fs.readFileSync(axeFile(), 'utf8');
  await page.route(base + '/__axe/axe.min.js', (route) => route.fulfill({
    status: 200, contentType: 'text/javascript; charset=utf-8', body: source,
  }));
  await page.addScriptTag({ url: base + '/__axe/axe.min.js' });
  await page.waitForFunction(() => typeof window.axe === 'object' && typeof window.axe.run === 'function');
}

// WCAG 2.0/2.1 A and AA plus best practices; counts of violating nodes by impact.
export async function runAxe(page) {
  return page.evaluate(async () => {
    const r = await window.axe.run(document, { runOnly: { type: 'tag', values: ['wcag2a', 'wcag2aa', 'wcag21a', 'wcag21aa', 'best-practice'] } });
    const counts = { critical: 0, serious: 0, moderate: 0, minor: 0 };
    for (const v of r.violations) counts[v.impact] = (counts[v.impact] || 0) + v.nodes.length;
    return {
      version: window.axe.version, counts, passes: r.passes.length,
      violations: r.violations.map((v) => ({ id: v.id, impact: v.impact, help: v.help, nodes: v.nodes.length, targets: v.nodes.slice(0, 3).map((n) => n.target.join(' ')) })),
    };
  });
}

// The smallest rendered font size (px) of any SVG text in the page's charts: the computed
// font size times the SVG's scale (its rendered width over its viewBox width).
export async function smallestChartText(page) {
  return page.evaluate(() => {
    let min = Infinity;
    let where = '';
    for (const t of document.querySelectorAll('main svg text')) {
      const svg = t.ownerSVGElement;
      if (!svg || !t.textContent.trim() || svg.getBoundingClientRect().width === 0) continue;
      const vb = svg.viewBox && svg.viewBox.baseVal;
      const scale = vb && vb.width ? svg.getBoundingClientRect().width / vb.width : 1;
      const px = parseFloat(getComputedStyle(t).fontSize) * scale;
      if (px < min) { min = px; where = t.textContent + ' in ' + (svg.getAttribute('aria-label') || svg.closest('[id]').id); }
    }
    return { px: min, where };
  });
}

// Table cells with a number that wraps onto two lines.
export async function wrappedNumbers(page) {
  return page.evaluate(() => {
    const out = [];
    for (const td of document.querySelectorAll('main td.num')) {
      if (!td.textContent.trim()) continue;
      const range = document.createRange();
      range.selectNodeContents(td);
      const lines = new Set([...range.getClientRects()].map((r) => Math.round(r.top)));
      if (lines.size > 1) out.push(td.textContent);
    }
    return out;
  });
}
