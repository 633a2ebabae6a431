// The survey page on a server with tokens, as every non-loopback deployment runs (issue 15
// probe): GET /v1/survey/next needs the ingest token, as POST /v1/responses does. Opened once
// with ?token= and an ingest token, the page sends it on survey/next and its rating is
// stored; opened without one, it says it is not authorised instead of showing a face.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import path from 'node:path';
import { SmiledServer, launchBrowser, watchPage, freePort, tempDir, until, getJson, unexpectedConsole } from './lib/harness.mjs';
import { shownFace, rate } from './lib/survey.mjs';

const INGEST = 'survey-ingest-token-0001';
const CLIENT = 'survey-client-token-0001';
const ADMIN = 'survey-admin-token-00001';

let server;
let browser;

before(async () => {
  const dir = tempDir('smiled-browser-survey-token-');
  server = new SmiledServer({ name: 'survey-token', db: path.join(dir, 'smiled.db'), port: await freePort(),
                              args: ['--token', 'ingest:' + INGEST, '--token', 'client:' + CLIENT, '--token', 'admin:' + ADMIN] });
  await server.start();
  browser = await launchBrowser('survey-token');
});

after(async () => {
  if (browser) await browser.close();
  if (server) await server.stop();
});

// The Authorization header of every survey/next request the page makes.
function watchSurveyNext(page) {
  const seen = [];
  page.on('request', (r) => {
    if (new URL(r.url()).pathname === '/v1/survey/next') seen.push(r.headerValue('authorization'));
  });
  return async () => Promise.all(seen);
}

test('survey token: with an ingest token the page gets faces and its rating is stored', { timeout: 90000 }, async () => {
  const direct = await getJson(server.base + '/v1/survey/next?participant_id=token-p');
  assert.equal(direct.status, 401);
  const page = await browser.context.newPage();
  const problems = watchPage(page);
  await page.goto(server.base + '/survey/');
  await page.evaluate(() => localStorage.clear());
  const asked = watchSurveyNext(page);
  await page.goto(server.base + '/survey/?participant_id=token-p&token=' + INGEST);
  const faceId = await shownFace(page);
  const headers = await asked();
  assert.ok(headers.length > 0 && headers.every((h) => h === 'Bearer ' + INGEST), JSON.stringify(headers));
  const n0 = (await getJson(server.base + '/v1/faces/' + faceId)).body.n;
  await rate(page, 5, 'happy');
  await page.waitForSelector('#queue-text[data-queued="0"]');
  await until('the rating to be stored', async () => (await getJson(server.base + '/v1/faces/' + faceId)).body.n === n0 + 1, 10000);
  assert.deepEqual(problems.pageErrors, []);
  assert.deepEqual(unexpectedConsole(problems), []);
  await page.close();
});

test('survey token: without a token the page says it is not authorised', { timeout: 60000 }, async () => {
  const page = await browser.context.newPage();
  const problems = watchPage(page);
  await page.goto(server.base + '/survey/');
  await page.evaluate(() => localStorage.clear());
  const asked = watchSurveyNext(page);
  await page.goto(server.base + '/survey/?participant_id=token-q');
  await page.waitForFunction(() => /Not authorised/.test(document.getElementById('status-text').textContent), null, { timeout: 15000 });
  assert.match(await page.$eval('#face-waiting', (e) => e.textContent), /Not authorised to ask for faces/);
  assert.equal(await page.$eval('#face-image', (img) => img.dataset.faceId || ''), '');
  assert.ok((await asked()).every((h) => h === null));
  assert.deepEqual(problems.pageErrors, []);
  assert.deepEqual(unexpectedConsole(problems, /^Failed to load resource: .* 401 .*\/v1\/survey\/next/), []);
  await page.close();
});
