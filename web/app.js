// The page: controls, the Web Worker that runs text2hoi (worker.js), and the three.js view
// that plays the generation. The view shows exactly the GLB the library exports (the
// downloadable file): hands as per-frame morph targets, the object as animated nodes with
// the contact map as vertex colours, already turned to glTF's +Y up when the model's
// frame is z-up (include/text2hoi/export.hpp), so the page adds no pose code of its own.
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';

const $ = (id) => document.getElementById(id);
const ui = {
  prompt: $('prompt'), then: $('then'), examples: $('examples'), object: $('object'), meshFile: $('mesh-file'), meshInfo: $('mesh-info'),
  pathFile: $('path-file'), pathClear: $('path-clear'), pathInfo: $('path-info'),
  meshUp: $('mesh-up'), meshUnits: $('mesh-units'), seed: $('seed'), steps: $('steps'), hand: $('hand'), sampler: $('sampler'), generate: $('generate'),
  cancel: $('cancel'), nextSeed: $('next-seed'), progress: $('progress'), status: $('status'), downloadGlb: $('download-glb'), downloadJson: $('download-json'),
  summary: $('summary'), notices: $('notices'), threads: $('threads'), canvas: $('canvas'), play: $('play'), scrubber: $('scrubber'), frame: $('frame'), speed: $('speed'),
};

// --- status and errors --------------------------------------------------------------

function status(text, error = false) {
  ui.status.textContent = text;
  ui.status.classList.toggle('error', error);
}

// The library's and the browser's failures in words a person can act on.
function explain(message, code) {
  if (code === 'unsupported' || /SIMD/.test(message)) return `${message}. Update the browser, or enable WebAssembly SIMD.`;
  if (code === 'out of memory' || /memory/i.test(message)) return `Out of memory: ${message}. Close other tabs, use a smaller mesh or fewer frames, then reload.`;
  return message;
}

// --- the 3D view ----------------------------------------------------------------------

let renderer;
try {
  renderer = new THREE.WebGLRenderer({ canvas: ui.canvas, antialias: true, preserveDrawingBuffer: true });
} catch (e) {
  status(`This browser cannot draw WebGL: ${e.message}`, true);
  throw e;
}
renderer.setPixelRatio(window.devicePixelRatio);
renderer.shadowMap.enabled = true;
renderer.shadowMap.type = THREE.PCFShadowMap; // three.js r180 removed PCFSoftShadowMap and falls back to this
const scene = new THREE.Scene();
scene.background = new THREE.Color(0xe9edf2);
const camera = new THREE.PerspectiveCamera(40, 1, 0.01, 50);
camera.position.set(0.45, 0.35, 0.6);
const controls = new OrbitControls(camera, ui.canvas);
controls.enableDamping = true;
scene.add(new THREE.HemisphereLight(0xffffff, 0x8d7c6a, 1.6));
const key = new THREE.DirectionalLight(0xffffff, 2.2);
key.position.set(0.6, 1.2, 0.8);
key.castShadow = true;
key.shadow.mapSize.set(2048, 2048);
key.shadow.bias = -0.0005;
scene.add(key, key.target);
const fill = new THREE.DirectionalLight(0xdde6ff, 0.7);
fill.position.set(-0.8, 0.4, -0.5);
scene.add(fill);
const ground = new THREE.Mesh(new THREE.CircleGeometry(1, 64).rotateX(-Math.PI / 2), new THREE.ShadowMaterial({ opacity: 0.18 }));
ground.receiveShadow = true;
scene.add(ground);
const grid = new THREE.GridHelper(2, 40, 0xb4bcc8, 0xcfd5dd);
scene.add(grid);

// The view is drawn only when something in it changed (a played frame, the camera, the
// scene, the canvas size): a still view costs nothing, which leaves the CPU to the
// generation where WebGL itself runs on it (a machine without a GPU).
let dirty = true;
const requestRender = () => { dirty = true; };
controls.addEventListener('change', requestRender);

function resize() {
  const { clientWidth: w, clientHeight: h } = ui.canvas;
  if (ui.canvas.width !== Math.floor(w * renderer.getPixelRatio()) || ui.canvas.height !== Math.floor(h * renderer.getPixelRatio())) {
    renderer.setSize(w, h, false);
    camera.aspect = w / h;
    camera.updateProjectionMatrix();
    requestRender();
  }
}

