// Browser test of the Sinew web app: serves web/ on 127.0.0.1, loads the page in headless
// Chromium (its --screenshot mode), and checks that the canvas drew: the screenshot is
// not blank and has coloured (scene) pixels in the viewport area.
//
//   scripts/web.sh --no-serve            # build web/pkg first
//   node web/browser_test.mjs [--webgl]  # WebGPU by default (SwiftShader), or WebGL2
//
// Environment: CHROMIUM (default /usr/bin/chromium), PORT (default 8093),
// SINEW_SCREENSHOT_DIR (where the PNG goes; default the system temp dir).
// Uses only Node's standard library (the PNG is decoded here with zlib).

import { spawn, spawnSync } from "node:child_process";
import { createServer } from "node:http";
import { mkdtempSync, readFileSync, existsSync } from "node:fs";
import { tmpdir } from "node:os";
import { join, extname, dirname, normalize } from "node:path";
import { inflateSync } from "node:zlib";
import { fileURLToPath } from "node:url";

const webDir = dirname(fileURLToPath(import.meta.url));
const chromium = process.env.CHROMIUM || "/usr/bin/chromium";
const port = Number(process.env.PORT || 8093);
const webgl = process.argv.includes("--webgl");
const outDir = process.env.SINEW_SCREENSHOT_DIR || tmpdir();
const shot = join(outDir, webgl ? "sinew-web-webgl2.png" : "sinew-web-webgpu.png");

if (!existsSync(join(webDir, "pkg", "sinew_app.js"))) {
  console.error("browser_test: web/pkg is missing; run scripts/web.sh --no-serve first");
  process.exit(1);
}
if (!existsSync(chromium)) {
  console.error(`browser_test: ${chromium} not found (install Debian's chromium)`);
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

const flags = [
  "--headless", "--no-sandbox", "--disable-quic", "--no-first-run",
  "--disable-background-networking", "--disable-component-update", "--disable-sync",
  `--user-data-dir=${mkdtempSync(join(tmpdir(), "sinew-chromium-"))}`,
  "--window-size=1280,800", "--virtual-time-budget=20000", `--screenshot=${shot}`,
];
if (!webgl) {
  flags.push("--enable-unsafe-webgpu", "--enable-features=Vulkan",
    "--use-angle=swiftshader", "--use-vulkan=swiftshader");
}
const child = spawn(chromium, [...flags, `http://127.0.0.1:${port}/`], { stdio: "inherit" });
const code = await new Promise((resolve) => child.on("exit", resolve));
server.close();
if (code !== 0 || !existsSync(shot)) {
  console.error(`browser_test: chromium exited with ${code} and no screenshot`);
  process.exit(1);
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

const image = decodePng(readFileSync(shot));
const background = [38, 42, 52];
let differ = 0, colored = 0, total = 0;
for (let y = 0; y < image.height - 70; y++) {
  for (let x = Math.floor(image.width * 0.4); x < image.width; x++) {
    const i = (y * image.width + x) * image.channels;
    const [r, g, b] = [image.pixels[i], image.pixels[i + 1], image.pixels[i + 2]];
    total++;
    if (Math.abs(r - background[0]) + Math.abs(g - background[1]) + Math.abs(b - background[2]) > 24) differ++;
    if (Math.max(r, g, b) - Math.min(r, g, b) > 45) colored++;
  }
}
const drawn = differ / total, scene = colored / total;
console.log(`browser_test: ${image.width}x${image.height}, ${(100 * drawn).toFixed(1)}% of the viewport drawn, ` +
  `${(100 * scene).toFixed(2)}% coloured -> ${shot}`);
if (drawn < 0.05 || scene < 0.002) {
  console.error("browser_test: the canvas is blank or the scene did not draw");
  process.exit(1);
}
