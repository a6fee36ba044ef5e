// Expected world-space vertex positions of skinned and morphed glTF models, evaluated by
// three.js (GLTFLoader, AnimationMixer, Mesh/SkinnedMesh.getVertexPosition), an
// implementation independent of Sinew's. Run once; the output is committed as
// tests/data/gltf_three_reference.json and read by tests/gltf_reference.rs.
//
//   npm ci                 (in this folder)
//   node three_reference.mjs MODELS_DIR > ../../tests/data/gltf_three_reference.json
//
// For each model: the rest pose and a few times inside the first clip; for each mesh
// primitive (node index, primitive index) a sample of vertices (every `stride`-th) and
// the bounds of all its vertices. Textures are removed before parsing: Node has no image
// decoder, and images do not move vertices. Rotation keys are normalized (see below).

import fs from 'node:fs';
import path from 'node:path';
import * as THREE from 'three';
import { GLTFLoader } from 'three/examples/jsm/loaders/GLTFLoader.js';

// Node has fetch (GLTFLoader reads data: URIs through it) but no ProgressEvent.
globalThis.ProgressEvent ??= class ProgressEvent extends Event {
  constructor(type, init = {}) {
    super(type);
    Object.assign(this, init);
  }
};

const MODELS = [
  'RiggedSimple.glb',
  'RiggedFigure.glb',
  'CesiumMan.glb',
  'SimpleSkin.gltf',
  'AnimatedMorphCube.glb',
  'SimpleMorph.gltf',
  // Skin edge cases: no inverse bind matrices, joints outside the scene, transforms on
  // the skinned node that must be ignored, a non-joint node inside the hierarchy, a
  // mesh attached to a joint.
  ...Array.from({ length: 10 }, (_, i) => `asset-generator/Animation_Skin/Animation_Skin_0${i}.gltf`),
];
const SAMPLES_PER_PRIMITIVE = 150;

// Removes images, textures and texture references so that GLTFLoader needs no DOM.
function stripTextures(json) {
  delete json.images;
  delete json.textures;
  delete json.samplers;
  for (const material of json.materials ?? []) {
    const pbr = material.pbrMetallicRoughness ?? {};
    delete pbr.baseColorTexture;
    delete pbr.metallicRoughnessTexture;
    delete material.normalTexture;
    delete material.occlusionTexture;
    delete material.emissiveTexture;
  }
  return json;
}

// Returns the document as an ArrayBuffer GLTFLoader can parse, textures stripped.
function loadDocument(file) {
  const bytes = fs.readFileSync(file);
  if (bytes.toString('latin1', 0, 4) !== 'glTF') {
    const json = stripTextures(JSON.parse(bytes.toString('utf8')));
    // Node's fetch cannot read files: inline external buffers as data URIs.
    for (const buffer of json.buffers ?? []) {
      if (buffer.uri && !buffer.uri.startsWith('data:')) {
        const data = fs.readFileSync(path.join(path.dirname(file), decodeURIComponent(buffer.uri)));
        buffer.uri = 'data:application/octet-stream;base64,' + data.toString('base64');
      }
    }
    return new TextEncoder().encode(JSON.stringify(json)).buffer;
  }
  const jsonLength = bytes.readUInt32LE(12);
  const json = stripTextures(JSON.parse(bytes.toString('utf8', 20, 20 + jsonLength)));
  let text = Buffer.from(JSON.stringify(json), 'utf8');
  const padded = Buffer.alloc(Math.ceil(text.length / 4) * 4, 0x20);
  text.copy(padded);
  const rest = bytes.subarray(20 + jsonLength);
  const header = Buffer.alloc(20);
  header.write('glTF', 0, 'latin1');
  header.writeUInt32LE(2, 4);
  header.writeUInt32LE(20 + padded.length + rest.length, 8);
  header.writeUInt32LE(padded.length, 12);
  header.writeUInt32LE(0x4e4f534a, 16);
  const out = Buffer.concat([header, padded, rest]);
  return out.buffer.slice(out.byteOffset, out.byteOffset + out.length);
}

function parse(file) {
  const loader = new GLTFLoader();
  const base = path.dirname(file) + '/';
  return new Promise((resolve, reject) =>
    loader.parse(loadDocument(file), base, resolve, reject),
  );
}

// (node index, primitive index) of a mesh object made by GLTFLoader.
function indices(parser, mesh) {
  const own = parser.associations.get(mesh) ?? {};
  if (own.nodes !== undefined) {
    return { node: own.nodes, primitive: own.primitives ?? 0 };
  }
  const parent = parser.associations.get(mesh.parent) ?? {};
  return { node: parent.nodes, primitive: own.primitives ?? 0 };
}

function sample(gltf) {
  gltf.scene.updateMatrixWorld(true);
  const out = [];
  const v = new THREE.Vector3();
  gltf.scene.traverse((object) => {
    if (!object.isMesh) return;
    const { node, primitive } = indices(gltf.parser, object);
    const count = object.geometry.attributes.position.count;
    const stride = Math.max(1, Math.floor(count / SAMPLES_PER_PRIMITIVE));
    const positions = [];
    const min = [Infinity, Infinity, Infinity];
    const max = [-Infinity, -Infinity, -Infinity];
    for (let i = 0; i < count; i++) {
      object.getVertexPosition(i, v);
      v.applyMatrix4(object.matrixWorld);
      const p = [v.x, v.y, v.z];
      for (let k = 0; k < 3; k++) {
        min[k] = Math.min(min[k], p[k]);
        max[k] = Math.max(max[k], p[k]);
      }
      if (i % stride === 0) positions.push(...p);
    }
    out.push({ node, primitive, count, stride, positions, min, max });
  });
  out.sort((a, b) => a.node - b.node || a.primitive - b.primitive);
  return out;
}

async function evaluate(file) {
  const gltf = await parse(file);
  const result = { rest: sample(gltf), clip: null, times: [], frames: [] };
  const clip = gltf.animations[0];
  if (!clip) return result;
  result.clip = clip.name;
  // glTF rotations are unit quaternions, but some files round them (SimpleSkin's keys
  // are 2e-4 off); three.js slerps them as stored and scales the mesh by |q|^2. Sinew
  // normalizes the keys, as the specification intends; so does this reference.
  for (const track of clip.tracks) {
    if (track.ValueTypeName !== 'quaternion') continue;
    const v = track.values;
    for (let i = 0; i < v.length; i += 4) {
      const n = Math.hypot(v[i], v[i + 1], v[i + 2], v[i + 3]);
      for (let k = 0; k < 4; k++) v[i + k] /= n;
    }
  }
  const mixer = new THREE.AnimationMixer(gltf.scene);
  mixer.clipAction(clip).play();
  for (const fraction of [0.0, 0.3, 0.55, 0.9]) {
    const t = Math.round(fraction * clip.duration * 1000) / 1000;
    mixer.setTime(t);
    result.times.push(t);
    result.frames.push(sample(gltf));
  }
  return result;
}

const dir = process.argv[2];
if (!dir) {
  console.error('usage: node three_reference.mjs MODELS_DIR');
  process.exit(2);
}
const output = { generator: `three.js r${THREE.REVISION} GLTFLoader`, models: {} };
for (const model of MODELS) {
  output.models[model] = await evaluate(path.join(dir, model));
}
process.stdout.write(JSON.stringify(output) + '\n');