// --- playback ---------------------------------------------------------------------------

const player = { root: null, mixer: null, action: null, frames: 0, fps: 30, playing: false, timer: new THREE.Timer() };
player.timer.connect(document); // no jump in the motion after the tab was hidden

function showFrame(frame) {
  player.action.time = Math.min(frame / player.fps, player.action.getClip().duration);
  player.mixer.update(0);
  ui.scrubber.value = String(frame);
  ui.frame.textContent = `${frame + 1} / ${player.frames}`;
  requestRender();
}

function setPlaying(playing) {
  player.playing = playing;
  ui.play.textContent = playing ? '❚❚' : '▶';
}

// Bounds of the whole motion (morphed hands, moving object) and of the object alone,
// from a few frames.
function motionBounds() {
  const box = new THREE.Box3(), object = new THREE.Box3();
  const objectMeshes = [];
  player.root.traverse((o) => o.isMesh && /^object/.test(o.name) && objectMeshes.push(o));
  for (let f = 0; f < player.frames; f += Math.max(1, Math.floor(player.frames / 8))) {
    showFrame(f);
    player.root.updateMatrixWorld(true);
    box.expandByObject(player.root, true);
    for (const mesh of objectMeshes) object.expandByObject(mesh, true);
  }
  showFrame(0);
  return { box, floor: object.isEmpty() ? box.min.y : object.min.y };
}

// The camera on the motion; the floor where the object rests at its lowest (a table,
// in the data), so hands reaching below it are not mistaken for it.
function frameView({ box, floor }) {
  const center = box.getCenter(new THREE.Vector3());
  const radius = Math.max(box.getSize(new THREE.Vector3()).length() / 2, 0.05);
  controls.target.copy(center);
  const direction = new THREE.Vector3(0.75, 0.55, 1).normalize();
  camera.position.copy(center).addScaledVector(direction, radius / Math.sin(THREE.MathUtils.degToRad(camera.fov / 2)) * 1.05);
  camera.near = radius / 50;
  camera.far = radius * 50;
  camera.updateProjectionMatrix();
  ground.position.y = grid.position.y = floor - 0.001;
  key.position.copy(center).add(new THREE.Vector3(radius * 2, radius * 4, radius * 2.5));
  key.target.position.copy(center);
  Object.assign(key.shadow.camera, { left: -radius * 2, right: radius * 2, top: radius * 2, bottom: -radius * 2, near: 0.01, far: radius * 12 });
  key.shadow.camera.updateProjectionMatrix();
  requestRender();
}

// What the view shows before a generation: the uploaded mesh as it will be placed, with a
// right hand in its rest pose lying palm down beside it for scale.
const preview = new THREE.Group();
scene.add(preview);
let zUp = false; // the model's frame is z-up: turned to three.js's +Y up as the GLB export does

// Removes the preview; the last generation, hidden while it showed, comes back in view.
function clearPreview() {
  for (const o of preview.children) o.geometry.dispose();
  preview.clear();
  requestRender();
  if (player.root && !player.root.visible) {
    player.root.visible = true;
    frameView(motionBounds());
  }
}

function showPreview(placed, triangles, hand) {
  for (const o of preview.children) o.geometry.dispose();
  preview.clear();
  if (player.root) player.root.visible = false; // the preview alone: not mixed with the last generation
  setPlaying(false); // nor drawn while hidden
  // The model's frame to three.js's (x, y, z) → (x, z, −y) when z-up.
  const toView = (v) => {
    const out = new Float32Array(v.length);
    for (let i = 0; i < v.length; i += 3) {
      if (zUp) out.set([v[i], v[i + 2], -v[i + 1]], i);
      else out.set([v[i], v[i + 1], v[i + 2]], i);
    }
    return out;
  };
  const body = (positions, index, color) => {
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute('position', new THREE.BufferAttribute(positions, 3));
    geometry.setIndex(new THREE.BufferAttribute(index, 1));
    geometry.computeVertexNormals();
    const mesh = new THREE.Mesh(geometry, new THREE.MeshStandardMaterial({ color, roughness: 0.6, side: THREE.DoubleSide }));
    mesh.castShadow = mesh.receiveShadow = true;
    return mesh;
  };
  const object = body(toView(placed.vertices), triangles, 0x8cb4e6);
  object.name = 'preview_object';
  // The rest hand (fingers along −x, palm towards −y in its own frame) turned palm down.
  const rest = toView(hand.vertices);
  const handMesh = body(rest, new Uint32Array(hand.faces), 0xdba184);
  handMesh.name = 'preview_hand';
  if (zUp) handMesh.geometry.rotateX(Math.PI / 2); // its palm (the model's −y) down; a y-up model's is already
  const objectBox = new THREE.Box3().setFromObject(object), handBox = new THREE.Box3().setFromObject(handMesh);
  handMesh.position.set(objectBox.max.x + 0.03 - handBox.min.x, objectBox.min.y - handBox.min.y,
    (objectBox.min.z + objectBox.max.z) / 2 - (handBox.min.z + handBox.max.z) / 2);
  preview.add(object, handMesh);
  const box = new THREE.Box3().setFromObject(preview);
  frameView({ box, floor: objectBox.min.y });
}

