// browser.setup: installs playwright-core from the committed package-lock.json into
// <dest>/node_modules with `npm ci` (no browser is ever downloaded: playwright-core has no
// install script, and the tests use Debian's /usr/bin/chromium). Offline-tolerant: when the
// destination already holds exactly the locked packages, nothing is fetched; npm ci also
// runs with --prefer-offline so a warm npm cache suffices.
//   node setup.mjs <dest-dir>
import { execFileSync } from 'node:child_process';
import crypto from 'node:crypto';
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const here = path.dirname(fileURLToPath(import.meta.url));
const dest = path.resolve(process.argv[2] || here);
fs.mkdirSync(dest, { recursive: true });
const lock = fs.readFileSync(path.join(here, 'package-lock.json'));
const hash = crypto.createHash('sha256').update(lock).update(fs.readFileSync(path.join(here, 'package.json'))).digest('hex');
const stamp = path.join(dest, 'node_modules', '.smiled-lock-sha256');
const installed = path.join(dest, 'node_modules', 'playwright-core', 'package.json');

if (fs.existsSync(stamp) && fs.readFileSync(stamp, 'utf8').trim() === hash && fs.existsSync(installed)) {
  console.log('browser.setup: playwright-core already installed in ' + dest + ' (lock unchanged)');
  process.exit(0);
}
if (dest !== here) {
  fs.copyFileSync(path.join(here, 'package.json'), path.join(dest, 'package.json'));
  fs.copyFileSync(path.join(here, 'package-lock.json'), path.join(dest, 'package-lock.json'));
}
try {
  execFileSync('npm', ['ci', '--no-audit', '--no-fund', '--prefer-offline', '--ignore-scripts'], {
    cwd: dest, stdio: 'inherit', env: Object.assign({}, process.env, { PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD: '1' }),
  });
} catch (e) {
  console.error('browser.setup: `npm ci` failed in ' + dest + ' (offline with a cold npm cache?). ' +
    'Run it once with network access, or copy tests/browser/node_modules there.');
  process.exit(1);
}
fs.writeFileSync(stamp, hash + '\n');
const version = JSON.parse(fs.readFileSync(installed, 'utf8')).version;
console.log('browser.setup: playwright-core ' + version + ' installed in ' + dest);
