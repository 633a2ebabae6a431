// Accessibility of the survey (issue 18, item 6): quality and intent are radio groups
// driven by the arrow keys (one tab stop each), the scores are announced "1, poor" …
// "7, excellent", the focus goes to the new face after each submit, and an axe-core scan
// (WCAG 2.1 A/AA and best practices) finds no serious or critical violation at phone,
// tablet and desktop sizes. Also saves the screenshots of the survey page at 390×844,
// 768×1024, 1024×768 and 1440×900 (paths printed).
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import path from 'node:path';
import { SmiledServer, launchBrowser, watchPage, screenshot, freePort, tempDir, unexpectedConsole } from './lib/harness.mjs';
import { shownFace, rate, freshParticipant, injectAxe, runAxe } from './lib/survey.mjs';

let server;
let browser;

before(async () => {
  const dir = tempDir('smiled-browser-survey-a11y-');
  server = new SmiledServer({ name: 'survey-a11y', db: path.join(dir, 'smiled.db'), port: await freePort() });
  await server.start();
  browser = await launchBrowser('survey-a11y');
});

after(async () => {
  if (browser) await browser.close();
  if (server) await server.stop();
});

const focused = (page) => page.evaluate(() => {
  const e = document.activeElement;
  return e ? (e.id || e.getAttribute('aria-label') || e.textContent) : null;
});

test('survey a11y: radio groups with arrow keys, "1, poor" … "7, excellent", focus to the face', { timeout: 60000 }, async () => {
  const page = await browser.context.newPage();
  const problems = watchPage(page);
  await page.setViewportSize({ width: 768, height: 1024 });
  await freshParticipant(page, server.base, 'a11y-keys');
  const first = await shownFace(page);
  const names = await page.$$eval('#quality-buttons [role=radio]', (bs) => bs.map((b) => b.getAttribute('aria-label')));
  assert.deepEqual(names, ['1, poor', '2', '3', '4', '5', '6', '7, excellent']);
  assert.equal(await page.$eval('#quality-buttons', (g) => g.getAttribute('role')), 'radiogroup');
  assert.equal(await page.$eval('#quality-buttons', (g) => document.getElementById(g.getAttribute('aria-labelledby')).textContent), 'How good is this smile?');
  // One tab stop per group.
  assert.equal(await page.$$eval('#quality-buttons [tabindex="0"]', (bs) => bs.length), 1);
  assert.equal(await page.$$eval('#intent-buttons [tabindex="0"]', (bs) => bs.length), 1);
  // Keyboard only: Tab into quality, arrows choose; Tab to intent, arrows choose; submit.
  await page.focus('#face-image');
  await page.keyboard.press('Tab');
  assert.equal(await focused(page), '1, poor');
  await page.keyboard.press('ArrowRight');
  await page.keyboard.press('ArrowRight');
  assert.equal(await focused(page), '3');
  assert.deepEqual(await page.$$eval('#quality-buttons [aria-checked=true]', (bs) => bs.map((b) => b.textContent)), ['3']);
  await page.keyboard.press('ArrowLeft');
  await page.keyboard.press('End');
  assert.equal(await focused(page), '7, excellent');
  await page.keyboard.press('ArrowRight');  // wraps
  assert.equal(await focused(page), '1, poor');
  await page.keyboard.press('ArrowDown');
  assert.equal(await page.$eval('#quality-buttons [tabindex="0"]', (b) => b.textContent), '2', 'the tab stop follows the choice');
  await page.keyboard.press('Tab');
  assert.equal(await focused(page), 'happy');
  await page.keyboard.press('ArrowDown');
  await page.keyboard.press('ArrowDown');
  assert.deepEqual(await page.$$eval('#intent-buttons [aria-checked=true]', (bs) => bs.map((b) => b.textContent)), ['angry']);
  await page.keyboard.press('Tab');
  assert.equal(await focused(page), 'submit-rating');
  await page.keyboard.press('Enter');
  const second = await shownFace(page);
  assert.notEqual(second, first);
  await page.waitForFunction(() => document.activeElement && document.activeElement.id === 'face-image', null, { timeout: 5000 });
  assert.match(await page.$eval('#face-image', (i) => i.alt), new RegExp('Face ' + second));
  // Keys do nothing to a group between faces (none is checked on the new face either).
  assert.equal(await page.locator('[role=radio][aria-checked=true]').count(), 0);
  assert.deepEqual(problems.pageErrors, []);
  assert.deepEqual(unexpectedConsole(problems), []);
  await page.close();
});

