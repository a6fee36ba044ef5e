// Browser test of the Sinew web app. Serves web/ on 127.0.0.1, opens the page in headless
// Chromium (driven by playwright-core; no browser download, Debian's chromium is used), and
// for each graphics path (WebGPU through Chromium's software adapter, then WebGL2):
//
// - waits for the app to start and checks it runs on the expected backend (compute shaders
//   on WebGPU, none on WebGL2);
// - switches to every scene the app lists, waits until it has drawn FRAMES frames, saves a
//   screenshot and checks that the viewport is not blank (a good share of pixels differ
//   from the clear colour) and that the scene drew geometry (coloured pixels: the clear
//   colour, the grid and the UI are grey), the same rule as the native screenshot test;
// - opens a malformed OBJ through the page's file path and checks that the app reports an
//   error and keeps drawing;
// - checks that the scenes with a GPU path (skinning, mass-spring) say they run on the
//   app's device on WebGPU and on the CPU on WebGL2;
// - "Export glTF": every scene that offers an export gives a GLB whose JSON has a mesh
//   (read in the page), the cloth records frames into a vertex animation, and pressing
//   the button downloads the file under its offered name.
//
//   scripts/web.sh --no-serve                   # build web/pkg first
//   (cd web && npm ci)                          # playwright-core, once
//   node web/browser_test.mjs [--webgpu|--webgl2] [--scene NAME]
//
// Environment: CHROMIUM (default /usr/bin/chromium), PORT (default 8093),
// SINEW_SCREENSHOT_DIR (where the PNGs go; default a folder in the system temp dir).

import { createServer } from "node:http";
import { mkdirSync, readFileSync, writeFileSync, existsSync } from "node:fs";
import { tmpdir } from "node:os";
import { join, extname, dirname, normalize } from "node:path";
import { inflateSync } from "node:zlib";
import { fileURLToPath } from "node:url";
import { chromium as playwright } from "playwright-core";

const webDir = dirname(fileURLToPath(import.meta.url));
const chromiumPath = process.env.CHROMIUM || "/usr/bin/chromium";
const port = Number(process.env.PORT || 8093);
const outDir = process.env.SINEW_SCREENSHOT_DIR || join(tmpdir(), "sinew-web-screenshots");
mkdirSync(outDir, { recursive: true });

/// Frames each scene draws before its screenshot.
const FRAMES = 4;
/// Longest wait for the app to start (the wasm compiles on a software CPU), ms.
const START_TIMEOUT = 180_000;
/// Longest wait for one scene's frames, ms.
const SCENE_TIMEOUT = 120_000;
/// The viewport's clear colour (`ViewSettings::default().background`).
const BACKGROUND = [38, 42, 52];

const argument = (flag) => {
  const index = process.argv.indexOf(flag);
  return index >= 0 ? process.argv[index + 1] : undefined;
};
const onlyScene = argument("--scene");
const modes = process.argv.includes("--webgpu") ? ["webgpu"]
  : process.argv.includes("--webgl2") ? ["webgl2"] : ["webgpu", "webgl2"];

if (!existsSync(join(webDir, "pkg", "sinew_app.js"))) {
  console.error("browser_test: web/pkg is missing; run scripts/web.sh --no-serve first");
  process.exit(1);
}
if (!existsSync(chromiumPath)) {
  console.error(`browser_test: ${chromiumPath} not found (install Debian's chromium)`);
  process.exit(1);
}

const types = { ".html": "text/html", ".js": "text/javascript", ".wasm": "application/wasm" };
const server = createServer((request, response) => {
  const path = normalize(decodeURIComponent(new URL(request.url, "http://x").pathname));
  const file = join(webDir, path === "/" ? "index.html" : path);
  if (!file.startsWith(webDir) || !existsSync(file)) {
    response.writeHead(404).end();
    return;
  }
  response.writeHead(200, { "Content-Type": types[extname(file)] || "application/octet-stream" });
  response.end(readFileSync(file));
});
await new Promise((resolve) => server.listen(port, "127.0.0.1", resolve));

/// Chromium's flags for each path. WebGPU needs the unsafe-WebGPU switch and SwiftShader's
/// Vulkan; without the switch the page gets WebGL2 and egui-wgpu falls back to GL.
function flags(mode) {
  const base = [
    "--no-sandbox", "--disable-quic", "--no-first-run", "--disable-background-networking",
    "--disable-component-update", "--disable-sync",
  ];
  if (mode === "webgpu") {
    base.push("--enable-unsafe-webgpu", "--enable-features=Vulkan,CDPScreenshotNewSurface",
      "--use-angle=swiftshader", "--use-vulkan=swiftshader");
  }
  return base;
}

