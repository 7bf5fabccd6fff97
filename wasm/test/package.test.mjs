// The npm package as a user gets it: `npm pack` of wasm/, installed (offline) into a
// temporary project, imported by name, then a real generation compared with the native
// build's (the CLI's --json of the same prompt, seed and steps), progress, cancellation,
// export, and the exceptions bad input gives; the threaded module (pthreads) against the
// single-threaded one, bit for bit. Run by ctest (wasm/test/tests.cmake), which
// sets T2H_MODEL, T2H_NATIVE_JSON, T2H_PROMPT, T2H_OBJECT, T2H_SEED, T2H_STEPS, T2H_WORK.
import assert from 'node:assert/strict';
import { execFileSync } from 'node:child_process';
import { mkdirSync, readFileSync, rmSync, writeFileSync } from 'node:fs';
import { availableParallelism } from 'node:os';
import { dirname, join } from 'node:path';
import { before, test } from 'node:test';
import { fileURLToPath, pathToFileURL } from 'node:url';

const env = (name) => {
  assert.ok(process.env[name], `${name} is not set (run this test through ctest)`);
  return process.env[name];
};
const work = env('T2H_WORK');
const request = { text: env('T2H_PROMPT'), object: env('T2H_OBJECT'), seed: Number(env('T2H_SEED')), steps: Number(env('T2H_STEPS')) };
const TOLERANCE = 1e-4;

let t2h; // the installed package's exports
let model;
let weights;

before(async () => {
  rmSync(work, { recursive: true, force: true });
  const project = join(work, 'project');
  mkdirSync(project, { recursive: true });
  const npm = (args, cwd) => execFileSync('npm', [...args, '--no-audit', '--no-fund', '--loglevel=error'], { cwd, encoding: 'utf8' });
  const packed = JSON.parse(npm(['pack', '--json', '--pack-destination', work], join(dirname(fileURLToPath(import.meta.url)), '..')));
  const files = packed[0].files.map((f) => f.path);
  for (const name of ['text2hoi.mjs', 'text2hoi.wasm', 'text2hoi-threads.mjs', 'text2hoi-threads.wasm', 'text2hoi-threads.worker.js', 'package.json'])
    assert.ok(files.includes(`dist/${name}`), `the package holds dist/${name}: ${files}`);
  writeFileSync(join(project, 'package.json'), JSON.stringify({ name: 'consumer', private: true, type: 'module' }));
  npm(['install', '--offline', join(work, packed[0].filename)], project);
  writeFileSync(join(project, 'entry.mjs'), "export * from 'text2hoi';\n"); // resolved by name, as a user's import
  t2h = await import(pathToFileURL(join(project, 'entry.mjs')).href);
  weights = readFileSync(env('T2H_MODEL'));
  model = await t2h.loadModel(weights);
});

function maxDifference(native, wasm) {
  const flat = native.flat(Infinity);
  assert.equal(flat.length, wasm.length, 'array lengths');
  let max = 0;
  for (let i = 0; i < flat.length; i++) max = Math.max(max, Math.abs(flat[i] - wasm[i]));
  return max;
}

test('a generation in WebAssembly equals the native build\'s (same seed)', (t) => {
  const native = JSON.parse(readFileSync(env('T2H_NATIVE_JSON'), 'utf8'));
  const started = performance.now();
  const g = model.generate(request);
  const wall = performance.now() - started;
  assert.equal(g.frames, native.frames);
  assert.equal(g.handType, native.hand_type);
  const diffs = { object: maxDifference(native.object.params, g.object.params) };
  for (const side of ['left', 'right']) {
    assert.equal(g[side] !== null, native[side] !== undefined, `${side} hand present`);
    if (!g[side]) continue;
    diffs[`${side} params`] = maxDifference(native[side].params, g[side].params);
    diffs[`${side} refined`] = maxDifference(native[side].refined, g[side].refined);
    diffs[`${side} coarse`] = maxDifference(native[side].coarse, g[side].coarse);
    diffs[`${side} joints`] = maxDifference(native[side].joints, g[side].joints);
    assert.equal(g[side].vertices.length, g.frames * g[side].vertexCount * 3);
  }
  diffs.contact = maxDifference(native.contact.probability, g.contact.probability);
  diffs.touch = maxDifference(native.contact.touch, g.contact.touch);
  t.diagnostic(`max |wasm - native|: ${Object.entries(diffs).map(([k, v]) => `${k} ${v.toExponential(2)}`).join(', ')}`);
  const stages = (ms) => `${ms.total.toFixed(0)} ms (object ${ms.object.toFixed(0)}, diffusion ${ms.diffusion.toFixed(0)})`;
  t.diagnostic(`${request.steps} steps, ${g.frames} frames: wasm ${stages(g.timings)}, call ${wall.toFixed(0)} ms; native ${stages(native.timings_ms)}`);
  for (const [what, d] of Object.entries(diffs)) {
    // touch is a distance scaled by 1 / (2 cm − 4 mm): hand positions within TOLERANCE m move it by 62.5 times that.
    const tolerance = what === 'touch' ? TOLERANCE / 0.016 : TOLERANCE;
    assert.ok(d <= tolerance, `${what}: ${d} > ${tolerance}`);
  }
  g.dispose();
});

