// browser.rig_render's page: loads a glTF rig with three.js (GLTFLoader + MeshoptDecoder +
// KTX2Loader, as a game would), renders faces for given morph-target weights with a fixed
// frontal camera into a grid canvas, and measures each face:
//   mirror   mean |L(x,y) - L(W-1-x,y)| over the mouth box (L = luminance 0..1): how far the
//            rendered mouth is from its own left-right mirror (the camera sits on the
//            sagittal plane, so a symmetric face gives only the texture's own asymmetry);
//   corners  the mouth-corner vertices after morphing, computed here on the CPU
//            (base + sum w_i * delta_i, glTF targets being relative), in the rig frame of the
//            landmarks file (cm, +Y up), with three's own Mesh.getVertexPosition as a check.
// window.rigRender: setup(options), renderFace(index, weights), label(index, lines), png().
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { KTX2Loader } from 'three/addons/loaders/KTX2Loader.js';
import { MeshoptDecoder } from 'three/addons/libs/meshopt_decoder.module.js';

const S = {};  // the loaded scene, camera, grid and measuring state

function rowMajor(m) {
  return new THREE.Matrix4().set(...m[0], ...m[1], ...m[2], ...m[3]);
}

function rigToWorld(p) { return new THREE.Vector3(...p).applyMatrix4(S.rigToScene); }

// The head: the mesh with the most morph targets.
function findHead(root) {
  let head = null;
  root.traverse((o) => {
    const n = o.isMesh && o.morphTargetDictionary ? Object.keys(o.morphTargetDictionary).length : 0;
    if (n > 0 && (!head || n > Object.keys(head.morphTargetDictionary).length)) head = o;
  });
  if (!head) throw new Error('no mesh with morph targets in the glTF');
  return head;
}

// Camera on the rig's sagittal plane (x = 0) looking along -Z, up = rig +Y; a key light
// above the camera on the same plane, so a mirror-symmetric face renders mirror-symmetric.
function frontalView(view) {
  const cam = new THREE.PerspectiveCamera(view.fov, 1, 0.5, 50);
  cam.position.copy(rigToWorld([0, view.center_y, view.distance]));
  cam.up.copy(new THREE.Vector3(0, 1, 0).transformDirection(S.rigToScene));
  cam.lookAt(rigToWorld([0, view.center_y, 0]));
  cam.updateMatrixWorld(true);
  const key = new THREE.DirectionalLight(0xffffff, 2.2);
  key.position.copy(rigToWorld([0, 40, 80]));
  key.target.position.copy(rigToWorld([0, view.center_y, 0]));
  S.scene.add(key, key.target, new THREE.AmbientLight(0xffffff, 0.9));
  return cam;
}

// The mouth box in tile pixels, symmetric about the tile's centre column.
function mouthBox(box) {
  const W = S.tile;
  let half = 0, y0 = W, y1 = 0;
  for (const x of [-box.half_width, box.half_width]) {
    for (const y of [box.y_min, box.y_max]) {
      const p = rigToWorld([x, y, box.z]).project(S.camera);
      const px = (p.x + 1) / 2 * W, py = (1 - p.y) / 2 * W;
      half = Math.max(half, Math.abs(px - W / 2));
      y0 = Math.min(y0, py); y1 = Math.max(y1, py);
    }
  }
  const x0 = Math.max(0, Math.floor(W / 2 - half));
  return { x0, x1: W - x0, y0: Math.max(0, Math.floor(y0)), y1: Math.min(W, Math.ceil(y1)) };
}

async function setup(o) {
  S.tile = o.tile;
  S.cols = o.cols;
  S.rows = o.rows;
  S.strip = o.label_height;
  S.rigToScene = rowMajor(o.rig_to_scene);
  S.sceneToRig = S.rigToScene.clone().invert();
  S.renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  S.renderer.setPixelRatio(1);
  S.renderer.setSize(S.tile, S.tile);
  const ktx2 = new KTX2Loader().setTranscoderPath('/three/examples/jsm/libs/basis/').detectSupport(S.renderer);
  const loader = new GLTFLoader().setMeshoptDecoder(MeshoptDecoder).setKTX2Loader(ktx2);
  const gltf = await loader.loadAsync(o.glb_url);
  S.scene = new THREE.Scene();
  S.scene.background = new THREE.Color(0x2a2e33);
  S.scene.add(gltf.scene);
  S.scene.updateMatrixWorld(true);
  S.head = findHead(gltf.scene);
  S.camera = frontalView(o.view);
  S.box = mouthBox(o.mouth_box);
  S.corners = o.corners;
  const grid = document.getElementById('grid');
  grid.width = S.tile * S.cols;
  grid.height = (S.tile + S.strip) * S.rows;
  S.grid = grid.getContext('2d', { willReadFrequently: true });
  S.grid.fillStyle = '#111';
  S.grid.fillRect(0, 0, grid.width, grid.height);
  const gl = S.renderer.getContext();
  const dbg = gl.getExtension('WEBGL_debug_renderer_info');
  const geo = S.head.geometry;
  return {
    head: S.head.name,
    morph_names: Object.keys(S.head.morphTargetDictionary),
    vertex_count: geo.attributes.position.count,
    morph_targets_relative: geo.morphTargetsRelative,
    position_array: geo.attributes.position.array.constructor.name,
    webgl: dbg ? gl.getParameter(dbg.UNMASKED_RENDERER_WEBGL) : gl.getParameter(gl.RENDERER),
    mouth_box: S.box,
  };
}

