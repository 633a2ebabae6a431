// Installs the packages of a committed package-lock.json into <dest>/node_modules with
// `npm ci` (the test stage's fixtures: browser.setup, openapi.redocly.setup). Offline-
// tolerant: when <dest> already holds exactly the locked packages (a stamp of the lock's
// hash), nothing is fetched; npm ci runs with --prefer-offline, so a warm npm cache
// suffices, and with --ignore-scripts. The npm registry is the only network it may use.
import { execFileSync } from 'node:child_process';
import crypto from 'node:crypto';
import fs from 'node:fs';
import path from 'node:path';

// from: the folder with package.json and package-lock.json; dest: where node_modules goes;
// marker: the package whose presence means "installed" (e.g. 'playwright-core');
// label: the test name for messages; env: extra environment for npm.
// Returns the marker's installed version; exits the process with 1 when npm ci fails.
export function installLocked({ from, dest, marker, label, env = {} }) {
  const files = ['package.json', 'package-lock.json'];
  const hash = crypto.createHash('sha256');
  for (const f of files) hash.update(fs.readFileSync(path.join(from, f)));
  const digest = hash.digest('hex');
  const stamp = path.join(dest, 'node_modules', '.smiled-lock-sha256');
  const installed = path.join(dest, 'node_modules', marker, 'package.json');
  const version = () => JSON.parse(fs.readFileSync(installed, 'utf8')).version;

  if (fs.existsSync(stamp) && fs.readFileSync(stamp, 'utf8').trim() === digest && fs.existsSync(installed)) {
    console.log(label + ': ' + marker + ' already installed in ' + dest + ' (lock unchanged)');
    return version();
  }
  fs.mkdirSync(dest, { recursive: true });
  if (path.resolve(dest) !== path.resolve(from)) {
    for (const f of files) fs.copyFileSync(path.join(from, f), path.join(dest, f));
  }
  try {
    execFileSync('npm', ['ci', '--no-audit', '--no-fund', '--prefer-offline', '--ignore-scripts'], {
      cwd: dest, stdio: 'inherit', env: Object.assign({}, process.env, env),
    });
  } catch (e) {
    console.error(label + ': `npm ci` failed in ' + dest + ' (offline with a cold npm cache?). ' +
      'Run it once with access to the npm registry, or copy ' + path.join(from, 'node_modules') + ' there.');
    process.exit(1);
  }
  fs.writeFileSync(stamp, digest + '\n');
  console.log(label + ': ' + marker + ' ' + version() + ' installed in ' + dest);
  return version();
}
