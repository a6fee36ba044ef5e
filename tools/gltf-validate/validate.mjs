#!/usr/bin/env node
// Validates every .glb and .gltf file under the given folders (default: the current
// folder) with the Khronos glTF validator, prints each file's errors and warnings
// (and, with --all, its infos and hints), and exits with status 1 when any file has an
// error, 2 on bad usage.
//
//   npm install && node validate.mjs [--all] FOLDER...

import { readFile, readdir } from "node:fs/promises";
import path from "node:path";
import validator from "gltf-validator";

const SEVERITY = ["error", "warning", "info", "hint"];

async function* gltfFiles(dir) {
  const entries = await readdir(dir, { withFileTypes: true });
  entries.sort((a, b) => (a.name < b.name ? -1 : a.name > b.name ? 1 : 0));
  for (const e of entries) {
    const p = path.join(dir, e.name);
    if (e.isDirectory()) {
      yield* gltfFiles(p);
    } else if (/\.(glb|gltf)$/i.test(e.name)) {
      yield p;
    }
  }
}

async function validate(file) {
  const data = new Uint8Array(await readFile(file));
  return validator.validateBytes(data, {
    uri: path.basename(file),
    maxIssues: 0,
    externalResourceFunction: async (uri) =>
      new Uint8Array(await readFile(path.join(path.dirname(file), decodeURIComponent(uri)))),
  });
}

async function main() {
  const args = process.argv.slice(2);
  const all = args.includes("--all");
  const dirs = args.filter((a) => a !== "--all");
  if (dirs.length === 0) dirs.push(".");
  let files = 0;
  let failed = 0;
  const totals = [0, 0, 0, 0];
  for (const dir of dirs) {
    for await (const file of gltfFiles(dir)) {
      files += 1;
      let report;
      try {
        report = await validate(file);
      } catch (e) {
        failed += 1;
        console.log(`${file}: could not be validated: ${e}`);
        continue;
      }
      const issues = report.issues;
      const counts = [issues.numErrors, issues.numWarnings, issues.numInfos, issues.numHints];
      counts.forEach((c, k) => (totals[k] += c));
      if (issues.numErrors > 0) failed += 1;
      console.log(
        `${file}: ${counts.map((c, k) => `${c} ${SEVERITY[k]}s`).join(", ")}`,
      );
      for (const m of issues.messages) {
        if (all || m.severity <= 1) {
          console.log(`  ${SEVERITY[m.severity]} ${m.code} at ${m.pointer ?? "-"}: ${m.message}`);
        }
      }
    }
  }
  console.log(
    `${files} files, ${failed} with errors; ${totals.map((c, k) => `${c} ${SEVERITY[k]}s`).join(", ")}`,
  );
  if (files === 0) {
    console.log("no .glb or .gltf files found");
    process.exit(2);
  }
  process.exit(failed > 0 ? 1 : 0);
}

main().catch((e) => {
  console.error(e);
  process.exit(2);
});
