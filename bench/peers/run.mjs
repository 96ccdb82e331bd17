// The lip-sync libraries a user would pick instead of speechmesh, run on a corpus's recordings in Debian's
// chromium (headless, real-time playback), their output written as opening tracks for
// `speechmesh eval --real-faces --peer-tracks DIR`:
//   node bench/peers/run.mjs --corpus DIR --out DIR [--takes a,b,...] [--chromium PATH]
// For each take (all of the corpus's, or those --takes names, by take or by voice) and each peer it writes OUT/<peer>/<take>.csv: a header
// line, then "t,opening,closed" every 10 ms: the media time heard, the peer's mouth opening (0 closed,
// 1 the open viseme aa) and 1 where the peer shows a closed mouth (its PP viseme leads). The opening of a
// viseme comes from the Oculus viseme reference shapes (OPENING below); a peer whose output is blend-shape
// weights opens by their weighted sum.
// The packages are pinned in bench/peers/package.json (scripts/install-deps.sh runs npm ci there);
// puppeteer-core comes from clients/viewer's. wlipsync is not run: it needs a speaker's calibration
// profile, which its package does not ship (docs/evaluation.md).
import fs from 'node:fs';
import http from 'node:http';
import path from 'node:path';
import { createRequire } from 'node:module';
import { fileURLToPath } from 'node:url';

const here = path.dirname(fileURLToPath(import.meta.url));
const args = {};
for (let i = 2; i < process.argv.length; i += 2) args[process.argv[i].replace(/^--/, '')] = process.argv[i + 1];
if (!args.corpus || !args.out) {
  console.error('usage: node bench/peers/run.mjs --corpus DIR --out DIR [--takes a,b] [--chromium PATH]');
  process.exit(2);
}
const modules = path.join(here, 'node_modules');
const viewer = path.resolve(here, '../../clients/viewer');
let puppeteer;
try {
  puppeteer = createRequire(path.join(viewer, 'package.json'))('puppeteer-core');
  for (const p of ['wawa-lipsync', '@met4citizen/headaudio'])
    if (!fs.existsSync(path.join(modules, p, 'package.json'))) throw new Error(`${p} is not in ${modules}`);
} catch (e) {
  console.error(`peers: ${e.message} (scripts/install-deps.sh runs npm ci in bench/peers and clients/viewer)`);
  process.exit(1);
}

// Mouth opening of each Oculus viseme, 0 closed to 1 aa, read off its reference shape.
const OPENING = {
  viseme_sil: 0.0, viseme_PP: 0.0, viseme_FF: 0.1, viseme_TH: 0.2, viseme_DD: 0.3, viseme_kk: 0.35,
  viseme_CH: 0.25, viseme_SS: 0.1, viseme_nn: 0.25, viseme_RR: 0.2, viseme_aa: 1.0, viseme_E: 0.6,
  viseme_I: 0.4, viseme_O: 0.7, viseme_U: 0.3,
};

// The takes: the corpus manifest's [[sentence]] names, voices and audio paths (the manifest is TOML; only
// these three keys of each sentence table are read).
const manifest = fs.readFileSync(path.join(args.corpus, 'corpus.toml'), 'utf8');
const takes = [];
for (const block of manifest.split(/^\[\[sentence\]\]\s*$/m).slice(1)) {
  const name = /^name\s*=\s*"([^"]+)"/m.exec(block)?.[1];
  const audio = /^audio\s*=\s*"([^"]+)"/m.exec(block)?.[1];
  const voice = /^voice\s*=\s*"([^"]+)"/m.exec(block)?.[1];
  if (name && audio) takes.push({ name, voice, audio: path.join(args.corpus, audio) });
}
const wanted = args.takes ? new Set(args.takes.split(',')) : null;
const run = wanted ? takes.filter((t) => wanted.has(t.name) || wanted.has(t.voice)) : takes;
const unknown = wanted ? [...wanted].filter((n) => !takes.some((t) => t.name === n || t.voice === n)) : [];
if (unknown.length) {
  console.error(`peers: ${unknown.join(', ')}: neither a take nor a voice of ${args.corpus}`);
  process.exit(1);
}

