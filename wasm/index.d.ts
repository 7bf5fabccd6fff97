// Types of the text2hoi package (index.js). Units: metres in the model's frame, 30 frames
// per second unless Model.info.fps says otherwise; per-frame arrays are row-major with the
// frame first, as in the C++ API (include/text2hoi/pipeline.hpp).

export type HandType = 'left' | 'right' | 'both';

/** A library failure; `code` is its status name. */
export class Text2HOIError extends Error {
  readonly code: 'invalid argument' | 'I/O error' | 'format error' | 'unsupported' | 'not found' | 'cancelled' | 'out of memory';
}

export interface InitOptions {
  /** Threads of a generation, the calling one included: 0 (default) = min(CPUs, 8) on the
   *  threaded module (dist/text2hoi-threads.*) where SharedArrayBuffer is usable (Node; a
   *  cross-origin isolated page), else 1; 1 = the single-threaded module (dist/text2hoi.*);
   *  2 … 64 = that many where usable, else 1. Any count gives the same result bits. The
   *  threaded module is made once: the first call that makes it sizes its Worker pool
   *  (threads − 1), later models get at most that many. */
  threads?: number;
  /** The .wasm bytes of the module chosen (dist/text2hoi.wasm, or dist/text2hoi-threads.wasm
   *  for the threaded one), when it cannot be fetched or read where it lies. */
  wasmBinary?: ArrayBuffer | Uint8Array;
}

export interface MeshInput {
  /** A catalogue name to report (optional with a mesh). */
  name?: string;
  /** [V * 3] in any unit and up axis: placed into the model's frame the way its catalogue's
   *  objects sit (upright, a graspable size, on the table; include/text2hoi/placement.hpp). */
  vertices: Float32Array;
  /** [F * 3] indices into the vertices. */
  triangles: Uint32Array;
  /** Articulated models: [V], nonzero on the top part. */
  top?: Uint8Array;
  /** The file format the mesh came from (parseMesh sets it): its default up axis, +Y for
   *  all three (glTF's by its spec); absent: the model's own up. */
  format?: 'obj' | 'ply' | 'glb';
  /** The mesh's up axis: 'x', 'y', 'z', '-x', '-y' or '-z' (default: by format). */
  up?: string;
  /** The mesh's unit: 'm', 'cm', 'mm' or 'in' (default: automatic, when its size in metres is not graspable). */
  units?: string;
  /** Scale the mesh so that its longest side is this many metres (0.005 … 2). */
  fit?: number;
  /** Keep the numbers exactly as they are (metres, the model's frame). */
  keepPlacement?: boolean;
}

/** What was applied to a caller's mesh: placed = scale · rotation · v + translation. */
export interface Placement {
  scale: number;
  /** [9] row-major. */
  rotation: Float64Array;
  translation: Float64Array;
  /** What was done, one sentence; '' when nothing. */
  notice: string;
}

export interface GenerateOptions {
  text: string;
  /** A catalogue name, or a mesh; absent: chosen from the text among the catalogue's names. */
  object?: string | { name: string } | MeshInput;
  /** Same seed, same result (on every platform). Default 0. */
  seed?: number | bigint;
  /** Diffusion steps: 0 (default) = the schedule's all (1000); 2 … T run the respaced process. */
  steps?: number;
  sampler?: 'ddpm' | 'ddim';
  /** DDIM's noise, 0 … 1 (default 0). */
  ddimEta?: number;
  /** Classifier-free guidance scale, 0 … 20: 1 (default) = none (the release); above 1 follows
   *  the text and object more closely, at twice the work per step. */
  guidance?: number;
  /** 'fp32' (default). 'bf16' is for native CPUs with AVX512-BF16: here it runs fp32 and a notice says so. */
  precision?: 'fp32' | 'bf16';
  /** Overrides the hand type predicted from the text. */
  hand?: HandType;
  /** 0 (default) = predicted from the text; else 1 … info.maxFrames, or up to 100000 in windows
   *  of info.maxFrames overlapping by `overlap` (one prompt); with `then`, each prompt's. */
  frames?: number;
  /** What the motion must do (docs/constraints.md): object keyframes or a whole path, hand
   *  frames. The object is at each keyframe exactly; the rest is generated around them. */
  constraints?: Constraints | string;
  /** An earlier generation (or its exportJSON() text) to continue: its last `overlap` frames
   *  are this one's first; its hands and catalogue object unless hand / object say else. */
  continueFrom?: Generation | string;
  /** Prompts after `text`: one sequence, each continuing the one before, one object. */
  then?: string[];
  /** Frames shared with continueFrom, between the prompts of `then`, or between the windows
   *  of a long `frames` (default 10). */
  overlap?: number;
  /** Run the hand refiner (default true). */
  refine?: boolean;
  /** The hand type by CLIP similarity alone, as the release (default false: the hands the text names, else that). */
  handByClip?: boolean;
  /** Hold and settle (default true: the object moves only in a gripping hand, the verb shows, the fingers close on it; false gives the release's output). */
  settle?: boolean;
  /** Threads of this generation: 0 (default) = model.info.threads; else 1 … model.info.threads. */
  threads?: number;
  /** After every diffusion step; return false to cancel (a Text2HOIError with code 'cancelled'). */
  onProgress?: (done: number, total: number) => boolean | void;
}

/** An object keyframe: its origin's position (metres, the model's frame), optionally its
 *  rotation (object frame → world, 3 rows of 3 or 9 numbers row by row) and lid angle. */
export interface ObjectKeyframe {
  frame: number;
  position: [number, number, number];
  rotation?: number[][] | number[];
  angle?: number;
}

/** A hand keyframe: params (3, 9 or all 99 numbers of the hand vector), or its translation
 *  and optionally its global orientation (a 3×3 matrix). */
