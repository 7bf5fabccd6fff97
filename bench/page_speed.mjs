// The page's default job side by side (issue #37): the same prompt, object, seed and
// steps through the native CLI (1 and 2 threads), the npm package's WebAssembly under
// node (the single-threaded module, and the threaded one on 2 threads) and the page in
// headless Chromium (cross-origin isolated: threads; not isolated: 1 thread), rounds
// alternating, every stage timed; medians, each stage's ratio to native at the same
// thread count. Not a test (the numbers are the machine's):
//
//   node bench/page_speed.mjs [--cli build/examples/text2hoi] [--rounds 3] [--steps 50] [--out DIR]
//
// The job: "Pick up the cylinder with your right hand.", a 66-vertex cylinder given as a
// mesh (the page: uploaded), 50 DDIM steps, seed 0, the embedded default model. Stages
// are the generation's own timings (text, object, diffusion, refiner, settle, hands) and
// the GLB export; "call" is the whole generate + export as its caller waits for it (the
// CLI: its process, model load and file writes included; the page: click to "Done").
// "ready" is the page's load to "Model … ready" with the model in its cache (weights:
// cache read; model: module start and parse). Chromium draws WebGL with SwiftShader, on
// the CPU: the page's "call" includes drawing the first frames of the result.
import { execFileSync, spawn } from 'node:child_process';
import { mkdirSync, readFileSync, writeFileSync } from 'node:fs';
import { dirname, join, resolve } from 'node:path';
import { fileURLToPath } from 'node:url';

const root = resolve(dirname(fileURLToPath(import.meta.url)), '..');
const option = (name, fallback) => {
  const i = process.argv.indexOf(name);
  return i > 0 ? process.argv[i + 1] : fallback;
};
const cli = resolve(option('--cli', join(root, 'build/examples/text2hoi')));
const rounds = Number(option('--rounds', '3'));
const steps = Number(option('--steps', '50'));
const out = resolve(option('--out', join(root, 'out/page_speed')));
const modelFile = join(root, 'models/text2hoi-default.t2h.gguf');
const prompt = 'Pick up the cylinder with your right hand.';
const seed = 0;
const STAGES = ['text', 'object', 'diffusion', 'refiner', 'settle', 'hands', 'export', 'call'];
mkdirSync(out, { recursive: true });

// The 66-vertex cylinder (32 segments, 3 cm radius, 10 cm tall, z up, metres).
function cylinderObj(segments = 32, radius = 0.03, height = 0.1) {
  const lines = [];
  for (const z of [0, height])
    for (let i = 0; i < segments; i++) lines.push(`v ${(radius * Math.cos((2 * Math.PI * i) / segments)).toFixed(6)} ${(radius * Math.sin((2 * Math.PI * i) / segments)).toFixed(6)} ${z}`);
  lines.push('v 0 0 0', `v 0 0 ${height}`);
  for (let i = 0; i < segments; i++) {
    const j = (i + 1) % segments;
    lines.push(`f ${i + 1} ${j + 1} ${j + segments + 1}`, `f ${i + 1} ${j + segments + 1} ${i + segments + 1}`,
      `f ${2 * segments + 1} ${j + 1} ${i + 1}`, `f ${2 * segments + 2} ${i + segments + 1} ${j + segments + 1}`);
  }
  return lines.join('\n') + '\n';
}
const meshPath = join(out, 'cylinder.obj');
writeFileSync(meshPath, cylinderObj());
const meshBytes = readFileSync(meshPath);

// --- the runners: each returns {stage: ms} for one run -------------------------------------

function native(threads) {
  return () => {
    const json = join(out, `native_${threads}.json`);
    const started = performance.now();
    execFileSync(cli, ['generate', prompt, '--object', meshPath, '--up', 'z', '--units', 'm', '--steps', String(steps), '--sampler', 'ddim',
      '--seed', String(seed), '--threads', String(threads), '--quiet', '--force', '--out', join(out, `native_${threads}.glb`), '--json', json]);
    const call = performance.now() - started;
    const t = JSON.parse(readFileSync(json, 'utf8')).timings_ms;
    return { ...t, export: NaN, call };
  };
}

async function wasm(threads) {
  const t2h = await import(join(root, 'wasm/index.js'));
  const model = await t2h.loadModel(readFileSync(modelFile), { threads });
  const object = { ...(await t2h.parseMesh(meshBytes, 'obj')), up: 'z', units: 'm' };
  return () => {
    const started = performance.now();
    const g = model.generate({ text: prompt, object, steps, sampler: 'ddim', seed });
    const exportStarted = performance.now();
    g.exportGLB();
    const done = performance.now();
    const t = { ...g.timings, export: done - exportStarted, call: done - started };
    g.dispose();
    return t;
  };
}

const servers = [];
let browser = null;
function serve(...flags) {
  const server = spawn(process.execPath, [join(root, 'web/serve.mjs'), '--port', '0', '--model', modelFile, ...flags], { stdio: ['ignore', 'pipe', 'inherit'] });
  servers.push(server);
  return new Promise((ok) => server.stdout.on('data', (c) => {
    const m = /serving (http:\/\/127\.0\.0\.1:\d+\/)/.exec(String(c));
    if (m) ok(m[1]);
  }));
}

