// The page in Debian's Chromium, headless, driven by playwright-core: serve.mjs on
// loopback with the test model, a generation of a few steps through the UI, then the
// checks a person would make — progress reached 100 %, hands and object are there and
// move, the threaded module runs (the page is cross-origin isolated), no console errors —
// and a screenshot (T2H_WORK/page.png) to look at; then the page served without the
// COOP/COEP headers (serve.mjs --no-isolation) falls back to one thread and still
// generates. Run by ctest (wasm/test/tests.cmake), which sets T2H_MODEL and T2H_WORK.
import assert from 'node:assert/strict';
import { spawn } from 'node:child_process';
import { mkdirSync } from 'node:fs';
import { dirname, join } from 'node:path';
import { after, before, test } from 'node:test';
import { fileURLToPath } from 'node:url';
import { chromium } from 'playwright-core';

const web = join(dirname(fileURLToPath(import.meta.url)), '..');
const work = process.env.T2H_WORK;
const model = process.env.T2H_MODEL;
const STEPS = 12;

const servers = [];
let browser;
let url;
let plainUrl; // the same page without COOP/COEP

// serve.mjs on a free port: its URL once it listens.
function serve(...flags) {
  const server = spawn(process.execPath, [join(web, 'serve.mjs'), '--port', '0', '--model', model, ...flags], { stdio: ['ignore', 'pipe', 'inherit'] });
  servers.push(server);
  return new Promise((resolve, reject) => {
    server.stdout.on('data', (chunk) => {
      const m = /serving (http:\/\/127\.0\.0\.1:\d+\/)/.exec(String(chunk));
      if (m) resolve(m[1]);
    });
    server.on('exit', (code) => reject(new Error(`serve.mjs exited with ${code}`)));
  });
}

// A new page that has loaded the model; `problems` collects its console errors.
async function open(address, problems) {
  const page = await browser.newPage({ viewport: { width: 1280, height: 800 } });
  page.on('console', (m) => m.type() === 'error' && problems.push(`console: ${m.text()}`));
  page.on('pageerror', (e) => problems.push(`page: ${e.message}`));
  const started = Date.now();
  await page.goto(address);
  await page.waitForFunction(() => /ready/.test(document.getElementById('status').textContent) ||
    document.getElementById('status').classList.contains('error'), null, { timeout: 120_000 });
  assert.match(await page.textContent('#status'), /Model .* ready/);
  page.loadSeconds = (Date.now() - started) / 1000;
  return page;
}

before(async () => {
  assert.ok(work && model, 'T2H_WORK and T2H_MODEL are not set (run this test through ctest)');
  mkdirSync(work, { recursive: true });
  [url, plainUrl] = await Promise.all([serve(), serve('--no-isolation')]);
  browser = await chromium.launch({
    executablePath: '/usr/bin/chromium',
    // root in a container: no sandbox; WebGL on the CPU (SwiftShader), as on a machine without a GPU
    args: ['--no-sandbox', '--use-angle=swiftshader', '--enable-unsafe-swiftshader', '--ignore-gpu-blocklist'],
  });
});

after(async () => {
  await browser?.close();
  for (const server of servers) server.kill();
});

