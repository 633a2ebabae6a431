// browser.rig_render (issue 20, the Rendering proof): what a game developer sees. facecap.glb
// (shared rigs: 52 ARKit morph targets, EXT_meshopt_compression + KHR_mesh_quantization) is
// registered with a real `smiled serve --demo`, default smiles are fetched at every level of
// the demo model (GET /v1/rigs/{id}/smiles, no solve options), and three.js from npm renders
// them in Debian chromium (WebGL on SwiftShader) with a fixed frontal camera: neutral + 4
// smiles per level, saved as one PNG grid in the artifacts folder (path printed).
//
// Requirements (numbers from the page, see rig_render/page.mjs for the measures):
//   - High: both mouth corners (vertices from facecap.landmarks.json) rise, computed on the CPU
//     from the morph targets, by at least RISE_MIN_CM each;
//   - every default smile's mouth-region mirror difference is at most MIRROR_RATIO_MAX times
//     the neutral's (the neutral's is the texture's own asymmetry, the floor).
// Skipped (exit 77, by tests/run-needing-rigs.sh) when the shared rigs are absent.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { ARTIFACTS, SmiledServer, launchBrowser, watchPage, freePort, tempDir, getJson, nodeModulesDir } from './lib/harness.mjs';
import { startStaticServer } from './lib/static-server.mjs';
import { facecapFiles, registerFacecapGlb, rigsDir } from './lib/rigs.mjs';

const here = path.dirname(fileURLToPath(import.meta.url));

const SEED = 20;
const COUNT = 4;
// Thresholds, from measured figures (this page, 320 px tiles; neutral mirror difference
// 0.0031). Symmetric faces: both smile shapes at 1: 1.07x the neutral's; + jawOpen 0.6:
// 1.86x; upper-up + lower-down (both sides) at 1: 2.10x (the upper teeth, which show, are
// not quite symmetric). One-sided: mouthSmile_L 0.3 alone: 6.0x; smile L 0.5 / R 0.3:
// 4.3x. Default smiles (seed 20) before issue 20: 2.9x to 23x (14x to 23x at High, where the
// right corner fell 0.27 to 0.56 cm); with its defaults: 1.05x to 1.86x, High corners up
// 0.35 to 0.45 cm on both sides. 3x lies between the symmetric and the one-sided faces.
// mouthSmile_L = 1 raises its corner 0.92 cm; a rise under 0.5 mm is no rise.
const RISE_MIN_CM = 0.05;
const MIRROR_RATIO_MAX = 3.0;
// Controls rendered with the smiles (last row): the measure must pass the symmetric ones and
// fail the one-sided one, whatever the server answers.
const CONTROLS = [
  { name: 'smiles 1', symmetric: true, rises: true, weights: { mouthSmileLeft: 1, mouthSmileRight: 1 } },
  { name: 'smiles 1 + upper-up 0.5 + jaw 0.3', symmetric: true,
    weights: { mouthSmileLeft: 1, mouthSmileRight: 1, mouthUpperUpLeft: 0.5, mouthUpperUpRight: 0.5, jawOpen: 0.3 } },
  { name: 'upper-up + lower-down 1', symmetric: true,
    weights: { mouthUpperUpLeft: 1, mouthUpperUpRight: 1, mouthLowerDownLeft: 1, mouthLowerDownRight: 1 } },
  { name: 'smile L 0.5, R 0.3', symmetric: false, weights: { mouthSmileLeft: 0.5, mouthSmileRight: 0.3 } },
];
const PAGE_OPTIONS = {
  tile: 320, label_height: 36,
  view: { fov: 18, center_y: -2.2, distance: 62 },               // rig frame, cm
  mouth_box: { half_width: 3.8, y_min: -6.8, y_max: -2.4, z: 5.5 }, // rig frame, cm
};

let server;
let browser;
let statics;
let files;
let rig;
let levels = [];
const smilesByLevel = {};
let rendered = null;  // renderGrid's answer: { info, neutral, faces, controls, png }
let dbDir;

before(async () => {
  files = facecapFiles(rigsDir());
  dbDir = tempDir('smiled-browser-rig-render-');
  server = new SmiledServer({ name: 'rig_render', db: path.join(dbDir, 'smiled.db'), port: await freePort() });
  await server.start();
  rig = await registerFacecapGlb(server.base, files);
  await server.ready(60000);
  levels = (await getJson(server.base + '/v1/model')).body.bins.map((b) => b.label);
  for (const level of levels) {
    const r = await getJson(server.base + '/v1/rigs/' + rig.id + '/smiles?' +
      new URLSearchParams({ level, count: String(COUNT), seed: String(SEED) }));
    assert.equal(r.status, 200, 'smiles at ' + level + ': ' + JSON.stringify(r.body));
    assert.equal(r.body.smiles.length, COUNT, 'smiles at ' + level);
    smilesByLevel[level] = r.body.smiles;
  }
  statics = await startStaticServer({
    '/three/': path.join(nodeModulesDir('three'), 'three'),
    '/rigs/': path.dirname(files.glb),
    '/': path.join(here, 'rig_render'),
  });
  browser = await launchBrowser('rig_render', { webgl: true });
});

