// k8s.validate: an offline check of the Kubernetes manifests in docker/k8s.
//   node validate.mjs <node_modules> <repository root>
// - every document of every docker/k8s/*.yaml (kustomization.yaml aside) parses, and
//   validates against the Kubernetes API schema of its apiVersion and kind (the pinned
//   kubernetes-models validators: types, formats, enums, required fields);
// - no field unknown to that schema (a misspelt field is silently dropped by the API
//   server): every field the validator never read is one;
// - references hold: selectors match their pod templates, Services select a workload,
//   named probe ports exist, Secrets and ConfigMaps named exist (the Secret's shape in
//   secret.example.yaml), the HPA targets the replicas' Deployment, the StatefulSet's
//   serviceName is a headless Service, the replicas' --replica-of is the primary Service;
// - kustomization.yaml lists every manifest (secret.example.yaml aside), and
//   nginx-configmap.yaml is what docker/render_nginx.py makes from docker/nginx.conf now.
// First a self-test: a misspelt field, a wrong type and a missing required field in a
// copy of a manifest must each be reported, so the check can fail.
import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import { createRequire } from 'node:module';
import path from 'node:path';

const [modulesDir, root] = process.argv.slice(2);
if (!modulesDir || !root) {
  console.error('usage: node validate.mjs <node_modules> <repository root>');
  process.exit(2);
}
const require = createRequire(path.join(path.resolve(modulesDir), 'x.js'));
const YAML = require('yaml');
const k8sDir = path.join(root, 'docker', 'k8s');

// The kubernetes-models module of an apiVersion: "v1" → kubernetes-models/v1,
// "apps/v1" → kubernetes-models/apps/v1.
function modelClass(apiVersion, kind) {
  let mod;
  try {
    mod = require('kubernetes-models/' + apiVersion);
  } catch {
    return null;
  }
  return typeof mod[kind] === 'function' ? mod[kind] : null;
}

// A copy of `value` whose objects record which of their keys were read.
function tracked(value, where, objects) {
  if (Array.isArray(value)) return value.map((v, i) => tracked(v, `${where}[${i}]`, objects));
  if (value === null || typeof value !== 'object') return value;
  const read = new Set();
  const copy = {};
  for (const k of Object.keys(value)) copy[k] = tracked(value[k], `${where}.${k}`, objects);
  objects.push({ where, keys: Object.keys(value), read });
  return new Proxy(copy, {
    get(target, key, receiver) {
      if (typeof key === 'string') read.add(key);
      return Reflect.get(target, key, receiver);
    },
  });
}

// Problems of one document: schema errors, then unknown fields.
function schemaProblems(doc) {
  if (!doc || typeof doc !== 'object') return ['not a mapping'];
  const Model = modelClass(String(doc.apiVersion), String(doc.kind));
  if (!Model) return [`unknown apiVersion/kind ${doc.apiVersion}/${doc.kind}`];
  const problems = [];
  const objects = [];
  try {
    Model.prototype.validate.call(tracked(doc, '', objects));
  } catch (e) {
    for (const line of String(e.message).split('\n')) if (line.trim()) problems.push(line.trim());
  }
  // The outermost unknown field only (what lies under it was never read either).
  const unknown = [];
  for (const o of objects) for (const k of o.keys) if (!o.read.has(k)) unknown.push(`${o.where}.${k}`.slice(1));
  for (const u of unknown) {
    if (!unknown.some((v) => v !== u && (u.startsWith(v + '.') || u.startsWith(v + '[')))) problems.push(`unknown field ${u}`);
  }
  return problems;
}

function loadDocs(file) {
  const docs = YAML.parseAllDocuments(fs.readFileSync(file, 'utf8'));
  const out = [];
  for (const d of docs) {
    for (const e of [...d.errors, ...d.warnings]) fail(`${path.basename(file)}: ${e.message}`);
    const js = d.toJS();
    if (js !== null && js !== undefined) out.push(js);
  }
  return out;
}

let failures = 0;
function fail(msg) {
  failures += 1;
  console.log('k8s: FAIL ' + msg);
}

