#!/usr/bin/env node
// Plays back the glTF files Sinew exported in three.js and compares every vertex with
// Sinew's own evaluation.
//
//   npm ci && node playback.mjs FOLDER...
//
// For every NAME.expected.json under the folders (written by
// tests/gltf_export_checks.rs next to NAME.glb): the file is parsed by GLTFLoader from
// an ArrayBuffer (no browser), its clip `clip` (an index into the animations, or null
// for the node transforms of the file) is played by an AnimationMixer at each time of
// `times` (LoopOnce, clamped at the end, so that the last key is the clip's end and not
// its start again), and every vertex of every mesh primitive is computed the way three.js
// renders it: after `scene.updateMatrixWorld`, `Mesh.getVertexPosition` (morph targets
// blended with the mixer's influences, then for a SkinnedMesh `applyBoneTransform`:
// bind matrix, bone matrices times inverses, inverse bind matrix), then the object's
// world matrix. Each vertex must lie within 1e-5 of the bounding-box diagonal of
// Sinew's positions at that time (both sides evaluate in single precision where the
// file does). Prints one line per case with the worst vertex, and exits with status 1
// when any case fails (naming the worst vertex), 2 on bad usage or when no case was found.
//
// The expected file: { "file", "clip", "times": [t], "frames": [[{ "node", "primitive",
// "positions": [x, y, z, ...] }]] }, one frame per time; `node` is the glTF node that
// draws the primitive, `primitive` its index in the node's mesh.

import fs from 'node:fs';
import path from 'node:path';
import * as THREE from 'three';
import { GLTFLoader } from 'three/examples/jsm/loaders/GLTFLoader.js';

const RELATIVE_TOLERANCE = 1e-5;

// Node has no ProgressEvent, which GLTFLoader's file loading refers to.
globalThis.ProgressEvent ??= class ProgressEvent extends Event {
  constructor(type, init = {}) {
    super(type);
    Object.assign(this, init);
  }
};

function* expectedFiles(dir) {
  const entries = fs.readdirSync(dir, { withFileTypes: true });
  entries.sort((a, b) => (a.name < b.name ? -1 : a.name > b.name ? 1 : 0));
  for (const e of entries) {
    const p = path.join(dir, e.name);
    if (e.isDirectory()) yield* expectedFiles(p);
    else if (e.name.endsWith('.expected.json')) yield p;
  }
}

// The file as an ArrayBuffer; a .gltf's external buffers are inlined as data URIs
// (Node's fetch does not read files).
function load(file) {
  const bytes = fs.readFileSync(file);
  if (bytes.toString('latin1', 0, 4) === 'glTF') {
    return bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.length);
  }
  const json = JSON.parse(bytes.toString('utf8'));
  for (const buffer of json.buffers ?? []) {
    if (buffer.uri && !buffer.uri.startsWith('data:')) {
      const data = fs.readFileSync(path.join(path.dirname(file), decodeURIComponent(buffer.uri)));
      buffer.uri = 'data:application/octet-stream;base64,' + data.toString('base64');
    }
  }
  return new TextEncoder().encode(JSON.stringify(json)).buffer;
}

function parse(file) {
  const loader = new GLTFLoader();
  return new Promise((resolve, reject) =>
    loader.parse(load(file), path.dirname(file) + '/', resolve, reject),
  );
}

// "node/primitive" of a mesh object: GLTFLoader associates a node's only primitive with
// the node, and several primitives with the meshes under the node's group.
function key(parser, object) {
  const own = parser.associations.get(object) ?? {};
  if (own.nodes !== undefined) return `${own.nodes}/${own.primitives ?? 0}`;
  const parent = parser.associations.get(object.parent) ?? {};
  return `${parent.nodes}/${own.primitives ?? 0}`;
}

// World positions of every vertex of every mesh, by "node/primitive".
function positions(gltf) {
  gltf.scene.updateMatrixWorld(true);
  const out = new Map();
  const v = new THREE.Vector3();
  gltf.scene.traverse((object) => {
    if (!object.isMesh) return;
    const count = object.geometry.attributes.position.count;
    const p = new Float64Array(3 * count);
    for (let i = 0; i < count; i++) {
      object.getVertexPosition(i, v);
      v.applyMatrix4(object.matrixWorld);
      p[3 * i] = v.x;
      p[3 * i + 1] = v.y;
      p[3 * i + 2] = v.z;
    }
    out.set(key(gltf.parser, object), p);
  });
  return out;
}