after(async () => {
  if (browser) await browser.close();
  if (statics) await statics.close();
  if (server) await server.stop();
  if (dbDir) fs.rmSync(dbDir, { recursive: true, force: true });
});

// ARKit name (the API's) -> the GLB's morph target name (source_names of the rig).
const morphName = (name) => (rig.source_names && rig.source_names[name]) || name;

function morphWeights(weights) {
  const out = {};
  for (const [name, w] of Object.entries(weights)) out[morphName(name)] = w;
  return out;
}

function topWeights(weights, n = 3) {
  return Object.entries(weights).filter(([, w]) => w >= 0.05).sort((a, b) => b[1] - a[1]).slice(0, n)
    .map(([k, w]) => k + ' ' + w.toFixed(2)).join(', ');
}

const rise = (m, neutral, side) => m.corners[side][1] - neutral.corners[side][1];

// The grid: one row per level (neutral, then the smiles), then the controls row.
function gridRows() {
  const rows = levels.map((level) => ({ title: level, faces: smilesByLevel[level].map((s, k) => ({ level, index: k, name: level + ' #' + (k + 1), weights: s.weights, point: s.point, reachable: s.reachable, residual: s.residual, shape_set: s.shape_set })) }));
  rows.push({ title: 'controls', faces: CONTROLS.map((c, k) => ({ level: 'controls', index: k, name: c.name, symmetric: c.symmetric, weights: c.weights })) });
  return rows;
}

async function renderGrid(page) {
  const lm = files.landmarks.landmarks;
  const rows = gridRows();
  const info = await page.evaluate((o) => window.rigRender.setup(o), Object.assign({}, PAGE_OPTIONS, {
    glb_url: '/rigs/facecap.glb', rig_to_scene: files.rigToScene, cols: COUNT + 1, rows: rows.length,
    corners: { left: lm.mouth_corner_left, right: lm.mouth_corner_right },
  }));
  const render = (index, weights) => page.evaluate(([i, w]) => window.rigRender.renderFace(i, w), [index, morphWeights(weights)]);
  const label = (index, lines) => page.evaluate(([i, l]) => window.rigRender.label(i, l, { outline: '#6a6' }), [index, lines]);
  const neutral = await render(0, {});
  const faces = [];
  for (const [row, { title, faces: cells }] of rows.entries()) {
    if (row > 0) await render(row * (COUNT + 1), {});
    await label(row * (COUNT + 1), [title + ': neutral', 'mirror ' + neutral.mirror.toFixed(4)]);
    for (const [k, face] of cells.entries()) {
      const index = row * (COUNT + 1) + k + 1;
      face.measure = await render(index, face.weights);
      faces.push(face);
      await label(index, [face.name + '  L ' + rise(face.measure, neutral, 'left').toFixed(2) + '  R ' +
        rise(face.measure, neutral, 'right').toFixed(2) + ' cm  mirror ' + (face.measure.mirror / neutral.mirror).toFixed(1) + 'x',
      topWeights(face.weights)]);
    }
  }
  const png = path.join(ARTIFACTS, 'rig_render.png');
  fs.writeFileSync(png, Buffer.from((await page.evaluate(() => window.rigRender.png())).split(',')[1], 'base64'));
  return { info, neutral, faces: faces.filter((f) => f.level !== 'controls'), controls: faces.filter((f) => f.level === 'controls'), png };
}

function report(r) {
  const rows = [...r.faces, ...r.controls].map((f) => ({
    face: f.name,
    left_rise_cm: +rise(f.measure, r.neutral, 'left').toFixed(3),
    right_rise_cm: +rise(f.measure, r.neutral, 'right').toFixed(3),
    mirror: +f.measure.mirror.toFixed(4),
    mirror_vs_neutral: +(f.measure.mirror / r.neutral.mirror).toFixed(2),
    shape_set: f.shape_set || '',
    weights: topWeights(f.weights, 4),
  }));
  console.log('rig_render: WebGL ' + r.info.webgl + '; neutral mirror difference ' + r.neutral.mirror.toFixed(4));
  console.table(rows);
  const json = path.join(ARTIFACTS, 'rig_render.json');
  fs.writeFileSync(json, JSON.stringify({
    rig: rig.id, seed: SEED, count: COUNT, levels, thresholds: { RISE_MIN_CM, MIRROR_RATIO_MAX },
    page: PAGE_OPTIONS, info: r.info, neutral: r.neutral, faces: r.faces, controls: r.controls, rows,
  }, null, 1));
  console.log('rig_render: grid ' + r.png);
  console.log('rig_render: figures ' + json);
}