// ---- self-test ----------------------------------------------------------------------------
const replicasFile = path.join(k8sDir, 'replicas.yaml');
const deployment = loadDocs(replicasFile).find((d) => d.kind === 'Deployment');
if (!deployment) {
  fail('self-test: replicas.yaml has no Deployment');
} else {
  if (schemaProblems(deployment).length) fail('self-test: the replicas Deployment must be valid');
  const mutants = [
    ['a misspelt field (spec.replica)', (d) => { d.spec.replica = d.spec.replicas; delete d.spec.replicas; }, /unknown field spec\.replica$/],
    ['a misspelt nested field (httpGet.pth)', (d) => { const h = d.spec.template.spec.containers[0].readinessProbe.httpGet; h.pth = h.path; delete h.path; }, /readinessProbe\.httpGet\.pth/],
    ['a string for an integer (replicas: "2")', (d) => { d.spec.replicas = '2'; }, /replicas must be integer/],
    ['a missing required field (containers[0].name)', (d) => { delete d.spec.template.spec.containers[0].name; }, /required property '?name'?/],
  ];
  for (const [what, mutate, expected] of mutants) {
    const copy = structuredClone(deployment);
    let problems;
    try {
      mutate(copy);
      problems = schemaProblems(copy);
    } catch (e) {
      problems = [`the mutation failed: ${e.message}`];
    }
    if (!problems.some((p) => expected.test(p))) fail(`self-test: ${what} was not reported (got: ${problems.join('; ') || 'nothing'})`);
  }
  console.log(`k8s: self-test: ${mutants.length} broken copies of the replicas Deployment each reported`);
}

// ---- the manifests ------------------------------------------------------------------------
const files = fs.readdirSync(k8sDir).filter((f) => /\.ya?ml$/.test(f) && f !== 'kustomization.yaml').sort();
const all = [];
for (const f of files) {
  for (const doc of loadDocs(path.join(k8sDir, f))) {
    const problems = schemaProblems(doc);
    const name = `${f}: ${doc.kind}/${doc.metadata?.name}`;
    for (const p of problems) fail(`${name}: ${p}`);
    if (!problems.length) console.log(`k8s: ${name} valid`);
    all.push({ file: f, doc });
  }
}

const byKind = (kind) => all.filter((e) => e.doc.kind === kind).map((e) => e.doc);
const find = (kind, name) => byKind(kind).find((d) => d.metadata?.name === name);
const matches = (selector, labels) => Object.entries(selector || {}).every(([k, v]) => labels?.[k] === v);
const workloads = [...byKind('Deployment'), ...byKind('StatefulSet')];