// Every typed array of a generation (the fields index.d.ts lists), by name.
function arrays(g) {
  const out = { 'object.params': g.object.params, 'object.points': g.object.points, 'contact.probability': g.contact.probability,
    'contact.contact': g.contact.contact, 'contact.touch': g.contact.touch, textFeature: g.textFeature };
  for (const side of ['left', 'right']) {
    if (!g[side]) continue;
    for (const key of ['params', 'refined', 'coarse', 'vertices', 'joints']) out[`${side}.${key}`] = g[side][key];
  }
  return out;
}

test('the threaded module gives the single-threaded module\'s bits, on 2 threads and on 1', async (t) => {
  const single = await t2h.loadModel(weights, { threads: 1 });
  const threaded = await t2h.loadModel(weights, { threads: 2 });
  assert.equal(single.info.module, 'text2hoi');
  assert.equal(single.info.threads, 1);
  assert.match(single.info.singleThreadReason, /threads: 1/);
  assert.equal(threaded.info.module, 'text2hoi-threads');
  assert.equal(threaded.info.threads, 2);
  if (availableParallelism() > 1) assert.equal(model.info.module, 'text2hoi-threads', 'Node has SharedArrayBuffer: the default is the threaded module');
  assert.equal(t2h.threadsUnavailable(), null);
  for (const options of [{ ...request, steps: 4 }, { ...request, steps: 3, hand: 'both', frames: 20, sampler: 'ddim' }]) {
    const runs = {};
    for (const [name, m, threads] of [['single', single, 0], ['2 threads', threaded, 2], ['threaded module, 1 thread', threaded, 1]]) {
      const started = performance.now();
      const g = m.generate({ ...options, threads });
      runs[name] = { g, ms: performance.now() - started };
    }
    const reference = arrays(runs.single.g);
    for (const [name, { g }] of Object.entries(runs)) {
      assert.equal(g.frames, runs.single.g.frames);
      const got = arrays(g);
      assert.deepEqual(Object.keys(got), Object.keys(reference));
      for (const [key, a] of Object.entries(reference))
        assert.ok(Buffer.from(got[key].buffer).equals(Buffer.from(a.buffer)), `${name}: ${key} differs from the single-threaded module's`);
    }
    t.diagnostic(`${options.steps} steps, ${runs.single.g.frames} frames, ${runs.single.g.handType}: ` +
      Object.entries(runs).map(([name, { ms }]) => `${name} ${ms.toFixed(0)} ms`).join(', ') + ' — identical bits');
    for (const { g } of Object.values(runs)) g.dispose();
  }
  assert.throws(() => threaded.generate({ ...request, steps: 2, threads: 3 }), /options.threads must be 0 \(all of the model's 2\) or 1 … 2/);
  await assert.rejects(t2h.loadModel(weights, { threads: -1 }), /options.threads must be 0/);
  single.dispose();
  threaded.dispose();
});

test('progress reports every step, and returning false cancels', () => {
  const seen = [];
  const g = model.generate({ ...request, steps: 4, frames: 8, onProgress: (done, total) => { seen.push([done, total]); } });
  assert.deepEqual(seen, [[1, 4], [2, 4], [3, 4], [4, 4]]);
  g.dispose();
  assert.throws(() => model.generate({ ...request, steps: 10, frames: 8, onProgress: (done) => done < 3 }),
    (e) => e instanceof t2h.Text2HOIError && e.code === 'cancelled');
  // An exception in the callback cancels the run and reaches the caller as it is.
  assert.throws(() => model.generate({ ...request, steps: 4, frames: 8, onProgress: () => { throw new RangeError('stop here'); } }), /stop here/);
});

test('GLB and JSON export, a mesh given as typed arrays', () => {
  const box = model.objectMesh(request.object);
  const g = model.generate({ ...request, object: { vertices: box.vertices, triangles: box.triangles }, hand: 'both', steps: 3, frames: 6 });
  assert.equal(g.handType, 'both');
  assert.ok(g.left && g.right);
  const glb = g.exportGLB();
  assert.equal(new TextDecoder().decode(glb.subarray(0, 4)), 'glTF');
  const json = JSON.parse(g.exportJSON());
  assert.equal(json.frames, 6);
  assert.equal(json.prompt, request.text);
  g.dispose();
  assert.throws(() => g.exportGLB(), /disposed/);
  assert.equal(model.handFaces('right').length % 3, 0);
});

test('a mesh in centimetres, y up, is placed as the native build places it', async () => {
  const box = model.objectMesh(request.object);
  // The catalogue mesh (metres, z up) written as a y-up file in centimetres: (x, y, z) → 100 (x, z, −y).
  const vertices = new Float32Array(box.vertices.length);
  for (let i = 0; i < vertices.length; i += 3) vertices.set([box.vertices[i] * 100, box.vertices[i + 2] * 100, -box.vertices[i + 1] * 100], i);
  const placed = model.placeMesh({ vertices, triangles: box.triangles, format: 'obj' });
  assert.equal(placed.placement.scale, 0.01);
  assert.deepEqual([...placed.placement.rotation], [1, 0, 0, 0, 0, -1, 0, 1, 0]);
  assert.match(placed.placement.notice, /turned \+y up .* read as centimetres/);
  let lowest = Infinity;
  for (let i = 2; i < placed.vertices.length; i += 3) lowest = Math.min(lowest, placed.vertices[i]);
  assert.ok(Math.abs(lowest) < 1e-6, `on the table: lowest z ${lowest}`);
  const g = model.generate({ ...request, object: { vertices, triangles: box.triangles, format: 'obj' }, steps: 2, frames: 4 });
  assert.equal(g.object.placement.scale, 0.01);
  assert.ok(g.notices.includes(placed.placement.notice), `the notices: ${g.notices}`);
  assert.ok(['pick_up', 'none'].includes(g.verb));
  g.dispose();
  assert.throws(() => model.placeMesh({ vertices, triangles: box.triangles, up: 'sideways' }), /an up axis is x, y, z/);
  assert.throws(() => model.placeMesh({ vertices, triangles: box.triangles, fit: '5' }), /fit must be a number/);
});

test('the words past the model\'s context are named, an empty prompt refused', () => {
  const long = `${request.text} ${'and then shake it again '.repeat(20)}`;
  const g = model.generate({ ...request, text: long, steps: 2, frames: 4 });
  assert.ok(g.notices.some((n) => /tokens of text .* so "[^"]*shake it again[^"]*" was left out/.test(n)), `the notices: ${g.notices}`);
  g.dispose();
  for (const text of ['', ' \t\n '])
    assert.throws(() => model.generate({ ...request, text }), (e) => e instanceof t2h.Text2HOIError && /the prompt is empty/.test(e.message));
});

test('bf16 runs fp32 in WebAssembly and says so', () => {
  const g = model.generate({ ...request, steps: 2, frames: 4, precision: 'bf16' });
  assert.ok(g.notices.some((n) => /bf16 was asked for, but WebAssembly has no bf16 products: computed in fp32/.test(n)), `the notices: ${g.notices}`);
  g.dispose();
  assert.throws(() => model.generate({ ...request, precision: 'fp16' }), /options.precision must be 'fp32' or 'bf16', got 'fp16'/);
});

test('bad input throws with the library\'s message', async () => {
  const { Text2HOIError, loadModel, parseMesh } = t2h;
  const fails = (code, pattern) => (e) => e instanceof Text2HOIError && e.code === code && pattern.test(e.message);
  await assert.rejects(loadModel('model.t2h.gguf'), /must be a Uint8Array or an ArrayBuffer, got string/);
  const corrupt = Uint8Array.from(weights);
  corrupt[corrupt.length >> 1] ^= 0xff;
  await assert.rejects(loadModel(corrupt), fails('format error', /checksum mismatch/));
  await assert.rejects(loadModel(weights.subarray(0, 1000)), fails('format error', /more than the file can hold/));
  assert.throws(() => model.generate({ text: 5 }), /options.text must be a string, got number/);
  assert.throws(() => model.generate({ ...request, seed: -1 }), /options.seed must be an integer/);
  assert.throws(() => model.generate({ ...request, object: 'spaceship' }), fails('not found', /object 'spaceship' is not in the weight file's catalogue/));
  assert.throws(() => model.generate({ ...request, steps: 1 }), fails('invalid argument', /1 steps requested; the schedule allows 2 to/));
  assert.throws(() => model.generate({ ...request, steps: 5000 }), fails('invalid argument', /5000 steps requested/));
  assert.throws(() => model.generate({ ...request, frames: 100001 }), fails('invalid argument', /100001 frames; at most 100000/));
  assert.throws(() => model.generate({ ...request, sampler: 'euler' }), fails('invalid argument', /'ddpm' or 'ddim'/));
  assert.throws(() => model.generate({ ...request, object: { vertices: [0, 0, 0], triangles: new Uint32Array(3) } }),
    /vertices must be a Float32Array/);
  assert.throws(() => model.generate({ ...request, object: { vertices: new Float32Array(9), triangles: Uint32Array.of(0, 1, 7) } }),
    fails('invalid argument', /triangle 0 uses vertex 7 of 3/));
  await assert.rejects(parseMesh(new TextEncoder().encode('v 0 0 0\nf 1 2 3\n'), 'obj'), fails('format error', /OBJ line 2: face index '2' is out of range/));
});

test('hostile input: detached buffers, lone surrogates, numbers out of range, wrong types', async () => {
  const { Text2HOIError, loadModel, parseMesh } = t2h;
  const fails = (code, pattern) => (e) => e instanceof Text2HOIError && e.code === code && pattern.test(e.message);
  // A view made before its buffer was transferred, as postMessage(..., [buffer]) does.
  const detached = (View = Uint8Array) => {
    const view = new View(16);
    structuredClone(view.buffer, { transfer: [view.buffer] });
    return view;
  };
  const gone = /is a detached buffer \(it was transferred/;
  await assert.rejects(loadModel(detached().buffer), (e) => e instanceof TypeError && /the weight file is a detached buffer/.test(e.message));
  await assert.rejects(loadModel(detached()), gone);
  await assert.rejects(parseMesh(detached(), 'obj'), gone);
  const cube = model.objectMesh('mug');
  const withMesh = (changes) => ({ ...request, object: { vertices: cube.vertices, triangles: cube.triangles, ...changes } });
  assert.throws(() => model.generate(withMesh({ vertices: detached(Float32Array) })), /options.object.vertices is a detached buffer/);
  assert.throws(() => model.generate(withMesh({ triangles: detached(Uint32Array) })), /options.object.triangles is a detached buffer/);
  assert.throws(() => model.generate(withMesh({ top: detached() })), /options.object.top is a detached buffer/);
  await assert.rejects(loadModel(new Uint8Array(0)), fails('invalid argument', /empty/));

  assert.throws(() => model.generate({ ...request, text: 'pick up \uD83D the mug' }), fails('invalid argument', /not well-formed Unicode: a lone surrogate at index 8/));
  assert.throws(() => model.generate({ ...request, text: '\uDC00' }), fails('invalid argument', /lone surrogate at index 0/));
  for (const frames of [1e300, -1e300, 2 ** 53, NaN, Infinity, 1.5, '40'])
    assert.throws(() => model.generate({ ...request, frames }), /options.frames must be an integer/, `frames ${frames}`);
  assert.throws(() => model.generate({ ...request, frames: -1 }), fails('invalid argument', /frames must be/));
  for (const threads of [NaN, false, -1, 1.5, 'all', model.info.threads + 1])
    assert.throws(() => model.generate({ ...request, threads }), /options.threads must be 0/, `threads ${String(threads)}`);
  assert.throws(() => model.generate({ ...request, guidance: NaN }), fails('invalid argument', /guidance/));
  assert.throws(() => model.generate({ ...request, guidance: 21 }), fails('invalid argument', /guidance/));
  assert.throws(() => model.generate({ ...request, guidance: '2' }), /options.guidance must be a number, got string/);
  assert.throws(() => model.generate({ ...request, sampler: 'ddim', ddimEta: 2 }), fails('invalid argument', /eta/));
  assert.throws(() => model.generate({ ...request, hand: 'middle' }), fails('invalid argument', /'left', 'right' or 'both', got 'middle'/));
  assert.throws(() => model.generate({ ...request, seed: 2n ** 64n }), /options.seed must be an integer/);
  assert.throws(() => model.generate(), /generate\(\) takes an options object, got undefined/);
  assert.throws(() => model.generate(null), /generate\(\) takes an options object, got null/);
  assert.throws(() => model.generate({ ...request, object: 5 }), /options.object must be a catalogue name/);
  assert.throws(() => model.generate(withMesh({ triangles: [0, 1, 2] })), /options.object.triangles must be a Uint32Array/);
  assert.throws(() => model.generate(withMesh({ top: [1] })), /options.object.top must be a Uint8Array/);
  assert.throws(() => model.generate(withMesh({ vertices: new Float32Array(4) })), /whole triples/);
  assert.throws(() => model.generate({ ...request, steps: '10' }), /options.steps must be an integer, got 10/);
  assert.throws(() => model.generate({ ...request, refine: 1 }), /options.refine must be a boolean, got number/);
  assert.throws(() => model.generate({ ...request, settle: 'no' }), /options.settle must be a boolean, got string/);
  assert.throws(() => model.generate({ ...request, onProgress: 'yes' }), /options.onProgress must be a function, got string/);
  assert.throws(() => model.handFaces('x'), fails('invalid argument', /'right' or 'left', got 'x'/));
  assert.throws(() => model.objectMesh(5), /objectMesh\(\) takes a name, got number/);
  await assert.rejects(parseMesh('v 0 0 0', 'obj'), /the mesh file must be a Uint8Array or an ArrayBuffer, got string/);
  await assert.rejects(parseMesh(new Uint8Array(8), 'stl'), fails('invalid argument', /'obj', 'ply' or 'glb', got 'stl'/));
  await assert.rejects(parseMesh(new Uint8Array(512 * 2 ** 20 + 1), 'glb'), fails('invalid argument', /GLB is larger than the 512 MiB limit/));
  // After all of that the model still generates.
  const g = model.generate({ ...request, steps: 2, frames: 8 });
  assert.equal(g.frames, 8);
  g.dispose();
});

test('constraints, a continuation and a sequence of prompts', () => {
  const quick = { object: 'mug', seed: 2, steps: 10, sampler: 'ddim', frames: 30 };
  const lifted = [0.02, -0.03, 0.18];
  const first = model.generate({ ...quick, text: 'Lift the mug.', constraints: { object: [{ frame: 15, position: lifted }] } });
  const width = first.object.paramCount;
  for (let d = 0; d < 3; d++) assert.ok(Math.abs(first.object.params[15 * width + d] - lifted[d]) <= 1e-5, `keyframe coordinate ${d}`);
  // The same constraints as JSON text give the same bits.
  const again = model.generate({ ...quick, text: 'Lift the mug.', constraints: JSON.stringify({ object: [{ frame: 15, position: lifted }] }) });
  assert.deepEqual(again.object.params, first.object.params);
  // A continuation from the Generation: its first 5 frames are the first's last 5.
  const next = model.generate({ ...quick, text: 'Shake the mug.', seed: 3, continueFrom: first, overlap: 5 });
  for (let i = 0; i < 5 * width; i++) assert.ok(Math.abs(next.object.params[i] - first.object.params[25 * width + i]) <= 1e-5, `overlap value ${i}`);
  assert.equal(next.handType, first.handType);
  // Two prompts, one sequence with its segments.
  const seq = model.generate({ ...quick, text: 'Pick up the mug.', then: ['Put the mug down.'], overlap: 6 });
  assert.equal(seq.frames, 54);
  assert.deepEqual(seq.segments.map((s) => [s.firstFrame, s.frames, s.seed]), [[0, 30, '2'], [24, 30, '3']]);
  assert.equal(first.segments.length, 0);
  assert.ok(JSON.parse(seq.exportJSON()).segments.length === 2);
  for (const g of [first, again, next, seq]) g.dispose();
  // The library's refusals are Text2HOIErrors; a value of the wrong type is a TypeError.
  const refused = (options, words, kind = t2h.Text2HOIError) => assert.throws(() => model.generate({ ...quick, text: 'Lift the mug.', ...options }), (e) => {
    assert.ok(e instanceof kind, `${e}`);
    assert.ok(e.message.includes(words), `'${e.message}' names '${words}'`);
    return true;
  });
  refused({ constraints: { object: [{ frame: 30, position: [0, 0, 0] }] } }, 'names frame 30, but the motion has frames 0 … 29');
  refused({ constraints: { object: [{ frame: 3, postion: [0, 0, 0] }] } }, 'options.constraints: object keyframe 0 has an unknown member "postion"');
  refused({ constraints: 7 }, 'options.constraints must be', TypeError);
  refused({ continueFrom: '{}' }, 'options.continueFrom: object.params is missing');
  refused({ continueFrom: {} }, 'options.continueFrom must be a Generation', TypeError);
  refused({ then: 'Put it down.' }, 'options.then must be an array', TypeError);
  refused({ then: ['\ud800'] }, 'options.then[0] is not well-formed Unicode');
  refused({ overlap: 0 }, 'options.overlap must be a positive integer', TypeError);
});
