// Issue 18 item 7: with no model the dashboard shows the reason at once (≤ 2 s), polls
// calmly (no retry storm, no request answered 503), logs no console error, and its banner
// does not double its words. Found at 1024×768; also saves a screenshot of it.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import path from 'node:path';
import { SmiledServer, launchBrowser, watchPage, screenshot, freePort, tempDir, sleep } from './lib/harness.mjs';

let server;
let browser;

before(async () => {
  const dir = tempDir('smiled-browser-dashboard-nomodel-');
  // No --demo: an empty database, so no model is ever published.
  server = new SmiledServer({ name: 'dashboard-nomodel', db: path.join(dir, 'smiled.db'), port: await freePort(), demo: false });
  await server.start();
  browser = await launchBrowser('dashboard-nomodel');
});

after(async () => {
  if (browser) await browser.close();
  if (server) await server.stop();
});

test('dashboard without a model: the reason within 2 s, calm polling, no console error', { timeout: 90000 }, async () => {
  const page = await browser.context.newPage();
  await page.setViewportSize({ width: 1024, height: 768 });
  const problems = watchPage(page);
  const api = [];
  page.on('request', (r) => { if (new URL(r.url()).pathname.startsWith('/v1/')) api.push({ t: Date.now(), path: new URL(r.url()).pathname }); });
  // Time from the start of the navigation (performance.now() in the page), as a user sees it.
  await page.goto(server.base + '/dashboard/', { waitUntil: 'commit' });
  const shown = await page.waitForFunction(() => {
    const b = document.getElementById('banner');
    return b && !b.classList.contains('hidden') && /No model published yet/.test(b.textContent) && performance.now();
  }, null, { timeout: 5000, polling: 'raf' });
  const shownAfter = Math.round(await shown.jsonValue());
  const text = await page.$eval('#banner', (b) => b.textContent);
  console.log('no-model banner after ' + shownAfter + ' ms: ' + JSON.stringify(text));
  assert.ok(shownAfter <= 2000, 'reason shown after ' + shownAfter + ' ms');
  assert.doesNotMatch(text, /no model.*no model/i, 'the banner does not double its words');
  assert.doesNotMatch(text, /published yet.*published yet/i);
  assert.match(text, /^No model published yet: \S/);
  assert.equal(await page.$eval('#model-meta', (e) => e.textContent), 'no model published yet');
  assert.equal(await page.$eval('#live-dot', (e) => e.className), 'dot warn');
  assert.doesNotMatch(await page.$eval('main', (m) => m.innerText), /Loading…/);

  // Calm polling: over 10 s about one poll every 4 s, never a burst.
  const start = Date.now();
  await sleep(10000);
  const polls = api.filter((r) => r.t >= start && r.path === '/v1/model/versions');
  console.log('polls of /v1/model/versions in 10 s: ' + polls.length + '; all API requests so far: ' + api.length);
  assert.ok(polls.length >= 1 && polls.length <= 4, polls.length + ' polls in 10 s');
  for (let i = 1; i < polls.length; i++) assert.ok(polls[i].t - polls[i - 1].t >= 3000, 'polls at least 3 s apart');
  assert.ok(api.length <= 12, api.length + ' API requests in about 11 s');

  assert.deepEqual(problems.badResponses, [], 'no request answered with an error (no 503 to log)');
  assert.deepEqual(problems.console, [], 'no console error');
  assert.deepEqual(problems.pageErrors, []);
  console.log('screenshot: ' + await screenshot(page, 'dashboard-nomodel-1024x768'));
  await page.close();
});
