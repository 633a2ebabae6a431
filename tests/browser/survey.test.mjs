// The survey page end to end against a real `smiled serve --demo`:
//  1. a participant rates a face and the response reaches the database;
//  2. a rating made while the server is down is kept in the browser's outbox and
//     delivered when the server is back on the same database and port.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import path from 'node:path';
import {
  SmiledServer, launchBrowser, watchPage, screenshot, freePort, tempDir, until, getJson, sqliteResponse, unexpectedConsole,
} from './lib/harness.mjs';

let server;
let browser;

before(async () => {
  const dir = tempDir('smiled-browser-survey-');
  server = new SmiledServer({ name: 'survey', db: path.join(dir, 'smiled.db'), port: await freePort() });
  await server.start();
  browser = await launchBrowser('survey');
});

after(async () => {
  if (browser) await browser.close();
  if (server) await server.stop();
});

// Waits for a face to be shown and returns its id.
async function shownFace(page) {
  await page.waitForFunction(() => {
    const img = document.getElementById('face-image');
    return img && img.dataset.faceId && img.complete && img.naturalWidth > 0 &&
      document.getElementById('face-waiting').classList.contains('hidden');
  }, null, { timeout: 30000 });
  return page.$eval('#face-image', (img) => img.dataset.faceId);
}

async function rate(page, quality, intent) {
  await page.click('#quality-buttons button[data-quality="' + quality + '"]');
  await page.click('#intent-buttons button[data-intent="' + intent + '"]');
  await page.click('#submit-rating');
}

async function faceN(id) {
  const r = await getJson(server.base + '/v1/faces/' + encodeURIComponent(id));
  assert.equal(r.status, 200, 'GET /v1/faces/' + id + ' → ' + r.status + ' ' + JSON.stringify(r.body));
  return r.body.n;
}

// Records the ids of response items the page POSTs.
function recordPosts(page) {
  const posted = [];
  page.on('request', (req) => {
    if (req.method() === 'POST' && new URL(req.url()).pathname === '/v1/responses') {
      try {
        for (const r of req.postDataJSON().responses) posted.push(r);
      } catch (e) { /* not JSON: the server will say so */ }
    }
  });
  return posted;
}

test('survey: a typed participant rates a face and the response is stored', async () => {
  const page = await browser.context.newPage();
  const problems = watchPage(page);
  const posted = recordPosts(page);
  await page.goto(server.base + '/survey/');
  await page.fill('#participant-input', 'browser-p1');
  await screenshot(page, 'survey-participant');
  await page.click('#participant-start');
  const faceId = await shownFace(page);
  // The scale and intents are the configured defaults (1..7, 8 intents), as large buttons.
  assert.equal(await page.locator('#quality-buttons button').count(), 7);
  assert.equal(await page.locator('#intent-buttons button').count(), 8);
  const box = await page.locator('#quality-buttons button').first().boundingBox();
  assert.ok(box.height >= 56 && box.width >= 44, 'touch target ' + JSON.stringify(box));
  const n0 = await faceN(faceId);
  await screenshot(page, 'survey-face');
  await rate(page, 6, 'happy');
  await page.waitForSelector('#queue-text[data-queued="0"]');
  await until('the rating to be delivered', () => posted.length === 1, 10000);
  const sent = posted[0];
  assert.match(sent.id, /^[0-9a-f]{8}-[0-9a-f]{4}-4[0-9a-f]{3}-[89ab][0-9a-f]{3}-[0-9a-f]{12}$/);
  assert.deepEqual({ face_id: sent.face_id, participant_id: sent.participant_id, quality: sent.quality, intent: sent.intent },
    { face_id: faceId, participant_id: 'browser-p1', quality: 6, intent: 'happy' });
  assert.ok(!Number.isNaN(Date.parse(sent.created_at)), 'created_at ' + sent.created_at);
  // In the database: the face's aggregate counts it, and the row is there.
  await until('face ' + faceId + ' n to grow', async () => (await faceN(faceId)) === n0 + 1, 10000);
  const rows = sqliteResponse(server.db, sent.id);
  if (rows !== null) {
    assert.equal(rows.length, 1);
    assert.equal(rows[0].face_id, faceId);
    assert.equal(rows[0].quality, 6);
    assert.equal(rows[0].intent, 'happy');
  }
  // The next face is another one (the participant has rated this one).
  const next = await shownFace(page);
  assert.notEqual(next, faceId);
  await screenshot(page, 'survey-next-face');
  assert.deepEqual(problems.pageErrors, []);
  assert.deepEqual(unexpectedConsole(problems), []);
  await page.close();
});

test('survey: a rating made while the server is down is delivered when it is back', async () => {
  const page = await browser.context.newPage();
  const problems = watchPage(page);
  const posted = recordPosts(page);
  await page.goto(server.base + '/survey/');
  // A fresh tablet: the first test left its participant in this context's storage.
  await page.evaluate(() => localStorage.clear());
  await page.reload();
  await page.click('#participant-anonymous');
  const faceId = await shownFace(page);
  const participant = await page.$eval('#who-id', (e) => e.textContent);
  assert.match(participant, /^anon-/);
  // Kept in the browser: a reload keeps the anonymous id.
  await page.reload();
  assert.equal(await shownFace(page), faceId);
  assert.equal(await page.$eval('#who-id', (e) => e.textContent), participant);
  const n0 = await faceN(faceId);

  await server.stop();
  await rate(page, 3, 'neutral');
  await page.waitForSelector('#queue-text[data-queued="1"]', { timeout: 15000 });
  await page.waitForFunction(() => document.getElementById('status-dot').classList.contains('bad'), null, { timeout: 15000 });
  const queued = await page.evaluate(() => JSON.parse(localStorage.getItem('smiled.survey.outbox.v1')));
  assert.equal(queued.length, 1);
  assert.equal(queued[0].face_id, faceId);
  await screenshot(page, 'survey-offline-queued');

  await server.start();
  await page.waitForSelector('#queue-text[data-queued="0"]', { timeout: 30000 });
  await until('face ' + faceId + ' n to grow', async () => (await faceN(faceId)) === n0 + 1, 15000);
  const delivered = posted.filter((r) => r.id === queued[0].id);
  assert.ok(delivered.length >= 1, 'the queued id was posted');
  const rows = sqliteResponse(server.db, queued[0].id);
  if (rows !== null) assert.equal(rows.length, 1);
  const next = await shownFace(page);
  assert.notEqual(next, faceId);
  await screenshot(page, 'survey-back-online');
  assert.deepEqual(problems.pageErrors, []);
  // Console errors here are the expected failed fetches while the server was down.
  assert.deepEqual(unexpectedConsole(problems, /^Failed to load resource: net::ERR_/), []);
  await page.close();
});
