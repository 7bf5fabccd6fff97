// text2hoi for JavaScript: the whole Text2HOI generation (text + object → both hands and
// the object moving) in WebAssembly, in browsers (main thread or Web Worker) and Node ≥ 18.
// README.md documents the API; index.d.ts types it. This file checks the JavaScript-side
// types, turns the library's failures into Text2HOIError and owns the native handles.
import createText2HOI from './dist/text2hoi.mjs';

const HANDS = ['left', 'right', 'both'];
const SAMPLERS = ['ddpm', 'ddim'];
const MESH_FORMATS = ['obj', 'ply', 'glb'];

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

let modulePromise = null;
let broken = null; // set when the module aborted: its memory can no longer be trusted

/**
 * Instantiates the WebAssembly module once (later calls return the same promise).
 * options.wasmBinary: the .wasm bytes, when the default location cannot be read.
 */
export function init(options = {}) {
  if (!modulePromise) modulePromise = instantiate(options);
  return modulePromise;
}

async function instantiate(options) {
  if (typeof WebAssembly !== 'object' || !WebAssembly.validate(SIMD_PROBE))
    throw new Text2HOIError('unsupported', 'this JavaScript engine has no WebAssembly SIMD (text2hoi needs it: Chrome 91+, Firefox 89+, Safari 16.4+, Node 16.4+)');
  const settings = {};
  if (options.wasmBinary) settings.wasmBinary = options.wasmBinary;
  else if (typeof process === 'object' && process.versions && process.versions.node) {
    // The glue's own loader would fetch() a file path under Node: read the bytes instead.
    const { readFile } = await import('node:fs/promises');
    settings.wasmBinary = await readFile(new URL('./dist/text2hoi.wasm', import.meta.url));
  }
  return createText2HOI(settings);
}

function fail(result) {
  if (result.error) throw new Text2HOIError(result.error.code, result.error.message);
  return result.value;
}

// Runs `body` on the module; an abort (the library itself never aborts on bad input, so
// in practice: the heap could not grow) becomes a Text2HOIError and retires the module.
function guarded(module, body) {
  if (broken) throw broken;
  try {
    return body();
  } catch (e) {
    if (!(e instanceof WebAssembly.RuntimeError)) throw e;
    const mb = Math.round(module.HEAPU8.length / 2 ** 20);
    broken = new Text2HOIError('out of memory', `the WebAssembly module ran out of memory (heap ${mb} MB, at most 2048 MB) and stopped: reload to start again (${e.message})`);
    throw broken;
  }
}

function check(condition, what) {
  if (!condition) throw new TypeError(`text2hoi: ${what}`);
}

function toBytes(data, what) {
  if (data instanceof Uint8Array) return data;
  if (data instanceof ArrayBuffer) return new Uint8Array(data);
  throw new TypeError(`text2hoi: ${what} must be a Uint8Array or an ArrayBuffer, got ${describe(data)}`);
}

function describe(value) {
  if (value === null) return 'null';
  if (typeof value === 'object') return value.constructor ? value.constructor.name : 'object';
  return typeof value;
}

// The native options of the binding (wasm/src/bindings.cpp) from the user's.
function nativeOptions(o, progress) {
  check(o !== null && typeof o === 'object', `generate() takes an options object, got ${describe(o)}`);
  check(typeof o.text === 'string', `options.text must be a string, got ${describe(o.text)}`);
  const object = o.object === undefined ? {} : typeof o.object === 'string' ? { name: o.object } : o.object;
  check(object !== null && typeof object === 'object', `options.object must be a catalogue name or {name?, vertices, triangles, top?}, got ${describe(o.object)}`);
  check(object.name === undefined || typeof object.name === 'string', `options.object.name must be a string, got ${describe(object.name)}`);
  const mesh = object.vertices !== undefined || object.triangles !== undefined;
  if (mesh) {
    check(object.vertices instanceof Float32Array, `options.object.vertices must be a Float32Array [V * 3], got ${describe(object.vertices)}`);
    check(object.triangles instanceof Uint32Array, `options.object.triangles must be a Uint32Array [F * 3], got ${describe(object.triangles)}`);
    check(object.top === undefined || object.top instanceof Uint8Array, `options.object.top must be a Uint8Array [V], got ${describe(object.top)}`);
    check(object.vertices.length % 3 === 0 && object.triangles.length % 3 === 0, 'options.object.vertices and .triangles must hold whole triples');
  }
  const seed = o.seed ?? 0;
  check((Number.isSafeInteger(seed) && seed >= 0) || (typeof seed === 'bigint' && seed >= 0n && seed < 2n ** 64n),
    `options.seed must be an integer 0 … 2^53 − 1 (or a BigInt below 2^64), got ${String(seed)}`);
  for (const key of ['steps', 'frames']) check(o[key] === undefined || Number.isInteger(o[key]), `options.${key} must be an integer, got ${String(o[key])}`);
  check(o.ddimEta === undefined || typeof o.ddimEta === 'number', `options.ddimEta must be a number, got ${describe(o.ddimEta)}`);
  check(o.refine === undefined || typeof o.refine === 'boolean', `options.refine must be a boolean, got ${describe(o.refine)}`);
  check(o.onProgress === undefined || typeof o.onProgress === 'function', `options.onProgress must be a function, got ${describe(o.onProgress)}`);
  const sampler = o.sampler ?? 'ddpm';
  if (!SAMPLERS.includes(sampler)) throw new Text2HOIError('invalid argument', `options.sampler must be 'ddpm' or 'ddim', got '${sampler}'`);
  const hand = o.hand ?? '';
  if (hand !== '' && !HANDS.includes(hand)) throw new Text2HOIError('invalid argument', `options.hand must be 'left', 'right' or 'both', got '${hand}'`);
  return {
    text: o.text,
    objectName: object.name ?? '',
    vertices: mesh ? object.vertices : null,
    triangles: mesh ? object.triangles : null,
    top: mesh && object.top ? object.top : null,
    seed: String(seed),
    frames: o.frames ?? 0,
    hand,
    steps: o.steps ?? 0,
    sampler,
    ddimEta: o.ddimEta ?? 0,
    refine: o.refine ?? true,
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
  constructor(module, native) {
    super(module, native);
    this.info = native.info();
  }

  /** The catalogue object's mesh: {vertices, triangles, top?}. */
  objectMesh(name) {
    check(typeof name === 'string', `objectMesh() takes a name, got ${describe(name)}`);
    return guarded(this._module, () => fail(this._live('model').objectMesh(name)));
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
    const o = nativeOptions(options, progress);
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

/** Loads a weight file (.t2h.gguf) from its bytes, copied once into the WebAssembly heap. */
export async function loadModel(bytes, options = {}) {
  const data = toBytes(bytes, 'the weight file');
  const module = await init(options);
  const native = new module.Model();
  try {
    guarded(module, () => fail(native.load(data)));
  } catch (e) {
    native.delete();
    throw e;
  }
  return new Model(module, native);
}

/** Reads an OBJ, PLY or GLB file's bytes into {vertices, triangles} (metres expected). */
export async function parseMesh(bytes, format) {
  const data = toBytes(bytes, 'the mesh file');
  if (!MESH_FORMATS.includes(format)) throw new Text2HOIError('invalid argument', `mesh format must be 'obj', 'ply' or 'glb', got '${format}'`);
  const module = await init();
  return guarded(module, () => fail(module.parseMesh(data, format)));
}
