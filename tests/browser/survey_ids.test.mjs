// Participant ids on the survey page (issue 18, item 4), on a phone: an invalid
// ?participant_id= is an error that asks for the id (never the previous participant);
// the page checks ids with the rule the server serves in /v1/survey/config (so '@', ':'
// and 128 characters are fine, a typed trailing space is trimmed) and says what is wrong
// in its own words, not the browser's.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import path from 'node:path';
import { SmiledServer, launchBrowser, watchPage, screenshot, freePort, tempDir, getJson, unexpectedConsole } from './lib/harness.mjs';
import { shownFace } from './lib/survey.mjs';

let server;
let browser;

before(async () => {
  const dir = tempDir('smiled-browser-survey-ids-');
  server = new SmiledServer({ name: 'survey-ids', db: path.join(dir, 'smiled.db'), port: await freePort() });
  await server.start();
  browser = await launchBrowser('survey-ids');
});

after(async () => {
  if (browser) await browser.close();
  if (server) await server.stop();
});

async function visibleError(page) {
  await page.waitForSelector('#participant-error:not(.hidden)', { timeout: 10000 });
  return page.$eval('#participant-error', (e) => e.textContent);
}

test('survey ids: the server serves its participant id rule', { timeout: 20000 }, async () => {
  const r = await getJson(server.base + '/v1/survey/config');
  assert.equal(r.status, 200);
  assert.equal(r.body.participant_id.pattern, '^[A-Za-z0-9._:@-]{1,128}$');
  assert.equal(r.body.participant_id.max_length, 128);
  assert.match(r.body.participant_id.rule, /128/);
  // The rule is the one /v1/survey/next applies.
  const re = new RegExp(r.body.participant_id.pattern);
  for (const id of ['a@b:c', 'x'.repeat(128), 'x'.repeat(129), 'a b', 'é']) {
    const next = await getJson(server.base + '/v1/survey/next?participant_id=' + encodeURIComponent(id));
    assert.equal(next.status === 200, re.test(id), id + ' → ' + next.status);
  }
});

test('survey ids: an invalid id in the URL is an error, not the previous participant', { timeout: 60000 }, async () => {
  const page = await browser.context.newPage();
  const problems = watchPage(page);
  await page.setViewportSize({ width: 390, height: 844 });
  // The previous participant of this tablet.
  await page.goto(server.base + '/survey/?participant_id=ids-previous');
  await shownFace(page);
  for (const bad of ['bad id!', 'x'.repeat(129), '']) {
    await page.goto(server.base + '/survey/?participant_id=' + encodeURIComponent(bad));
    const message = await visibleError(page);
    assert.match(message, /participant id is not valid/, bad + ': ' + message);
    assert.ok(await page.isVisible('#participant-view'), 'the page asks for the id');
    assert.ok(!(await page.isVisible('#rating-view')), 'no face is shown');
    assert.ok(!(await page.isVisible('#who')), 'no participant is named');
    assert.equal(await page.$eval('#participant-input', (e) => e.value), bad, 'the rejected id is shown for correction');
    if (bad === 'bad id!') {
      assert.match(message, /space/);
      assert.match(message, /"!"/);
      console.log('invalid URL id: ' + await screenshot(page, 'survey-ids-invalid-url'));
    }
    if (bad.length === 129) assert.match(message, /129 characters; at most 128/);
  }
  // Nothing was rated for the previous participant meanwhile, and correcting the id starts.
  await page.fill('#participant-input', 'ids-corrected ');
  await page.click('#participant-start');
  await shownFace(page);
  assert.equal(await page.$eval('#who-id', (e) => e.textContent), 'ids-corrected');
  assert.equal(new URL(page.url()).searchParams.get('participant_id'), 'ids-corrected', 'the link now names who rates');
  assert.deepEqual(problems.pageErrors, []);
  assert.deepEqual(unexpectedConsole(problems), []);
  await page.close();
});

test('survey ids: typed ids follow the server\'s rule, with the page\'s own messages', { timeout: 60000 }, async () => {
  const page = await browser.context.newPage();
  await page.setViewportSize({ width: 390, height: 844 });
  await page.goto(server.base + '/survey/');
  await page.evaluate(() => localStorage.clear());
  await page.reload();
  await page.waitForSelector('#participant-view:not(.hidden)');
  assert.equal(await page.$eval('#participant-form', (f) => f.noValidate), true, 'no browser validation bubble');
  assert.equal(await page.$eval('#participant-input', (e) => e.getAttribute('pattern')), null);
  const cases = [
    ['', /Type a participant id/],
    ['p 1', /Not allowed in an id: space/],
    ['p#1', /Not allowed in an id: "#"/],
    ['y'.repeat(129), /129 characters/],
  ];
  for (const [typed, want] of cases) {
    await page.fill('#participant-input', typed);
    await page.click('#participant-start');
    assert.match(await visibleError(page), want, JSON.stringify(typed));
    assert.equal(await page.$eval('#participant-input', (e) => e.getAttribute('aria-invalid')), 'true');
    assert.ok(await page.isVisible('#participant-view'));
  }
  // '@' and ':' (the server accepts them) and a trailing space (trimmed) are fine.
  await page.fill('#participant-input', 'ana@fair:7 ');
  await page.click('#participant-start');
  await shownFace(page);
  assert.equal(await page.$eval('#who-id', (e) => e.textContent), 'ana@fair:7');
  await page.close();
});

test('survey ids: the page applies the rule /v1/survey/config serves', { timeout: 30000 }, async () => {
  const page = await browser.context.newPage();
  // A server with a stricter rule: lower-case letters only, at most 8.
  await page.route('**/v1/survey/config', async (route) => {
    const res = await route.fetch();
    const body = await res.json();
    body.participant_id = { pattern: '^[a-z]{1,8}$', max_length: 8, rule: '1 to 8 lower-case letters' };
    await route.fulfill({ response: res, json: body });
  });
  await page.goto(server.base + '/survey/');
  await page.evaluate(() => localStorage.clear());
  await page.goto(server.base + '/survey/?participant_id=abc1');
  assert.match(await visibleError(page), /Not allowed in an id: "1".*1 to 8 lower-case letters/);
  await page.fill('#participant-input', 'abcdefghi');
  await page.click('#participant-start');
  assert.match(await visibleError(page), /9 characters; at most 8/);
  await page.close();
});
