// The page's Web Worker: downloads the weight file once (Cache API), runs the WebAssembly
// generation off the main thread and answers app.js's messages. In a cross-origin
// isolated page (serve.mjs) it runs the package's threaded module, one thread per CPU (up
// to 8); elsewhere (any plain static server) the single-threaded one; info.threads and
// info.singleThreadReason say which.
//   in:  {type: 'load', url, cancelFlag?}  {type: 'mesh', bytes, format}
//        {type: 'place', mesh}  {type: 'generate', options}  {type: 'json'}
//   out: {type: 'download', loaded, total}  {type: 'ready', info}  {type: 'mesh', mesh}
//        {type: 'place', placed, hand: {vertices, faces}}
//        {type: 'progress', done, total}  {type: 'result', glb, summary}  {type: 'json', text}
//   ready's timings and summary.timings (the generation's stages and its export) are ms.
//        {type: 'error', message, code}
import { loadModel, parseMesh } from '/text2hoi/index.js';

const CACHE = 'text2hoi-models-v1';
let model = null;
let generation = null; // the last one, kept for its JSON download
let cancelFlag = null; // Int32Array over a SharedArrayBuffer: [0] = 1 asks to stop

// The weight file's bytes: the cached copy while the server's ETag matches (one
// conditional GET: 304 Not Modified, no body), else downloaded and cached.
async function weights(url) {
  const cache = self.caches ? await caches.open(CACHE) : null; // no Cache API outside secure contexts
  const cached = cache && (await cache.match(url));
  const etag = cached && cached.headers.get('ETag');
  // A request with its own If-None-Match bypasses the browser's HTTP cache (Fetch spec), so
  // the 304 reaches us rather than being answered from that cache.
  const response = await fetch(url, etag ? { headers: { 'If-None-Match': etag } } : {});
  if (response.status === 304 && cached) {
    await response.arrayBuffer(); // its empty body read to the end: the request completes
    return new Uint8Array(await cached.arrayBuffer());
  }
  if (!response.ok) throw new Error(`the weight file ${url}: HTTP ${response.status} (is the server given a weight file? node web/serve.mjs --model FILE)`);
  const total = Number(response.headers.get('Content-Length')) || 0;
  const chunks = [];
  let loaded = 0;
  for (const reader = response.body.getReader(); ;) {
    const { done, value } = await reader.read();
    if (done) break;
    chunks.push(value);
    loaded += value.length;
    postMessage({ type: 'download', loaded, total });
  }
  if (total && loaded !== total) throw new Error(`the weight file ${url}: the download stopped at ${loaded} of ${total} bytes`);
  const data = new Uint8Array(await new Blob(chunks).arrayBuffer());
  if (cache) await cache.put(url, new Response(data, { headers: { ETag: response.headers.get('ETag') || '', 'Content-Type': 'application/octet-stream' } }));
  return data;
}

const handlers = {
  async load({ url, cancelFlag: flag }) {
    cancelFlag = flag || null;
    const started = performance.now();
    const bytes = await weights(url);
    const fetched = performance.now();
    model = await loadModel(bytes, { threads: self.crossOriginIsolated ? 0 : 1 });
    // ms to get the weight file's bytes (download or cache) and to start the module on them
    const timings = { weights: fetched - started, model: performance.now() - fetched };
    postMessage({ type: 'ready', info: model.info, timings });
  },

  async mesh({ bytes, format }) {
    postMessage({ type: 'mesh', mesh: await parseMesh(bytes, format) });
  },

  // Where the mesh lands, and a right hand in its rest pose to show beside it for scale.
  place({ mesh }) {
    postMessage({ type: 'place', placed: model.placeMesh(mesh), hand: { vertices: model.restHand('right'), faces: model.handFaces('right') } });
  },

  generate({ options }) {
    if (generation) generation.dispose();
    generation = null;
    if (cancelFlag) Atomics.store(cancelFlag, 0, 0);
    const onProgress = (done, total) => {
      postMessage({ type: 'progress', done, total });
      return !(cancelFlag && Atomics.load(cancelFlag, 0));
    };
    generation = model.generate({ ...options, onProgress });
    const exportStarted = performance.now();
    const glb = generation.exportGLB();
    const timings = { ...generation.timings, export: performance.now() - exportStarted };
    // notices: one sentence each of what the generation did unasked (the words cut at the
    // model's context, a text without a known word, the mesh's placement).
    const { handType, objectName, frames, fps, notices, segments } = generation;
    const touched = generation.contact.touch.filter((t) => t >= 0.5).length; // a hand within 1.2 cm
    postMessage({ type: 'result', glb, summary: { seed: options.seed ?? 0, handType, objectName, frames, fps, timings, touched, notices, segments } },
      [glb.buffer]);
  },

  json() {
    postMessage({ type: 'json', text: generation.exportJSON() });
  },
};

onmessage = async ({ data }) => {
  try {
    await handlers[data.type](data);
  } catch (e) {
    postMessage({ type: 'error', message: e.message, code: e.code || e.name });
  }
};
