// The page in Debian's Chromium, headless, driven by playwright-core: serve.mjs on
// loopback with the test model; the checks a person would make — the model downloads once
// and a second visit reads it from the page's cache (one conditional GET, 304), a
// generation of a few steps reaches 100 % and its hands and object are there and move, the
// threaded module runs (the page is cross-origin isolated), "Next seed" reruns with the
// seed one higher, an upload is previewed on the table with a hand beside it, a failed
// upload keeps the object that was in use and says which, the picker always shows the
// object Generate uses, an object path's keyframes shown and kept, a step after the prompt,
// and no console error or warning and no failed request — with screenshots in T2H_WORK
// (page.png, next_seed.png, upload_preview.png, failed_upload.png, path_then.png) to look at; then the page served without the COOP/COEP headers
// (serve.mjs --no-isolation) falls back to one thread and still generates. Run by ctest
// (wasm/test/tests.cmake), which sets T2H_MODEL and T2H_WORK.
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

// A new page that has loaded the model; `problems` collects its console errors and
// warnings (three.js's deprecations among them) and failed requests; page.modelStatuses
// the HTTP status of each request for the weight file.
async function open(address, problems) {
  const page = await browser.newPage({ viewport: { width: 1280, height: 800 } });
  page.on('console', (m) => ['error', 'warning'].includes(m.type()) && problems.push(`console ${m.type()}: ${m.text()}`));
  page.on('pageerror', (e) => problems.push(`page: ${e.message}`));
  page.on('requestfailed', (r) => problems.push(`request ${r.method()} ${r.url()}: ${r.failure()?.errorText}`));
  page.modelStatuses = [];
  page.on('response', (r) => r.url().endsWith('/model.t2h.gguf') && page.modelStatuses.push(r.status()));
  await untilReady(page, () => page.goto(address));
  return page;
}

// Loads the page (`load`: goto or reload) and waits for "ready"; page.loadSeconds is how long it took.
async function untilReady(page, load) {
  const started = Date.now();
  await load();
  await page.waitForFunction(() => /ready/.test(document.getElementById('status').textContent) ||
    document.getElementById('status').classList.contains('error'), null, { timeout: 120_000 });
  assert.match(await page.textContent('#status'), /Model .* ready/);
  page.loadSeconds = (Date.now() - started) / 1000;
}

