// The shared test rigs (../shared/rigs, README there): where they are, and facecap.glb
// registered with a running smiled through POST /v1/rigs (model/gltf-binary + landmark
// query parameters, as tests/integration/rigs.sh does).
//
// Environment: SMILED_RIGS_DIR (set by tests/browser/CMakeLists.txt from the CMake cache
// variable of the same name; default: <repo>/../shared/rigs).
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const here = path.dirname(fileURLToPath(import.meta.url));

export function rigsDir() {
  return path.resolve(process.env.SMILED_RIGS_DIR || path.resolve(here, '../../../../shared/rigs'));
}

// facecap.glb, its landmarks file (parsed) and the rig-frame -> glTF-scene matrix (row-major 4x4).
export function facecapFiles(dir = rigsDir()) {
  const glb = path.join(dir, 'facecap.glb');
  const landmarksFile = path.join(dir, 'facecap.landmarks.json');
  for (const f of [glb, landmarksFile]) {
    if (!fs.existsSync(f)) throw new Error('shared rig file missing: ' + f + ' (the rigs folder exists but is incomplete)');
  }
  const landmarks = JSON.parse(fs.readFileSync(landmarksFile, 'utf8'));
  return { glb, landmarks, rigToScene: landmarks.frame.rig_to_gltf_scene_matrix_row_major };
}

// A row-major 4x4 matrix applied to a 3-point (w = 1).
export function applyRowMajor(m, p) {
  const v = [p[0], p[1], p[2], 1];
  return [0, 1, 2].map((r) => m[r].reduce((s, mc, c) => s + mc * v[c], 0));
}

// The upload's query: head mesh, the four mouth vertices, and the pupils (fixed points of
// the landmarks file, which are in the rig frame) mapped into the glTF scene frame, which is
// the frame the server reads a GLB in.
export function facecapGlbQuery(landmarks) {
  const lm = landmarks.landmarks;
  const m = landmarks.frame.rig_to_gltf_scene_matrix_row_major;
  const q = new URLSearchParams({
    name: 'facecap',
    mesh: String(landmarks.mesh.index),
    upper_lip: String(lm.upper_lip),
    lower_lip: String(lm.lower_lip),
    mouth_corner_left: String(lm.mouth_corner_left),
    mouth_corner_right: String(lm.mouth_corner_right),
  });
  for (const eye of ['pupil_left', 'pupil_right']) q.set(eye, applyRowMajor(m, lm[eye].point).join(','));
  return q.toString();
}

// Registers facecap.glb (201, or 200 when already there); returns the rig's JSON.
// `headers`: extra request headers (e.g. an admin's Authorization).
export async function registerFacecapGlb(base, files = facecapFiles(), headers = {}) {
  const res = await fetch(base + '/v1/rigs?' + facecapGlbQuery(files.landmarks), {
    method: 'POST',
    headers: { 'Content-Type': 'model/gltf-binary', ...headers },
    body: fs.readFileSync(files.glb),
  });
  const body = await res.json().catch(() => null);
  if (res.status !== 201 && res.status !== 200) {
    throw new Error('POST /v1/rigs (facecap.glb) -> ' + res.status + ' ' + JSON.stringify(body));
  }
  return body;
}