// Minimal PNG decoder: 8-bit RGB or RGBA, non-interlaced (what Chromium writes).
function decodePng(bytes) {
  let offset = 8, width = 0, height = 0, channels = 0;
  const idat = [];
  while (offset < bytes.length) {
    const length = bytes.readUInt32BE(offset);
    const type = bytes.toString("ascii", offset + 4, offset + 8);
    const data = bytes.subarray(offset + 8, offset + 8 + length);
    if (type === "IHDR") {
      width = data.readUInt32BE(0);
      height = data.readUInt32BE(4);
      const colorType = data[9];
      if (data[8] !== 8 || data[12] !== 0 || (colorType !== 2 && colorType !== 6)) {
        throw new Error("unsupported PNG layout");
      }
      channels = colorType === 6 ? 4 : 3;
    } else if (type === "IDAT") {
      idat.push(data);
    }
    offset += 12 + length;
  }
  const raw = inflateSync(Buffer.concat(idat));
  const stride = width * channels;
  const pixels = Buffer.alloc(height * stride);
  for (let y = 0; y < height; y++) {
    const filter = raw[y * (stride + 1)];
    for (let x = 0; x < stride; x++) {
      const value = raw[y * (stride + 1) + 1 + x];
      const a = x >= channels ? pixels[y * stride + x - channels] : 0;
      const b = y > 0 ? pixels[(y - 1) * stride + x] : 0;
      const c = x >= channels && y > 0 ? pixels[(y - 1) * stride + x - channels] : 0;
      let predictor = 0;
      if (filter === 1) predictor = a;
      else if (filter === 2) predictor = b;
      else if (filter === 3) predictor = (a + b) >> 1;
      else if (filter === 4) {
        const p = a + b - c, pa = Math.abs(p - a), pb = Math.abs(p - b), pc = Math.abs(p - c);
        predictor = pa <= pb && pa <= pc ? a : pb <= pc ? b : c;
      }
      pixels[y * stride + x] = (value + predictor) & 255;
    }
  }
  return { width, height, channels, pixels };
}

/// Share of viewport pixels (right of the side panel, above the timeline and status line)
/// that differ from the clear colour, and share that are clearly coloured.
function viewportStatistics(image) {
  let differ = 0, colored = 0, total = 0;
  for (let y = 0; y < image.height - 70; y++) {
    for (let x = Math.floor(image.width * 0.4); x < image.width; x++) {
      const i = (y * image.width + x) * image.channels;
      const [r, g, b] = [image.pixels[i], image.pixels[i + 1], image.pixels[i + 2]];
      total++;
      const distance = Math.abs(r - BACKGROUND[0]) + Math.abs(g - BACKGROUND[1]) +
        Math.abs(b - BACKGROUND[2]);
      if (distance > 24) differ++;
      if (Math.max(r, g, b) - Math.min(r, g, b) > 45) colored++;
    }
  }
  return { drawn: differ / total, colored: colored / total };
}

const slug = (name) => name.toLowerCase().replace(/[^a-z0-9]/g, "_");
const failures = [];
const fail = (message) => {
  console.error(`browser_test: FAIL ${message}`);
  failures.push(message);
};

async function status(page) {
  const text = await page.evaluate(() => window.sinewApp.status());
  return text ? JSON.parse(text) : null;
}

/// Waits until the open scene is `name` and has drawn at least `frames` frames.
async function waitForFrames(page, name, frames, timeout) {
  await page.waitForFunction(([scene, count]) => {
    const text = window.sinewApp && window.sinewApp.status();
    if (!text) return false;
    const s = JSON.parse(text);
    return s.scene === scene && s.scene_frames >= count;
  }, [name, frames], { timeout, polling: 100 });
}

