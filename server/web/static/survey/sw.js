// The survey's service worker (issue 18): keeps the app shell (the page, its script and
// styles, and the shared ones under /common/) so that a tablet reloads the survey without
// the server. Served as /survey/sw.js, so its scope is /survey/.
//
// Strategy: network first for the shell (the server's files are always revalidated, so a
// new release is picked up as soon as the server answers), the cached copy when the
// network fails or takes longer than NETWORK_TIMEOUT_MS. Everything else (the API, the
// face drawings) is not touched: the page keeps its own queue of faces and ratings in
// localStorage, and the API must never be answered from a cache.
'use strict';

const CACHE = 'smiled-survey-shell-v1';
const SHELL = ['./', './survey.css', './survey.js', '../common/base.css', '../common/smiled.js'];
const NETWORK_TIMEOUT_MS = 4000;

const scopeUrl = new URL(self.registration.scope);
const shellUrls = new Set(SHELL.map((p) => new URL(p, scopeUrl).href));
const indexUrl = new URL('./', scopeUrl).href;

self.addEventListener('install', (event) => {
  event.waitUntil(caches.open(CACHE).then((c) => c.addAll(SHELL)).then(() => self.skipWaiting()));
});

self.addEventListener('activate', (event) => {
  event.waitUntil(caches.keys()
    .then((keys) => Promise.all(keys.filter((k) => k.startsWith('smiled-survey-') && k !== CACHE).map((k) => caches.delete(k))))
    .then(() => self.clients.claim()));
});

// The shell entry a request stands for: the page itself for a navigation within the scope
// (whatever its query: ?participant_id=...), the asset for one of the shell's files.
function shellKey(request) {
  if (request.method !== 'GET') return null;
  const url = new URL(request.url);
  if (url.origin !== scopeUrl.origin) return null;
  const bare = url.origin + url.pathname;
  if (request.mode === 'navigate') {
    return bare === indexUrl || bare === indexUrl + 'index.html' ? indexUrl : null;
  }
  return shellUrls.has(bare) ? bare : null;
}

function withTimeout(promise, ms) {
  return new Promise((resolve, reject) => {
    const timer = setTimeout(() => reject(new Error('network timeout')), ms);
    promise.then((v) => { clearTimeout(timer); resolve(v); }, (e) => { clearTimeout(timer); reject(e); });
  });
}

async function networkFirst(request, key) {
  const cache = await caches.open(CACHE);
  try {
    const response = await withTimeout(fetch(request), NETWORK_TIMEOUT_MS);
    if (response.ok) await cache.put(key, response.clone());
    return response;
  } catch (e) {
    const cached = await cache.match(key);
    if (cached) return cached;
    throw e;
  }
}

self.addEventListener('fetch', (event) => {
  const key = shellKey(event.request);
  if (key) event.respondWith(networkFirst(event.request, key));
});