// Vertex `i` after morphing, computed from the attributes (not by three), in the rig frame.
function morphedRig(i, influences) {
  const geo = S.head.geometry;
  const base = new THREE.Vector3().fromBufferAttribute(geo.attributes.position, i);
  const sum = new THREE.Vector3();
  const d = new THREE.Vector3();
  geo.morphAttributes.position.forEach((attr, k) => {
    const w = influences[k];
    if (!w) return;
    d.fromBufferAttribute(attr, i);
    if (!geo.morphTargetsRelative) d.sub(base);
    sum.addScaledVector(d, w);
  });
  return base.add(sum).applyMatrix4(S.head.matrixWorld).applyMatrix4(S.sceneToRig);
}

function threeRig(i) {
  return S.head.getVertexPosition(i, new THREE.Vector3()).applyMatrix4(S.head.matrixWorld).applyMatrix4(S.sceneToRig);
}

function mirrorDifference(img) {
  const { x0, x1, y0, y1 } = S.box;
  const lum = (x, y) => {
    const k = ((y - y0) * (x1 - x0) + (x - x0)) * 4;
    return (0.299 * img.data[k] + 0.587 * img.data[k + 1] + 0.114 * img.data[k + 2]) / 255;
  };
  let sum = 0, n = 0, lo = 1, hi = 0;
  for (let y = y0; y < y1; y++) {
    for (let x = x0; x < S.tile / 2; x++) {
      const a = lum(x, y);
      sum += Math.abs(a - lum(S.tile - 1 - x, y));
      lo = Math.min(lo, a); hi = Math.max(hi, a);
      n++;
    }
  }
  return { mirror: sum / n, contrast: hi - lo };
}

// weights: { morphTargetName: w }. Unknown names are returned, not applied.
function renderFace(index, weights) {
  const inf = S.head.morphTargetInfluences;
  inf.fill(0);
  const unknown = [];
  for (const [name, w] of Object.entries(weights)) {
    const k = S.head.morphTargetDictionary[name];
    if (k === undefined) unknown.push(name); else inf[k] = w;
  }
  S.renderer.render(S.scene, S.camera);
  const x = (index % S.cols) * S.tile, y = Math.floor(index / S.cols) * (S.tile + S.strip);
  S.grid.drawImage(S.renderer.domElement, x, y);
  const { x0, x1, y0, y1 } = S.box;
  const measured = mirrorDifference(S.grid.getImageData(x + x0, y + y0, x1 - x0, y1 - y0));
  const corners = {};
  let cpuVsThree = 0;
  for (const [side, v] of Object.entries(S.corners)) {
    const p = morphedRig(v, inf);
    cpuVsThree = Math.max(cpuVsThree, p.distanceTo(threeRig(v)));
    corners[side] = p.toArray();
  }
  return { unknown, ...measured, corners, cpu_vs_three: cpuVsThree };
}

function label(index, lines, { outline = null } = {}) {
  const x = (index % S.cols) * S.tile, y = Math.floor(index / S.cols) * (S.tile + S.strip);
  const g = S.grid;
  if (outline) {
    g.strokeStyle = outline;
    g.lineWidth = 1;
    g.strokeRect(x + S.box.x0 + 0.5, y + S.box.y0 + 0.5, S.box.x1 - S.box.x0 - 1, S.box.y1 - S.box.y0 - 1);
  }
  g.fillStyle = '#111';
  g.fillRect(x, y + S.tile, S.tile, S.strip);
  g.fillStyle = '#e8e8e8';
  g.font = '12px sans-serif';
  lines.forEach((t, k) => g.fillText(t, x + 6, y + S.tile + 15 + 15 * k, S.tile - 12));
}

window.rigRender = { setup, renderFace, label, png: () => document.getElementById('grid').toDataURL('image/png') };
document.body.dataset.state = 'ready';
