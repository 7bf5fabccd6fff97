// Out of memory in the WebAssembly heap (at most 2 GB) is a Text2HOIError with code
// 'out of memory', never a crash or a hang, and the module goes on working afterwards:
// a weight file larger than the heap can ever be, and one the heap has no room for, in the
// single-threaded and the threaded module. Its own process (ctest wasm_out_of_memory),
// so that the package test's modules never see these allocations. T2H_MODEL: a weight file.
import assert from 'node:assert/strict';
import { readFileSync } from 'node:fs';
import { test } from 'node:test';
import { Text2HOIError, loadModel, threadsUnavailable } from '../index.js';

assert.ok(process.env.T2H_MODEL, 'T2H_MODEL is not set (run this test through ctest)');
const weights = readFileSync(process.env.T2H_MODEL);
const outOfMemory = (pattern) => (e) => e instanceof Text2HOIError && e.code === 'out of memory' && pattern.test(e.message);

for (const threads of [1, 2]) {
  test(`${threads === 1 ? 'single-threaded' : 'threaded'} module: out of memory is an error, and the module goes on`, async (t) => {
    if (threads > 1 && threadsUnavailable()) return t.skip(threadsUnavailable());
    await assert.rejects(loadModel(new Uint8Array(2 ** 31), { threads }),
      outOfMemory(/the weight file is 2147483648 bytes, more than the WebAssembly heap can hold \(2048 MB\)/));
    const almost = 2 ** 31 - 2 ** 20; // passes that check; the heap (64 MB, growing) cannot hold it beside the program
    await assert.rejects(loadModel(new Uint8Array(almost), { threads }), outOfMemory(new RegExp(`no room for a weight file of ${almost} bytes`)));
    const model = await loadModel(weights, { threads });
    assert.equal(model.info.threads, threads);
    const g = model.generate({ text: 'Pick up the mug with your right hand.', steps: 2, frames: 8 });
    assert.equal(g.frames, 8);
    g.dispose();
    model.dispose();
  });
}
