// An empty server (issue 18, item 5): with no faces at all the survey says there is nothing
// to rate yet (not "you have rated every face"); once a face is added and rated, it thanks
// the participant for rating every face.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import path from 'node:path';
import { SmiledServer, launchBrowser, watchPage, screenshot, freePort, tempDir, getJson, unexpectedConsole } from './lib/harness.mjs';
import { shownFace, rate, freshParticipant } from './lib/survey.mjs';

let server;
let browser;

before(async () => {
  const dir = tempDir('smiled-browser-survey-empty-');
  server = new SmiledServer({ name: 'survey-empty', db: path.join(dir, 'smiled.db'), port: await freePort(), demo: false });
  await server.start();
  browser = await launchBrowser('survey-empty');
});

after(async () => {
  if (browser) await browser.close();
  if (server) await server.stop();
});

test('survey empty: no faces → "nothing to rate yet"; all rated → "thank you"', { timeout: 60000 }, async () => {
  const api = await getJson(server.base + '/v1/survey/next?participant_id=empty-p');
  assert.equal(api.status, 404);
  assert.equal(api.body.type, 'urn:smiled:problem:survey-complete');
  assert.equal(api.body.faces, 0);

  const page = await browser.context.newPage();
  const problems = watchPage(page);
  await page.setViewportSize({ width: 768, height: 1024 });
  await freshParticipant(page, server.base, 'empty-p');
  await page.waitForSelector('#done-view:not(.hidden)', { timeout: 15000 });
  assert.equal(await page.$eval('#done-title', (e) => e.textContent), 'Nothing to rate yet');
  assert.match(await page.$eval('#done-text', (e) => e.textContent), /no faces on the server yet/);
  assert.doesNotMatch(await page.$eval('#done-view', (e) => e.textContent), /rated every face/);
  console.log('empty server: ' + await screenshot(page, 'survey-empty-nothing-to-rate'));

  // A face arrives: "Check for more faces" shows it; once it is rated, all are rated.
  const put = await getJson(server.base + '/v1/faces/e001', {
    method: 'PUT', headers: { 'Content-Type': 'application/json' },
    body: JSON.stringify({ features: { lip_corner_angle: 8, lip_corner_extension: 0.4, dental_show: 0.1 } }),
  });
  assert.equal(put.status, 201, JSON.stringify(put.body));
  await page.click('#check-again');
  assert.equal(await shownFace(page), 'e001');
  await rate(page, 6, 'happy');
  await page.waitForSelector('#done-view:not(.hidden)', { timeout: 15000 });
  assert.equal(await page.$eval('#done-title', (e) => e.textContent), 'Thank you!');
  assert.match(await page.$eval('#done-text', (e) => e.textContent), /rated every face/);
  const done = await getJson(server.base + '/v1/survey/next?participant_id=empty-p');
  assert.equal(done.status, 404);
  assert.equal(done.body.faces, 1);
  assert.deepEqual(problems.pageErrors, []);
  // The 404s of survey/next are the expected answer for "nothing left".
  assert.deepEqual(unexpectedConsole(problems, /^Failed to load resource: .* 404 .*\/v1\/survey\/next/), []);
  await page.close();
});
