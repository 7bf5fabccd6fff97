// text2hoi for JavaScript: the whole Text2HOI generation (text + object → both hands and
// the object moving) in WebAssembly, in browsers (main thread or Web Worker) and Node ≥ 18.
// README.md documents the API; index.d.ts types it. This file checks the JavaScript-side
// types, turns the library's failures into Text2HOIError and owns the native handles.
// Two builds of the same code (wasm/build.sh): dist/text2hoi.mjs, single-threaded, and
// dist/text2hoi-threads.mjs, pthreads over a shared heap, which needs SharedArrayBuffer
// (Node; in a browser only a cross-origin isolated page, i.e. served with COOP/COEP).
// Each is imported (and instantiated) only when first used.

const HANDS = ['left', 'right', 'both'];
const SAMPLERS = ['ddpm', 'ddim'];
const MESH_FORMATS = ['obj', 'ply', 'glb'];
const MAX_MESH_BYTES = 512 * 2 ** 20; // the library's max_mesh_bytes (include/text2hoi/mesh_io.hpp)
const MAX_HEAP_BYTES = 2 ** 31; // both modules' MAXIMUM_MEMORY (wasm/build.sh)
const DEFAULT_MAX_THREADS = 8; // threads: 0 uses min(CPUs, this)
const MAX_THREADS = 64;

// The smallest module with a v128 instruction (as wasm-feature-detect's SIMD check).
const SIMD_PROBE = new Uint8Array([0, 97, 115, 109, 1, 0, 0, 0, 1, 5, 1, 96, 0, 1, 123, 3, 2, 1, 0, 10, 10, 1, 8, 0, 65, 0, 253, 15, 253, 98, 11]);

/** A failure reported by the library: `code` is its status ("invalid argument", "not found", ...). */
export class Text2HOIError extends Error {
  constructor(code, message) {
    super(message);
    this.name = 'Text2HOIError';
    this.code = code;
  }
}

const isNode = typeof process === 'object' && !!process.versions && typeof process.versions.node === 'string';
const modules = { single: null, threads: null }; // promises of the instantiated modules
let lastModule = null; // the promise parseMesh() uses: the last module asked for

/** Why the threaded module cannot run here, or null when it can. */
export function threadsUnavailable() {
  if (typeof SharedArrayBuffer !== 'function' || typeof Atomics !== 'object' || (!isNode && typeof Worker !== 'function'))
    return 'this JavaScript engine has no SharedArrayBuffer, Atomics or Worker';
  if (!isNode && globalThis.crossOriginIsolated !== true)
    return 'the page is not cross-origin isolated (serve it with Cross-Origin-Opener-Policy: same-origin and Cross-Origin-Embedder-Policy: require-corp)';
  try {
    new WebAssembly.Memory({ initial: 1, maximum: 1, shared: true }); // eslint-disable-line no-new
  } catch {
    return 'this engine has no shared WebAssembly memory';
  }
  return null;
}

async function cpuCount() {
  if (globalThis.navigator && navigator.hardwareConcurrency > 0) return navigator.hardwareConcurrency;
  if (isNode) {
    const os = await import('node:os');
    return os.availableParallelism ? os.availableParallelism() : os.cpus().length;
  }
  return 1;
}

// Which module `threads` (0 = as many as the CPUs, up to 8; 1 = the single-threaded
// module) asks for here: {threads, reason} — reason says why it is 1 thread.
async function choose(threads) {
  if (threads === 1) return { threads: 1, reason: 'threads: 1 was asked for' };
  const why = threadsUnavailable();
  if (why) return { threads: 1, reason: why };
  const count = threads || Math.min(await cpuCount(), DEFAULT_MAX_THREADS);
  return count > 1 ? { threads: count, reason: null } : { threads: 1, reason: 'this machine has one CPU' };
}

/**
 * Instantiates a WebAssembly module once (later calls return the same promise):
 * the threaded one when options.threads is not 1 and SharedArrayBuffer is usable, else
 * the single-threaded one. The threaded module's worker pool is sized by the first call
 * that makes it (options.threads − 1 Workers; threads: 0 → min(CPUs, 8) − 1).
 * options.wasmBinary: the .wasm bytes of the module chosen (dist/text2hoi.wasm or
 * dist/text2hoi-threads.wasm), when the default location cannot be read.
 */
export function init(options = {}) {
  return select(options).then((chosen) => chosen.module);
}