test('rig render: facecap.glb in three.js, neutral + ' + COUNT + ' default smiles per level, saved as a grid', async () => {
  assert.ok(levels.length >= 2, 'the demo model has levels: ' + levels.join(', '));
  const page = await browser.context.newPage();
  const problems = watchPage(page);
  await page.goto(statics.base + '/index.html');
  await page.waitForSelector('body[data-state="ready"]', { timeout: 30000 });
  rendered = await renderGrid(page);
  report(rendered);
  await page.close();

  const { info, neutral } = rendered;
  const faces = [...rendered.faces, ...rendered.controls];
  assert.equal(info.morph_names.length, rig.blendshapes.length, 'the GLB mesh has the rig\'s morph targets');
  for (const f of faces) assert.deepEqual(f.measure.unknown, [], 'every weight names a morph target');
  // The frame is right: unmorphed corners are the rig JSON's control points (cm, rig frame).
  const rigJson = JSON.parse(fs.readFileSync(path.join(rigsDir(), 'facecap.rig.json'), 'utf8'));
  for (const side of ['left', 'right']) {
    const want = rigJson.control_points['mouth_corner_' + side];
    neutral.corners[side].forEach((v, k) => assert.ok(Math.abs(v - want[k]) < 0.01, side + ' corner ' + neutral.corners[side] + ' vs ' + want));
  }
  // The CPU morph agrees with three's own (Mesh.getVertexPosition).
  for (const f of faces) assert.ok(f.measure.cpu_vs_three < 1e-4, 'CPU morph vs three: ' + f.measure.cpu_vs_three);
  // Something was drawn: the mouth box has contrast, and the neutral is near its mirror.
  assert.ok(neutral.contrast > 0.1, 'mouth region contrast ' + neutral.contrast);
  assert.ok(neutral.mirror < 0.01, 'the frontal neutral is near-symmetric: ' + neutral.mirror);
  assert.deepEqual(problems.pageErrors, []);
  assert.deepEqual(problems.console, []);
  // No bad responses. (failedRequests is not checked: chromium reports the loader's
  // streamed fetches of the .glb and the basis transcoder as net::ERR_ABORTED after they
  // completed, some runs and not others; the rendered faces show they loaded.)
  assert.deepEqual(problems.badResponses, []);
});

test('rig render: at High both mouth corners rise (CPU morph of the corner vertices)', () => {
  assert.ok(rendered, 'rendered');
  const high = rendered.faces.filter((f) => f.level.toLowerCase() === 'high');
  assert.equal(high.length, COUNT, 'the demo model has a High level');
  const low = high.filter((f) => ['left', 'right'].some((s) => rise(f.measure, rendered.neutral, s) < RISE_MIN_CM));
  assert.deepEqual(low.map((f) => f.name + ': L ' + rise(f.measure, rendered.neutral, 'left').toFixed(3) +
    ' R ' + rise(f.measure, rendered.neutral, 'right').toFixed(3) + ' cm (' + topWeights(f.weights) + ')'), [],
  'both corners rise by >= ' + RISE_MIN_CM + ' cm');
});

test('rig render: the mirror measure passes symmetric controls and fails a one-sided one', () => {
  assert.ok(rendered, 'rendered');
  const limit = MIRROR_RATIO_MAX * rendered.neutral.mirror;
  for (const c of rendered.controls) {
    const ratio = c.measure.mirror / rendered.neutral.mirror;
    assert.equal(c.measure.mirror <= limit, c.symmetric, c.name + ': ' + ratio.toFixed(2) + 'x the neutral (limit ' + MIRROR_RATIO_MAX + 'x)');
    if (c.rises) {
      for (const side of ['left', 'right']) assert.ok(rise(c.measure, rendered.neutral, side) > 0.5, c.name + ': ' + side + ' corner rises > 0.5 cm');
    }
  }
});

test('rig render: default smiles are about as mirror-symmetric as the neutral', () => {
  assert.ok(rendered, 'rendered');
  const limit = MIRROR_RATIO_MAX * rendered.neutral.mirror;
  const lopsided = rendered.faces.filter((f) => f.measure.mirror > limit);
  assert.deepEqual(lopsided.map((f) => f.name + ': ' + (f.measure.mirror / rendered.neutral.mirror).toFixed(2) +
    'x (' + topWeights(f.weights) + ')'), [], 'mouth mirror difference <= ' + MIRROR_RATIO_MAX + 'x the neutral\'s (' + limit.toFixed(4) + ')');
});