/// The open scene's export, summarized in the page: the GLB header and what its JSON
/// chunk holds (glTF 2.0 section 4.4).
async function exportSummary(page) {
  return page.evaluate(() => {
    let bytes;
    try {
      bytes = window.sinewApp.export_gltf();
    } catch (error) {
      return { error: String(error) };
    }
    const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
    const magic = String.fromCharCode(...bytes.slice(0, 4));
    const jsonLength = view.getUint32(12, true);
    const json = JSON.parse(new TextDecoder().decode(bytes.slice(20, 20 + jsonLength)));
    const primitive = json.meshes && json.meshes[0] && json.meshes[0].primitives[0];
    return {
      magic,
      version: view.getUint32(4, true),
      length: view.getUint32(8, true),
      size: bytes.byteLength,
      meshes: (json.meshes || []).length,
      targets: primitive && primitive.targets ? primitive.targets.length : 0,
      animations: (json.animations || []).length,
      skins: (json.skins || []).length,
    };
  });
}

async function runMode(mode) {
  const browser = await playwright.launch({
    executablePath: chromiumPath,
    headless: true,
    args: flags(mode),
  });
  try {
    const page = await browser.newPage({ viewport: { width: 1280, height: 800 } });
    const consoleErrors = [];
    page.on("console", (message) => {
      if (message.type() === "error") consoleErrors.push(message.text());
    });
    page.on("pageerror", (error) => consoleErrors.push(String(error)));
    const started = Date.now();
    await page.goto(`http://127.0.0.1:${port}/`);
    await page.waitForFunction(() => window.sinewApp || window.sinewStartError, null,
      { timeout: START_TIMEOUT, polling: 200 });
    const startError = await page.evaluate(() => window.sinewStartError || null);
    if (startError) {
      fail(`${mode}: the app did not start: ${startError}`);
      return;
    }
    const names = await page.evaluate(() => window.sinewApp.scene_names());
    const first = await status(page);
    console.log(`browser_test: ${mode}: started in ${((Date.now() - started) / 1000).toFixed(1)} s ` +
      `on ${first.backend} (${first.adapter}), compute shaders ${first.compute_available ? "on" : "off"}, ` +
      `${names.length} scenes`);
    const backend = (first.backend || "").toLowerCase();
    if (mode === "webgpu" && !(backend.includes("webgpu") && first.compute_available)) {
      fail(`webgpu: expected the WebGPU backend with compute, got ${JSON.stringify(first)}`);
    }
    if (mode === "webgl2" && !(backend.includes("gl") && !first.compute_available)) {
      fail(`webgl2: expected the GL backend without compute, got ${JSON.stringify(first)}`);
    }
    if (names.length < 8) fail(`${mode}: expected the scene list, got ${JSON.stringify(names)}`);

    const computeScenes = [];
    for (const name of names.filter((n) => !onlyScene || n === onlyScene)) {
      const sceneStart = Date.now();
      await page.evaluate((n) => window.sinewApp.set_scene(n), name);
      try {
        await waitForFrames(page, name, FRAMES, SCENE_TIMEOUT);
      } catch (error) {
        fail(`${mode}: ${name}: did not draw ${FRAMES} frames: ${error.message.split("\n")[0]}`);
        continue;
      }
      const shot = join(outDir, `${mode}-${slug(name)}.png`);
      const png = await page.screenshot();
      writeFileSync(shot, png);
      const image = decodePng(png);
      const { drawn, colored } = viewportStatistics(image);
      const s = await status(page);
      console.log(`browser_test: ${mode}: ${name}: ${image.width}x${image.height}, ` +
        `${(100 * drawn).toFixed(1)}% of the viewport drawn, ${(100 * colored).toFixed(2)}% coloured, ` +
        `frame ${s.frame_ms ? s.frame_ms.toFixed(1) : "-"} ms, ` +
        `${((Date.now() - sceneStart) / 1000).toFixed(1)} s -> ${shot}`);
      // Scenes with a GPU path say where their solver runs: on the app's device with
      // WebGPU, on the CPU (with the reason) with WebGL2.
      if (s.scene_compute) {
        computeScenes.push(name);
        const expected = mode === "webgpu" ? "GPU" : "CPU";
        console.log(`browser_test: ${mode}: ${name}: compute path "${s.scene_compute}"`);
        if (!s.scene_compute.startsWith(expected)) {
          fail(`${mode}: ${name}: expected the ${expected} path, the scene says "${s.scene_compute}"`);
        }
      }
      // Export glTF: a scene that offers an export gives a valid GLB header and a mesh
      // (a recording scene needs a recording first: checked below).
      if (s.export_offer && !s.export_offer.includes("Record first")) {
        const e = await exportSummary(page);
        if (e.error || e.magic !== "glTF" || e.version !== 2 || e.length !== e.size || e.meshes < 1) {
          fail(`${mode}: ${name}: the glTF export is not a GLB with a mesh: ${JSON.stringify(e)}`);
        } else {
          console.log(`browser_test: ${mode}: ${name}: export ${e.size} bytes, ${e.meshes} mesh(es), ` +
            `${e.targets} morph targets, ${e.animations} animation(s), ${e.skins} skin(s)`);
        }
      }
      if (drawn < 0.05 || colored < 0.002) {
        fail(`${mode}: ${name}: the viewport is blank or the scene drew nothing (${shot})`);
      }
      if (await page.evaluate(() => window.sinewApp.has_panicked())) {
        fail(`${mode}: ${name}: the app panicked: ${consoleErrors.join(" | ")}`);
        return;
      }
    }

    // Skinning and the mass-spring scene have GPU paths: both must have reported one.
    if (!onlyScene && computeScenes.length < 2) {
      fail(`${mode}: expected the skinning and mass-spring scenes to report their compute path, got ${JSON.stringify(computeScenes)}`);
    }

    // Record the cloth, export it as a vertex animation, and download it as the button does.
    if (!onlyScene) {
      const cloth = names.find((n) => n.startsWith("Mass-spring"));
      await page.evaluate((n) => window.sinewApp.set_scene(n), cloth);
      await waitForFrames(page, cloth, 2, SCENE_TIMEOUT);
      await page.evaluate(() => window.sinewApp.start_recording());
      const before = await status(page);
      await waitForFrames(page, cloth, before.scene_frames + 20, SCENE_TIMEOUT);
      const e = await exportSummary(page);
      if (e.error || e.magic !== "glTF" || e.targets < 2 || e.animations !== 1) {
        fail(`${mode}: the cloth recording did not export as a vertex animation: ${JSON.stringify(e)}`);
      } else {
        console.log(`browser_test: ${mode}: cloth recording -> ${e.targets} morph targets, ${e.size} bytes`);
      }
      const [download] = await Promise.all([
        page.waitForEvent("download", { timeout: SCENE_TIMEOUT }),
        page.evaluate(() => window.sinewApp.download_gltf()),
      ]);
      const saved = join(outDir, `${mode}-${download.suggestedFilename()}`);
      await download.saveAs(saved);
      const size = readFileSync(saved).length;
      if (download.suggestedFilename() !== "cloth-recording.glb" || size < e.size) {
        fail(`${mode}: the download was ${download.suggestedFilename()} (${size} bytes), expected cloth-recording.glb`);
      } else {
        console.log(`browser_test: ${mode}: downloaded ${download.suggestedFilename()} (${size} bytes)`);
      }
    }

    // A malformed file: an error in the UI, and the app keeps drawing (the OBJ goes to
    // the scene that opens OBJ files, which may be another one).
    await page.evaluate(() => window.sinewApp.open_file("broken.obj",
      new TextEncoder().encode("v 0 0 0\nv 1 0 0\nf 1 2 7\nv nan\n")));
    const opened = await status(page);
    await waitForFrames(page, opened.scene, opened.scene_frames + FRAMES, SCENE_TIMEOUT)
      .catch((error) => fail(`${mode}: no frames after a malformed file: ${error.message}`));
    const after = await status(page);
    if (!after.file_error) {
      fail(`${mode}: the malformed OBJ did not report an error: ${JSON.stringify(after)}`);
    } else {
      console.log(`browser_test: ${mode}: malformed OBJ -> "${after.file_error}", ` +
        `still drawing (${after.scene}, ${after.scene_frames} frames)`);
    }
    const shot = join(outDir, `${mode}-malformed-file.png`);
    writeFileSync(shot, await page.screenshot());
    if (await page.evaluate(() => window.sinewApp.has_panicked())) {
      fail(`${mode}: the app panicked on the malformed file: ${consoleErrors.join(" | ")}`);
    }
  } finally {
    await browser.close();
  }
}

try {
  for (const mode of modes) {
    await runMode(mode);
  }
} catch (error) {
  fail(String(error && error.stack || error));
} finally {
  server.close();
}
if (failures.length > 0) {
  console.error(`browser_test: ${failures.length} failure(s)`);
  process.exit(1);
}
console.log(`browser_test: every scene drew in ${modes.join(" and ")}; screenshots in ${outDir}`);
