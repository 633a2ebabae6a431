// Shared helpers of the browser tests: a real `smiled serve` on a free port with a temp
// database and the demo survey, and headless Debian chromium through playwright-core
// (never a downloaded browser).
//
// Environment (set by tests/browser/CMakeLists.txt; defaults for running by hand):
//   SMILED_BIN                  the smiled executable
//   SMILED_BROWSER_NODE_MODULES where `npm ci` put playwright-core (default ./node_modules)
//   SMILED_BROWSER_ARTIFACTS    screenshots and server logs (default ./artifacts)
//   SMILED_CHROMIUM             the browser (default /usr/bin/chromium)
//   SMILED_BROWSER_SERVE_ARGS   extra `smiled serve` arguments, space-separated
import { spawn, execFileSync } from 'node:child_process';
import { createRequire } from 'node:module';
import fs from 'node:fs';
import net from 'node:net';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const here = path.dirname(fileURLToPath(import.meta.url));
const root = path.resolve(here, '..');

export const ARTIFACTS = process.env.SMILED_BROWSER_ARTIFACTS || path.join(root, 'artifacts');
fs.mkdirSync(ARTIFACTS, { recursive: true });

// The node_modules folder that holds `pkg` (SMILED_BROWSER_NODE_MODULES first, then
// tests/browser/node_modules); throws when neither does.
export function nodeModulesDir(pkg) {
  const dirs = [process.env.SMILED_BROWSER_NODE_MODULES, path.join(root, 'node_modules')].filter(Boolean);
  for (const dir of dirs) {
    if (fs.existsSync(path.join(dir, pkg, 'package.json'))) return dir;
  }
  throw new Error(pkg + ' is not installed (run `npm ci` in tests/browser or the browser.setup test); looked in ' + dirs.join(', '));
}

export function loadPlaywright() {
  return createRequire(path.join(nodeModulesDir('playwright-core'), 'noop.js'))('playwright-core');
}

export function smiledBin() {
  const bin = process.env.SMILED_BIN || path.resolve(root, '../../build/web/server/smiled');
  if (!fs.existsSync(bin)) throw new Error('smiled executable not found: ' + bin + ' (set SMILED_BIN)');
  return bin;
}

export function tempDir(prefix) {
  return fs.mkdtempSync(path.join(os.tmpdir(), prefix));
}

export async function freePort() {
  return new Promise((resolve, reject) => {
    const srv = net.createServer();
    srv.unref();
    srv.on('error', reject);
    srv.listen(0, '127.0.0.1', () => {
      const { port } = srv.address();
      srv.close(() => resolve(port));
    });
  });
}

export const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

// Polls fn() until it returns a truthy value (returned) or `timeoutMs` passes (throws).
export async function until(what, fn, timeoutMs = 30000, everyMs = 250) {
  const deadline = Date.now() + timeoutMs;
  let last;
  for (;;) {
    try {
      const v = await fn();
      if (v) return v;
    } catch (e) {
      if (e && e.fatal) throw e;
      last = e;
    }
    if (Date.now() > deadline) {
      throw new Error('timed out after ' + timeoutMs + ' ms waiting for ' + what + (last ? ': ' + last.message : ''));
    }
    await sleep(everyMs);
  }
}

export async function getJson(url, init) {
  const res = await fetch(url, init);
  const text = await res.text();
  let body = null;
  try { body = text ? JSON.parse(text) : null; } catch (e) { body = text; }
  return { status: res.status, headers: res.headers, body };
}

// A running `smiled serve`. start() waits for /healthz; stop() sends SIGTERM (SIGKILL after
// 10 s) and waits for the exit. The same instance can be started again on the same
// database and port.
export class SmiledServer {
  constructor({ name, db, port, demo = true, args = [] }) {
    this.name = name;
    this.db = db;
    this.port = port;
    this.demo = demo;
    this.args = args;  // extra `smiled serve` arguments of this server
    this.proc = null;
    this.starts = 0;
  }

  get base() { return 'http://127.0.0.1:' + this.port; }

  async start() {
    const args = ['serve', '--bind', '127.0.0.1', '--port', String(this.port), '--db', this.db];
    if (this.demo) args.push('--demo');
    args.push(...this.args);
    const extra = (process.env.SMILED_BROWSER_SERVE_ARGS || '').split(' ').filter(Boolean);
    args.push(...extra);
    this.starts++;
    const log = fs.openSync(path.join(ARTIFACTS, this.name + '.server.' + this.starts + '.log'), 'w');
    const proc = spawn(smiledBin(), args, { stdio: ['ignore', log, log], env: Object.assign({}, process.env) });
    this.proc = proc;
    this.exited = new Promise((resolve) => proc.on('exit', (code, signal) => { fs.closeSync(log); resolve({ code, signal }); }));
    let exitedEarly = null;
    this.exited.then((r) => { exitedEarly = r; });
    await until('smiled to answer /healthz on ' + this.base, async () => {
      if (exitedEarly) {
        const logFile = path.join(ARTIFACTS, this.name + '.server.' + this.starts + '.log');
        const err = new Error('smiled exited early: ' + JSON.stringify(exitedEarly) + '; its log (' + logFile + '):\n' +
          fs.readFileSync(logFile, 'utf8').slice(-2000));
        err.fatal = true;
        throw err;
      }
      const r = await fetch(this.base + '/healthz');
      return r.status === 200;
    }, 60000, 200);
  }

