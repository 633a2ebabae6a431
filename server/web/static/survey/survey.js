// The tablet survey (the report's Figure 2): one face at a time, a smile-quality rating on
// the configured scale and an emotional-intent choice. Ratings go into an outbox kept in
// localStorage first and are posted from there, so none is lost to a network failure or a
// reload; the server makes replays idempotent by the client-made response id.
//
// API used:
//   GET  /v1/survey/config                  → {"quality":{"min","max"},"intents":[...]}
//                                            (optional; defaults 1..7 and the 8 intents)
//   GET  /v1/survey/next?participant_id=ID  → 200 {"face":{"id","features":{...}}}; when
//                                            nothing is left: 404 problem+json of type
//                                            urn:smiled:problem:survey-complete (or 204, or
//                                            {"face":null})
//   POST /v1/responses {"responses":[{id, face_id, participant_id, quality, intent, created_at,
//                                     shown_ms}]}
//   GET  /v1/render.svg?...                 → the face image
//
// A rating belongs to the face on screen: input is closed (choices cleared, buttons
// disabled, taps ignored) from a submit until the next face's image has loaded and been
// painted; only then is it open again, and that moment starts the face's `shown_ms`.
'use strict';

(function () {
  const S = window.Smiled;
  const PARTICIPANT_KEY = 'smiled.survey.participant_id';
  const OUTBOX_KEY = 'smiled.survey.outbox.v1';
  const REJECTED_KEY = 'smiled.survey.rejected.v1';
  const CONFIG_KEY = 'smiled.survey.config.v1';
  const COUNT_KEY = 'smiled.survey.rated.';
  const BATCH = 100;
  const MAX_SHOWN_MS = 86400000;  // the contract's maximum for shown_ms (a day)
  const DEFAULT_CONFIG = {
    quality: { min: 1, max: 7 },
    intents: ['happy', 'sad', 'angry', 'fearful', 'disgusted', 'surprised', 'neutral', 'other'],
  };

  const $ = (id) => document.getElementById(id);
  const state = {
    config: DEFAULT_CONFIG,
    participant: null,
    face: null,          // {id, features}: the face on screen, set only while input is open
    quality: null,
    intent: null,
    inputOpen: false,    // choices are taken only while the current face is displayed
    shownAt: 0,          // performance.now() when the current face was first painted
    faceSeq: 0,          // bumped whenever input closes: a stale image load is ignored
    flushing: false,
    retryMs: 1000,
    retryTimer: null,
    nextTimer: null,
    online: null,        // last known server reachability
    authError: false,    // the last failure was a 401/403
    lastError: '',
  };

  // ---- outbox ---------------------------------------------------------------------------
  function readList(key) {
    try {
      const v = JSON.parse(S.storage.getItem(key) || '[]');
      return Array.isArray(v) ? v : [];
    } catch (e) {
      return [];
    }
  }
  function writeList(key, list) { S.storage.setItem(key, JSON.stringify(list)); }
  function outbox() { return readList(OUTBOX_KEY); }

  function uuid() {
    if (window.crypto && typeof window.crypto.randomUUID === 'function') return window.crypto.randomUUID();
    // Insecure contexts (plain http on a LAN address) lack randomUUID: RFC 4122 v4 by hand.
    const b = new Uint8Array(16);
    window.crypto.getRandomValues(b);
    b[6] = (b[6] & 0x0f) | 0x40;
    b[8] = (b[8] & 0x3f) | 0x80;
    const h = Array.from(b, (x) => x.toString(16).padStart(2, '0')).join('');
    return h.slice(0, 8) + '-' + h.slice(8, 12) + '-' + h.slice(12, 16) + '-' + h.slice(16, 20) + '-' + h.slice(20);
  }

  function enqueue(response) {
    const list = outbox();
    list.push(response);
    writeList(OUTBOX_KEY, list);
    updateStatus();
  }

  function removeFromOutbox(ids) {
    const gone = new Set(ids);
    writeList(OUTBOX_KEY, outbox().filter((r) => !gone.has(r.id)));
  }

  function scheduleRetry() {
    if (state.retryTimer) return;
    const wait = state.retryMs;
    state.retryMs = Math.min(state.retryMs * 2, 10000);
    state.retryTimer = setTimeout(() => {
      state.retryTimer = null;
      flush();
    }, wait);
  }

  // Items named by a 422's errors[].path ("responses[3].quality") cannot ever succeed: move
  // them aside (kept in localStorage, never silently dropped) so the rest can go through.
  function setAsideRejected(batch, problem) {
    const bad = new Set();
    for (const e of (problem && problem.errors) || []) {
      const m = /^\/?responses[\[\/](\d+)/.exec(e.path || '');
      if (m) bad.add(Number(m[1]));
    }
    if (bad.size === 0) return false;
    const rejected = readList(REJECTED_KEY);
    const ids = [];
    batch.forEach((r, i) => {
      if (bad.has(i)) {
        rejected.push({ response: r, problem: problem, at: new Date().toISOString() });
        ids.push(r.id);
      }
    });
    writeList(REJECTED_KEY, rejected);
    removeFromOutbox(ids);
    return true;
  }

  // Posts the outbox in batches until it is empty or the server cannot be reached.
  async function flush() {
    if (state.flushing) return;
    state.flushing = true;
    try {
      for (;;) {
        const batch = outbox().slice(0, BATCH);
        if (batch.length === 0) break;
        try {
          await S.api('/v1/responses', { method: 'POST', json: { responses: batch } });
          removeFromOutbox(batch.map((r) => r.id));
          state.retryMs = 1000;
          state.authError = false;
          setOnline(true);
        } catch (e) {
          if (e.status === 422 && setAsideRejected(batch, e.problem)) continue;
          if (e.status === 409 && batch.length > 1) {
            // A conflicting replay somewhere in the batch: find it by sending one at a time.
            let progressed = false;
            for (const r of batch) {
              try {
                await S.api('/v1/responses', { method: 'POST', json: { responses: [r] } });
                removeFromOutbox([r.id]);
                progressed = true;
              } catch (e1) {
                if (e1.status === 409 || e1.status === 422) {
                  setAsideRejected([r], { errors: [{ path: 'responses[0]' }], detail: e1.message, status: e1.status });
                  progressed = true;
                } else {
                  throw e1;
                }
              }
            }
            if (progressed) continue;
          }
          if (e.status === 409 || e.status === 422) {
            setAsideRejected(batch, { errors: batch.map((_, i) => ({ path: 'responses[' + i + ']' })), detail: e.message, status: e.status });
            continue;
          }
          // Network failure, 5xx, 401/403/413/429: keep everything and try again later.
          state.authError = e.status === 401 || e.status === 403;
          setOnline(false, e.message);
          scheduleRetry();
          break;
        }
      }
    } catch (e) {
      setOnline(false, e.message);
      scheduleRetry();
    } finally {
      state.flushing = false;
      updateStatus();
    }
  }

  // ---- status line ----------------------------------------------------------------------
  function setOnline(ok, why) {
    state.online = ok;
    state.lastError = ok ? '' : (why || 'server unreachable');
    updateStatus();
  }

  function updateStatus() {
    const queued = outbox().length;
    const q = $('queue-text');
    q.textContent = queued + ' queued';
    q.dataset.queued = String(queued);
    const rated = state.participant ? Number(S.storage.getItem(COUNT_KEY + state.participant) || 0) : 0;
    const dot = $('status-dot');
    let text;
    if (state.online === false && state.authError) {
      dot.className = 'dot bad';
      text = 'Not authorised to send ratings (open the page with ?token=…) — ratings are kept on this tablet';
    } else if (state.online === false) {
      dot.className = 'dot bad';
      text = 'Offline — ratings are kept on this tablet and sent when the server is back';
    } else if (queued > 0) {
      dot.className = 'dot warn';
      text = 'Sending…';
    } else if (state.online === true) {
      dot.className = 'dot ok';
      text = 'Connected · all ratings sent';
    } else {
      dot.className = 'dot';
      text = 'Connecting…';
    }
    if (state.participant) text += ' · ' + rated + ' rated on this tablet';
    $('status-text').textContent = text;
    $('retry-now').classList.toggle('hidden', !(state.online === false || queued > 0));
  }

  // ---- config ---------------------------------------------------------------------------
  function validConfig(c) {
    if (!c || !c.quality) return null;
    const min = Number(c.quality.min);
    const max = Number(c.quality.max);
    if (!Number.isInteger(min) || !Number.isInteger(max) || max <= min || max - min > 20) return null;
    const intents = Array.isArray(c.intents) && c.intents.length > 0
      ? c.intents.filter((s) => typeof s === 'string' && s.length > 0) : DEFAULT_CONFIG.intents;
    return { quality: { min: min, max: max, labels: c.quality.labels || null }, intents: intents };
  }

  async function loadConfig() {
    try {
      const cached = validConfig(JSON.parse(S.storage.getItem(CONFIG_KEY) || 'null'));
      if (cached) state.config = cached;
    } catch (e) { /* ignore a damaged cache */ }
    try {
      const res = await S.api('/v1/survey/config');
      const c = validConfig(res.body);
      if (c) {
        state.config = c;
        S.storage.setItem(CONFIG_KEY, JSON.stringify(c));
      }
    } catch (e) {
      // No config endpoint (or offline): the defaults of DESIGN §6 / the cached config.
    }
  }

  function buildQuestions() {
    const { min, max, labels } = state.config.quality;
    const scale = $('quality-buttons');
    scale.textContent = '';
    scale.style.setProperty('--n', String(max - min + 1));
    for (let v = min; v <= max; v++) {
      const b = S.el('button', { type: 'button', role: 'radio', 'aria-checked': 'false', 'data-quality': v }, [String(v)]);
      b.addEventListener('click', () => { if (state.inputOpen) { state.quality = v; syncChoices(); } });
      scale.appendChild(b);
    }
    if (labels && labels.min) $('quality-min-label').textContent = labels.min;
    if (labels && labels.max) $('quality-max-label').textContent = labels.max;
    const intents = $('intent-buttons');
    intents.textContent = '';
    for (const name of state.config.intents) {
      const b = S.el('button', { type: 'button', role: 'radio', 'aria-checked': 'false', 'data-intent': name }, [name]);
      b.addEventListener('click', () => { if (state.inputOpen) { state.intent = name; syncChoices(); } });
      intents.appendChild(b);
    }
  }

  function syncChoices() {
    for (const b of $('quality-buttons').children) {
      b.setAttribute('aria-checked', String(Number(b.dataset.quality) === state.quality));
      b.disabled = !state.inputOpen;
    }
    for (const b of $('intent-buttons').children) {
      b.setAttribute('aria-checked', String(b.dataset.intent === state.intent));
      b.disabled = !state.inputOpen;
    }
    $('rating-form').dataset.input = state.inputOpen ? 'open' : 'closed';
    $('submit-rating').disabled = !ready();
  }

  function ready() {
    return state.inputOpen && state.face !== null && state.quality !== null && state.intent !== null;
  }

  // ---- participant ----------------------------------------------------------------------
  const ID_RE = /^[A-Za-z0-9._-]{1,64}$/;

  function show(view) {
    for (const v of ['participant-view', 'rating-view', 'done-view']) $(v).classList.toggle('hidden', v !== view);
    $('who').classList.toggle('hidden', view === 'participant-view' || !state.participant);
  }

  function setParticipant(id) {
    state.participant = id;
    S.storage.setItem(PARTICIPANT_KEY, id);
    $('who-id').textContent = id;
    show('rating-view');
    updateStatus();
    loadNext();
  }

  function askParticipant() {
    clearTimeout(state.nextTimer);
    closeInput();
    $('participant-input').value = '';
    $('participant-error').classList.add('hidden');
    show('participant-view');
    $('participant-input').focus();
  }

  // ---- faces ----------------------------------------------------------------------------
  // No face on screen: nothing selected, no input taken, the old image hidden.
  function closeInput() {
    state.faceSeq++;
    state.inputOpen = false;
    state.face = null;
    state.quality = null;
    state.intent = null;
    const img = $('face-image');
    delete img.dataset.faceId;
    img.closest('.face-frame').classList.add('pending');
    syncChoices();
  }

  // The face is on screen: input opens, with nothing selected, and its shown time starts.
  function openInput(face) {
    state.face = face;
    state.quality = null;
    state.intent = null;
    state.inputOpen = true;
    state.shownAt = performance.now();
    syncChoices();
  }

  function shownMs() {
    return Math.min(MAX_SHOWN_MS, Math.max(0, Math.round(performance.now() - state.shownAt)));
  }

  function waitForFace(message) {
    $('face-waiting').textContent = message;
    $('face-waiting').classList.remove('hidden');
    clearTimeout(state.nextTimer);
    state.nextTimer = setTimeout(loadNext, Math.min(state.retryMs, 5000));
  }

  async function loadNext() {
    clearTimeout(state.nextTimer);
    if (!state.participant) return;
    closeInput();
    // Send what is queued first, so the server does not offer a face already rated here.
    if (outbox().length > 0) await flush();
    let res;
    try {
      res = await S.api('/v1/survey/next?participant_id=' + encodeURIComponent(state.participant));
    } catch (e) {
      if (e.status === 404 && e.problem && e.problem.type === 'urn:smiled:problem:survey-complete') {
        if (outbox().length === 0) setOnline(true);
        show('done-view');
        return;
      }
      if (e.status === 0 || e.status >= 500 || e.status === 429) setOnline(false, e.message);
      waitForFace(e.status === 0 ? 'Cannot reach the server — retrying…' : 'The server answered ' + e.message + ' — retrying…');
      return;
    }
    if (outbox().length === 0) setOnline(true);
    const face = res.status === 204 || !res.body ? null : res.body.face;
    if (!face) {
      show('done-view');
      return;
    }
    const pending = outbox().some((r) => r.face_id === face.id && r.participant_id === state.participant);
    if (pending) {
      waitForFace('Sending your last rating…');
      return;
    }
    showFace(face);
  }

  // Loads the face's image; input opens once it is painted (two animation frames after the
  // load: the first runs before the paint that shows it).
  function showFace(face) {
    closeInput();
    const seq = state.faceSeq;
    const img = $('face-image');
    const url = face.features
      ? S.renderUrl(face.features, { size: 360 })
      : '/v1/faces/' + encodeURIComponent(face.id) + '.svg?size=360';
    img.onload = () => {
      if (seq !== state.faceSeq) return;
      img.dataset.faceId = face.id;
      img.closest('.face-frame').classList.remove('pending');
      $('face-waiting').classList.add('hidden');
      requestAnimationFrame(() => requestAnimationFrame(() => {
        if (seq === state.faceSeq) openInput(face);
      }));
    };
    img.onerror = () => {
      if (seq === state.faceSeq) waitForFace('Could not load the face image — retrying…');
    };
    img.removeAttribute('src');  // the same URL again must load (and fire onload) again
    img.src = url;
    $('face-caption').textContent = 'Face ' + face.id;
    show('rating-view');
  }

  function submitRating(ev) {
    ev.preventDefault();
    if (!ready()) return;
    const response = {
      id: uuid(),
      face_id: state.face.id,
      participant_id: state.participant,
      quality: state.quality,
      intent: state.intent,
      created_at: new Date().toISOString().replace(/\.\d{3}Z$/, 'Z'),
      shown_ms: shownMs(),
    };
    enqueue(response);
    const countKey = COUNT_KEY + state.participant;
    S.storage.setItem(countKey, String(Number(S.storage.getItem(countKey) || 0) + 1));
    $('face-waiting').textContent = 'Loading the next face…';
    $('face-waiting').classList.remove('hidden');
    closeInput();
    flush().then(loadNext);
  }

  // ---- wiring ---------------------------------------------------------------------------
  async function main() {
    $('participant-form').addEventListener('submit', (ev) => {
      ev.preventDefault();
      const id = $('participant-input').value.trim();
      if (!ID_RE.test(id)) {
        $('participant-error').textContent = 'Use 1–64 letters, digits, ".", "_" or "-".';
        $('participant-error').classList.remove('hidden');
        return;
      }
      setParticipant(id);
    });
    $('participant-anonymous').addEventListener('click', () => setParticipant('anon-' + uuid().slice(0, 13)));
    $('change-participant').addEventListener('click', askParticipant);
    $('next-participant').addEventListener('click', askParticipant);
    $('check-again').addEventListener('click', () => { show('rating-view'); loadNext(); });
    $('rating-form').addEventListener('submit', submitRating);
    $('retry-now').addEventListener('click', () => {
      state.retryMs = 1000;
      clearTimeout(state.retryTimer);
      state.retryTimer = null;
      flush().then(() => { if (!state.face && state.participant) loadNext(); });
    });
    window.addEventListener('online', () => { state.retryMs = 1000; flush(); });
    document.addEventListener('visibilitychange', () => { if (!document.hidden) flush(); });

    updateStatus();
    await loadConfig();
    buildQuestions();
    const url = new URL(window.location.href);
    const fromUrl = url.searchParams.get('participant_id');
    const stored = S.storage.getItem(PARTICIPANT_KEY);
    if (fromUrl && ID_RE.test(fromUrl)) setParticipant(fromUrl);
    else if (stored && ID_RE.test(stored)) setParticipant(stored);
    else askParticipant();
    flush();
  }

  main();
})();
