// browser.setup: installs playwright-core from the committed package-lock.json into
// <dest>/node_modules with `npm ci` (no browser is ever downloaded: playwright-core has no
// install script, and the tests use Debian's /usr/bin/chromium). Skipped when <dest>
// already holds exactly the locked packages (lib/npm-ci.mjs).
//   node setup.mjs <dest-dir>
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { installLocked } from './lib/npm-ci.mjs';

const here = path.dirname(fileURLToPath(import.meta.url));
installLocked({
  from: here, dest: path.resolve(process.argv[2] || here), marker: 'playwright-core', label: 'browser.setup',
  env: { PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD: '1' },
});
