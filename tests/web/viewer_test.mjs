// The viewer in a real browser: Debian's chromium, headless, driven by puppeteer-core (pinned in
// clients/viewer/package.json). Run by tests/system/web_viewer_test.cc, which owns the daemon and the gateway:
//   node tests/web/viewer_test.mjs CONFIG.json
// CONFIG: {url, stream, expectFrames, open: [D coefficients], closed: [D], artifacts: folder, chromium,
// glb: a URL of the gateway's /files/ (optional: then the page also plays it offline)}.
// It opens url?stream=STREAM, waits until the page has the model and the gateway confirmed its
// subscription, prints "ready" (the caller then replays the sentence), waits for the frames, keeps a
// screenshot, renders the open and the closed frame and compares the mouth region's pixels, and prints one
// line of JSON with what it saw. Exits 0 when it could measure (the caller judges), 1 on a failure.
import fs from 'node:fs';
import path from 'node:path';
import { createRequire } from 'node:module';
import { fileURLToPath } from 'node:url';

const here = path.dirname(fileURLToPath(import.meta.url));
const viewerDir = process.env.SPEECHMESH_VIEWER_DIR || path.resolve(here, '../../clients/viewer');
const require = createRequire(path.join(viewerDir, 'package.json'));
let puppeteer;
try {
  puppeteer = require('puppeteer-core');
} catch (e) {
  console.error(`viewer_test: puppeteer-core is not installed in ${viewerDir}/node_modules ` +
                `(scripts/install-deps.sh runs npm ci there): ${e.message}`);
  process.exit(1);
}

const config = JSON.parse(fs.readFileSync(process.argv[2], 'utf8'));
fs.mkdirSync(config.artifacts, { recursive: true });
const errors = [];
const browser = await puppeteer.launch({
  executablePath: config.chromium || '/usr/bin/chromium',
  headless: true,
  // No sandbox (CI runs as root); software WebGL; none of chromium's own network traffic (the machine has
  // no network, and a refused connection is only noise).
  args: ['--no-sandbox', '--disable-gpu', '--use-angle=swiftshader', '--enable-unsafe-swiftshader',
         '--disable-background-networking', '--disable-component-update', '--disable-sync', '--no-first-run',
         '--disable-default-apps', '--disable-extensions'],
});
let status = 0;
try {
  const page = await browser.newPage();
  await page.setViewport({ width: 1200, height: 800 });
  page.on('pageerror', e => errors.push(`page error: ${e.message}`));
  page.on('console', m => { if (m.type() === 'error') errors.push(`console: ${m.text()}`); });
  page.on('requestfailed', r => errors.push(`request failed: ${r.url()} ${r.failure()?.errorText}`));
  const url = `${config.url}?stream=${encodeURIComponent(config.stream)}`;
  await page.goto(url, { waitUntil: 'load', timeout: 60000 });
  await page.waitForFunction(
    s => { const v = window.speechmeshViewer; return v && v.modelSha256 && v.subscribed && v.subscribed.includes(s); },
    { timeout: 60000, polling: 100 }, config.stream);
  console.log('ready');
  await page.waitForFunction(
    n => window.speechmeshViewer.frames >= n, { timeout: 120000, polling: 100 }, config.expectFrames);
  await new Promise(r => setTimeout(r, 500));  // anything after the last frame would be a duplicate
  const state = await page.evaluate(() => {
    const v = window.speechmeshViewer;
    return { stream: v.stream, frames: v.frames, gaps: v.gaps, restarts: v.restarts, lastSeq: v.lastSeq,
             degraded: v.degraded, latencyMs: v.latencyMs, modelSha256: v.modelSha256, rendered: v.rendered,
             bilabialFrames: v.bilabialFrames, gatewayDropped: v.gatewayDropped, units: v.units };
  });
  const screenshot = path.join(config.artifacts, 'viewer.png');
  await page.screenshot({ path: screenshot });

  // The mouth region of the canvas, read back after rendering each frame.
  const mouth = async coeffs => page.evaluate(c => {
    const v = window.speechmeshViewer;
    const opening = v.renderCoeffs(c);
    const r = v.mouthRect();
    const canvas = document.querySelector('#stage canvas') || document.querySelector('canvas');
    const copy = document.createElement('canvas');
    copy.width = r.width; copy.height = r.height;
    const ctx = copy.getContext('2d');
    ctx.drawImage(canvas, r.x, r.y, r.width, r.height, 0, 0, r.width, r.height);
    return { opening, rect: r, pixels: Array.from(ctx.getImageData(0, 0, r.width, r.height).data) };
  }, coeffs);
  const open = await mouth(config.open);
  await page.screenshot({ path: path.join(config.artifacts, 'mouth-open.png'), clip: open.rect.css });
  const closed = await mouth(config.closed);
  await page.screenshot({ path: path.join(config.artifacts, 'mouth-closed.png'), clip: closed.rect.css });
  let differ = 0;
  const n = Math.min(open.pixels.length, closed.pixels.length) / 4;
  for (let i = 0; i < n; ++i) {
    let d = 0;
    for (let c = 0; c < 3; ++c) d = Math.max(d, Math.abs(open.pixels[4 * i + c] - closed.pixels[4 * i + c]));
    if (d > 24) ++differ;
  }
  // Offline: the same sentence as a .glb (written by the caller with the exporter synth uses), played.
  let offline = null;
  if (config.glb) {
    await page.goto(`${config.url}?glb=${encodeURIComponent(config.glb)}`, { waitUntil: 'load', timeout: 60000 });
    await page.waitForFunction(() => { const v = window.speechmeshViewer; return v.mode === 'offline' && v.rendered >= 5; },
                               { timeout: 60000, polling: 100 });
    offline = await page.evaluate(() => {
      const v = window.speechmeshViewer;
      return { mode: v.mode, duration: v.duration, morphTargets: v.morphTargets, rendered: v.rendered,
               lips: v.offlineLips, mouthOpening: v.mouthOpening };
    });
    await page.screenshot({ path: path.join(config.artifacts, 'offline.png') });
  }
  console.log(JSON.stringify({ ...state, screenshot, mouthPixels: n, mouthDiffer: differ,
                               openingOpen: open.opening, openingClosed: closed.opening, offline, errors }));
} catch (e) {
  console.error(`viewer_test: ${e.message}`);
  for (const err of errors) console.error(`  ${err}`);
  status = 1;
} finally {
  await browser.close();
}
process.exit(status);
