// The dashboard against a real `smiled serve --demo` once its model is published: bins,
// tables, trade-off curves, samples and the gallery are drawn, with no console errors.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import path from 'node:path';
import { SmiledServer, launchBrowser, watchPage, screenshot, freePort, tempDir, getJson } from './lib/harness.mjs';

let server;
let browser;

before(async () => {
  const dir = tempDir('smiled-browser-dashboard-');
  server = new SmiledServer({ name: 'dashboard', db: path.join(dir, 'smiled.db'), port: await freePort() });
  await server.start();
  await server.ready();
  browser = await launchBrowser('dashboard');
});

after(async () => {
  if (browser) await browser.close();
  if (server) await server.stop();
});

test('dashboard: shows the demo model\'s bins, tables and curves without console errors', async () => {
  const model = (await getJson(server.base + '/v1/model')).body;
  const faces = (await getJson(server.base + '/v1/faces')).body.faces;
  assert.ok(Array.isArray(model.bins) && model.bins.length >= 2, 'the demo model has bins');
  const labels = model.bins.map((b) => b.label);

  const page = await browser.context.newPage();
  const problems = watchPage(page);
  await page.goto(server.base + '/dashboard/');
  await page.waitForSelector('body[data-state="ready"][data-model-version="' + model.version + '"]', { timeout: 60000 });

  // Figure 4: one point per rated face, used faces coloured by their bin.
  const rated = faces.filter((f) => Number.isFinite(f.mean));
  assert.equal(await page.locator('#faces-chart .face-point').count(), rated.length);
  for (const label of labels) {
    const used = faces.filter((f) => f.status === 'used' && f.bin === label).length;
    assert.equal(await page.locator('#faces-chart .face-point[data-bin="' + label + '"]').count(), used, 'faces in ' + label);
  }
  assert.deepEqual(await page.$$eval('#bin-legend > span', (s) => s.map((e) => e.textContent)), [...labels, 'pending / excluded']);

  // Tables: ANOVA with its F, every post-hoc pair, one row per bin.
  const anova = await page.$$eval('#anova-table tbody tr', (rows) => rows.map((r) => [...r.cells].map((c) => c.textContent)));
  assert.equal(anova[0][0], 'between bins');
  assert.equal(Number(anova[0][4]).toFixed(0), Number(model.anova.f).toFixed(0));
  assert.equal(await page.locator('#posthoc-table tbody tr').count(), model.posthoc.pairs.length);
  assert.equal(await page.locator('#bins-table tbody tr').count(), labels.length);

  // Figures 6–7: a precision curve per level.
  assert.equal(await page.locator('#tradeoff-charts figure').count(), labels.length);
  assert.equal(await page.locator('#tradeoff-charts .precision-line').count(), labels.length,
    await page.locator('#tradeoff-charts').innerText());
  // Samples in facial space (3 projections) and the gallery of rendered smiles.
  assert.equal(await page.locator('#samples-charts figure').count(), 3);
  assert.ok(await page.locator('#samples-charts .samples circle').count() > 0, 'sample points drawn');
  assert.equal(await page.locator('#gallery .gallery-row').count(), labels.length);
  const images = page.locator('#gallery img');
  assert.ok(await images.count() > 0, 'gallery images');
  await images.last().scrollIntoViewIfNeeded();
  await page.waitForFunction(() => [...document.querySelectorAll('#gallery img')].every((i) => i.complete && i.naturalWidth > 0), null, { timeout: 30000 });

  await screenshot(page, 'dashboard');
  assert.deepEqual(problems.pageErrors, []);
  assert.deepEqual(problems.console, []);
  assert.deepEqual(problems.badResponses, []);
  await page.close();
});

test('dashboard: follows a newly published model version', async (t) => {
  const page = await browser.context.newPage();
  const problems = watchPage(page);
  await page.goto(server.base + '/dashboard/');
  await page.waitForSelector('body[data-state="ready"][data-model-version]', { timeout: 60000 });
  const before = Number(await page.$eval('body', (b) => b.dataset.modelVersion));
  const r = await getJson(server.base + '/v1/model/retrain', { method: 'POST' });
  assert.ok(r.status >= 200 && r.status < 300, 'retrain → ' + r.status + ' ' + JSON.stringify(r.body));
  const now = (await getJson(server.base + '/v1/model')).body.version;
  if (now === before) {
    // Retraining unchanged data may keep the version; then there is nothing to follow.
    t.skip('retrain published no new version');
    await page.close();
    return;
  }
  await page.waitForSelector('body[data-state="ready"][data-model-version="' + now + '"]', { timeout: 30000 });
  assert.deepEqual(problems.pageErrors, []);
  assert.deepEqual(problems.console, []);
  await page.close();
});