async function show(glb, summary) {
  const gltf = await new GLTFLoader().parseAsync(glb.buffer.slice(glb.byteOffset, glb.byteOffset + glb.byteLength), '');
  if (player.root) {
    scene.remove(player.root);
    player.root.traverse((o) => o.geometry && o.geometry.dispose());
    player.root = null;
  }
  clearPreview();
  player.root = gltf.scene;
  player.root.traverse((o) => {
    if (!o.isMesh) return;
    o.castShadow = o.receiveShadow = true;
    o.material.side = THREE.DoubleSide; // user meshes may wind either way
  });
  scene.add(player.root);
  player.mixer = new THREE.AnimationMixer(player.root);
  player.action = player.mixer.clipAction(gltf.animations[0]).play();
  player.frames = summary.frames;
  player.fps = summary.fps;
  ui.scrubber.max = String(summary.frames - 1);
  for (const el of [ui.play, ui.scrubber]) el.disabled = false;
  frameView(motionBounds());
  setPlaying(true);
}

ui.play.onclick = () => setPlaying(!player.playing);
ui.scrubber.oninput = () => {
  setPlaying(false);
  showFrame(Number(ui.scrubber.value));
};

renderer.setAnimationLoop((timestamp) => {
  resize();
  player.timer.update(timestamp);
  const dt = player.timer.getDelta();
  if (player.mixer && player.playing) {
    player.mixer.update(dt * Number(ui.speed.value));
    const frame = Math.min(Math.floor(player.action.time * player.fps), player.frames - 1);
    ui.scrubber.value = String(frame);
    ui.frame.textContent = `${frame + 1} / ${player.frames}`;
    dirty = true;
  }
  controls.update(); // while damping eases the camera, 'change' asks for the next frame
  if (!dirty) return;
  dirty = false;
  renderer.render(scene, camera);
});

// --- the worker ---------------------------------------------------------------------------

// With cross-origin isolation (serve.mjs sends the headers) Cancel sets a shared flag the
// progress callback reads; without it, Cancel has to restart the worker.
const cancelFlag = self.crossOriginIsolated ? new Int32Array(new SharedArrayBuffer(4)) : null;
let worker = null;
let mesh = null; // the uploaded mesh {vertices, triangles, format, name}, or null for the catalogue
let lastGlb = null;
let lastSummary = null, lastLoad = null; // the last result's summary, the model's load timings (bench/page_speed.mjs reads them)
const pending = new Map(); // reply type ('mesh', 'place', 'json') → the resolve of the ask awaiting it

// Resolves the ask awaiting replies of `type` (null: it failed).
function answer(type, data) {
  const resolve = pending.get(type);
  pending.delete(type);
  if (resolve) resolve(data);
}
let ready = false; // the model is loaded

function busy(on) {
  ui.generate.disabled = ui.nextSeed.disabled = on;
  ui.cancel.hidden = !on;
}

