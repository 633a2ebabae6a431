// The survey page end to end against a real `smiled serve --demo`:
//  1. a participant rates a face and the response reaches the database;
//  2. a rating made while the server is down is kept in the browser's outbox and
//     delivered when the server is back on the same database and port;
//  3. taps between two faces (the next face or its image still loading, or the network
//     down) never carry over: each new face starts with nothing selected and Next disabled,
//     and every rating carries how long its face was shown (`shown_ms`).
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import path from 'node:path';
import {
  SmiledServer, launchBrowser, watchPage, screenshot, freePort, tempDir, until, getJson, sqliteResponse, unexpectedConsole,
} from './lib/harness.mjs';
import { retryNowIfOffered } from './lib/survey.mjs';

let server;
let browser;

before(async () => {
  const dir = tempDir('smiled-browser-survey-');
  // The adaptive policy (not the default, see DESIGN §12 in server/config.h) for the
  // adaptive stimulus test; the other tests here hold under both policies.
  server = new SmiledServer({ name: 'survey', db: path.join(dir, 'smiled.db'), port: await freePort(),
                              args: ['--survey-policy', 'adaptive'] });
  await server.start();
  browser = await launchBrowser('survey');
});

after(async () => {
  if (browser) await browser.close();
  if (server) await server.stop();
});

