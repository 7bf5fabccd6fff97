// The page's static server, on loopback only:
//   node web/serve.mjs [--port 8080] [--model FILE.t2h.gguf] [--no-isolation]
// serves web/ at /, three.js (web/node_modules/three, installed by scripts/setup.sh) at
// /three/, the npm package (wasm/: index.js and dist/, built by wasm/build.sh) at
// /text2hoi/ and the weight file at /model.t2h.gguf (default: the embedded default model,
// models/text2hoi-default.t2h.gguf). It sends COOP/COEP headers, so the page is
// cross-origin isolated: it runs the threaded module (pthreads over a SharedArrayBuffer)
// and cancels a generation through a shared flag. --no-isolation leaves the headers out,
// as a plain static server would: the page then runs the single-threaded module.
import { createReadStream, statSync } from 'node:fs';
import { createServer } from 'node:http';
import { dirname, extname, join, normalize, resolve, sep } from 'node:path';
import { fileURLToPath } from 'node:url';

const web = dirname(fileURLToPath(import.meta.url));
const root = resolve(web, '..');

function option(name, fallback) {
  const i = process.argv.indexOf(name);
  return i > 0 && i + 1 < process.argv.length ? process.argv[i + 1] : fallback;
}
const port = Number(option('--port', '8080'));
const model = resolve(option('--model', join(root, 'models', 'text2hoi-default.t2h.gguf')));
const isolation = !process.argv.includes('--no-isolation');
// Cross-origin isolation: SharedArrayBuffer (and so WebAssembly threads) for the page.
const isolationHeaders = isolation ? { 'Cross-Origin-Opener-Policy': 'same-origin', 'Cross-Origin-Embedder-Policy': 'require-corp' } : {};

const mounts = [
  ['/three/', join(web, 'node_modules', 'three')],
  ['/text2hoi/', join(root, 'wasm')],
  ['/', web],
];
const types = {
  '.html': 'text/html; charset=utf-8', '.js': 'text/javascript; charset=utf-8', '.mjs': 'text/javascript; charset=utf-8',
  '.css': 'text/css; charset=utf-8', '.json': 'application/json', '.wasm': 'application/wasm', '.png': 'image/png',
  '.obj': 'text/plain; charset=utf-8', '.gguf': 'application/octet-stream',
};

// The file behind a URL path, never outside its mount (".." is resolved first).
function lookup(path) {
  if (path === '/model.t2h.gguf') return model;
  if (path === '/') path = '/index.html';
  for (const [prefix, folder] of mounts) {
    if (!path.startsWith(prefix)) continue;
    const file = normalize(join(folder, decodeURIComponent(path.slice(prefix.length))));
    return file === folder || file.startsWith(folder + sep) ? file : null;
  }
  return null;
}

const server = createServer((request, response) => {
  const path = new URL(request.url, 'http://localhost').pathname;
  const file = lookup(path);
  let stat = null;
  try {
    stat = file && statSync(file);
  } catch {
    // missing: 404 below
  }
  if (!stat || !stat.isFile() || (request.method !== 'GET' && request.method !== 'HEAD')) {
    const status = file && stat ? 405 : 404;
    response.writeHead(status, { 'Content-Type': 'text/plain; charset=utf-8' });
    response.end(status === 404 ? `not found: ${path}${path === '/model.t2h.gguf' ? ` (no weight file at ${model}: pass --model)` : ''}\n` : 'method not allowed\n');
    return;
  }
  // The page's model cache sends the ETag of the copy it holds: 304 while it is current.
  const etag = `"${stat.size}-${Math.floor(stat.mtimeMs)}"`;
  const headers = { ETag: etag, 'Cache-Control': 'no-cache', ...isolationHeaders };
  if (request.headers['if-none-match'] === etag) {
    response.writeHead(304, headers);
    response.end();
    return;
  }
  response.writeHead(200, { 'Content-Type': types[extname(file)] || 'application/octet-stream', 'Content-Length': stat.size, ...headers });
  if (request.method === 'HEAD') response.end();
  else createReadStream(file).pipe(response);
});

server.listen(port, '127.0.0.1', () => {
  console.log(`text2hoi page: serving http://127.0.0.1:${server.address().port}/ (model ${model}; ` +
    `${isolation ? 'cross-origin isolated: threads' : 'not cross-origin isolated (--no-isolation): 1 thread'})`);
});