// {module, threads, reason}: the module for options.threads, the threads a model on it
// uses (never more than its pool can run) and why that is 1, where it is.
function select(options) {
  const threads = options.threads ?? 0;
  if (!Number.isInteger(threads) || threads < 0 || threads > MAX_THREADS)
    return Promise.reject(new TypeError(`text2hoi: options.threads must be 0 (one per CPU, up to ${DEFAULT_MAX_THREADS}) or 1 … ${MAX_THREADS}, got ${String(threads)}`));
  const chosen = choose(threads).then(async ({ threads: count, reason }) => {
    const kind = count > 1 ? 'threads' : 'single';
    if (!modules[kind]) modules[kind] = instantiate(kind, count, options);
    const module = await modules[kind];
    return { module, threads: Math.min(count, module.t2hThreads), reason };
  });
  lastModule = chosen.then((c) => c.module);
  lastModule.catch(() => {}); // the caller of init()/loadModel() sees the failure
  return chosen;
}

async function instantiate(kind, threads, options) {
  if (typeof WebAssembly !== 'object' || !WebAssembly.validate(SIMD_PROBE))
    throw new Text2HOIError('unsupported', 'this JavaScript engine has no WebAssembly SIMD (text2hoi needs it: Chrome 91+, Firefox 89+, Safari 16.4+, Node 16.4+)');
  const name = kind === 'threads' ? 'text2hoi-threads' : 'text2hoi';
  const { default: factory } = kind === 'threads' ? await import('./dist/text2hoi-threads.mjs') : await import('./dist/text2hoi.mjs');
  // The threaded module starts its Workers before it resolves: generate() creates its
  // threads synchronously, which only Workers already running can take.
  const settings = kind === 'threads' ? { pthreadPoolSize: threads - 1 } : {};
  if (options.wasmBinary) settings.wasmBinary = options.wasmBinary;
  else if (isNode) {
    // The glue's own loader would fetch() a file path under Node: read the bytes instead.
    const { readFile } = await import('node:fs/promises');
    settings.wasmBinary = await readFile(new URL(`./dist/${name}.wasm`, import.meta.url));
  }
  const module = await factory(settings);
  module.t2hName = name;
  module.t2hThreads = threads;
  module.t2hBroken = null; // set when the module aborted: its memory can no longer be trusted
  // Idle Workers must not keep a Node process alive (the pool is reused, never grown).
  if (isNode && module.PThread) for (const worker of module.PThread.unusedWorkers) worker.unref();
  return module;
}

function fail(result) {
  if (result.error) throw new Text2HOIError(result.error.code, result.error.message);
  return result.value;
}

// Runs `body` on the module; an abort (the library itself never aborts on bad input, so
// in practice: the heap could not grow) becomes a Text2HOIError and retires the module.
function guarded(module, body) {
  if (module.t2hBroken) throw module.t2hBroken;
  try {
    return body();
  } catch (e) {
    if (!(e instanceof WebAssembly.RuntimeError)) throw e;
    const mb = Math.round(module.HEAPU8.length / 2 ** 20);
    module.t2hBroken = new Text2HOIError('out of memory', `the WebAssembly module ran out of memory (heap ${mb} MB, at most ${MAX_HEAP_BYTES / 2 ** 20} MB) and stopped: reload to start again (${e.message})`);
    throw module.t2hBroken;
  }
}

function check(condition, what) {
  if (!condition) throw new TypeError(`text2hoi: ${what}`);
}

// A buffer transferred to another thread (postMessage) is detached: it reads as empty.
function isDetached(buffer) {
  if (typeof buffer.detached === 'boolean') return buffer.detached;
  try {
    new Uint8Array(buffer, 0, 0); // eslint-disable-line no-new
    return false;
  } catch {
    return true;
  }
}

function checkAttached(view, what) {
  check(!isDetached(view instanceof ArrayBuffer ? view : view.buffer),
    `${what} is a detached buffer (it was transferred, e.g. by postMessage): pass one that this thread still owns`);
}

function toBytes(data, what) {
  if (!(data instanceof Uint8Array) && !(data instanceof ArrayBuffer))
    throw new TypeError(`text2hoi: ${what} must be a Uint8Array or an ArrayBuffer, got ${describe(data)}`);
  checkAttached(data, what);
  return data instanceof Uint8Array ? data : new Uint8Array(data);
}

