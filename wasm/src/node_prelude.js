// Prepended to dist/text2hoi-threads.mjs by wasm/build.sh (--extern-pre-js). Emscripten
// 3.1.6's Node code path (needed there for the pthreads' worker_threads) calls require()
// and reads __dirname, which an ES module does not have: this gives the module its own.
// In a browser (no process.versions.node) it does nothing.
var require, __filename, __dirname;
if (typeof process == 'object' && typeof process.versions == 'object' && typeof process.versions.node == 'string') {
  require = (await import('node:module')).createRequire(import.meta.url);
  __filename = require('node:url').fileURLToPath(import.meta.url);
  __dirname = require('node:path').dirname(__filename);
}