  // Waits until a model is published (the demo survey is trained in the background).
  async ready(timeoutMs = 180000) {
    await until('a published model (/readyz 200)', async () => (await fetch(this.base + '/readyz')).status === 200, timeoutMs, 500);
  }

  async stop() {
    if (!this.proc || this.proc.exitCode !== null || this.proc.signalCode !== null) return;
    const timer = setTimeout(() => this.proc.kill('SIGKILL'), 10000);
    this.proc.kill('SIGTERM');
    await this.exited;
    clearTimeout(timer);
    this.proc = null;
  }
}

// Chromium flags for WebGL without a GPU: ANGLE on SwiftShader (software), which recent
// chromium only allows with --enable-unsafe-swiftshader.
export const WEBGL_SWIFTSHADER_ARGS = ['--use-angle=swiftshader', '--enable-unsafe-swiftshader'];

// Headless Debian chromium with a fresh profile; collects console errors, page errors and
// failed requests per page. Options: webgl (true: WebGL on SwiftShader instead of
// --disable-gpu), viewport.
export async function launchBrowser(name, { webgl = false, viewport = { width: 1280, height: 900 } } = {}) {
  const { chromium } = loadPlaywright();
  const executablePath = process.env.SMILED_CHROMIUM || '/usr/bin/chromium';
  const userDataDir = tempDir('smiled-chromium-' + name + '-');
  const context = await chromium.launchPersistentContext(userDataDir, {
    executablePath,
    headless: true,
    viewport,
    args: ['--headless', '--no-sandbox', ...(webgl ? WEBGL_SWIFTSHADER_ARGS : ['--disable-gpu']), '--disable-quic',
      '--no-first-run', '--disable-background-networking', '--disable-component-update', '--disable-sync'],
  });
  const close = async () => {
    await context.close().catch(() => {});
    fs.rmSync(userDataDir, { recursive: true, force: true });
  };
  return { context, close };
}

export function watchPage(page) {
  const problems = { console: [], pageErrors: [], failedRequests: [], badResponses: [] };
  page.on('console', (msg) => {
    if (msg.type() !== 'error') return;
    const where = msg.location() && msg.location().url ? ' @ ' + msg.location().url : '';
    problems.console.push(msg.text() + where);
  });
  page.on('pageerror', (err) => problems.pageErrors.push(String(err && err.stack ? err.stack : err)));
  page.on('requestfailed', (req) => problems.failedRequests.push(req.url() + ' ' + (req.failure() ? req.failure().errorText : '')));
  page.on('response', (res) => {
    if (res.status() >= 400) problems.badResponses.push(res.status() + ' ' + res.url());
  });
  return problems;
}

export async function screenshot(page, name) {
  const file = path.join(ARTIFACTS, name + '.png');
  await page.screenshot({ path: file, fullPage: true });
  return file;
}

// Rows of the responses table for `id` (id, face_id, participant_id, quality, intent,
// shown_ms), read with the sqlite3 CLI: no HTTP route returns stored responses. The CLI is
// a test dependency (docker/debian-packages.txt); without it this throws, so a database
// check never passes by being skipped.
export function sqliteResponse(db, id) {
  if (!/^[0-9a-fA-F-]{36}$/.test(id)) throw new Error('not a uuid: ' + id);
  let out;
  try {
    out = execFileSync('sqlite3', ['-readonly', '-json', db,
      "SELECT id, face_id, participant_id, quality, intent, shown_ms FROM responses WHERE id = '" + id + "'"]).toString();
  } catch (e) {
    if (e.code === 'ENOENT') throw new Error('the sqlite3 CLI is not installed (Debian: sqlite3); the browser tests read the database with it');
    throw e;
  }
  return out.trim() ? JSON.parse(out) : [];
}

// Console errors other than the failed load of an optional endpoint: GET /v1/survey/config
// may be absent (the survey then uses the defaults of DESIGN §6).
export function unexpectedConsole(problems, extra) {
  const allowed = [/^Failed to load resource: .* @ https?:\/\/[^/]+\/v1\/survey\/config$/];
  if (extra) allowed.push(extra);
  return problems.console.filter((t) => !allowed.some((re) => re.test(t)));
}
