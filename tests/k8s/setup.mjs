// k8s.setup: installs kubernetes-models and yaml from the committed package-lock.json into
// <dest>/node_modules with `npm ci` (skipped when <dest> already holds exactly the locked
// packages; ../browser/lib/npm-ci.mjs).
//   node setup.mjs <dest-dir>
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { installLocked } from '../browser/lib/npm-ci.mjs';

const here = path.dirname(fileURLToPath(import.meta.url));
installLocked({
  from: here, dest: path.resolve(process.argv[2] || here), marker: 'kubernetes-models', label: 'k8s.setup',
});