// Waits for a face to be shown (painted, input open) and returns its id.
async function shownFace(page) {
  await page.waitForFunction(() => {
    const img = document.getElementById('face-image');
    return img && img.dataset.faceId && img.complete && img.naturalWidth > 0 &&
      document.getElementById('face-waiting').classList.contains('hidden') &&
      document.getElementById('rating-form').dataset.input === 'open';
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

test('survey: a typed participant rates a face and the response is stored', async () => {
  const page = await browser.context.newPage();
  const problems = watchPage(page);
  const net = await routeSurvey(page);
  const { posted } = net;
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
  await assertAccepted(net);
  assertStored(sent, { face_id: faceId, participant_id: 'browser-p1', quality: 6, intent: 'happy' });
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
  const net = await routeSurvey(page);
  const { posted } = net;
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
  await assertAccepted(net);
  assertStored(queued[0], { face_id: faceId, participant_id: participant, quality: 3, intent: 'neutral' });
  const next = await shownFace(page);
  assert.notEqual(next, faceId);
  await screenshot(page, 'survey-back-online');
  assert.deepEqual(problems.pageErrors, []);
  // Console errors here are the expected failed fetches while the server was down.
  assert.deepEqual(unexpectedConsole(problems, /^Failed to load resource: net::ERR_/), []);
  await page.close();
});

// What the page shows as chosen, and whether it would take a submit.
async function choices(page) {
  return page.evaluate(() => ({
    checked: Array.from(document.querySelectorAll('#quality-buttons button, #intent-buttons button'))
      .filter((b) => b.getAttribute('aria-checked') === 'true').map((b) => b.textContent),
    nextDisabled: document.getElementById('submit-rating').disabled,
  }));
}

// Taps as a participant would, without waiting for the control to be enabled: a tap on a
// disabled button does nothing, as on a tablet.
async function tapNow(page, selector) {
  await page.click(selector, { force: true, timeout: 2000 });
}
async function tapRatingNow(page, quality, intent) {
  await tapNow(page, '#quality-buttons button[data-quality="' + quality + '"]');
  await tapNow(page, '#intent-buttons button[data-intent="' + intent + '"]');
  await tapNow(page, '#submit-rating');
}

// Routes the survey's API calls. `net.offline` makes them fail as with no network;
// `net.hold` holds /v1/survey/next and the face images back until `net.release()` (each
// held request is announced: `await net.held(kind)`). Every POST /v1/responses item the
// page sends is recorded in `net.posted`, and every answer to it in `net.answers` (status
// and body; `net.pending` counts those not answered yet): the tests require all answers
// to be 2xx.
async function routeSurvey(page) {
  const waiters = [];
  let gate = null;
  const net = {
    offline: false, posted: [], answers: [], pending: 0, heldKinds: [],
    get hold() { return gate !== null; },
    set hold(on) {
      if (on && !gate) { let open; gate = new Promise((r) => { open = r; }); gate.open = open; }
      if (!on && gate) { gate.open(); gate = null; }
    },
    release() { net.hold = false; },
    held(kind, timeoutMs = 10000) {
      if (net.heldKinds.includes(kind)) return Promise.resolve(true);
      return new Promise((resolve) => {
        const w = { kind, resolve };
        waiters.push(w);
        setTimeout(() => resolve(false), timeoutMs);
      });
    },
  };
  await page.route(/\/v1\/(survey\/next|render\.svg|faces\/[^/]+\.svg|responses)/, async (route) => {
    const req = route.request();
    if (net.offline) return route.abort('internetdisconnected');
    const p = new URL(req.url()).pathname;
    if (p !== '/v1/responses') {
      if (gate) {
        const kind = p === '/v1/survey/next' ? 'next' : 'image';
        net.heldKinds.push(kind);
        for (const w of waiters.splice(0)) (w.kind === kind ? w.resolve(true) : waiters.push(w));
        await gate;
      }
      return route.continue();
    }
    if (req.method() !== 'POST') return route.continue();
    net.posted.push(...req.postDataJSON().responses);
    net.pending++;
    let res;
    let text;
    try {
      res = await route.fetch();
      text = await res.text();
    } catch (e) {
      return route.abort('connectionrefused');  // the server is down
    } finally {
      net.pending--;
    }
    net.answers.push({ status: res.status(), body: text });
    return route.fulfill({ response: res, body: text });
  });
  return net;
}

// shown_ms starts when the page paints the face; the test sees that a little later (it
// polls), so an upper bound allows this much more.
const SLACK_MS = 500;

function assertShownMs(r, atLeast, atMost) {
  assert.ok(Number.isInteger(r.shown_ms), 'shown_ms is an integer: ' + JSON.stringify(r));
  assert.ok(r.shown_ms >= atLeast && r.shown_ms <= atMost,
    'shown_ms ' + r.shown_ms + ' not in [' + atLeast + ', ' + atMost + ']');
}

// Once every POST /v1/responses is answered: the server answered at least one, and all
// were accepted (a 422, e.g. for shown_ms, fails the test).
async function assertAccepted(net) {
  await until('the POSTs to /v1/responses to be answered', () => net.pending === 0, 10000);
  assert.ok(net.answers.length >= 1, 'the server answered a POST /v1/responses');
  for (const a of net.answers) assert.ok(a.status >= 200 && a.status < 300, 'POST /v1/responses → ' + a.status + ' ' + a.body);
}

// The rating `sent` (as the page posted it) is one row in the database, with its fields
// and its shown_ms.
function assertStored(sent, want) {
  assert.ok(Number.isInteger(sent.shown_ms), 'the page sent shown_ms: ' + JSON.stringify(sent));
  const rows = sqliteResponse(server.db, sent.id);
  assert.equal(rows.length, 1, 'rows for ' + sent.id + ': ' + JSON.stringify(rows));
  assert.deepEqual(rows[0], Object.assign({ id: sent.id, shown_ms: sent.shown_ms }, want));
}

// The race tests ask the server for each face (?prefetch=0): the network path, where a
// next face can be slow to come; from the prefetched queue it shows at once.
async function freshParticipant(page, id) {
  await page.goto(server.base + '/survey/');
  await page.evaluate(() => localStorage.clear());
  await page.goto(server.base + '/survey/?participant_id=' + id + '&prefetch=0');
}

test('survey: taps while the next face loads do not carry over to it', async () => {
  const page = await browser.context.newPage();
  const problems = watchPage(page);
  await page.setViewportSize({ width: 768, height: 1024 });  // a portrait tablet, as reported
  const net = await routeSurvey(page);
  await freshParticipant(page, 'browser-race');
  const first = await shownFace(page);
  const t0 = Date.now();
  assert.deepEqual(await choices(page), { checked: [], nextDisabled: true });
  await page.waitForTimeout(400);
  // The reported sequence: 2 + Angry, Next face, then 7 + Other (and Next) at once: while
  // the next face is asked for, and again while its image loads.
  net.hold = true;
  await rate(page, 2, 'angry');
  const submitted = Date.now();
  const dt = Date.now() - t0;
  assert.ok(await net.held('next'), 'the page asks for the next face');
  await tapRatingNow(page, 7, 'other');
  assert.deepEqual(await choices(page), { checked: [], nextDisabled: true }, 'nothing is taken between faces');
  assert.equal(await page.$eval('#face-image', (img) => getComputedStyle(img).visibility), 'hidden',
    'the rated face is not shown while the next one loads');
  await page.waitForTimeout(SLACK_MS + 200);  // a slow network: longer than the slack below
  net.release();
  net.hold = true;
  assert.ok(await net.held('image'), 'the page loads the next face\'s image');
  await tapRatingNow(page, 7, 'other');
  assert.deepEqual(await choices(page), { checked: [], nextDisabled: true }, 'nothing is taken before the image shows');
  net.release();
  const second = await shownFace(page);
  const t1 = Date.now();
  const transition = t1 - submitted;
  assert.notEqual(second, first);
  assert.deepEqual(await choices(page), { checked: [], nextDisabled: true }, 'the new face starts blank');
  await screenshot(page, 'survey-race-next-face');
  // Only the one real rating was sent, for the face that was on screen, with its shown time.
  await until('the first rating to be posted', () => net.posted.length >= 1, 10000);
  assert.equal(net.posted.length, 1, 'posted: ' + JSON.stringify(net.posted));
  assert.deepEqual([net.posted[0].face_id, net.posted[0].quality, net.posted[0].intent], [first, 2, 'angry']);
  assertShownMs(net.posted[0], 400, dt + SLACK_MS);
  // The new face is rated normally; its shown time starts when it was painted.
  await page.waitForTimeout(300);
  await rate(page, 5, 'happy');
  const dt1 = Date.now() - t1;
  await until('the second rating to be posted', () => net.posted.length === 2, 10000);
  assert.deepEqual([net.posted[1].face_id, net.posted[1].quality, net.posted[1].intent], [second, 5, 'happy']);
  assertShownMs(net.posted[1], 300, dt1 + SLACK_MS);
  assert.ok(transition > SLACK_MS, 'the transition (' + transition + ' ms) is longer than the slack: the bound means something');
  await assertAccepted(net);
  assertStored(net.posted[0], { face_id: first, participant_id: 'browser-race', quality: 2, intent: 'angry' });
  assertStored(net.posted[1], { face_id: second, participant_id: 'browser-race', quality: 5, intent: 'happy' });
  assert.deepEqual(problems.pageErrors, []);
  await page.close();
});

test('survey: taps while offline between faces do not carry over to the next face', async () => {
  const page = await browser.context.newPage();
  const problems = watchPage(page);
  await page.setViewportSize({ width: 1024, height: 768 });  // a landscape tablet
  const net = await routeSurvey(page);
  await freshParticipant(page, 'browser-offline-race');
  const first = await shownFace(page);
  net.offline = true;
  await rate(page, 2, 'angry');
  await page.waitForFunction(() => document.getElementById('status-dot').classList.contains('bad'), null, { timeout: 15000 });
  await page.waitForSelector('#queue-text[data-queued="1"]');
  await tapRatingNow(page, 7, 'other');
  await page.waitForTimeout(1200);  // the page retries /v1/survey/next meanwhile
  await tapRatingNow(page, 7, 'other');
  const queued = await page.evaluate(() => JSON.parse(localStorage.getItem('smiled.survey.outbox.v1')));
  assert.equal(queued.length, 1, 'only the real rating is queued: ' + JSON.stringify(queued));
  assert.equal(queued[0].face_id, first);
  // Back online: the queued rating is sent, then the next face is asked for (held back
  // here) and its image loaded (held back too); the participant keeps tapping.
  net.offline = false;
  net.hold = true;
  await retryNowIfOffered(page);
  assert.ok(await net.held('next'), 'the page asks for the next face');
  await tapRatingNow(page, 7, 'other');
  net.release();
  net.hold = true;
  assert.ok(await net.held('image'), 'the page loads the next face\'s image');
  await tapRatingNow(page, 7, 'other');
  net.release();
  const second = await shownFace(page);
  assert.notEqual(second, first);
  assert.deepEqual(await choices(page), { checked: [], nextDisabled: true }, 'the new face starts blank');
  assert.ok(Number.isInteger(queued[0].shown_ms) && queued[0].shown_ms >= 0, 'queued shown_ms ' + queued[0].shown_ms);
  await page.waitForSelector('#queue-text[data-queued="0"]', { timeout: 15000 });
  const sent = net.posted.filter((r) => r.id === queued[0].id);
  assert.ok(sent.length >= 1, 'the queued rating was delivered');
  assert.equal(sent[0].shown_ms, queued[0].shown_ms);
  assert.equal(net.posted.filter((r) => r.quality === 7).length, 0, 'no phantom rating was posted');
  await assertAccepted(net);
  assertStored(queued[0], { face_id: first, participant_id: 'browser-offline-race', quality: 2, intent: 'angry' });
  await screenshot(page, 'survey-offline-race-next-face');
  assert.deepEqual(problems.pageErrors, []);
  await page.close();
});

// DESIGN §12: with the demo model served, survey/next (--survey-policy adaptive) hands out
// new stimuli the service created; the page shows one like any face and its rating is stored.
test('survey: an adaptive stimulus is shown and rated end to end', { timeout: 120000 }, async () => {
  await server.ready();
  const page = await browser.context.newPage();
  const problems = watchPage(page);
  await page.goto(server.base + '/survey/');
  // A fresh tablet: earlier tests left their participant in this context's storage.
  await page.evaluate(() => localStorage.clear());
  await page.reload();
  await page.fill('#participant-input', 'browser-adaptive');
  await page.click('#participant-start');
  let adaptive = null;
  for (let i = 0; i < 6 && !adaptive; i++) {
    const id = await shownFace(page);
    const face = await getJson(server.base + '/v1/faces/' + encodeURIComponent(id));
    assert.equal(face.status, 200);
    if (face.body.label.startsWith('adaptive')) {
      adaptive = face.body;
      assert.match(id, /^adaptive-[0-9a-f]{16}$/);
      assert.equal(face.body.status, 'pending');
      await screenshot(page, 'survey-adaptive-face');
    }
    const n0 = face.body.n;
    await rate(page, 4, 'neutral');
    await page.waitForSelector('#queue-text[data-queued="0"]');
    await until('face ' + id + ' n to grow', async () => (await faceN(id)) === n0 + 1, 10000);
  }
  assert.ok(adaptive, 'an adaptive stimulus among the first 6 faces (80 % of picks are adaptive)');
  const listed = await getJson(server.base + '/v1/faces');
  const row = listed.body.faces.find((f) => f.id === adaptive.id);
  assert.ok(row && row.n === adaptive.n + 1, 'the adaptive face is listed with its rating');
  assert.deepEqual(problems.pageErrors, []);
  assert.deepEqual(unexpectedConsole(problems), []);
  await page.close();
});
