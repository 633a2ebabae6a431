// The survey's layout (issue 18, item 2): on a phone (390×844) the face, the quality and
// intent questions and "Next face" fit one screen, and after "Next face" the new face is in
// the viewport (with nothing selected, and the focus on it); on tablets, in both
// orientations, everything fits too and the face is large (it was 255×319 px). A 64- and a
// 128-character participant id keep "change" on screen.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import path from 'node:path';
import { SmiledServer, launchBrowser, watchPage, screenshot, freePort, tempDir, unexpectedConsole } from './lib/harness.mjs';
import { shownFace, rate, freshParticipant, boxes, assertInViewport, drawnFace } from './lib/survey.mjs';

let server;
let browser;

before(async () => {
  const dir = tempDir('smiled-browser-survey-layout-');
  server = new SmiledServer({ name: 'survey-layout', db: path.join(dir, 'smiled.db'), port: await freePort() });
  await server.start();
  browser = await launchBrowser('survey-layout');
});

after(async () => {
  if (browser) await browser.close();
  if (server) await server.stop();
});

const RATING_PARTS = {
  face: '#face-image', quality: '#quality-buttons', intent: '#intent-buttons', next: '#submit-rating',
};

test('survey layout: on a phone the next face is on screen after "Next face"', { timeout: 90000 }, async () => {
  const page = await browser.context.newPage();
  const problems = watchPage(page);
  const viewport = { width: 390, height: 844 };
  await page.setViewportSize(viewport);
  await freshParticipant(page, server.base, 'layout-phone');
  const first = await shownFace(page);
  assertInViewport(await boxes(page, RATING_PARTS), viewport, 'phone, first face');
  // Targets: every button ≥ 44×44 px on the phone.
  const small = await page.$$eval('#quality-buttons button, #intent-buttons button, #submit-rating, #change-participant',
    (bs) => bs.map((b) => ({ t: b.textContent, r: b.getBoundingClientRect() })).filter((x) => x.r.width < 44 || x.r.height < 44)
      .map((x) => x.t + ' ' + Math.round(x.r.width) + '×' + Math.round(x.r.height)));
  assert.deepEqual(small, [], 'targets under 44 px');
  // The reported case: the page was scrolled down to reach "Next face".
  await page.evaluate(() => { window.scrollTo(0, 10000); document.getElementById('main').scrollTop = 10000; });
  await rate(page, 4, 'surprised');
  const second = await shownFace(page);
  assert.notEqual(second, first);
  const after = await boxes(page, RATING_PARTS);
  assertInViewport(after, viewport, 'phone, after Next face');
  assert.equal(await page.evaluate(() => window.scrollY + document.getElementById('main').scrollTop), 0, 'scrolled to the top');
  const face = await drawnFace(page);
  assert.ok(face.height >= 250, 'the face is drawn ' + JSON.stringify(face) + ' on a phone');
  // Nothing preselected on the new face, and the focus is on it (issue 18 item 6).
  assert.equal(await page.locator('[role=radio][aria-checked=true]').count(), 0);
  assert.equal(await page.evaluate(() => document.activeElement && document.activeElement.id), 'face-image');
  console.log('phone 390×844: face drawn ' + face.width + '×' + face.height + ' px; Next face ends at y=' + Math.round(after.next.bottom) +
    '; ' + await screenshot(page, 'survey-layout-phone-next-face'));
  assert.deepEqual(problems.pageErrors, []);
  assert.deepEqual(unexpectedConsole(problems), []);
  await page.close();
});

for (const viewport of [{ width: 768, height: 1024, name: 'portrait tablet' }, { width: 1024, height: 768, name: 'landscape tablet' }]) {
  test('survey layout: a ' + viewport.name + ' shows everything on one screen with a large face', { timeout: 60000 }, async () => {
    const page = await browser.context.newPage();
    const problems = watchPage(page);
    await page.setViewportSize(viewport);
    await freshParticipant(page, server.base, 'layout-' + viewport.width);
    await shownFace(page);
    assertInViewport(await boxes(page, RATING_PARTS), viewport, viewport.name);
    const face = await drawnFace(page);
    // Was 255×319 px with half the screen empty: now ≥ 1.5× as tall, and ≥ 45 % of the
    // viewport's height.
    assert.ok(face.height >= 1.5 * 319 && face.height >= viewport.height * 0.45, viewport.name + ': the face is drawn ' + JSON.stringify(face));
    const small = await page.$$eval('#quality-buttons button, #intent-buttons button, #submit-rating',
      (bs) => bs.filter((b) => b.getBoundingClientRect().height < 56).length);
    assert.equal(small, 0, 'tablet targets are ≥ 56 px high');
    await rate(page, 5, 'happy');
    await shownFace(page);
    assertInViewport(await boxes(page, RATING_PARTS), viewport, viewport.name + ' after Next face');
    console.log(viewport.name + ' ' + viewport.width + '×' + viewport.height + ': face drawn ' + face.width + '×' + face.height + ' px; ' +
      await screenshot(page, 'survey-layout-' + viewport.width + 'x' + viewport.height));
    assert.deepEqual(problems.pageErrors, []);
    assert.deepEqual(unexpectedConsole(problems), []);
    await page.close();
  });
}

test('survey layout: a 64- or 128-character participant id keeps "change" on screen', { timeout: 60000 }, async () => {
  const page = await browser.context.newPage();
  const viewport = { width: 390, height: 844 };
  await page.setViewportSize(viewport);
  for (const n of [64, 128]) {
    const id = ('p' + 'x'.repeat(n)).slice(0, n - 2) + '@:';
    assert.equal(id.length, n);
    await freshParticipant(page, server.base, id);
    await shownFace(page);
    assert.equal(await page.$eval('#who-id', (e) => e.textContent), id);
    assert.equal(await page.$eval('#who-id', (e) => e.title), id, 'the whole id is its title');
    const b = await boxes(page, { change: '#change-participant', who: '#who', topbar: '.topbar' });
    assertInViewport({ change: b.change, who: b.who }, viewport, n + '-character id');
    assert.ok(b.topbar.height < 80, 'the top bar stays one line: ' + JSON.stringify(b.topbar));
    assert.equal(await page.evaluate(() => document.documentElement.scrollWidth), viewport.width, 'no sideways scrolling');
    if (n === 64) console.log('64-character id: ' + await screenshot(page, 'survey-layout-long-id'));
  }
  await page.click('#change-participant');
  await page.waitForSelector('#participant-view:not(.hidden)');
  await page.close();
});