const LONE_SURROGATE = /[\uD800-\uDBFF](?![\uDC00-\uDFFF])|(?<![\uD800-\uDBFF])[\uDC00-\uDFFF]/;

function describe(value) {
  if (value === null) return 'null';
  if (typeof value === 'object') return value.constructor ? value.constructor.name : 'object';
  return typeof value;
}

// The native options of the binding (wasm/src/bindings.cpp) from the user's.
function nativeOptions(o, progress, maxThreads) {
  check(o !== null && typeof o === 'object', `generate() takes an options object, got ${describe(o)}`);
  check(typeof o.text === 'string', `options.text must be a string, got ${describe(o.text)}`);
  // UTF-8 has no form for half a surrogate pair: say so instead of encoding something else.
  const lone = o.text.search(LONE_SURROGATE);
  if (lone >= 0) throw new Text2HOIError('invalid argument', `options.text is not well-formed Unicode: a lone surrogate at index ${lone}`);
  const object = o.object === undefined ? {} : typeof o.object === 'string' ? { name: o.object } : o.object;
  check(object !== null && typeof object === 'object', `options.object must be a catalogue name or {name?, vertices, triangles, top?}, got ${describe(o.object)}`);
  check(object.name === undefined || typeof object.name === 'string', `options.object.name must be a string, got ${describe(object.name)}`);
  const mesh = object.vertices !== undefined || object.triangles !== undefined;
  return {
    text: o.text,
    objectName: object.name ?? '',
    ...(mesh ? nativeMesh(object, 'options.object') : { vertices: null, triangles: null, top: null }),
    ...nativeRun(o, progress, maxThreads),
  };
}

// A caller's mesh and its placement options, checked, as the binding reads them.
function nativeMesh(object, what) {
  check(object !== null && typeof object === 'object', `${what} must be {vertices, triangles, …}, got ${describe(object)}`);
  check(object.vertices instanceof Float32Array, `${what}.vertices must be a Float32Array [V * 3], got ${describe(object.vertices)}`);
  check(object.triangles instanceof Uint32Array, `${what}.triangles must be a Uint32Array [F * 3], got ${describe(object.triangles)}`);
  check(object.top === undefined || object.top instanceof Uint8Array, `${what}.top must be a Uint8Array [V], got ${describe(object.top)}`);
  for (const key of ['vertices', 'triangles', 'top']) if (object[key]) checkAttached(object[key], `${what}.${key}`);
  check(object.vertices.length % 3 === 0 && object.triangles.length % 3 === 0, `${what}.vertices and .triangles must hold whole triples`);
  check(object.format === undefined || MESH_FORMATS.includes(object.format), `${what}.format must be 'obj', 'ply' or 'glb', got ${describe(object.format)}`);
  for (const key of ['up', 'units']) check(object[key] === undefined || typeof object[key] === 'string', `${what}.${key} must be a string, got ${describe(object[key])}`);
  check(object.fit === undefined || typeof object.fit === 'number', `${what}.fit must be a number (metres), got ${describe(object.fit)}`);
  check(object.keepPlacement === undefined || typeof object.keepPlacement === 'boolean', `${what}.keepPlacement must be a boolean, got ${describe(object.keepPlacement)}`);
  return {
    vertices: object.vertices,
    triangles: object.triangles,
    top: object.top || null,
    format: object.format || '',
    up: object.up || '',
    units: object.units || '',
    fit: object.fit || 0,
    keepPlacement: !!object.keepPlacement,
  };
}