// Clicks `button` and waits for the generation to end; its status line.
async function run(page, button = '#generate') {
  await page.click(button);
  await page.waitForFunction(() => /Done|error/i.test(document.getElementById('status').textContent), null, { timeout: 600_000 });
  return page.textContent('#status');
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
  t.diagnostic(`cross-origin isolated page: ${mode}; model ready after ${page.loadSeconds.toFixed(1)} s (downloaded)`);
  if (cpus > 1) assert.equal(mode, `${Math.min(cpus, 8)} threads (WebAssembly pthreads)`, 'the threaded module runs');
  assert.ok((await page.$$eval('#object option', (o) => o.map((x) => x.value))).includes('mug'), 'the catalogue is in the picker');
  // A second visit reads the model from the page's cache: one conditional GET answered 304.
  await untilReady(page, () => page.reload());
  assert.deepEqual(page.modelStatuses, [200, 304], 'the weight file downloaded once, then confirmed current');
  t.diagnostic(`model ready after ${page.loadSeconds.toFixed(1)} s on the second visit (cached)`);

  await page.selectOption('#object', 'mug');
  await page.fill('#steps', String(STEPS));
  await page.fill('#seed', '3');
  const started = Date.now();
  assert.equal(await run(page), 'Done: playing.');
  const seconds = (Date.now() - started) / 1000;
  assert.equal(await page.$eval('#progress', (p) => p.value), 1, 'progress reached 100 %');
  assert.match(await page.textContent('#summary'), /^Seed 3: right hand, mug, /);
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
  const middle = await page.evaluate((f) => window.text2hoiPage.sample(f), Math.floor(frames / 2));
  await page.waitForTimeout(300); // a few rendered frames at that pose
  await page.screenshot({ path: join(work, 'page.png') });
  t.diagnostic(`screenshot: ${join(work, 'page.png')}`);
  for (const id of ['#download-glb', '#download-json']) assert.equal(await page.$eval(id, (b) => b.disabled), false);

  // Comparing seeds: one click runs the same job with the next seed, and the motion differs.
  assert.equal(await run(page, '#next-seed'), 'Done: playing.');
  assert.equal(await page.inputValue('#seed'), '4');
  assert.match(await page.textContent('#summary'), /^Seed 4: right hand, mug, /);
  await page.click('#play');
  const frames4 = await page.evaluate(() => window.text2hoiPage.frames);
  const middle4 = await page.evaluate((f) => window.text2hoiPage.sample(f), Math.floor(frames4 / 2));
  assert.notDeepEqual(middle4.right_hand, middle.right_hand, 'seed 4 moves the hand otherwise than seed 3');
  await page.waitForTimeout(300);
  await page.screenshot({ path: join(work, 'next_seed.png') });

  // An uploaded mesh: a broken file is refused with the parser's message and the page says
  // which object Generate will use instead.
  const upload = (name, text) => page.setInputFiles('#mesh-file', { name, mimeType: 'text/plain', buffer: Buffer.from(text) });
  await upload('broken.obj', 'v 0 0 0\nf 1 2 3\n');
  await page.waitForFunction(() => /was not used/.test(document.getElementById('status').textContent));
  assert.match(await page.textContent('#status'), /^broken\.obj was not used \(.*OBJ line 2.*\)\. Generate uses the catalogue's mug\.$/);
  assert.equal(await page.inputValue('#object'), 'mug');
  // A mesh that parses but has no surface: the generation fails and the page says why.
  await upload('flat.obj', 'v 0 0 0\nv 0.1 0 0\nv 0.2 0 0\nf 1 2 3\n');
  await page.waitForFunction(() => /3 vertices/.test(document.getElementById('mesh-info').textContent));
  assert.equal(await page.$eval('#object', (o) => o.selectedOptions[0].textContent), 'your mesh: flat.obj', 'the picker shows the upload');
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
  assert.equal(await page.evaluate(() => window.text2hoiPage.generationVisible), false, 'the preview is shown alone');
  await page.screenshot({ path: join(work, 'upload_preview.png') });
  // Its units given as metres: 8 m, which the page says no hand can take.
  await page.selectOption('#mesh-units', 'm');
  await page.waitForFunction(() => /800 × 800 × 800 cm/.test(document.getElementById('mesh-info').textContent));
  assert.match(await page.textContent('#mesh-info'), /not a size a hand can take/);
  await page.selectOption('#mesh-units', '');
  await page.waitForFunction(() => /after ×0\.01/.test(document.getElementById('mesh-info').textContent));
  // A broken file after a good one: the good one stays in use, and the page says so.
  await upload('broken.obj', 'v 0 0 0\nf 1 2 3\n');
  await page.waitForFunction(() => /was not used/.test(document.getElementById('status').textContent));
  assert.match(await page.textContent('#status'), /Generate uses your earlier mesh cube_cm\.obj\.$/);
  assert.equal(await page.$eval('#object', (o) => o.selectedOptions[0].textContent), 'your mesh: cube_cm.obj');
  assert.match(await page.textContent('#mesh-info'), /^cube_cm\.obj: /);
  await page.screenshot({ path: join(work, 'failed_upload.png') });
  // Choosing a catalogue object drops the upload; uploading again brings a mesh back.
  await page.selectOption('#object', 'mug');
  assert.equal(await page.textContent('#status'), "The catalogue's mug will be used.");
  assert.deepEqual(await page.evaluate(() => window.text2hoiPage.preview()), [], 'the preview is cleared');
  assert.equal(await page.evaluate(() => window.text2hoiPage.generationVisible), true, 'the last generation is back in view');
  assert.equal(await page.$$eval('#object option', (o) => o.filter((x) => /your mesh/.test(x.textContent)).length), 0);
  await upload('cube.obj', cube);
  await page.waitForFunction(() => /cube\.obj: 8 vertices/.test(document.getElementById('mesh-info').textContent));
  await page.fill('#steps', '4');
  assert.equal(await run(page), 'Done: playing.');
  assert.match(await page.textContent('#summary'), /your mesh/);
  assert.deepEqual(problems, [], 'no console errors or warnings, no failed request');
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
  assert.equal(await run(page), 'Done: playing.');
  t.diagnostic(`generation in the page without isolation (2 steps): ${((Date.now() - started) / 1000).toFixed(1)} s; ${await page.textContent('#summary')}`);
  assert.equal(await page.$$eval('#notices li', (l) => l.length), 0, 'no notices for a plain prompt');
  // A blank prompt is refused before any work; words past the model's context are named.
  await page.fill('#prompt', '  \n ');
  await page.click('#generate');
  assert.match(await page.textContent('#status'), /The prompt is empty/);
  await page.fill('#prompt', 'Pick up the mug with your right hand, lift it to your mouth, drink from it, and then put it down.');
  await run(page);
  assert.match(await page.textContent('#notices'), /", and then put it down\." was left out/);
  assert.deepEqual(problems, [], 'no console errors or warnings, no failed request');
});

