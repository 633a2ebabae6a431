// browser.gltf_clip (issue 16, the glTF proof): GET /v1/rigs/{id}/animations?format=gltf
// for facecap.glb (registered from the GLB: EXT_meshopt_compression, KHR_mesh_quantization,
// KTX2 textures) from a real `smiled serve --demo`:
//   - the Khronos glTF-Validator (npm gltf-validator, pinned in package-lock.json) reports no
//     error and no issue of warning severity or worse that the uploaded facecap.glb does not
//     have itself (the validator cannot check the meshopt/basisu extensions: it says so);
//   - three.js's GLTFLoader (from npm) in Debian chromium loads it, an AnimationMixer plays
//     clip 0, and at t = onset + hold the mesh's morphTargetInfluences equal the JSON answer's
//     apex weights (the same query as JSON) to 1e-6, 0 for every shape the solve does not
//     move; at every frame time they equal the JSON weights to 1e-6.
// Skipped (exit 77, by tests/run-needing-rigs.sh) when the shared rigs are absent.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import fs from 'node:fs';
import path from 'node:path';
import { createRequire } from 'node:module';
import { fileURLToPath } from 'node:url';
import { SmiledServer, launchBrowser, watchPage, freePort, tempDir, getJson, nodeModulesDir } from './lib/harness.mjs';
import { startStaticServer } from './lib/static-server.mjs';
import { facecapFiles, registerFacecapGlb, rigsDir } from './lib/rigs.mjs';

const here = path.dirname(fileURLToPath(import.meta.url));
const QUERY = { level: 'High', count: '2', seed: '9', fps: '30', onset_ms: '400', hold_ms: '500' };
const APEX_T = (400 + 500) / 1000;  // onset + hold, seconds: a frame time at 30 fps
const TOL = 1e-6;

let server;
let browser;
let statics;
let dir;
let rig;
let clipsJson;
let glbBytes;

before(async () => {
  const files = facecapFiles(rigsDir());
  dir = tempDir('smiled-browser-gltf-clip-');
  server = new SmiledServer({ name: 'gltf_clip', db: path.join(dir, 'smiled.db'), port: await freePort() });
  await server.start();
  rig = await registerFacecapGlb(server.base, files);
  await server.ready(60000);
  const base = server.base + '/v1/rigs/' + rig.id + '/animations?';
  const j = await getJson(base + new URLSearchParams(QUERY));
  assert.equal(j.status, 200, JSON.stringify(j.body));
  clipsJson = j.body;
  const res = await fetch(base + new URLSearchParams({ ...QUERY, format: 'gltf' }));
  assert.equal(res.status, 200, await res.clone().text());
  assert.equal(res.headers.get('content-type'), 'model/gltf-binary');
  glbBytes = new Uint8Array(await res.arrayBuffer());
  fs.mkdirSync(path.join(dir, 'clip'));
  fs.writeFileSync(path.join(dir, 'clip', 'smiles.glb'), glbBytes);
  statics = await startStaticServer({
    '/three/': path.join(nodeModulesDir('three'), 'three'),
    '/clip/': path.join(dir, 'clip'),
    '/': path.join(here, 'gltf_clip'),
  });
  browser = await launchBrowser('gltf_clip', { webgl: true });
});

after(async () => {
  if (browser) await browser.close();
  if (statics) await statics.close();
  if (server) await server.stop();
  if (dir) fs.rmSync(dir, { recursive: true, force: true });
});

test('the Khronos glTF-Validator finds no error and no new warning', async () => {
  const require = createRequire(import.meta.url);
  const validator = require(path.join(nodeModulesDir('gltf-validator'), 'gltf-validator'));
  const opts = { maxIssues: 0 };
  const ours = await validator.validateBytes(glbBytes, opts);
  const theirs = await validator.validateBytes(new Uint8Array(fs.readFileSync(facecapFiles(rigsDir()).glb)), opts);
  console.log('gltf-validator ' + validator.version() + ': ' + glbBytes.length + ' bytes, errors ' +
    ours.issues.numErrors + ', warnings ' + ours.issues.numWarnings + ', infos ' + ours.issues.numInfos +
    ' (facecap.glb: ' + theirs.issues.numWarnings + ' warnings)');
  assert.equal(ours.issues.numErrors, 0, JSON.stringify(ours.issues.messages.filter((m) => m.severity === 0)));
  const key = (m) => m.code + ' ' + m.pointer;
  const known = new Set(theirs.issues.messages.filter((m) => m.severity <= 1).map(key));
  const added = ours.issues.messages.filter((m) => m.severity <= 1 && !known.has(key(m)));
  assert.deepEqual(added, [], 'issues the uploaded asset does not have');
  assert.equal(ours.info.animationCount, (theirs.info.animationCount || 0) + clipsJson.clips.length);
});

test('GLTFLoader + AnimationMixer: influences at onset + hold are the JSON apex weights', async () => {
  const page = await browser.context.newPage();
  const problems = watchPage(page);
  await page.goto(statics.base + '/index.html');
  await page.waitForFunction(() => document.body.dataset.state === 'ready');
  const info = await page.evaluate((u) => window.gltfClip.load(u), '/clip/smiles.glb');
  // GLB target name -> the API's (ARKit) name.
  const arkit = {};
  for (const [name, source] of Object.entries(rig.source_names || {})) arkit[source] = name;
  for (const [c, clip] of clipsJson.clips.entries()) {
    const name = 'smile ' + clipsJson.level + ' ' + c;
    const anim = info.animations.find((a) => a.name === name);
    assert.ok(anim, 'animation ' + name + ' in ' + JSON.stringify(info.animations.map((a) => a.name)));
    assert.equal(anim.tracks.length, 1, 'one weights channel');
    assert.ok(Math.abs(anim.duration - clip.times[clip.times.length - 1]) <= TOL);
    const [apex] = await page.evaluate(([n, t]) => window.gltfClip.sample(n, t), [name, [APEX_T]]);
    assert.equal(Object.keys(apex.influences).length, 52, 'the 52 morph targets of facecap');
    let moved = 0;
    for (const [target, value] of Object.entries(apex.influences)) {
      const want = clip.apex[arkit[target] || target] ?? 0;
      if (want > 0) moved++;
      assert.ok(Math.abs(value - want) <= TOL, `clip ${c} ${target} at ${APEX_T} s: ${value} vs apex ${want}`);
    }
    assert.ok(moved > 0, 'the apex moves some shape');
    // Every frame: the JSON curve's value.
    const frames = await page.evaluate(([n, t]) => window.gltfClip.sample(n, t), [name, clip.times]);
    let worst = 0;
    for (const [k, f] of frames.entries()) {
      for (const [target, value] of Object.entries(f.influences)) {
        const curve = clip.weights[arkit[target] || target];
        worst = Math.max(worst, Math.abs(value - (curve ? curve[k] : 0)));
      }
    }
    console.log(`clip ${c}: ${clip.times.length} frames, delay ${clip.delay.side} ${clip.delay.ms.toFixed(1)} ms, ` +
      `largest |influence - JSON weight| ${worst.toExponential(2)}`);
    assert.ok(worst <= TOL, 'largest difference ' + worst);
  }
  assert.deepEqual(problems.pageErrors, []);
  await page.close();
});