const SIZES = [
  { width: 390, height: 844, name: 'phone' },
  { width: 768, height: 1024, name: 'tablet-portrait' },
  { width: 1024, height: 768, name: 'tablet-landscape' },
  { width: 1440, height: 900, name: 'desktop' },
];

test('survey a11y: axe-core finds no serious or critical violation; screenshots', { timeout: 90000 }, async () => {
  const page = await browser.context.newPage();
  const problems = watchPage(page);
  const failures = [];
  await page.goto(server.base + '/survey/');
  await page.evaluate(() => localStorage.clear());
  for (const size of SIZES) {
    await page.setViewportSize(size);
    // The participant form (with an error shown), the rating view with a choice made, and
    // the rating view as it opens.
    await page.goto(server.base + '/survey/');
    await page.evaluate(() => localStorage.clear());
    await page.reload();
    await page.waitForSelector('#participant-view:not(.hidden)');
    await page.click('#participant-start');
    await page.waitForSelector('#participant-error:not(.hidden)');
    await injectAxe(page, server.base);
    const scans = [['participant form', await runAxe(page)]];
    await freshParticipant(page, server.base, 'a11y-' + size.name);
    await shownFace(page);
    await injectAxe(page, server.base);
    scans.push(['rating view', await runAxe(page)]);
    await page.click('#quality-buttons button[data-quality="5"]');
    await page.click('#intent-buttons button[data-intent="surprised"]');
    scans.push(['rating view, chosen', await runAxe(page)]);
    const shot = await screenshot(page, 'survey-' + size.width + 'x' + size.height);
    for (const [view, r] of scans) {
      console.log('axe ' + r.version + ' ' + size.width + '×' + size.height + ' ' + view + ': critical ' + r.counts.critical + ', serious ' + r.counts.serious +
        ', moderate ' + r.counts.moderate + ', minor ' + r.counts.minor + ' (' + r.passes + ' rules passed)' +
        (r.violations.length ? ' — ' + r.violations.map((v) => v.impact + ' ' + v.id + ' ×' + v.nodes + ' ' + v.targets.join(', ')).join('; ') : ''));
      for (const v of r.violations) {
        if (v.impact === 'serious' || v.impact === 'critical') failures.push(size.name + ' ' + view + ': ' + v.id + ' (' + v.help + ') ' + v.targets.join(', '));
      }
    }
    console.log('screenshot ' + size.width + '×' + size.height + ': ' + shot);
    // The scan looked at what the issue measured: contrast, names, roles of the groups.
    for (const rule of ['color-contrast', 'aria-allowed-attr', 'aria-valid-attr-value', 'button-name', 'label', 'aria-allowed-role']) {
      assert.ok(scans.some(([, r]) => r.passed.includes(rule)), size.name + ': axe rule ' + rule + ' ran and passed');
    }
  }
  // A control: the same scan flags a low-contrast text (today's 1.44:1 border colour).
  await page.evaluate(() => {
    const p = document.createElement('p');
    p.id = 'axe-control';
    p.textContent = 'low contrast';
    p.style.color = '#ddd6cc';
    document.getElementById('main').appendChild(p);
  });
  const control = await runAxe(page);
  assert.ok(control.violations.some((v) => v.id === 'color-contrast' && v.impact === 'serious'),
    'axe flags a 1.44:1 text: ' + JSON.stringify(control.violations));
  assert.deepEqual(failures, []);
  assert.deepEqual(problems.pageErrors, []);
  await page.close();
});
