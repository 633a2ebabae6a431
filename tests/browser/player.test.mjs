// browser.player (issue 16, item 4): the product's smile player page (/player/, embedded
// with its three.js from server/web/package-lock.json) in Debian chromium against a real
// `smiled serve --demo` with facecap.glb registered from the GLB. The page loads the rig's
// format=gltf animations, plays (the time advances), and the slider scrubs: at onset + hold
// the face's morph influences are the JSON apex weights to 1e-6. No console error and no
// CSP violation; a screenshot of the scrubbed apex goes to artifacts/player.png (path printed).
// Skipped (exit 77, by tests/run-needing-rigs.sh) when the shared rigs are absent.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import fs from 'node:fs';
import path from 'node:path';
import { SmiledServer, launchBrowser, watchPage, freePort, tempDir, getJson, until, screenshot } from './lib/harness.mjs';
import { facecapFiles, registerFacecapGlb, rigsDir } from './lib/rigs.mjs';

const QUERY = { level: 'High', count: '1', seed: '9' };
const APEX_T = 0.9;  // default onset 400 ms + hold 500 ms
const TOL = 1e-6;
const ADMIN = 'player-admin-token';
const CLIENT = 'player-client-token';

let server;
let browser;
let dir;
let rig;

before(async () => {
  const files = facecapFiles(rigsDir());
  dir = tempDir('smiled-browser-player-');
  // With tokens, as every non-loopback deployment runs: the page must send the client's.
  server = new SmiledServer({
    name: 'player', db: path.join(dir, 'smiled.db'), port: await freePort(),
    args: ['--token', 'admin:' + ADMIN, '--token', 'client:' + CLIENT],
  });
  await server.start();
  rig = await registerFacecapGlb(server.base, files, { Authorization: 'Bearer ' + ADMIN });
  await server.ready(60000);
  browser = await launchBrowser('player', { webgl: true, viewport: { width: 1000, height: 1000 } });
});

after(async () => {
  if (browser) await browser.close();
  if (server) await server.stop();
  if (dir) fs.rmSync(dir, { recursive: true, force: true });
});

test('the player loads facecap, plays, and the slider scrubs to the apex', async () => {
  const json = await getJson(server.base + '/v1/rigs/' + rig.id + '/animations?' + new URLSearchParams(QUERY),
    { headers: { Authorization: 'Bearer ' + CLIENT } });
  assert.equal(json.status, 200);
  const clip = json.body.clips[0];
  const page = await browser.context.newPage();
  const problems = watchPage(page);
  const csp = [];
  page.on('console', (m) => { if (/Content Security Policy/i.test(m.text())) csp.push(m.text()); });
  await page.goto(server.base + '/player/?' + new URLSearchParams({ rig: rig.id, ...QUERY, token: CLIENT }));
  await page.waitForFunction(() => ['ready', 'error'].includes(document.body.dataset.state), null, { timeout: 60000 });
  const state = await page.evaluate(() => ({ state: document.body.dataset.state, status: document.getElementById('status').textContent }));
  assert.equal(state.state, 'ready', state.status);
  const duration = await page.evaluate(() => window.smiledPlayer.duration);
  assert.ok(Math.abs(duration - clip.times[clip.times.length - 1]) <= TOL, 'duration ' + duration);

  // Play: the clip's time advances.
  await page.click('#play');
  await until('the clip time to advance', async () => (await page.evaluate(() => window.smiledPlayer.time)) > 0.05, 15000, 50);

  // Scrub (the slider's own input event) to onset + hold.
  await page.evaluate((t) => {
    const s = document.getElementById('time');
    s.value = String(t);
    s.dispatchEvent(new Event('input', { bubbles: true }));
  }, APEX_T);
  const at = await page.evaluate(() => ({ t: window.smiledPlayer.time, text: document.getElementById('time-text').textContent, influences: window.smiledPlayer.influences() }));
  // The slider steps by the clip's float32 frame interval: within 1e-6 s of the frame time.
  assert.ok(Math.abs(at.t - APEX_T) <= 1e-6, 'time ' + at.t);
  assert.equal(at.text, APEX_T.toFixed(3) + ' s');
  const arkit = {};
  for (const name of Object.keys(at.influences)) arkit[name] = name;
  for (const [name, source] of Object.entries(rig.source_names || {})) arkit[source] = name;
  assert.equal(Object.keys(at.influences).length, 52);
  for (const [target, value] of Object.entries(at.influences)) {
    const want = clip.apex[arkit[target]] ?? 0;
    assert.ok(Math.abs(value - want) <= TOL, `${target}: ${value} vs apex ${want}`);
  }
  await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
  const file = await screenshot(page, 'player');
  console.log('player screenshot (scrubbed to ' + APEX_T + ' s): ' + file);
  assert.deepEqual(csp, [], 'CSP violations');
  assert.deepEqual(problems.pageErrors, []);
  assert.deepEqual(problems.console, []);
  assert.deepEqual(problems.badResponses, []);
  await page.close();
});