export interface HandKeyframe {
  frame: number;
  params?: number[];
  translation?: [number, number, number];
  orientation?: number[][] | number[];
}

export interface Constraints {
  object?: ObjectKeyframe[];
  left?: HandKeyframe[];
  right?: HandKeyframe[];
  /** Resampling passes per diffusion step, 1 (default) … 32: that many times the diffusion's time. */
  passes?: number;
  /** Frames over which the motion meets the given values (default 8). */
  border_frames?: number;
}

/** One prompt's part of a sequence (options.then, or a long `frames`). */
export interface Segment {
  prompt: string;
  seed: string;
  /** Its first frame in the sequence (the first `overlap` shared with the one before). */
  firstFrame: number;
  frames: number;
  handType: HandType;
  verb: string;
}

export interface HandResult {
  /** [frames * paramCount] the final hand vectors [t (3) | rot6d × 16]: refined, then settled. */
  params: Float32Array;
  /** [frames * paramCount] the refiner's, before settling (the release's output). */
  refined: Float32Array;
  /** [frames * paramCount] the sampler's, before the refiner. */
  coarse: Float32Array;
  /** [frames * vertexCount * 3] metres. */
  vertices: Float32Array;
  /** [frames * jointCount * 3] metres (MANO: 21 joints). */
  joints: Float32Array;
  /** [frames] 1 where the hand grips the object (hold.hpp); empty when settle is false. */
  holds: Uint8Array;
  /** Its grip is on the lid (articulated objects). */
  holdsLid: boolean;
  paramCount: number;
  vertexCount: number;
  jointCount: number;
}

export interface Timings {
  text: number; object: number; diffusion: number; hands: number; refiner: number; settle: number; total: number;
}

export class Generation {
  readonly handType: HandType;
  /** The catalogue name used ('' for a mesh given without one). */
  readonly objectName: string;
  readonly frames: number;
  readonly fps: number;
  readonly left: HandResult | null;
  readonly right: HandResult | null;
  /** params [frames * paramCount] object vectors [t | rot6d | angle if articulated]; points [N * 3] sampled, object frame. */
  /** params: the object vectors as held (hold.hpp); coarse: the sampler's (what settle: false gives). */
  readonly object: { params: Float32Array; coarse: Float32Array; paramCount: number; points: Float32Array; placement: Placement };
  /** The verb the prompt names ('pick_up', 'pour', …, 'none'; verb.hpp). */
  readonly verb: string;
  /** What the generation did that was not asked for (e.g. the mesh's placement), one sentence each. */
  readonly notices: string[];
  /** Per object point: the contact CVAE's probability [N] and contact [N] (1 or 0), and touch [N]:
   * where the final hands touch it, 1 (a hand vertex within 4 mm) … 0 (none within 2 cm), the GLB's colours. */
  readonly contact: { probability: Float32Array; contact: Float32Array; touch: Float32Array };
  /** CLIP's text feature. */
  readonly textFeature: Float32Array;
  /** A sequence's segments (options.then or a long `frames`); [] for one generation. */
  readonly segments: Segment[];
  /** Milliseconds per stage. */
  readonly timings: Timings;
  /** The animated GLB (hands, object, contact heat colours), glTF's +Y up. */
  exportGLB(): Uint8Array;
  /** Every per-frame value as JSON. */
  exportJSON(): string;
  /** Frees the native memory now (otherwise when garbage collected). */
  dispose(): void;
}

export interface ModelInfo {
  name: string;
  maxFrames: number;
  fps: number;
  /** The full schedule's steps (1000 for the release). */
  diffusionSteps: number;
  /** 'z' or 'y': the up axis of the model's frame (the GLB is always +Y up). */
  upAxis: string;
  articulated: boolean;
  /** The catalogue's object names. */
  objects: string[];
  /** The module that runs the model: 'text2hoi-threads' (pthreads) or 'text2hoi'. */
  module: 'text2hoi' | 'text2hoi-threads';
  /** Threads a generation uses by default (the calling one included). */
  threads: number;
  /** When threads is 1: why (e.g. the page is not cross-origin isolated). */
  singleThreadReason?: string;
}

export class Model {
  readonly info: ModelInfo;
  objectMesh(name: string): { vertices: Float32Array; triangles: Uint32Array; top?: Uint8Array };
  /** Where a generation would place `mesh`: the transform, the placed size (metres, the model's axes) and vertices. */
  placeMesh(mesh: MeshInput): { placement: Placement; size: Float64Array; vertices: Float32Array };
  /** The hand mesh in its rest pose (every rotation the identity), the model's frame: [V * 3]. */
  restHand(side: 'right' | 'left'): Float32Array;
  handFaces(side: 'right' | 'left'): Uint32Array;
  /** Runs the whole generation synchronously (use a Web Worker in a page). */
  generate(options: GenerateOptions): Generation;
  dispose(): void;
}

/** Instantiates (once) the module `options.threads` picks here; loadModel() calls it. */
export function init(options?: InitOptions): Promise<unknown>;
/** Why the threaded module cannot run here (no SharedArrayBuffer, a page that is not
 *  cross-origin isolated, ...), or null when it can. */
export function threadsUnavailable(): string | null;
/** Loads a weight file from its bytes (copied once into the WebAssembly heap). */
export function loadModel(bytes: Uint8Array | ArrayBuffer, options?: InitOptions): Promise<Model>;
/** OBJ, PLY or GLB bytes → a mesh. */
export function parseMesh(bytes: Uint8Array | ArrayBuffer, format: 'obj' | 'ply' | 'glb'): Promise<{ vertices: Float32Array; triangles: Uint32Array; format: 'obj' | 'ply' | 'glb' }>;