// The run's options (seed … threads, progress).
function nativeRun(o, progress, maxThreads) {
  const seed = o.seed ?? 0;
  check((Number.isSafeInteger(seed) && seed >= 0) || (typeof seed === 'bigint' && seed >= 0n && seed < 2n ** 64n),
    `options.seed must be an integer 0 … 2^53 − 1 (or a BigInt below 2^64), got ${String(seed)}`);
  for (const key of ['steps', 'frames']) check(o[key] === undefined || Number.isSafeInteger(o[key]), `options.${key} must be an integer, got ${String(o[key])}`);
  for (const key of ['ddimEta', 'guidance']) check(o[key] === undefined || typeof o[key] === 'number', `options.${key} must be a number, got ${describe(o[key])}`);
  for (const key of ['refine', 'settle', 'handByClip']) check(o[key] === undefined || typeof o[key] === 'boolean', `options.${key} must be a boolean, got ${describe(o[key])}`);
  check(o.onProgress === undefined || typeof o.onProgress === 'function', `options.onProgress must be a function, got ${describe(o.onProgress)}`);
  const threads = o.threads === undefined || o.threads === 0 ? maxThreads : o.threads;
  check(Number.isInteger(threads) && threads >= 1 && threads <= maxThreads,
    `options.threads must be 0 (all of the model's ${maxThreads}) or 1 … ${maxThreads} (model.info.threads; loadModel's threads option sets it), got ${String(o.threads)}`);
  const sampler = o.sampler ?? 'ddpm';
  if (!SAMPLERS.includes(sampler)) throw new Text2HOIError('invalid argument', `options.sampler must be 'ddpm' or 'ddim', got '${sampler}'`);
  const precision = o.precision ?? 'fp32';
  if (precision !== 'fp32' && precision !== 'bf16')
    throw new Text2HOIError('invalid argument', `options.precision must be 'fp32' or 'bf16', got ${typeof precision === 'string' ? `'${precision}'` : describe(precision)}`);
  const hand = o.hand ?? '';
  if (hand !== '' && !HANDS.includes(hand)) throw new Text2HOIError('invalid argument', `options.hand must be 'left', 'right' or 'both', got '${hand}'`);
  // Constrained and composed generation: JSON text for the binding (constraints.hpp, sequence.hpp).
  const constraints = o.constraints ?? '';
  check(typeof constraints === 'string' || (constraints !== null && typeof constraints === 'object'),
    `options.constraints must be {object?, left?, right?, passes?, border_frames?} or its JSON text, got ${describe(o.constraints)}`);
  const continueFrom = o.continueFrom ?? '';
  check(typeof continueFrom === 'string' || continueFrom instanceof Generation,
    `options.continueFrom must be a Generation or its exportJSON() text, got ${describe(o.continueFrom)}`);
  const then = o.then ?? [];
  check(Array.isArray(then) && then.every((t) => typeof t === 'string'), `options.then must be an array of prompts (strings), got ${describe(o.then)}`);
  for (const [i, t] of then.entries()) {
    const lone = t.search(LONE_SURROGATE);
    if (lone >= 0) throw new Text2HOIError('invalid argument', `options.then[${i}] is not well-formed Unicode: a lone surrogate at index ${lone}`);
  }
  check(o.overlap === undefined || (Number.isSafeInteger(o.overlap) && o.overlap >= 1), `options.overlap must be a positive integer (frames), got ${String(o.overlap)}`);
  return {
    constraints: typeof constraints === 'string' ? constraints : JSON.stringify(constraints),
    continueFrom: typeof continueFrom === 'string' ? continueFrom : continueFrom.exportJSON(),
    then,
    overlap: o.overlap ?? 0,
    seed: String(seed),
    frames: o.frames ?? 0,
    hand,
    steps: o.steps ?? 0,
    sampler,
    ddimEta: o.ddimEta ?? 0,
    guidance: o.guidance ?? 1,
    precision,
    refine: o.refine ?? true,
    settle: o.settle ?? true,
    handByClip: o.handByClip ?? false,
    threads,
    progress,
  };
}

// Native objects the garbage collector found without a dispose().
const finalizer = new FinalizationRegistry((native) => native.delete());

class Handle {
  constructor(module, native) {
    this._module = module;
    this._native = native;
    finalizer.register(this, native, this);
  }

  _live(what) {
    if (!this._native) throw new Text2HOIError('invalid argument', `this ${what} was disposed`);
    return this._native;
  }

  /** Frees the native memory now (otherwise when garbage collected). */
  dispose() {
    if (!this._native) return;
    finalizer.unregister(this);
    this._native.delete();
    this._native = null;
  }
}

/** A finished generation: typed arrays (owned copies) plus GLB/JSON export. */
export class Generation extends Handle {
  constructor(module, native, model, fps) {
    super(module, native);
    this._model = model;
    Object.assign(this, guarded(module, () => native.result()));
    this.fps = fps;
  }

  /** The animated GLB (hands, object, contact heat colours), as `text2hoi generate --out`. */
  exportGLB() {
    this._model._live('model');
    return guarded(this._module, () => fail(this._live('generation').glb()));
  }

