// The survey offline (issue 18, item 3), on a landscape tablet: with the server gone, a
// participant rates 10 faces from the page's prefetched queue, with a reload after the 5th
// and another after the 10th (the service worker serves the page), and once the server is
// back all 10 ratings are stored, once each (checked through the API and in the database).
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import path from 'node:path';
import {
  SmiledServer, launchBrowser, watchPage, screenshot, freePort, tempDir, until, getJson, sqliteResponse,
} from './lib/harness.mjs';
import { shownFace, rate, freshParticipant, totalRatings, retryNowIfOffered } from './lib/survey.mjs';

let server;
let browser;

before(async () => {
  const dir = tempDir('smiled-browser-survey-offline-');
  server = new SmiledServer({ name: 'survey-offline', db: path.join(dir, 'smiled.db'), port: await freePort() });
  await server.start();
  browser = await launchBrowser('survey-offline');
});

after(async () => {
  if (browser) await browser.close();
  if (server) await server.stop();
});

test('survey next: count=N lists the participant\'s next faces in a stable order', { timeout: 30000 }, async () => {
  const one = await getJson(server.base + '/v1/survey/next?participant_id=api-p&tablet_id=t0');
  assert.equal(one.status, 200);
  assert.equal(one.body.faces.length, 1);
  assert.deepEqual(one.body.face, one.body.faces[0]);
  const many = await getJson(server.base + '/v1/survey/next?participant_id=api-p&count=12&tablet_id=t0');
  assert.equal(many.status, 200);
  assert.equal(many.body.faces.length, 12);
  assert.equal(new Set(many.body.faces.map((f) => f.id)).size, 12, 'distinct faces');
  assert.equal(many.body.faces[0].id, one.body.face.id, 'the first is the one count=1 gives');
  // A hand-out is leased to its tablet (issue 15): the same tablet asking again gets the
  // same faces; another tablet of the participant gets none of them.
  const mine = await getJson(server.base + '/v1/survey/next?participant_id=api-q&count=12&tablet_id=t1');
  const again = await getJson(server.base + '/v1/survey/next?participant_id=api-q&count=12&tablet_id=t1');
  assert.deepEqual(again.body.faces.map((f) => f.id), mine.body.faces.map((f) => f.id), 'deterministic');
  const other = await getJson(server.base + '/v1/survey/next?participant_id=api-q&count=12&tablet_id=t2');
  const held = new Set(mine.body.faces.map((f) => f.id));
  assert.equal(other.body.faces.filter((f) => held.has(f.id)).length, 0, 'another tablet: other faces');
  for (const bad of ['0', '51', 'x', '']) {
    const r = await getJson(server.base + '/v1/survey/next?participant_id=api-p&count=' + bad);
    assert.equal(r.status, 422, 'count=' + bad);
    assert.equal(r.body.errors[0].path, 'query.count');
  }
});

test('survey offline: the service worker is served at the survey\'s scope', { timeout: 20000 }, async () => {
  const res = await fetch(server.base + '/survey/sw.js');
  assert.equal(res.status, 200);
  assert.match(res.headers.get('content-type'), /^text\/javascript/);
  assert.match(await res.text(), /caches\.open/);
});

test('survey offline: 10 ratings offline, a reload offline, then online: 10 rows', { timeout: 90000 }, async () => {
  const page = await browser.context.newPage();
  const problems = watchPage(page);
  await page.setViewportSize({ width: 1024, height: 768 });
  const participant = 'offline-ten';
  await freshParticipant(page, server.base, participant);
  await shownFace(page);
  // The service worker is active with the app shell cached (a reload, even of a page it
  // does not control yet, goes through it), and the page holds its queue of faces with
  // their drawings, before the network goes away.
  await page.waitForFunction(async () => {
    const r = await navigator.serviceWorker.getRegistration();
    if (!r || !r.active || r.active.state !== 'activated') return false;
    const keys = await (await caches.open('smiled-survey-shell-v1')).keys();
    return ['/survey/', '/survey/survey.js', '/survey/survey.css', '/common/smiled.js', '/common/base.css']
      .every((p) => keys.some((k) => new URL(k.url).pathname === p));
  }, null, { timeout: 15000, polling: 200 });
  await page.waitForFunction((p) => {
    const q = JSON.parse(localStorage.getItem('smiled.survey.faces.v1.' + p) || '[]');
    return q.length >= 12 && q.every((f) => typeof f.svg === 'string' && f.svg.startsWith('<'));
  }, participant, { timeout: 20000 });
  const total0 = await totalRatings(server.base);

  await server.stop();
  const rated = [];
  for (let i = 0; i < 10; i++) {
    if (i === 5) {
      // Half way: the page is reloaded with the server gone.
      await page.reload();
      assert.equal(await page.$eval('#who-id', (e) => e.textContent), participant, 'the participant survives the reload');
    }
    const face = await shownFace(page, 15000);
    assert.ok(!rated.includes(face), 'face ' + face + ' is offered once');
    rated.push(face);
    await rate(page, 1 + (i % 7), i % 2 ? 'happy' : 'neutral');
  }
  await shownFace(page, 15000);  // an 11th face is there, still offline
  await page.waitForSelector('#queue-text[data-queued="10"]', { timeout: 15000 });
  // After the 10 ratings, another reload offline: the page, the queue and the 10 ratings
  // are all still there.
  await page.reload();
  const eleventh = await shownFace(page, 15000);
  assert.ok(!rated.includes(eleventh), 'after the reload, a face not rated yet: ' + eleventh);
  await page.waitForSelector('#queue-text[data-queued="10"]', { timeout: 15000 });
  await page.waitForFunction(() => document.getElementById('status-dot').classList.contains('bad'), null, { timeout: 15000 });
  assert.ok(await page.$eval('#status-dot', (d) => d.classList.contains('bad')), 'the page says it is offline');
  const queued = await page.evaluate(() => JSON.parse(localStorage.getItem('smiled.survey.outbox.v1')));
  assert.deepEqual(queued.map((r) => r.face_id), rated);
  console.log('offline: ' + await screenshot(page, 'survey-offline-10-queued'));

  await server.start();
  await retryNowIfOffered(page);
  await page.waitForSelector('#queue-text[data-queued="0"]', { timeout: 30000 });
  await until('10 more ratings through the API', async () => (await totalRatings(server.base)) === total0 + 10, 15000);
  for (const r of queued) {
    const rows = sqliteResponse(server.db, r.id);
    assert.equal(rows.length, 1, 'one row for ' + r.id);
    assert.deepEqual([rows[0].face_id, rows[0].participant_id, rows[0].quality, rows[0].intent], [r.face_id, participant, r.quality, r.intent]);
  }
  // The server agrees that these faces are rated: none is offered again.
  const next = await getJson(server.base + '/v1/survey/next?participant_id=' + participant + '&count=50');
  assert.equal(next.status, 200);
  assert.deepEqual(next.body.faces.filter((f) => rated.includes(f.id)), []);
  console.log('back online: ' + await screenshot(page, 'survey-offline-back-online'));
  assert.deepEqual(problems.pageErrors, []);
  await page.close();
});
