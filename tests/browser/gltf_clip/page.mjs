// browser.gltf_clip's page: loads a GLB with three.js's GLTFLoader (MeshoptDecoder and
// KTX2Loader, as a game would), plays one of its animations with an AnimationMixer and
// reads the mesh's morphTargetInfluences at given times.
// window.gltfClip: load(url) -> {animations}; sample(clipName, times) -> [{t, influences:
// {targetName: value}}], read from the mesh the clip's weights track animates.
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { KTX2Loader } from 'three/addons/loaders/KTX2Loader.js';
import { MeshoptDecoder } from 'three/addons/libs/meshopt_decoder.module.js';

const S = {};

// The object a clip's (single) track animates: the node of its weights channel.
function animatedMesh(clip) {
  const { nodeName } = THREE.PropertyBinding.parseTrackName(clip.tracks[0].name);
  const node = S.gltf.scene.getObjectByProperty('uuid', nodeName) || S.gltf.scene.getObjectByName(nodeName);
  if (!node || !node.morphTargetDictionary) throw new Error('the clip does not animate a morphed mesh: ' + nodeName);
  return node;
}

async function load(url) {
  S.renderer = new THREE.WebGLRenderer();
  const ktx2 = new KTX2Loader().setTranscoderPath('/three/examples/jsm/libs/basis/').detectSupport(S.renderer);
  const loader = new GLTFLoader().setMeshoptDecoder(MeshoptDecoder).setKTX2Loader(ktx2);
  S.gltf = await loader.loadAsync(url);
  return {
    animations: S.gltf.animations.map((a) => ({ name: a.name, duration: a.duration, tracks: a.tracks.map((t) => t.name) })),
  };
}

function sample(clipName, times) {
  const clip = S.gltf.animations.find((a) => a.name === clipName);
  if (!clip) throw new Error('no animation ' + clipName);
  const head = animatedMesh(clip);
  const mixer = new THREE.AnimationMixer(S.gltf.scene);
  const action = mixer.clipAction(clip);
  action.setLoop(THREE.LoopOnce, 1);
  action.clampWhenFinished = true;
  action.play();
  const out = [];
  for (const t of times) {
    mixer.setTime(t);
    const influences = {};
    for (const [name, i] of Object.entries(head.morphTargetDictionary)) influences[name] = head.morphTargetInfluences[i];
    out.push({ t, influences });
  }
  mixer.stopAllAction();
  return out;
}

window.gltfClip = { load, sample };
document.body.dataset.state = 'ready';