  /** Every per-frame value as JSON text, as `text2hoi generate --json`. */
  exportJSON() {
    this._model._live('model');
    return guarded(this._module, () => this._live('generation').json());
  }
}

export class Model extends Handle {
  constructor(module, native, threads = 1, reason = null) {
    super(module, native);
    // Which module runs it and the threads generate() uses by default (1: singleThreadReason says why).
    this.info = { ...native.info(), module: module.t2hName, threads };
    if (threads === 1 && reason) this.info.singleThreadReason = reason;
  }

  /** The catalogue object's mesh: {vertices, triangles, top?}. */
  objectMesh(name) {
    check(typeof name === 'string', `objectMesh() takes a name, got ${describe(name)}`);
    return guarded(this._module, () => fail(this._live('model').objectMesh(name)));
  }

  /** Where a generation would place the mesh {vertices, triangles, format?, up?, units?, fit?,
   *  keepPlacement?} (as options.object): {placement, size [3] metres, vertices placed}. */
  placeMesh(mesh) {
    const native = nativeMesh(mesh, 'placeMesh(mesh): mesh');
    return guarded(this._module, () => fail(this._live('model').placeMesh(native)));
  }

  /** The 'right' or 'left' hand mesh in its rest pose (the model's frame): [V * 3]. */
  restHand(side) {
    if (side !== 'right' && side !== 'left') throw new Text2HOIError('invalid argument', `restHand() takes 'right' or 'left', got '${side}'`);
    return guarded(this._module, () => fail(this._live('model').restHand(side === 'right')));
  }

  /** The triangles of the 'right' or 'left' hand mesh, indices into a hand's vertices. */
  handFaces(side) {
    if (side !== 'right' && side !== 'left') throw new Text2HOIError('invalid argument', `handFaces() takes 'right' or 'left', got '${side}'`);
    return guarded(this._module, () => this._live('model').handFaces(side === 'right'));
  }

  /** Runs the whole generation (synchronously: call it in a Web Worker in a page). */
  generate(options) {
    const native = this._live('model');
    let callbackError = null;
    const onProgress = options && options.onProgress;
    const progress = (done, total) => {
      if (!onProgress) return true;
      try {
        return onProgress(done, total) !== false;
      } catch (e) {
        callbackError = e; // thrown once the C++ side has returned and cleaned up
        return false;
      }
    };
    const o = nativeOptions(options, progress, this.info.threads);
    const generation = new this._module.Generation();
    try {
      guarded(this._module, () => fail(native.generate(o, generation)));
    } catch (e) {
      generation.delete();
      throw callbackError || e;
    }
    return new Generation(this._module, generation, this, this.info.fps);
  }
}

/**
 * Loads a weight file (.t2h.gguf) from its bytes, copied once into the WebAssembly heap.
 * options.threads: 0 (default) = the threaded module with min(CPUs, 8) threads where
 * SharedArrayBuffer is usable, else the single-threaded one; 1 = the single-threaded
 * module; N = N threads (the threaded module where usable). model.info.threads says
 * what it got. The result is the same bits with any of them.
 */
export async function loadModel(bytes, options = {}) {
  const data = toBytes(bytes, 'the weight file');
  if (data.length >= MAX_HEAP_BYTES) throw new Text2HOIError('out of memory', `the weight file is ${data.length} bytes, more than the WebAssembly heap can hold (${MAX_HEAP_BYTES / 2 ** 20} MB)`);
  const { module, threads, reason } = await select(options);
  const native = new module.Model();
  try {
    guarded(module, () => fail(native.load(data)));
  } catch (e) {
    native.delete();
    throw e;
  }
  return new Model(module, native, threads, reason);
}

/** Reads an OBJ, PLY or GLB file's bytes into {vertices, triangles} (metres expected). */
export async function parseMesh(bytes, format) {
  const data = toBytes(bytes, 'the mesh file');
  if (!MESH_FORMATS.includes(format)) throw new Text2HOIError('invalid argument', `mesh format must be 'obj', 'ply' or 'glb', got '${format}'`);
  // Checked before the bytes are copied into the heap, which they could exhaust.
  if (data.length > MAX_MESH_BYTES) throw new Text2HOIError('invalid argument', `${format.toUpperCase()} is larger than the 512 MiB limit (${data.length} bytes)`);
  const module = await (lastModule || init());
  return guarded(module, () => fail(module.parseMesh(data, format)));
}