for (const w of workloads) {
  const name = `${w.kind}/${w.metadata.name}`;
  const tpl = w.spec.template;
  if (!matches(w.spec.selector.matchLabels, tpl.metadata?.labels)) fail(`${name}: selector does not match its pod template`);
  for (const c of tpl.spec.containers) {
    const ports = new Set((c.ports || []).map((p) => p.name));
    for (const probe of ['startupProbe', 'readinessProbe', 'livenessProbe']) {
      const port = c[probe]?.httpGet?.port;
      if (typeof port === 'string' && !ports.has(port)) fail(`${name}: ${probe} port ${port} is not a container port`);
    }
    for (const e of c.env || []) {
      const ref = e.valueFrom?.secretKeyRef;
      if (!ref) continue;
      const secret = find('Secret', ref.name);
      if (!secret) fail(`${name}: env ${e.name} reads Secret ${ref.name}, whose shape is in no manifest`);
      else if (!(ref.key in (secret.stringData || {})) && !(ref.key in (secret.data || {}))) fail(`${name}: Secret ${ref.name} has no key ${ref.key}`);
    }
  }
  for (const v of tpl.spec.volumes || []) {
    if (v.configMap && !find('ConfigMap', v.configMap.name)) fail(`${name}: volume ${v.name}: no ConfigMap ${v.configMap.name}`);
  }
}
for (const s of byKind('Service')) {
  if (!workloads.some((w) => matches(s.spec.selector, w.spec.template.metadata.labels))) fail(`Service/${s.metadata.name} selects no workload`);
  for (const p of s.spec.ports) {
    if (typeof p.targetPort !== 'string') continue;
    const served = workloads.filter((w) => matches(s.spec.selector, w.spec.template.metadata.labels))
      .some((w) => w.spec.template.spec.containers.some((c) => (c.ports || []).some((cp) => cp.name === p.targetPort)));
    if (!served) fail(`Service/${s.metadata.name}: targetPort ${p.targetPort} is no container port`);
  }
}
const statefulSets = byKind('StatefulSet');
if (statefulSets.length !== 1 || statefulSets[0].spec.replicas !== 1) fail('expected one StatefulSet (the primary) with replicas: 1');
for (const ss of statefulSets) {
  const svc = find('Service', ss.spec.serviceName);
  if (!svc || svc.spec.clusterIP !== 'None') fail(`StatefulSet/${ss.metadata.name}: serviceName ${ss.spec.serviceName} is no headless Service`);
  const mount = ss.spec.template.spec.containers[0].volumeMounts?.find((m) => m.mountPath === '/var/lib/smiled');
  if (!mount || !(ss.spec.volumeClaimTemplates || []).some((t) => t.metadata.name === mount.name)) fail(`StatefulSet/${ss.metadata.name}: /var/lib/smiled is on no PersistentVolumeClaim`);
}
const hpas = byKind('HorizontalPodAutoscaler');
if (!hpas.length) fail('no HorizontalPodAutoscaler');
for (const h of hpas) {
  const target = find(h.spec.scaleTargetRef.kind, h.spec.scaleTargetRef.name);
  if (!target) fail(`HorizontalPodAutoscaler/${h.metadata.name}: no ${h.spec.scaleTargetRef.kind} ${h.spec.scaleTargetRef.name}`);
  if (!(h.spec.metrics || []).some((m) => m.resource?.name === 'cpu')) fail(`HorizontalPodAutoscaler/${h.metadata.name}: not on CPU`);
  const c = target?.spec.template.spec.containers[0];
  if (c && !c.resources?.requests?.cpu) fail(`HorizontalPodAutoscaler/${h.metadata.name}: its target requests no CPU (utilisation is relative to it)`);
  if (c && c.readinessProbe?.httpGet?.path !== '/readyz') fail(`${target.kind}/${target.metadata.name}: replicas must be ready on /readyz`);
  const args = c?.args || [];
  const of = args[args.indexOf('--replica-of') + 1] || '';
  const m = /^http:\/\/([^/:]+):(\d+)$/.exec(of);
  const primarySvc = m && find('Service', m[1]);
  if (!args.includes('--replica-of') || !primarySvc || !primarySvc.spec.ports.some((p) => String(p.port) === m[2])) fail(`replicas: --replica-of ${of} is not a primary Service and port`);
  else if (!statefulSets.some((ss) => matches(primarySvc.spec.selector, ss.spec.template.metadata.labels))) fail(`replicas: --replica-of ${of} does not select the primary`);
}

// kustomization.yaml and the generated ConfigMap.
const kust = YAML.parse(fs.readFileSync(path.join(k8sDir, 'kustomization.yaml'), 'utf8'));
const listed = new Set(kust.resources || []);
for (const r of listed) if (!fs.existsSync(path.join(k8sDir, r))) fail(`kustomization.yaml: ${r} does not exist`);
for (const f of files) if (f !== 'secret.example.yaml' && !listed.has(f)) fail(`kustomization.yaml does not list ${f}`);
if (listed.has('secret.example.yaml')) fail('kustomization.yaml must not apply the example Secret');
const rendered = execFileSync('python3', [path.join(root, 'docker', 'render_nginx.py'), '--primary', 'smiled-primary:8080',
  '--replica', 'smiled-replica:8080', '--configmap', 'smiled-nginx'], { encoding: 'utf8' });
if (rendered !== fs.readFileSync(path.join(k8sDir, 'nginx-configmap.yaml'), 'utf8')) {
  fail('nginx-configmap.yaml is not current: docker/render_nginx.py --primary smiled-primary:8080 '
    + '--replica smiled-replica:8080 --configmap smiled-nginx >docker/k8s/nginx-configmap.yaml');
}
for (const w of workloads) {
  for (const v of w.spec.template.spec.volumes || []) {
    if (v.configMap?.name === 'smiled-nginx' && !find('Service', 'smiled-primary')) fail('nginx.conf names smiled-primary, which is no Service');
  }
}
if (!find('Service', 'smiled-replica')) fail('nginx.conf names smiled-replica, which is no Service');

console.log(`k8s: ${all.length} documents in ${files.length} files, ${failures} problems`);
process.exit(failures ? 1 : 0);