function diagonal(flat) {
  const lo = [Infinity, Infinity, Infinity];
  const hi = [-Infinity, -Infinity, -Infinity];
  for (let i = 0; i < flat.length; i += 3) {
    for (let k = 0; k < 3; k++) {
      lo[k] = Math.min(lo[k], flat[i + k]);
      hi[k] = Math.max(hi[k], flat[i + k]);
    }
  }
  return Math.hypot(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]);
}

async function check(expectedPath) {
  const expected = JSON.parse(fs.readFileSync(expectedPath, 'utf8'));
  const file = path.join(path.dirname(expectedPath), expected.file);
  const gltf = await parse(file);
  let mixer = null;
  let action = null;
  if (expected.clip !== null) {
    const clip = gltf.animations[expected.clip];
    if (!clip) throw new Error(`${expected.file} has no animation ${expected.clip}`);
    mixer = new THREE.AnimationMixer(gltf.scene);
    action = mixer.clipAction(clip);
    action.setLoop(THREE.LoopOnce, 1);
    action.clampWhenFinished = true;
  }
  const failures = [];
  let worst = { ratio: 0, text: 'no vertices' };
  let vertices = 0;
  expected.times.forEach((t, f) => {
    if (mixer) {
      // A finished action stays paused: start it again for every time.
      action.reset();
      action.play();
      mixer.setTime(t);
    }
    const ours = positions(gltf);
    const frame = expected.frames[f];
    const all = frame.flatMap((p) => p.positions);
    const d = diagonal(all);
    const tolerance = RELATIVE_TOLERANCE * d;
    if (ours.size !== frame.length) {
      failures.push(`t = ${t}: three.js has ${ours.size} mesh primitives, Sinew ${frame.length}`);
    }
    for (const prim of frame) {
      const name = `${prim.node}/${prim.primitive}`;
      const theirs = ours.get(name);
      if (!theirs) {
        failures.push(`t = ${t}: three.js has no mesh for node ${prim.node} primitive ${prim.primitive}`);
        continue;
      }
      if (theirs.length !== prim.positions.length) {
        failures.push(
          `t = ${t}: node ${prim.node} primitive ${prim.primitive} has ${theirs.length / 3} vertices in three.js, ${prim.positions.length / 3} in Sinew`,
        );
        continue;
      }
      vertices += theirs.length / 3;
      let bad = null;
      for (let i = 0; i < theirs.length; i += 3) {
        const e = Math.hypot(
          theirs[i] - prim.positions[i],
          theirs[i + 1] - prim.positions[i + 1],
          theirs[i + 2] - prim.positions[i + 2],
        );
        const ratio = e / d;
        const text =
          `t = ${t}: node ${prim.node} primitive ${prim.primitive} vertex ${i / 3}: ` +
          `three.js (${theirs[i]}, ${theirs[i + 1]}, ${theirs[i + 2]}), Sinew ` +
          `(${prim.positions[i]}, ${prim.positions[i + 1]}, ${prim.positions[i + 2]}), ` +
          `off by ${e.toExponential(3)} = ${ratio.toExponential(3)} of the diagonal ${d.toPrecision(4)}`;
        if (!(ratio <= worst.ratio)) worst = { ratio, text };
        if (!(e <= tolerance) && (bad === null || !(ratio <= bad.ratio))) bad = { ratio, text };
      }
      if (bad) failures.push(bad.text);
    }
  });
  return { file: expected.file, times: expected.times.length, vertices, worst, failures };
}

async function main() {
  const dirs = process.argv.slice(2);
  if (dirs.length === 0) {
    console.error('usage: node playback.mjs FOLDER...');
    process.exit(2);
  }
  let cases = 0;
  let failed = 0;
  for (const dir of dirs) {
    for (const expectedPath of expectedFiles(dir)) {
      cases += 1;
      let r;
      try {
        r = await check(expectedPath);
      } catch (e) {
        failed += 1;
        console.log(`${expectedPath}: could not be played back: ${e.stack ?? e}`);
        continue;
      }
      const status = r.failures.length === 0 ? 'ok' : 'FAILED';
      console.log(
        `${path.join(path.dirname(expectedPath), r.file)}: ${status}, ${r.times} times, ${r.vertices} vertex positions; worst ${r.worst.text}`,
      );
      if (r.failures.length > 0) {
        failed += 1;
        for (const f of r.failures) console.log(`  beyond ${RELATIVE_TOLERANCE} of the diagonal: ${f}`);
      }
    }
  }
  console.log(`three.js r${THREE.REVISION}: ${cases} cases, ${failed} failed`);
  if (cases === 0) {
    console.log('no .expected.json files found');
    process.exit(2);
  }
  process.exit(failed > 0 ? 1 : 0);
}

main().catch((e) => {
  console.error(e);
  process.exit(2);
});
