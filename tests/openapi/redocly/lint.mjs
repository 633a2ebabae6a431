// openapi.redocly: `redocly lint` of the OpenAPI document with the root redocly.yaml;
// fails on any error OR warning (redocly itself exits 0 on warnings). Prints the findings
// in redocly's stylish format, then the totals.
//   node lint.mjs <node_modules dir> <redocly.yaml> <openapi.json>
import { spawnSync } from 'node:child_process';
import path from 'node:path';

const [modules, config, doc] = process.argv.slice(2);
if (!modules || !config || !doc) {
  console.error('usage: node lint.mjs <node_modules dir> <redocly.yaml> <openapi.json>');
  process.exit(2);
}
const cli = path.join(modules, '@redocly', 'cli', 'bin', 'cli.js');
// No telemetry, no update check: the lint needs no network at all.
const env = Object.assign({}, process.env, {
  REDOCLY_TELEMETRY: 'off', REDOCLY_SUPPRESS_UPDATE_NOTICE: 'true', REDOCLY_SUPPRESS_NOTIFICATIONS: 'true',
});
function lint(format) {
  return spawnSync(process.execPath, [cli, 'lint', '--config', config, '--format', format, doc],
    { env, encoding: 'utf8', maxBuffer: 64 << 20 });
}

const human = lint('stylish');
process.stdout.write(human.stdout);
process.stdout.write(human.stderr);
const run = lint('json');
let totals;
try {
  totals = JSON.parse(run.stdout).totals;
} catch (e) {
  process.stderr.write(run.stderr);
  console.error('openapi.redocly: could not read redocly\'s JSON report (exit ' + run.status + ')');
  process.exit(1);
}
console.log('openapi.redocly: %d errors, %d warnings, %d ignored', totals.errors, totals.warnings,
  totals.ignored);
process.exit(totals.errors === 0 && totals.warnings === 0 && totals.ignored === 0 && run.status === 0 ? 0 : 1);