const ready = { isolated: [], 'not isolated': [] }; // per page: {ready, weights, model} on warm-cache reloads

async function page(isolated) {
  if (!browser) {
    const { chromium } = await import(join(root, 'web/node_modules/playwright-core/index.mjs'));
    browser = await chromium.launch({ executablePath: '/usr/bin/chromium', args: ['--no-sandbox', '--use-angle=swiftshader', '--enable-unsafe-swiftshader'] });
  }
  const url = await serve(...(isolated ? [] : ['--no-isolation']));
  const p = await browser.newPage({ viewport: { width: 1280, height: 800 } });
  const untilReady = async (load) => {
    const started = performance.now();
    await load();
    await p.waitForFunction(() => /ready/.test(document.getElementById('status').textContent), null, { timeout: 120_000 });
    return performance.now() - started;
  };
  await untilReady(() => p.goto(url)); // downloads the model into the page's cache
  const upload = async () => {
    await p.selectOption('#mesh-up', 'z');
    await p.selectOption('#mesh-units', 'm');
    await p.setInputFiles('#mesh-file', { name: 'cylinder.obj', mimeType: 'text/plain', buffer: meshBytes });
    await p.waitForFunction(() => /cylinder\.obj: 66 vertices/.test(document.getElementById('mesh-info').textContent));
    await p.fill('#prompt', prompt);
    await p.fill('#steps', String(steps));
    await p.fill('#seed', String(seed));
    await p.selectOption('#sampler', 'ddim');
  };
  await upload();
  return async () => {
    // A warm-cache visit first ("ready"), then the job.
    const readyMs = await untilReady(() => p.reload());
    ready[isolated ? 'isolated' : 'not isolated'].push({ ready: readyMs, ...(await p.evaluate(() => window.text2hoiPage.loadTimings)) });
    await upload();
    const started = performance.now();
    await p.click('#generate');
    await p.waitForFunction(() => /Done|error/i.test(document.getElementById('status').textContent), null, { timeout: 600_000 });
    const call = performance.now() - started;
    const status = await p.textContent('#status');
    if (status !== 'Done: playing.') throw new Error(`the page (${isolated ? 'isolated' : 'not isolated'}): ${status}`);
    // Paused, so that its drawing (WebGL on the CPU here: SwiftShader takes both cores while
    // it plays) does not slow the other runs.
    await p.click('#play');
    return { ...(await p.evaluate(() => window.text2hoiPage.summary.timings)), call };
  };
}

// --- the runs -----------------------------------------------------------------------------

const configs = [
  ['native, 1 thread', 1, native(1)], ['native, 2 threads', 2, native(2)],
  ['WASM node, 1 thread', 1, await wasm(1)], ['WASM node, 2 threads', 2, await wasm(2)],
  ['page, not isolated (1 thread)', 1, await page(false)], ['page, isolated (2 threads)', 2, await page(true)],
];
const runs = new Map(configs.map(([name]) => [name, []]));
for (let r = 0; r < rounds; r++)
  for (const [name, , run] of r % 2 ? [...configs].reverse() : configs) runs.get(name).push(await run());
await browser?.close();
for (const s of servers) s.kill();

const median = (xs) => {
  const v = xs.filter((x) => Number.isFinite(x)).sort((a, b) => a - b);
  return v.length ? (v.length % 2 ? v[(v.length - 1) / 2] : (v[v.length / 2 - 1] + v[v.length / 2]) / 2) : NaN;
};
const medians = new Map([...runs].map(([name, rs]) => [name, Object.fromEntries(STAGES.map((s) => [s, median(rs.map((r) => r[s]))]))]));
const fmt = (x) => (Number.isFinite(x) ? x.toFixed(0) : '–');
const lines = [`| ${['', ...STAGES].join(' | ')} |`, `|${' --- |'.repeat(STAGES.length + 1)}`];
for (const [name, threads] of configs) {
  const m = medians.get(name), base = medians.get(threads === 1 ? 'native, 1 thread' : 'native, 2 threads');
  const cells = STAGES.map((s) => (name.startsWith('native') || !Number.isFinite(base[s]) ? fmt(m[s]) : `${fmt(m[s])} (${(m[s] / base[s]).toFixed(1)}×)`));
  lines.push(`| ${name} | ${cells.join(' | ')} |`);
}
lines.push('', 'ms, medians of ' + rounds + ' rounds; (×): against native at the same thread count. Page "ready" on a warm cache (ms):');
for (const [name, rs] of Object.entries(ready))
  lines.push(`- ${name}: ready ${fmt(median(rs.map((r) => r.ready)))} (weights from the cache ${fmt(median(rs.map((r) => r.weights)))}, module start + parse ${fmt(median(rs.map((r) => r.model)))})`);
const cpu = readFileSync('/proc/cpuinfo', 'utf8').match(/model name\s*:\s*(.*)/)?.[1] ?? 'unknown CPU';
lines.push('', `${steps} DDIM steps, seed ${seed}, ${prompt} (66-vertex cylinder); ${cpu}, ${(await import('node:os')).availableParallelism()} CPUs; node ${process.version}`);
writeFileSync(join(out, 'table.md'), lines.join('\n') + '\n');
console.log(lines.join('\n'));
