// Times one generation on the single-threaded module and on the threaded one (1 and N
// threads), under Node, and checks that all give the same bits. Not a ctest test (the
// numbers depend on the machine and its load):
//   node --no-liftoff wasm/test/threads_timing.mjs [model.t2h.gguf] [steps=50] [threads=2] [repeats=2]
import { readFileSync } from 'node:fs';
import { loadModel } from '../index.js';

const [file, steps = '50', threads = '2', repeats = '2'] = process.argv.slice(2);
const weights = readFileSync(file || new URL('../../models/text2hoi-default.t2h.gguf', import.meta.url));
const single = await loadModel(weights, { threads: 1 });
const threaded = await loadModel(weights, { threads: Number(threads) });
const request = { text: 'Pick up the mug with your right hand.', object: 'mug', seed: 7, steps: Number(steps) };
const runs = [['single-threaded module', single, 0], ['threaded module, 1 thread', threaded, 1], [`threaded module, ${threaded.info.threads} threads`, threaded, 0]];
let reference = null;
for (let r = 0; r < Number(repeats); r++) {
  for (const [name, model, n] of runs) {
    const started = performance.now();
    const g = model.generate({ ...request, threads: n });
    const ms = performance.now() - started;
    const bits = Buffer.from(g.right.params.buffer);
    reference ??= bits;
    const t = g.timings;
    console.log(`${name.padEnd(28)} ${ms.toFixed(0).padStart(5)} ms (diffusion ${t.diffusion.toFixed(0)}, object ${t.object.toFixed(0)}, text ${t.text.toFixed(0)}, refiner ${t.refiner.toFixed(0)})` +
      `${bits.equals(reference) ? '' : '  DIFFERENT BITS'}`);
    g.dispose();
  }
}
console.log(`${request.steps} steps, seed ${request.seed}, node ${process.version}`);
