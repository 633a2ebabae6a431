// openapi.redocly.setup: installs the pinned @redocly/cli from the committed
// package-lock.json into <dest>/node_modules with `npm ci` (test stage only, never at build
// time; the npm registry is the only network it may use). When <dest> already holds exactly
// the locked packages, nothing is fetched; npm ci runs with --prefer-offline, so a warm npm
// cache suffices. Same scheme as tests/browser/setup.mjs.
//   node setup.mjs <dest-dir>
import { execFileSync } from 'node:child_process';
import crypto from 'node:crypto';
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const here = path.dirname(fileURLToPath(import.meta.url));
const dest = path.resolve(process.argv[2] || here);
const files = ['package.json', 'package-lock.json'];
const hash = crypto.createHash('sha256');
for (const f of files) hash.update(fs.readFileSync(path.join(here, f)));
const digest = hash.digest('hex');
const stamp = path.join(dest, 'node_modules', '.smiled-lock-sha256');
const installed = path.join(dest, 'node_modules', '@redocly', 'cli', 'package.json');

if (fs.existsSync(stamp) && fs.readFileSync(stamp, 'utf8').trim() === digest && fs.existsSync(installed)) {
  console.log('openapi.redocly.setup: @redocly/cli already installed in ' + dest + ' (lock unchanged)');
  process.exit(0);
}
fs.mkdirSync(dest, { recursive: true });
if (dest !== here) {
  for (const f of files) fs.copyFileSync(path.join(here, f), path.join(dest, f));
}
try {
  execFileSync('npm', ['ci', '--no-audit', '--no-fund', '--prefer-offline', '--ignore-scripts'], {
    cwd: dest, stdio: 'inherit',
  });
} catch (e) {
  console.error('openapi.redocly.setup: `npm ci` failed in ' + dest + ' (offline with a cold npm cache?). ' +
    'Run it once with access to the npm registry.');
  process.exit(1);
}
fs.writeFileSync(stamp, digest + '\n');
const version = JSON.parse(fs.readFileSync(installed, 'utf8')).version;
console.log('openapi.redocly.setup: @redocly/cli ' + version + ' installed in ' + dest);
