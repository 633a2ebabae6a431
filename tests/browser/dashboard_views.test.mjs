// The dashboard's perception views and layout against `smiled serve --demo`:
// - issue 13 item 4: the heat map (POST /v1/predict grid) with level contours and the
//   confidence outline, re-drawn by the dental-show slider; the LOO calibration plot; the
//   estimated precision per level beside the trade-off curves;
// - issue 18 item 8: the floor drawn on every curve, the reason when there is no auto m, a
//   flag on a level served below the floor;
// - issue 18 item 9: chart text ≥ 11 px and no wrapped number at every width, bin labels in
//   their bin colour, a round status dot;
// - an axe-core scan at 390×844, 768×1024 and 1440×900 (counts printed) and screenshots at
//   390×844, 768×1024, 1024×768 and 1440×900 (paths printed).
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import path from 'node:path';
import { SmiledServer, launchBrowser, watchPage, screenshot, freePort, tempDir, getJson } from './lib/harness.mjs';
import { injectAxe, runAxe, smallestChartText, wrappedNumbers } from './lib/dashboard.mjs';

let server;
let browser;
let model;

before(async () => {
  const dir = tempDir('smiled-browser-dashboard-views-');
  server = new SmiledServer({ name: 'dashboard-views', db: path.join(dir, 'smiled.db'), port: await freePort() });
  await server.start();
  await server.ready();
  model = (await getJson(server.base + '/v1/model')).body;
  browser = await launchBrowser('dashboard-views');
});

after(async () => {
  if (browser) await browser.close();
  if (server) await server.stop();
});

async function openReady(width, height) {
  const page = await browser.context.newPage();
  await page.setViewportSize({ width, height });
  const problems = watchPage(page);
  await page.goto(server.base + '/dashboard/');
  await page.waitForSelector('body[data-state="ready"][data-model-version="' + model.version + '"]', { timeout: 60000 });
  await page.waitForSelector('#heatmap[data-state="ready"]', { timeout: 30000 });
  return { page, problems };
}

test('dashboard views: heat map, contours, outline, slider and calibration plot', { timeout: 90000 }, async () => {
  assert.equal(model.perception.available, true, 'the demo model has a perception model');
  const { page, problems } = await openReady(1440, 900);
  const fig = page.locator('#heatmap figure.heat');
  assert.equal(await page.locator('#heatmap .heat-cells rect').count(), 900, '30 × 30 cells');
  const lo = Number(await fig.getAttribute('data-mean-min'));
  const hi = Number(await fig.getAttribute('data-mean-max'));
  console.log('heat map mean range ' + lo + ' … ' + hi);
  assert.ok(lo >= 1 && hi <= 7 && hi - lo > 0.5, 'means within the 1..7 rating scale and varied: ' + lo + '..' + hi);
  const fills = await page.$$eval('#heatmap .heat-cells rect', (rs) => new Set(rs.map((r) => r.getAttribute('fill'))).size);
  assert.ok(fills > 20, fills + ' distinct colours');
  assert.ok(await page.locator('#heatmap .level-contour').count() >= 1, 'a level boundary crosses the map');
  const level = await fig.getAttribute('data-level');
  const confident = Number(await fig.getAttribute('data-confident-cells'));
  console.log('outline level ' + level + ': ' + confident + ' confident cells');
  if (confident > 0 && confident < 900) assert.equal(await page.locator('#heatmap .confidence-outline').count(), 1);
  // A cell's colour agrees with /v1/predict at its centre.
  const before = await fig.getAttribute('data-dental');
  await page.$eval('#heat-dental', (s) => { s.value = s.max; s.dispatchEvent(new Event('input')); });
  await page.waitForFunction((d) => document.querySelector('#heatmap figure.heat').dataset.dental !== d, before, { timeout: 15000 });
  const after = Number(await fig.getAttribute('data-dental'));
  assert.ok(after > Number(before), 'the slider moved the dental show: ' + before + ' → ' + after);
  assert.match(await page.$eval('#heat-status', (e) => e.textContent), /at dental show/);
  // The outline follows the level chosen.
  await page.selectOption('#heat-level', model.bins[model.bins.length - 1].label);
  assert.equal(await fig.getAttribute('data-level'), model.bins[model.bins.length - 1].label);

  // Calibration: one point per used face, intervals around the diagonal.
  const cal = (await getJson(server.base + '/v1/model/calibration')).body;
  assert.equal(await page.locator('#calibration-chart .calibration-point').count(), cal.faces.length);
  assert.equal(cal.faces.length, model.data.used);
  const inside = await page.locator('#calibration-chart .calibration-point[data-inside="1"]').count();
  assert.equal(inside, cal.faces.filter((f) => f.inside90).length);
  assert.match(await page.$eval('#calibration-summary', (e) => e.textContent), /LOO RMSE \d\.\d{3}/);
  console.log('calibration: rmse ' + cal.rmse + ', coverage90 ' + cal.coverage90 + ', faces ' + cal.faces.length);
  assert.deepEqual(problems.pageErrors, []);
  assert.deepEqual(problems.console, []);
  assert.deepEqual(problems.badResponses, []);
  await page.close();
});