const replies = {
  download({ loaded, total }) {
    ui.progress.value = total ? loaded / total : 0;
    status(`Downloading the model: ${(loaded / 2 ** 20).toFixed(1)}${total ? ` of ${(total / 2 ** 20).toFixed(1)}` : ''} MB`);
  },
  ready({ info, timings }) {
    lastLoad = timings;
    ui.object.length = 1;
    for (const name of info.objects) ui.object.add(new Option(name, name));
    if (mesh) showUploadInPicker(); // a restarted worker (Cancel without isolation) keeps the upload
    zUp = info.upAxis === 'z';
    showKeyframes(); // a path chosen before the model said its axes
    ui.steps.max = String(info.diffusionSteps);
    ui.progress.value = 0;
    ready = true;
    const why = !self.crossOriginIsolated ? 'page not cross-origin isolated' : info.singleThreadReason;
    ui.threads.textContent = info.threads > 1 ? `${info.threads} threads (WebAssembly pthreads)` : `1 thread${why ? ` (${why})` : ''}`;
    ui.threads.dataset.threads = String(info.threads);
    status(`Model “${info.name}” ready: ${info.objects.length} catalogue objects, up to ${info.maxFrames} frames.`);
    busy(false);
  },
  progress({ done, total }) {
    ui.progress.value = done / total;
    status(done < total ? `Diffusion step ${done} of ${total}…` : 'Refining and settling the hands…');
  },
  async result({ glb, summary }) {
    lastGlb = glb;
    lastSummary = summary;
    const t = summary.timings;
    ui.summary.textContent = `Seed ${summary.seed}: ${summary.handType} hand${summary.handType === 'both' ? 's' : ''}, ${summary.objectName || 'your mesh'}, ` +
      `${summary.frames} frames (${(summary.frames / summary.fps).toFixed(1)} s), ${summary.touched} object points touched; ` +
      `${(t.total / 1000).toFixed(1)} s (diffusion ${(t.diffusion / 1000).toFixed(1)} s)` +
      (summary.segments.length ? `; ${summary.segments.length} steps from frames ${summary.segments.map((g) => g.firstFrame).join(', ')}.` : '.');
    // What the generation did unasked: words past the model's context, a text of no known
    // word, the mesh's placement.
    ui.notices.replaceChildren(...summary.notices.map((n) => Object.assign(document.createElement('li'), { textContent: n })));
    await show(glb, summary);
    for (const el of [ui.downloadGlb, ui.downloadJson]) el.disabled = false;
    status('Done: playing.');
    busy(false);
  },
  mesh(data) { answer('mesh', data); },
  place(data) { answer('place', data); },
  json(data) { answer('json', data); },
  error({ message, code }) {
    status(explain(message, code), true);
    for (const type of [...pending.keys()]) answer(type, null);
    busy(false);
    ui.generate.disabled = ui.nextSeed.disabled = !ready || code === 'out of memory'; // an aborted module needs a reload
  },
};

function startWorker() {
  ready = false;
  worker = new Worker('worker.js', { type: 'module' });
  worker.onmessage = ({ data }) => replies[data.type](data);
  worker.onerror = (e) => status(`The worker failed to start: ${e.message || 'see the console'}`, true);
  busy(true);
  ui.cancel.hidden = true;
  status('Loading the model…');
  worker.postMessage({ type: 'load', url: '/model.t2h.gguf', cancelFlag });
}

function ask(message) {
  return new Promise((resolve) => {
    answer(message.type, null); // an older ask of the same kind is superseded
    pending.set(message.type, resolve);
    worker.postMessage(message);
  });
}

// --- controls -------------------------------------------------------------------------------

ui.examples.onchange = () => {
  if (ui.examples.value) ui.prompt.value = ui.examples.value;
  ui.examples.value = '';
};

// The mesh's placement options, as options.object takes them.
function placementOptions() {
  const options = {};
  if (ui.meshUp.value) options.up = ui.meshUp.value;
  if (ui.meshUnits.value) options.units = ui.meshUnits.value;
  return options;
}

const cm = (m) => `${+(m * 100).toPrecision(3)}`;

// Shows where the uploaded mesh lands with the chosen up axis and units.
async function place() {
  const current = mesh;
  if (!current) return;
  const reply = await ask({ type: 'place', mesh: { vertices: current.vertices, triangles: current.triangles, format: current.format, ...placementOptions() } });
  if (!reply || mesh !== current) return; // failed (the status line says why), or another mesh came meanwhile
  const { placement, size } = reply.placed;
  const scaled = placement.scale === 1 ? '' : ` after ×${+placement.scale.toPrecision(4)}`;
  ui.meshInfo.textContent = `${mesh.name}: ${mesh.vertices.length / 3} vertices, ${mesh.triangles.length / 3} triangles; ` +
    `${[...size].map(cm).join(' × ')} cm${scaled}.` + (placement.notice ? ` ${placement.notice.replace(/^object mesh: /, 'Placed: ')}.` : '');
  showPreview(reply.placed, mesh.triangles, reply.hand);
  status('Your mesh will be used, placed as shown (a right hand beside it for scale).');
}

