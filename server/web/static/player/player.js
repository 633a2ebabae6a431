// The smile player: fetches GET /v1/rigs/{id}/animations?format=gltf (the rig's own GLB with
// one glTF animation per smile clip on its morph-target weights), loads it with three.js
// (GLTFLoader with the meshopt and KTX2 decoders, embedded in smiled from npm) and plays a
// clip with an AnimationMixer; the slider scrubs the clip's time. The page's URL query
// (rig, level, count, seed) fills the form and loads at once.
// window.smiledPlayer (for checks): {state, time, duration, clip, influences()}.
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { KTX2Loader } from 'three/addons/loaders/KTX2Loader.js';
import { MeshoptDecoder } from 'three/addons/libs/meshopt_decoder.module.js';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

const $ = (id) => document.getElementById(id);
const P = { mixer: null, action: null, clip: null, head: null, playing: false, root: null };
const timer = new THREE.Timer();

const canvas = $('view');
const renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
const scene = new THREE.Scene();
scene.background = new THREE.Color(0x2a2e33);
scene.add(new THREE.AmbientLight(0xffffff, 0.9));
const key = new THREE.DirectionalLight(0xffffff, 2.2);
scene.add(key, key.target);
const camera = new THREE.PerspectiveCamera(20, 1, 0.01, 100);
const controls = new OrbitControls(camera, canvas);
const ktx2 = new KTX2Loader().setTranscoderPath('/vendor/three/examples/jsm/libs/basis/').detectSupport(renderer);
const loader = new GLTFLoader().setMeshoptDecoder(MeshoptDecoder).setKTX2Loader(ktx2);

function status(text, error = false) {
  $('status').textContent = text;
  $('status').classList.toggle('error', error);
}

function setState(state) {
  document.body.dataset.state = state;
}

// The mesh with the most morph targets: the face.
function findHead(root) {
  let head = null;
  root.traverse((o) => {
    const n = o.isMesh && o.morphTargetDictionary ? Object.keys(o.morphTargetDictionary).length : 0;
    if (n > 0 && (!head || n > Object.keys(head.morphTargetDictionary).length)) head = o;
  });
  return head;
}

// Camera in front of the face (+Z, glTF's forward), fitted to its bounds.
function frame(head) {
  const box = new THREE.Box3().setFromObject(head);
  const center = box.getCenter(new THREE.Vector3());
  const size = box.getSize(new THREE.Vector3());
  const radius = Math.max(size.x, size.y) * 0.62;
  const distance = radius / Math.tan(THREE.MathUtils.degToRad(camera.fov / 2));
  camera.position.set(center.x, center.y, center.z + size.z / 2 + distance);
  camera.near = distance / 50;
  camera.far = distance * 10;
  camera.updateProjectionMatrix();
  controls.target.copy(center);
  controls.update();
  key.position.set(center.x, center.y + radius * 4, center.z + distance * 2);
  key.target.position.copy(center);
}

function resize() {
  const w = canvas.clientWidth || 640;
  const h = canvas.clientHeight || 640;
  if (canvas.width !== Math.round(w * renderer.getPixelRatio())) {
    renderer.setSize(w, h, false);
    camera.aspect = w / h;
    camera.updateProjectionMatrix();
  }
}

function showTime(t) {
  $('time').value = String(t);
  $('time-text').textContent = t.toFixed(3) + ' s';
}

function seek(t) {
  if (!P.mixer) return;
  P.mixer.setTime(Math.min(Math.max(t, 0), P.clip.duration));
  showTime(P.action.time);
}

function selectClip(index) {
  if (P.mixer) P.mixer.stopAllAction();
  P.clip = P.clips[index];
  P.mixer = new THREE.AnimationMixer(P.root);
  P.action = P.mixer.clipAction(P.clip);
  P.action.setLoop(THREE.LoopOnce, 1);
  P.action.clampWhenFinished = true;
  P.action.play();
  $('time').max = String(P.clip.duration);
  $('time').step = String(P.step);
  seek(0);
}

function setPlaying(on) {
  P.playing = on && !!P.mixer;
  $('play').textContent = P.playing ? 'Pause' : 'Play';
  if (P.playing && P.action.time >= P.clip.duration) seek(0);
  // A LoopOnce action that reached either end is paused (clampWhenFinished): playing resumes it.
  if (P.playing) P.action.paused = false;
  timer.update();
}