test('the page generates and plays an interaction', async (t) => {
  const problems = [];
  const page = await open(url, problems);
  assert.ok(await page.evaluate(() => self.crossOriginIsolated), 'serve.mjs makes the page cross-origin isolated');
  const cpus = await page.evaluate(() => navigator.hardwareConcurrency);
  const mode = await page.textContent('#threads');
  t.diagnostic(`cross-origin isolated page: ${mode}; model ready after ${page.loadSeconds.toFixed(1)} s`);
  if (cpus > 1) assert.equal(mode, `${Math.min(cpus, 8)} threads (WebAssembly pthreads)`, 'the threaded module runs');
  assert.ok((await page.$$eval('#object option', (o) => o.map((x) => x.value))).includes('mug'), 'the catalogue is in the picker');

  await page.selectOption('#object', 'mug');
  await page.fill('#steps', String(STEPS));
  await page.fill('#seed', '3');
  const started = Date.now();
  await page.click('#generate');
  await page.waitForFunction(() => /Done|error/i.test(document.getElementById('status').textContent), null, { timeout: 600_000 });
  const seconds = (Date.now() - started) / 1000;
  assert.equal(await page.textContent('#status'), 'Done: playing.');
  assert.equal(await page.$eval('#progress', (p) => p.value), 1, 'progress reached 100 %');
  t.diagnostic(`generation in the page (${STEPS} steps): ${seconds.toFixed(1)} s; ${await page.textContent('#summary')}`);

  const frames = await page.evaluate(() => window.text2hoiPage.frames);
  assert.ok(frames > 1);
  await page.click('#play'); // pause, so the samples below are the frames asked for
  const first = await page.evaluate(() => window.text2hoiPage.sample(0));
  const last = await page.evaluate((f) => window.text2hoiPage.sample(f), frames - 1);
  const hands = Object.keys(first).filter((name) => /hand/.test(name));
  assert.ok(hands.length >= 1, `hand meshes in the scene: ${Object.keys(first)}`);
  assert.ok(Object.keys(first).some((name) => /object/.test(name)), `an object mesh in the scene: ${Object.keys(first)}`);
  for (const name of Object.keys(first)) assert.notDeepEqual(first[name], last[name], `${name} moves between frames`);

  await page.evaluate((f) => window.text2hoiPage.sample(f), Math.floor(frames / 2));
  await page.waitForTimeout(300); // a few rendered frames at that pose
  await page.screenshot({ path: join(work, 'page.png') });
  t.diagnostic(`screenshot: ${join(work, 'page.png')}`);
  for (const id of ['#download-glb', '#download-json']) assert.equal(await page.$eval(id, (b) => b.disabled), false);

  // An uploaded mesh: a broken file is refused with the parser's message, a good one is used.
  const upload = (name, text) => page.setInputFiles('#mesh-file', { name, mimeType: 'text/plain', buffer: Buffer.from(text) });
  await upload('broken.obj', 'v 0 0 0\nf 1 2 3\n');
  await page.waitForFunction(() => document.getElementById('status').classList.contains('error'));
  assert.match(await page.textContent('#status'), /OBJ line 2/);
  // A mesh that parses but has no surface: the generation fails and the page says why.
  await upload('flat.obj', 'v 0 0 0\nv 0.1 0 0\nv 0.2 0 0\nf 1 2 3\n');
  await page.waitForFunction(() => /3 vertices/.test(document.getElementById('mesh-info').textContent));
  await page.fill('#steps', '2');
  await page.click('#generate');
  await page.waitForFunction(() => document.getElementById('status').classList.contains('error'), null, { timeout: 300_000 });
  assert.match(await page.textContent('#status'), /no area to sample points from/);
  const cube = [...[0, 1].flatMap((x) => [0, 1].flatMap((y) => [0, 1].map((z) => `v ${x * 0.08} ${y * 0.08} ${z * 0.08}`))),
    'f 1 3 4 2', 'f 5 6 8 7', 'f 1 2 6 5', 'f 3 7 8 4', 'f 1 5 7 3', 'f 2 4 8 6'].join('\n');
  // The same cube in centimetres: scaled ×0.01, shown on the table with a hand beside it.
  const cubeCm = cube.replace(/v (\S+) (\S+) (\S+)/g, (_, x, y, z) => `v ${x * 100} ${y * 100} ${z * 100}`);
  await upload('cube_cm.obj', cubeCm);
  await page.waitForFunction(() => /after ×0\.01/.test(document.getElementById('mesh-info').textContent));
  assert.match(await page.textContent('#mesh-info'), /cube_cm\.obj: 8 vertices, 12 triangles; 8 × 8 × 8 cm after ×0\.01\. Placed: .*read as centimetres/);
  const shown = await page.evaluate(() => window.text2hoiPage.preview());
  assert.deepEqual(shown.map((o) => o.name), ['preview_object', 'preview_hand']);
  assert.ok(Math.abs(shown[0].min[1]) < 1e-6 && Math.abs(shown[0].max[1] - 0.08) < 1e-6, `the cube stands on the table: ${JSON.stringify(shown[0])}`);
  assert.ok(shown[1].min[0] > shown[0].max[0], 'the hand lies beside the cube');
  // Its units given as metres: 8 m, which the page says no hand can take.
  await page.selectOption('#mesh-units', 'm');
  await page.waitForFunction(() => /800 × 800 × 800 cm/.test(document.getElementById('mesh-info').textContent));
  assert.match(await page.textContent('#mesh-info'), /not a size a hand can take/);
  await page.selectOption('#mesh-units', '');
  await upload('cube.obj', cube);
  await page.waitForFunction(() => /cube\.obj: 8 vertices/.test(document.getElementById('mesh-info').textContent));
  await page.fill('#steps', '4');
  await page.click('#generate');
  await page.waitForFunction(() => /Done|error/i.test(document.getElementById('status').textContent), null, { timeout: 300_000 });
  assert.equal(await page.textContent('#status'), 'Done: playing.');
  assert.match(await page.textContent('#summary'), /your mesh/);
  assert.deepEqual(problems, [], 'no console errors');
});

test('without COOP/COEP the page falls back to one thread and still generates', async (t) => {
  const problems = [];
  const page = await open(plainUrl, problems);
  assert.equal(await page.evaluate(() => self.crossOriginIsolated), false);
  assert.equal(await page.textContent('#threads'), '1 thread (page not cross-origin isolated)');
  t.diagnostic(`page without COOP/COEP: model ready after ${page.loadSeconds.toFixed(1)} s`);
  await page.selectOption('#object', 'mug');
  await page.fill('#steps', '2');
  const started = Date.now();
  await page.click('#generate');
  await page.waitForFunction(() => /Done|error/i.test(document.getElementById('status').textContent), null, { timeout: 300_000 });
  assert.equal(await page.textContent('#status'), 'Done: playing.');
  t.diagnostic(`generation in the page without isolation (2 steps): ${((Date.now() - started) / 1000).toFixed(1)} s; ${await page.textContent('#summary')}`);
  assert.equal(await page.$$eval('#notices li', (l) => l.length), 0, 'no notices for a plain prompt');
  // A blank prompt is refused before any work; words past the model's context are named.
  await page.fill('#prompt', '  \n ');
  await page.click('#generate');
  assert.match(await page.textContent('#status'), /The prompt is empty/);
  await page.fill('#prompt', 'Pick up the mug with your right hand, lift it to your mouth, drink from it, and then put it down.');
  await page.click('#generate');
  await page.waitForFunction(() => /Done|error/i.test(document.getElementById('status').textContent), null, { timeout: 300_000 });
  assert.match(await page.textContent('#notices'), /", and then put it down\." was left out/);
  assert.deepEqual(problems, [], 'no console errors');
});