// The object the next Generate uses is always the one the picker shows: an upload adds
// and selects "your mesh: NAME"; choosing a catalogue entry drops the upload.
const UPLOADED = '__uploaded';

function showUploadInPicker() {
  let option = ui.object.querySelector(`option[value="${UPLOADED}"]`);
  if (!option) ui.object.add((option = new Option('', UPLOADED)));
  option.textContent = `your mesh: ${mesh.name}`;
  ui.object.value = UPLOADED;
}

function useCatalogue() {
  mesh = null;
  ui.meshInfo.textContent = '';
  ui.meshFile.value = '';
  clearPreview();
  ui.object.querySelector(`option[value="${UPLOADED}"]`)?.remove();
}

ui.meshFile.onchange = async () => {
  const file = ui.meshFile.files[0];
  if (!file) return; // the dialog was cancelled: the object stays as it was
  const format = file.name.split('.').pop().toLowerCase();
  const reply = await ask({ type: 'mesh', bytes: new Uint8Array(await file.arrayBuffer()), format });
  if (!reply) {
    // Refused (the status line has the parser's words): the object stays what it was.
    ui.meshFile.value = '';
    const using = mesh ? `your earlier mesh ${mesh.name}` : ui.object.value ? `the catalogue's ${ui.object.value}` : 'the object the prompt names';
    status(`${file.name} was not used (${ui.status.textContent.replace(/\.$/, '')}). Generate uses ${using}.`, true);
    return;
  }
  mesh = { ...reply.mesh, name: file.name };
  showUploadInPicker();
  await place();
};
ui.object.onchange = () => {
  if (ui.object.value === UPLOADED || !mesh) return;
  useCatalogue();
  status(ui.object.value ? `The catalogue's ${ui.object.value} will be used.` : 'The object the prompt names will be used.');
};
ui.meshUp.onchange = ui.meshUnits.onchange = () => place();

// --- an object path (docs/constraints.md): its keyframes go to the generation as JSON text
// (the library checks them against the model) and are shown in the scene as markers.

let objectPath = null; // {name, text, keyframes: [{frame, position}]} or null
const keyframeMarkers = new THREE.Group();
scene.add(keyframeMarkers);

ui.pathFile.onchange = async () => {
  const file = ui.pathFile.files[0];
  ui.pathFile.value = '';
  if (!file) return;
  try {
    const text = await file.text();
    const doc = JSON.parse(text);
    const keyframes = Array.isArray(doc?.object) ? doc.object.filter((k) => Number.isInteger(k?.frame) && Array.isArray(k.position)) : [];
    const hands = ['left', 'right'].reduce((n, side) => n + (Array.isArray(doc?.[side]) ? doc[side].length : 0), 0);
    if (!keyframes.length && !hands) throw new Error('it has no "object" keyframes (and no hand keyframes)');
    objectPath = { name: file.name, text, keyframes };
    ui.pathInfo.textContent = `${file.name}: ${keyframes.length} object keyframe${keyframes.length === 1 ? '' : 's'}` +
      `${hands ? `, ${hands} hand keyframe${hands === 1 ? '' : 's'}` : ''}, used by Generate (frames ${keyframes.map((k) => k.frame).join(', ')}).`;
    ui.pathClear.hidden = false;
    showKeyframes();
  } catch (e) {
    status(`${file.name} was not used as a path (${e.message}).${objectPath ? ` Generate uses your earlier path ${objectPath.name}.` : ''}`, true);
  }
};
ui.pathClear.onclick = () => {
  objectPath = null;
  ui.pathInfo.textContent = '';
  ui.pathClear.hidden = true;
  showKeyframes();
};

