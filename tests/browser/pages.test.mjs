// The web routes over plain HTTP against a real `smiled serve`: pages and assets with their
// content types and cache validators, the /survey → /survey/ redirect, and /v1/render.svg
// (valid SVG for good points, 422 problem+json naming each bad field).
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import path from 'node:path';
import { SmiledServer, freePort, tempDir } from './lib/harness.mjs';

let server;

before(async () => {
  const dir = tempDir('smiled-browser-pages-');
  server = new SmiledServer({ name: 'pages', db: path.join(dir, 'smiled.db'), port: await freePort(), demo: false });
  await server.start();
});

after(async () => { if (server) await server.stop(); });

test('pages: /survey/ and /dashboard/ and their assets, with ETags', async () => {
  for (const [url, type] of [
    ['/survey/', 'text/html'], ['/survey/index.html', 'text/html'], ['/survey/survey.js', 'text/javascript'],
    ['/survey/survey.css', 'text/css'], ['/dashboard/', 'text/html'], ['/dashboard/dashboard.js', 'text/javascript'],
    ['/dashboard/charts.js', 'text/javascript'], ['/common/smiled.js', 'text/javascript'], ['/common/base.css', 'text/css'],
  ]) {
    const res = await fetch(server.base + url);
    assert.equal(res.status, 200, url);
    assert.ok(res.headers.get('content-type').startsWith(type), url + ': ' + res.headers.get('content-type'));
    const etag = res.headers.get('etag');
    // Node's fetch asks for gzip: the gzip'd representation has its own validator.
    assert.match(etag, /^"[0-9a-f]{16}-gzip"$/, url);
    assert.equal(res.headers.get('vary'), 'Accept-Encoding', url);
    assert.equal(res.headers.get('x-content-type-options'), 'nosniff');
    const again = await fetch(server.base + url, { headers: { 'If-None-Match': etag } });
    assert.equal(again.status, 304, url + ' revalidation');
  }
  const html = await fetch(server.base + '/survey/');
  assert.match(html.headers.get('content-security-policy') || '', /default-src 'self'/);
});

test('pages: /survey redirects to /survey/ keeping the query; unknown assets are 404', async () => {
  const res = await fetch(server.base + '/survey?participant_id=p%201', { redirect: 'manual' });
  assert.equal(res.status, 308);
  assert.equal(res.headers.get('location'), '/survey/?participant_id=p%201');
  const dash = await fetch(server.base + '/dashboard', { redirect: 'manual' });
  assert.equal(dash.status, 308);
  for (const url of ['/survey/nope.js', '/common/', '/common/nope.css', '/dashboard/x/../../etc/passwd']) {
    const r = await fetch(server.base + url);
    assert.ok(r.status === 404 || r.status === 400, url + ' → ' + r.status);
  }
});

test('pages: /v1/render.svg draws a point and names bad fields', async () => {
  const ok = await fetch(server.base + '/v1/render.svg?lip_corner_angle=11.38&lip_corner_extension=0.4667&dental_show=0.2004&label=High');
  assert.equal(ok.status, 200);
  assert.ok(ok.headers.get('content-type').startsWith('image/svg+xml'));
  const svg = await ok.text();
  assert.match(svg, /^<\?xml version="1.0" encoding="UTF-8"\?>\n<svg xmlns="http:\/\/www.w3.org\/2000\/svg"/);
  assert.match(svg, /id="teeth"/);
  assert.match(svg, />High<\/text>/);
  const etag = ok.headers.get('etag');
  const again = await fetch(server.base + '/v1/render.svg?lip_corner_angle=11.38&lip_corner_extension=0.4667&dental_show=0.2004&label=High', { headers: { 'If-None-Match': etag } });
  assert.equal(again.status, 304);

  const cases = [
    ['lip_corner_angle=nan&lip_corner_extension=0.4&dental_show=0', ['query.lip_corner_angle']],
    ['lip_corner_angle=inf&lip_corner_extension=0.4&dental_show=0', ['query.lip_corner_angle']],
    ['lip_corner_angle=1e999&lip_corner_extension=0.4&dental_show=0', ['query.lip_corner_angle']],
    ['lip_corner_angle=5abc&lip_corner_extension=0.4&dental_show=0', ['query.lip_corner_angle']],
    ['lip_corner_angle=%205&lip_corner_extension=0.4&dental_show=0', ['query.lip_corner_angle']],
    ['lip_corner_angle=0x10&lip_corner_extension=0.4&dental_show=0', ['query.lip_corner_angle']],
    ['lip_corner_angle=61&lip_corner_extension=0&dental_show=-1', ['query.lip_corner_angle', 'query.lip_corner_extension', 'query.dental_show']],
    ['lip_corner_extension=0.4&dental_show=0', ['query.lip_corner_angle']],
    ['lip_corner_angle=1&lip_corner_angle=2&lip_corner_extension=0.4&dental_show=0', ['query.lip_corner_angle']],
    ['lip_corner_angle=1&lip_corner_extension=0.4&dental_show=0&size=9999', ['query.size']],
    ['lip_corner_angle=1&lip_corner_extension=0.4&dental_show=0&background=url(x)', ['query.background']],
  ];
  for (const [q, fields] of cases) {
    const r = await fetch(server.base + '/v1/render.svg?' + q);
    assert.equal(r.status, 422, q);
    assert.ok(r.headers.get('content-type').startsWith('application/problem+json'), q);
    const body = await r.json();
    assert.equal(body.status, 422);
    assert.deepEqual(body.errors.map((e) => e.path), fields, q);
  }
});
