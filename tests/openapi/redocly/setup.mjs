// openapi.redocly.setup: installs the pinned @redocly/cli from the committed
// package-lock.json into <dest>/node_modules with `npm ci`, in the test stage (never at
// build time). Skipped when <dest> already holds exactly the locked packages (the same
// helper as browser.setup: tests/browser/lib/npm-ci.mjs).
//   node setup.mjs <dest-dir>
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { installLocked } from '../../browser/lib/npm-ci.mjs';

const here = path.dirname(fileURLToPath(import.meta.url));
installLocked({
  from: here, dest: path.resolve(process.argv[2] || here), marker: '@redocly/cli', label: 'openapi.redocly.setup',
});
