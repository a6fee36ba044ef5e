#!/usr/bin/env node
// Validates every .glb and .gltf file under the given folders (default: the current
// folder) with the Khronos glTF validator, prints a line per file with its counts and
// its errors and warnings (with --all, its infos and hints too), then every issue code
// that occurred with its severity, how often and in how many files, and exits with
// status 1 when any file has an error, 2 on bad usage or when no file was found.
//
//   npm ci && node validate.mjs [--all] FOLDER...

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
  // "severity code" -> { count, files }
  const codes = new Map();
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
      const seen = new Set();
      for (const m of issues.messages) {
        const key = `${SEVERITY[m.severity]} ${m.code}`;
        const entry = codes.get(key) ?? { severity: m.severity, count: 0, files: 0 };
        entry.count += 1;
        if (!seen.has(key)) {
          entry.files += 1;
          seen.add(key);
        }
        codes.set(key, entry);
        if (all || m.severity <= 1) {
          console.log(`  ${SEVERITY[m.severity]} ${m.code} at ${m.pointer ?? "-"}: ${m.message}`);
        }
      }
    }
  }
  const sorted = [...codes.entries()].sort(
    (a, b) => a[1].severity - b[1].severity || (a[0] < b[0] ? -1 : a[0] > b[0] ? 1 : 0),
  );
  if (sorted.length > 0) console.log("issues by code:");
  for (const [key, e] of sorted) {
    console.log(`  ${key}: ${e.count} in ${e.files} files`);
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