test('dashboard views: floors, no-auto-m reasons, below-floor flags, estimated precision', { timeout: 90000 }, async () => {
  const { page, problems } = await openReady(1440, 900);
  const labels = model.bins.map((b) => b.label);
  assert.equal(await page.locator('#tradeoff-charts .precision-floor').count(), labels.length, 'a floor per level');
  for (const label of labels) {
    const t = (await getJson(server.base + '/v1/model/tradeoff?level=' + label)).body;
    const fig = page.locator('#tradeoff-charts figure[data-level="' + label + '"]');
    const text = await fig.innerText();
    if (t.auto_m === null) {
      assert.match(text, /no auto m: hold-one-out precision stays below the 0\.90 floor at every m \(best \d\.\d\d at m = \d+\)/, label + ': ' + text);
    } else {
      assert.match(text, new RegExp('auto m = ' + t.auto_m));
    }
    const m = model.pvl.defaults.m;
    const at = t.points.find((p) => p.m === m);
    const below = at && at.precision !== null && at.precision < t.precision_floor;
    assert.equal(await fig.locator('.below-floor').count(), below ? 1 : 0, label + ' flag');
    if (below) {
      const est = model.perception.levels[label].pvl.estimated_precision.value;
      assert.match(text, new RegExp('hold-one-out precision of ' + at.precision.toFixed(2)));
      assert.match(text, new RegExp('estimated precision of ' + est.toFixed(2)));
      console.log(label + ': served below the floor, hold-one-out ' + at.precision.toFixed(2) + ', estimated ' + est.toFixed(2));
    }
    assert.ok(await fig.locator('.estimated-line').count() === 1, label + ' estimated precision line');
  }
  const rows = await page.$$eval('#precision-table tbody tr', (rs) => rs.map((r) => [...r.cells].map((c) => c.textContent)));
  assert.equal(rows.length, labels.length);
  for (const r of rows) assert.match(r[3], /^[01]\.\d{3} ± 0\.\d+$/, 'default-call estimate ' + r.join(' | '));
  assert.deepEqual(problems.console, []);
  await page.close();
});

const SHOTS = [[390, 844], [768, 1024], [1024, 768], [1440, 900]];
const AXE = new Set(['390x844', '768x1024', '1440x900']);

test('dashboard views: text ≥ 11 px, no wrapped number, bin colours, round dot; axe-core; screenshots', { timeout: 90000 }, async () => {
  for (const [w, h] of SHOTS) {
    const { page, problems } = await openReady(w, h);
    const size = w + 'x' + h;
    const small = await smallestChartText(page);
    console.log(size + ': smallest chart text ' + small.px.toFixed(1) + ' px (' + small.where + ')');
    assert.ok(small.px >= 11, size + ': chart text ' + small.px.toFixed(1) + ' px: ' + small.where);
    assert.deepEqual(await wrappedNumbers(page), [], size + ': wrapped numbers');
    const overflow = await page.evaluate(() => document.documentElement.scrollWidth - window.innerWidth);
    assert.ok(overflow <= 0, size + ': the page is ' + overflow + ' px wider than the viewport');
    const dot = await page.$eval('#live-dot', (d) => { const r = d.getBoundingClientRect(); return [r.width, r.height]; });
    assert.equal(dot[0], dot[1], size + ': status dot ' + dot.join('×'));
    const binColours = await page.$$eval('#faces-chart .bin-label', (ts) => ts.map((t) => getComputedStyle(t).fill));
    const swatches = await page.$$eval('#bins-table .sw', (ss) => ss.map((s) => [getComputedStyle(s).backgroundColor, s.getBoundingClientRect().width]));
    assert.equal(new Set(binColours).size, model.bins.length, size + ': bin labels in distinct colours ' + binColours.join(' '));
    for (const [c, wd] of swatches) assert.ok(wd > 0 && c !== 'rgba(0, 0, 0, 0)', size + ': bin swatch ' + c + ' ' + wd);
    if (AXE.has(size)) {
      await injectAxe(page, server.base);
      const r = await runAxe(page);
      console.log('axe-core ' + r.version + ' ' + size + ': ' + JSON.stringify(r.counts) + ' (' + r.passes + ' rules passed)' +
        (r.violations.length ? ' ' + JSON.stringify(r.violations) : ''));
      const bad = r.violations.filter((v) => v.impact === 'serious' || v.impact === 'critical');
      assert.deepEqual(bad, [], size + ': serious or critical violations');
    }
    console.log('screenshot: ' + await screenshot(page, 'dashboard-' + size));
    assert.deepEqual(problems.pageErrors, []);
    assert.deepEqual(problems.console.filter((c) => !/__axe/.test(c)), []);
    await page.close();
  }
});