test('an object path with its keyframes shown, and steps after the prompt', async (t) => {
  const problems = [];
  const page = await open(url, problems);
  await page.selectOption('#object', 'mug');
  await page.fill('#steps', '6');
  const path = { object: [{ frame: 0, position: [0, 0, 0] }, { frame: 20, position: [0, 0, 0.15] }, { frame: 40, position: [-0.1, 0, 0] }] };
  const choose = (name, text) => page.setInputFiles('#path-file', { name, mimeType: 'application/json', buffer: Buffer.from(text) });
  await choose('lift.json', JSON.stringify(path));
  await page.waitForFunction(() => /lift\.json: 3 object keyframes/.test(document.getElementById('path-info').textContent));
  const markers = await page.evaluate(() => window.text2hoiPage.keyframes());
  assert.deepEqual(markers.map((m) => m.name), ['keyframe_0', 'keyframe_20', 'keyframe_40']);
  assert.deepEqual(markers[1].position.map((v) => +v.toFixed(6)), [0, 0.15, 0], 'the lifted keyframe 15 cm above the table (three.js +y up)');
  // A broken file keeps the path in use and says so.
  await choose('broken.json', '{"object": [');
  await page.waitForFunction(() => /was not used as a path/.test(document.getElementById('status').textContent));
  assert.match(await page.textContent('#status'), /Generate uses your earlier path lift\.json\.$/);
  await page.fill('#then', 'Put the mug down.\n');
  assert.equal(await run(page), 'Done: playing.');
  assert.match(await page.textContent('#summary'), /; 2 steps from frames 0, \d+\.$/);
  await page.click('#play');
  const origin = await page.evaluate(() => window.text2hoiPage.objectOrigin(20));
  assert.ok(Math.hypot(origin[0], origin[1] - 0.15, origin[2]) < 1e-4, `the mug at its keyframe on frame 20: ${origin}`);
  await page.waitForTimeout(300);
  await page.screenshot({ path: join(work, 'path_then.png') });
  t.diagnostic(`object path and a second step: ${await page.textContent('#summary')}; screenshot ${join(work, 'path_then.png')}`);
  await page.click('#path-clear');
  assert.deepEqual(await page.evaluate(() => window.text2hoiPage.keyframes()), [], 'dropping the path removes its markers');
  assert.deepEqual(problems, [], 'no console errors or warnings, no failed request');
});