const types = { '.html': 'text/html', '.js': 'text/javascript', '.mjs': 'text/javascript',
                '.wav': 'audio/wav', '.bin': 'application/octet-stream' };
const server = http.createServer((req, res) => {
  const url = decodeURIComponent(new URL(req.url, 'http://localhost').pathname);
  let file = null;
  if (url === '/' || url === '/page.html') file = path.join(here, 'page.html');
  else if (url === '/page.js') file = path.join(here, 'page.js');
  else if (url.startsWith('/modules/')) file = path.join(modules, path.normalize(url.slice(9)));
  else if (url.startsWith('/take/')) file = run.find((t) => t.name === url.slice(6))?.audio;
  if (!file || (url.startsWith('/modules/') && !file.startsWith(modules)) || !fs.existsSync(file)) {
    res.writeHead(404);
    res.end();
    return;
  }
  res.writeHead(200, { 'Content-Type': types[path.extname(file)] || 'application/octet-stream' });
  fs.createReadStream(file).pipe(res);
});
await new Promise((ok) => server.listen(0, '127.0.0.1', ok));
const base = `http://localhost:${server.address().port}`;

const browser = await puppeteer.launch({
  executablePath: args.chromium || '/usr/bin/chromium',
  headless: true,
  args: ['--no-sandbox', '--autoplay-policy=no-user-gesture-required', '--disable-background-timer-throttling',
         '--disable-renderer-backgrounding', '--disable-background-networking', '--disable-component-update',
         '--disable-sync', '--no-first-run', '--disable-default-apps', '--disable-extensions'],
});
let status = 0;
try {
  const page = await browser.newPage();
  const errors = [];
  page.on('pageerror', (e) => errors.push(e.message));
  await page.goto(`${base}/page.html`, { waitUntil: 'load', timeout: 60000 });
  await page.waitForFunction(() => window.peersReady === true, { timeout: 60000 });
  for (const peer of ['wawa-lipsync', 'headaudio']) fs.mkdirSync(path.join(args.out, peer), { recursive: true });
  for (const take of run) {
    const got = await page.evaluate((u) => window.runTake(u), `${base}/take/${encodeURIComponent(take.name)}`);
    if (errors.length) throw new Error(`${take.name}: ${errors.join('; ')}`);
    const rows = { 'wawa-lipsync': [], headaudio: [] };
    for (const s of got.samples) {
      rows['wawa-lipsync'].push([s.t, OPENING[s.wawa] ?? 0, s.wawa === 'viseme_PP' ? 1 : 0]);
      let open = 0, lead = 'viseme_sil', most = 0;
      for (const [k, v] of Object.entries(s.head)) {
        open += v * (OPENING[k] ?? 0);
        if (v > most) { most = v; lead = k; }
      }
      rows.headaudio.push([s.t, open, lead === 'viseme_PP' ? 1 : 0]);
    }
    for (const [peer, r] of Object.entries(rows)) {
      const file = path.join(args.out, peer, `${take.name}.csv`);
      const text = 't,opening,closed\n' + r.map((x) => `${x[0].toFixed(4)},${x[1].toFixed(4)},${x[2]}`).join('\n') + '\n';
      fs.writeFileSync(`${file}.tmp`, text);
      fs.renameSync(`${file}.tmp`, file);
    }
    console.log(`peers: ${take.name}: ${got.samples.length} samples (output latency ${(got.outputLatency * 1000).toFixed(0)} ms)`);
  }
} catch (e) {
  console.error(`peers: ${e.message}`);
  status = 1;
} finally {
  await browser.close();
  server.close();
}
process.exit(status);
