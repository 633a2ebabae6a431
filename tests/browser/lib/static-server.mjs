// A tiny read-only HTTP server for test pages that are not part of the product (e.g. the
// rig render page and the three.js modules from node_modules): each URL prefix maps to a
// folder; GET and HEAD only; no directory listings; paths that escape their folder are 404.
//   const s = await startStaticServer({ '/three/': threeDir, '/': pageDir });
//   s.base  -> 'http://127.0.0.1:<port>'    await s.close();
import fs from 'node:fs';
import http from 'node:http';
import path from 'node:path';

const TYPES = {
  '.html': 'text/html; charset=utf-8',
  '.js': 'text/javascript; charset=utf-8',
  '.mjs': 'text/javascript; charset=utf-8',
  '.json': 'application/json',
  '.wasm': 'application/wasm',
  '.glb': 'model/gltf-binary',
  '.png': 'image/png',
};

// mounts: { '/prefix/': '/abs/folder', ... }; the longest matching prefix wins.
export async function startStaticServer(mounts) {
  const prefixes = Object.keys(mounts).sort((a, b) => b.length - a.length);
  const server = http.createServer((req, res) => {
    const url = new URL(req.url, 'http://localhost');
    const prefix = prefixes.find((p) => url.pathname.startsWith(p));
    const notFound = () => { res.writeHead(404, { 'Content-Type': 'text/plain' }); res.end('not found\n'); };
    if (req.method !== 'GET' && req.method !== 'HEAD') {
      res.writeHead(405, { Allow: 'GET, HEAD' });
      res.end();
      return;
    }
    if (!prefix) return notFound();
    const root = path.resolve(mounts[prefix]);
    const file = path.resolve(root, '.' + path.sep + decodeURIComponent(url.pathname.slice(prefix.length)));
    if (file !== root && !file.startsWith(root + path.sep)) return notFound();
    fs.stat(file, (err, st) => {
      if (err || !st.isFile()) return notFound();
      res.writeHead(200, {
        'Content-Type': TYPES[path.extname(file)] || 'application/octet-stream',
        'Content-Length': st.size,
        'Cache-Control': 'no-store',
      });
      if (req.method === 'HEAD') return res.end();
      fs.createReadStream(file).pipe(res);
    });
  });
  await new Promise((resolve, reject) => {
    server.once('error', reject);
    server.listen(0, '127.0.0.1', resolve);
  });
  const { port } = server.address();
  return {
    base: 'http://127.0.0.1:' + port,
    close: () => new Promise((resolve) => { server.closeAllConnections?.(); server.close(() => resolve()); }),
  };
}