async function problemText(res) {
  try {
    const p = await res.json();
    const fields = (p.errors || []).map((e) => e.path + ': ' + e.message).join('; ');
    return (p.detail || p.title || res.statusText) + (fields ? ' (' + fields + ')' : '');
  } catch (e) {
    return res.status + ' ' + res.statusText;
  }
}

// The API's bearer token (../common/smiled.js: from ?token=, then kept on this device), as the
// survey and dashboard pages send it: a server with tokens answers 401 without it.
function apiInit() {
  const headers = {};
  if (window.Smiled && window.Smiled.token) headers.Authorization = 'Bearer ' + window.Smiled.token;
  return { headers, cache: 'no-store' };
}

async function load(q) {
  setState('loading');
  setPlaying(false);
  status('Loading the smiles of ' + q.get('rig') + '…');
  const query = new URLSearchParams({ level: q.get('level'), count: q.get('count') || '1', seed: q.get('seed') || '1', format: 'gltf' });
  const res = await fetch('/v1/rigs/' + encodeURIComponent(q.get('rig')) + '/animations?' + query, apiInit());
  if (!res.ok) throw new Error(await problemText(res));
  const bytes = await res.arrayBuffer();
  const gltf = await loader.parseAsync(bytes, '');
  if (P.root) scene.remove(P.root);
  P.root = gltf.scene;
  scene.add(P.root);
  P.head = findHead(P.root);
  if (!P.head) throw new Error('the GLB has no mesh with morph targets');
  // The server appends one clip per smile after the asset's own animations (whatever their
  // names), so ours are the last `count`.
  P.clips = gltf.animations.slice(-Number(query.get('count')));
  if (P.clips.length === 0) throw new Error('the GLB holds no smile clip');
  const times = P.clips[0].tracks[0].times;
  P.step = times.length > 1 ? times[1] - times[0] : 0.001;
  $('clip').replaceChildren(...P.clips.map((c, i) => new Option(c.name, String(i))));
  frame(P.head);
  selectClip(0);
  for (const id of ['play', 'time']) $(id).disabled = false;
  status(`${P.clips.length} clip${P.clips.length > 1 ? 's' : ''}, ${P.clip.duration.toFixed(2)} s, ` +
    `${(bytes.byteLength / 1048576).toFixed(2)} MiB GLB`);
  setState('ready');
}

async function levels() {
  const res = await fetch('/v1/model', apiInit());
  if (!res.ok) throw new Error('no model: ' + (await problemText(res)));
  const model = await res.json();
  const wanted = new URLSearchParams(location.search).get('level');
  $('level').replaceChildren(...model.bins.map((b) => new Option(b.label, b.label, false, b.label === wanted)));
}

function animate(timestamp) {
  requestAnimationFrame(animate);
  timer.update(timestamp);
  // Never backwards: a frame's timestamp can precede the performance.now() of a click handled
  // in that frame (setPlaying's timer.update()), and a negative step took the LoopOnce action
  // below 0, where three.js pauses it for good: Play then did nothing.
  const dt = Math.max(0, timer.getDelta());
  if (P.playing && P.mixer) {
    P.mixer.update(dt);
    showTime(P.action.time);
    if (P.action.time >= P.clip.duration) setPlaying(false);
  }
  resize();
  controls.update();
  renderer.render(scene, camera);
}

function fail(e) {
  status(String(e && e.message ? e.message : e), true);
  setState('error');
}

$('query').addEventListener('submit', (ev) => {
  ev.preventDefault();
  const q = new URLSearchParams(new FormData($('query')));
  history.replaceState(null, '', '?' + q);
  load(q).catch(fail);
});
$('play').addEventListener('click', () => setPlaying(!P.playing));
$('time').addEventListener('input', () => { setPlaying(false); seek(Number($('time').value)); });
$('clip').addEventListener('change', () => { setPlaying(false); selectClip(Number($('clip').value)); });

window.smiledPlayer = {
  get state() { return document.body.dataset.state; },
  get time() { return P.action ? P.action.time : 0; },
  get duration() { return P.clip ? P.clip.duration : 0; },
  get clip() { return P.clip ? P.clip.name : null; },
  influences() {
    const out = {};
    if (!P.head) return out;
    for (const [name, i] of Object.entries(P.head.morphTargetDictionary)) out[name] = P.head.morphTargetInfluences[i];
    return out;
  },
};

animate();
(async () => {
  const url = new URLSearchParams(location.search);
  for (const k of ['rig', 'count', 'seed']) if (url.get(k)) $(k).value = url.get(k);
  await levels();
  if (url.get('rig')) await load(new URLSearchParams(new FormData($('query'))));
})().catch(fail);