// A small sphere at each keyframe's position (the object's origin), in three.js's axes.
function showKeyframes() {
  for (const o of keyframeMarkers.children) o.geometry.dispose();
  keyframeMarkers.clear();
  for (const k of objectPath?.keyframes ?? []) {
    const [x, y, z] = k.position.map(Number);
    const marker = new THREE.Mesh(new THREE.SphereGeometry(0.008, 16, 12), new THREE.MeshStandardMaterial({ color: 0xf2a20c, emissive: 0x4a3000 }));
    marker.position.set(x, zUp ? z : y, zUp ? -y : z);
    marker.name = `keyframe_${k.frame}`;
    keyframeMarkers.add(marker);
  }
  requestRender();
}

function generate() {
  const seed = Number(ui.seed.value), steps = Number(ui.steps.value);
  if (!Number.isSafeInteger(seed) || seed < 0) return status('The seed must be a whole number, 0 or more.', true);
  if (!Number.isInteger(steps)) return status('The number of steps must be a whole number.', true);
  if (!ui.prompt.value.trim()) return status('The prompt is empty: say what the hands do, e.g. “Pick up the mug with your right hand.”', true);
  const options = { text: ui.prompt.value, seed, steps, sampler: ui.sampler.value };
  const then = ui.then.value.split('\n').map((line) => line.trim()).filter(Boolean);
  if (then.length) options.then = then;
  if (objectPath) options.constraints = objectPath.text;
  if (ui.hand.value) options.hand = ui.hand.value;
  if (mesh) options.object = { vertices: mesh.vertices, triangles: mesh.triangles, format: mesh.format, ...placementOptions() };
  else if (ui.object.value && ui.object.value !== UPLOADED) options.object = ui.object.value;
  busy(true);
  setPlaying(false); // the last result holds still while the next is computed: the CPU is the generation's
  ui.progress.value = 0;
  status('Reading the prompt and the object…');
  worker.postMessage({ type: 'generate', options });
}
ui.generate.onclick = generate;
// Comparing seeds: the same job with the next seed, in one click.
ui.nextSeed.onclick = () => {
  ui.seed.value = String(Math.max(0, Math.floor(Number(ui.seed.value)) || 0) + 1);
  generate();
};

ui.cancel.onclick = () => {
  if (cancelFlag) return Atomics.store(cancelFlag, 0, 1);
  worker.terminate();
  startWorker();
};

function download(data, name, type) {
  const a = document.createElement('a');
  a.href = URL.createObjectURL(new Blob([data], { type }));
  a.download = name;
  a.click();
  setTimeout(() => URL.revokeObjectURL(a.href), 1000);
}
ui.downloadGlb.onclick = () => download(lastGlb, 'text2hoi.glb', 'model/gltf-binary');
ui.downloadJson.onclick = async () => {
  const reply = await ask({ type: 'json' });
  if (reply) download(reply.text, 'text2hoi.json', 'application/json');
};

// For the browser test (web/test/browser.test.mjs) and bench/page_speed.mjs: what the page shows and how long it took.
window.text2hoiPage = {
  get frames() { return player.frames; },
  get summary() { return lastSummary; },
  get loadTimings() { return lastLoad; },
  // Whether the last generation is in view (it is hidden while an upload is previewed).
  get generationVisible() { return Boolean(player.root?.visible); },
  // The object path's markers: [{name, position (three.js axes)}].
  keyframes() { return keyframeMarkers.children.map((o) => ({ name: o.name, position: o.position.toArray() })); },
  // The preview's meshes and their bounds (three.js axes, metres).
  preview() {
    return preview.children.map((o) => {
      const box = new THREE.Box3().setFromObject(o);
      return { name: o.name, min: box.min.toArray(), max: box.max.toArray() };
    });
  },
  // Where the object's origin is on `frame` (three.js axes): its node's, or its bottom part's.
  objectOrigin(frame) {
    showFrame(frame);
    player.root.updateMatrixWorld(true);
    const node = player.root.getObjectByName('object') || player.root.getObjectByName('object_bottom');
    return node.getWorldPosition(new THREE.Vector3()).toArray();
  },
  sample(frame) {
    showFrame(frame);
    player.root.updateMatrixWorld(true);
    const out = {};
    player.root.traverse((o) => {
      if (!o.isMesh) return;
      const p = o.getVertexPosition(0, new THREE.Vector3()).applyMatrix4(o.matrixWorld);
      out[o.name || o.parent.name] = p.toArray();
    });
    return out;
  },
};

startWorker();
