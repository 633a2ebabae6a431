// The tablet survey (the report's Figure 2): one face at a time, a smile-quality rating on
// the configured scale and an emotional-intent choice. Ratings go into an outbox kept in
// localStorage first and are posted from there, so none is lost to a network failure or a
// reload; the server makes replays idempotent by the client-made response id.
//
// Offline (issue 18): the page keeps a queue of this participant's next faces with their
// drawings (localStorage), refilled from the server whenever it is reachable, so a tablet
// keeps rating without the server; a service worker (sw.js) keeps the page itself, so it
// reloads offline too. Faces rated on this tablet are remembered per participant and never
// offered again, even before the server has their ratings.
//
// API used:
//   GET  /v1/survey/config                  → {"quality":{"min","max"},"intents":[...],
//                                              "participant_id":{"pattern","max_length","rule"}}
//                                            (optional; defaults 1..7, the 8 intents and
//                                            the server's id rule of DESIGN §6)
//   GET  /v1/survey/next?participant_id=ID&count=N&tablet_id=T  (ingest token when the
//                                            server has tokens, as POST /v1/responses)
//                                          → 200 {"face":{...},"faces":[{"id","features"}...]};
//                                            when nothing is left: 404 problem+json of type
//                                            urn:smiled:problem:survey-complete, whose
//                                            "faces" is 0 on a server with no faces yet
//   POST /v1/responses {"responses":[{id, face_id, participant_id, quality, intent, created_at,
//                                     shown_ms}]}
//   GET  /v1/render.svg?...                 → the face image (fetched once per queued face)
//
// URL parameters: ?token= (an ingest token, kept by smiled.js and sent with every call;
// survey/next and POST /v1/responses need it on a server with tokens), ?participant_id=
// (checked against the server's rule: an invalid one is shown as an error, never replaced
// by the previous participant), ?prefetch=N (0..50, default 50: how many faces to keep
// queued; 0 asks the server for each face).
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
  const QUEUE_KEY = 'smiled.survey.faces.v1.';   // + participant: the prefetched faces
  const SEEN_KEY = 'smiled.survey.seen.v1.';     // + participant: faces rated on this tablet
  const TABLET_KEY = 'smiled.survey.tablet_id';  // this tablet's name for survey/next hand-outs
  const MAX_PREFETCH = 50;                        // the server's most for ?count=
  const MAX_SEEN = 5000;
  const BATCH = 100;
  const MAX_SHOWN_MS = 86400000;  // the contract's maximum for shown_ms (a day)
  // The server's participant id rule (ingest_routes.cpp), used until /v1/survey/config
  // has answered once.
  const DEFAULT_ID_RULE = {
    pattern: '^[A-Za-z0-9._:@-]{1,128}$',
    max_length: 128,
    rule: "1 to 128 characters: letters A-Z and a-z, digits, '.', '_', ':', '@' or '-'",
  };
  const DEFAULT_CONFIG = {
    quality: { min: 1, max: 7, labels: null },
    intents: ['happy', 'sad', 'angry', 'fearful', 'disgusted', 'surprised', 'neutral', 'other'],
    participant: DEFAULT_ID_RULE,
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
    flushing: null,      // the running flush (a promise), if any
    retryMs: 1000,
    retryTimer: null,
    nextTimer: null,
    queue: [],           // the prefetched faces {id, features, svg}; [0] is the one on screen
    refilling: null,     // the running refill (a promise), if any
    refillingFor: null,  // ... and the participant it is for
    prefetch: MAX_PREFETCH,
    imageUrl: null,      // the blob: URL of the face on screen
    focusFace: false,    // move focus to the face once it is shown (after a submit)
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

  // This tablet's id, made once: survey/next leases the faces it hands out to it, so another
  // tablet of the same participant is never handed them (issue 15), and this tablet asking
  // again gets its own faces again.
  function tabletId() {
    let id = S.storage.getItem(TABLET_KEY);
    if (!id || !/^[A-Za-z0-9._:@-]{1,128}$/.test(id)) {
      id = 'tab-' + uuid();
      S.storage.setItem(TABLET_KEY, id);
    }
    return id;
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
  // One flush at a time: a caller during a flush gets (and may await) the running one.
  function flush() {
    if (!state.flushing) state.flushing = flushOnce().finally(() => { state.flushing = null; });
    return state.flushing;
  }

  async function flushOnce() {
    let delivered = false;
    try {
      for (;;) {
        const batch = outbox().slice(0, BATCH);
        if (batch.length === 0) break;
        try {
          await S.api('/v1/responses', { method: 'POST', json: { responses: batch } });
          removeFromOutbox(batch.map((r) => r.id));
          state.retryMs = 1000;
          delivered = true;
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
      updateStatus();
    }
    // Back in touch with the server: top the face queue up.
    if (delivered && outbox().length === 0) maybeRefill();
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
      text = 'Not authorised (open the page with ?token=… with an ingest token) — ratings are kept on this tablet';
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
  // The id rule of a config, or null: a pattern that compiles, a positive max length, a
  // sentence to show.
  function validIdRule(p) {
    if (!p || typeof p.pattern !== 'string' || typeof p.rule !== 'string') return null;
    try {
      new RegExp(p.pattern);
    } catch (e) {
      return null;
    }
    const max = Number(p.max_length);
    if (!Number.isInteger(max) || max < 1) return null;
    return { pattern: p.pattern, max_length: max, rule: p.rule };
  }

  function validConfig(c) {
    if (!c || !c.quality) return null;
    const min = Number(c.quality.min);
    const max = Number(c.quality.max);
    if (!Number.isInteger(min) || !Number.isInteger(max) || max <= min || max - min > 20) return null;
    const intents = Array.isArray(c.intents) && c.intents.length > 0
      ? c.intents.filter((s) => typeof s === 'string' && s.length > 0) : DEFAULT_CONFIG.intents;
    const labels = c.quality.labels && typeof c.quality.labels === 'object' ? c.quality.labels : null;
    return {
      quality: { min: min, max: max, labels: labels },
      intents: intents,
      participant: validIdRule(c.participant_id) || (c.participant ? validIdRule(c.participant) : null) || DEFAULT_ID_RULE,
    };
  }

  async function loadConfig() {
    try {
      const cached = validConfig(JSON.parse(S.storage.getItem(CONFIG_KEY) || 'null'));
      if (cached) state.config = cached;
    } catch (e) { /* ignore a damaged cache */ }
    try {
      const res = await S.api('/v1/survey/config', { retries: 1 });
      if (outbox().length === 0) setOnline(true);
      const c = validConfig(res.body);
      if (c) {
        state.config = c;
        S.storage.setItem(CONFIG_KEY, JSON.stringify(Object.assign({}, c, { participant_id: c.participant })));
      }
    } catch (e) {
      // No config endpoint (or offline): the defaults of DESIGN §6 / the cached config.
      if (e.status === 0) setOnline(false, e.message);
    }
  }

  // The caption of score v: the config's labels by score ({"1": "poor"}) or by end
  // ({"min": "poor"}), else the page's end captions; null for a middle score.
  function scoreLabel(v) {
    const { min, max, labels } = state.config.quality;
    if (labels && typeof labels[String(v)] === 'string') return labels[String(v)];
    if (v === min) return (labels && labels.min) || 'poor';
    if (v === max) return (labels && labels.max) || 'excellent';
    return null;
  }

  // A radio group of buttons with a roving tabindex: Tab enters at the checked (or first)
  // button, the arrow keys (and Home/End) move and choose, as WAI-ARIA's radio group.
  function radioButtons(container, items, choose) {
    container.textContent = '';
    const buttons = items.map((item) => {
      const b = S.el('button', Object.assign({ type: 'button', role: 'radio', 'aria-checked': 'false', tabindex: '-1' }, item.attrs), [item.text]);
      if (item.label) b.setAttribute('aria-label', item.label);
      b.addEventListener('click', () => { if (state.inputOpen) choose(item.value); });
      container.appendChild(b);
      return b;
    });
    container.addEventListener('keydown', (ev) => {
      const i = buttons.indexOf(document.activeElement);
      if (i < 0 || !state.inputOpen) return;
      const prev = ev.key === 'ArrowLeft' || ev.key === 'ArrowUp';
      const next = ev.key === 'ArrowRight' || ev.key === 'ArrowDown';
      let j = -1;
      if (prev) j = (i - 1 + buttons.length) % buttons.length;
      else if (next) j = (i + 1) % buttons.length;
      else if (ev.key === 'Home') j = 0;
      else if (ev.key === 'End') j = buttons.length - 1;
      if (j < 0) return;
      ev.preventDefault();
      choose(items[j].value);
      buttons[j].focus();
    });
  }

  function buildQuestions() {
    const { min, max } = state.config.quality;
    const scale = $('quality-buttons');
    scale.style.setProperty('--n', String(max - min + 1));
    const scores = [];
    for (let v = min; v <= max; v++) {
      const label = scoreLabel(v);
      scores.push({ value: v, text: String(v), label: label ? v + ', ' + label : String(v), attrs: { 'data-quality': v } });
    }
    radioButtons(scale, scores, (v) => { state.quality = v; syncChoices(); });
    $('quality-min-label').textContent = scoreLabel(min);
    $('quality-max-label').textContent = scoreLabel(max);
    const intents = state.config.intents.map((name) => ({ value: name, text: name, attrs: { 'data-intent': name } }));
    radioButtons($('intent-buttons'), intents, (name) => { state.intent = name; syncChoices(); });
  }

  // Checked state, the roving tab stop (the checked button, else the first) and enabled.
  function syncGroup(container, isChecked) {
    const buttons = Array.from(container.children);
    const checked = buttons.findIndex(isChecked);
    buttons.forEach((b, i) => {
      b.setAttribute('aria-checked', String(i === checked));
      b.tabIndex = i === (checked < 0 ? 0 : checked) ? 0 : -1;
      b.disabled = !state.inputOpen;
    });
  }

  function syncChoices() {
    syncGroup($('quality-buttons'), (b) => Number(b.dataset.quality) === state.quality);
    syncGroup($('intent-buttons'), (b) => b.dataset.intent === state.intent);
    $('rating-form').dataset.input = state.inputOpen ? 'open' : 'closed';
    $('submit-rating').disabled = !ready();
  }

  function ready() {
    return state.inputOpen && state.face !== null && state.quality !== null && state.intent !== null;
  }

  // ---- participant ----------------------------------------------------------------------
  // Why `id` (already trimmed) is not a valid participant id, or '' when it is.
  function idProblem(id) {
    const rule = state.config.participant;
    if (id === '') return 'Type a participant id, or continue anonymously.';
    if (id.length > rule.max_length) {
      return 'That id has ' + id.length + ' characters; at most ' + rule.max_length + ' are allowed.';
    }
    if (new RegExp(rule.pattern).test(id)) return '';
    const single = new RegExp(rule.pattern.replace(/\{\d+,\d+\}(\$?)$/, '$1').replace(/\+(\$?)$/, '$1'));
    const bad = Array.from(new Set(Array.from(id).filter((ch) => !single.test(ch))));
    const shown = bad.slice(0, 5).map((ch) => (ch === ' ' ? 'space' : '"' + ch + '"')).join(', ');
    return (shown ? 'Not allowed in an id: ' + shown + '. ' : 'That id is not valid. ') +
      'A participant id is ' + rule.rule + '.';
  }

  function show(view) {
    for (const v of ['participant-view', 'rating-view', 'done-view']) $(v).classList.toggle('hidden', v !== view);
    $('who').classList.toggle('hidden', view === 'participant-view' || !state.participant);
  }

  function setParticipant(id) {
    state.participant = id;
    S.storage.setItem(PARTICIPANT_KEY, id);
    forgetOtherParticipants(id);
    state.queue = readList(QUEUE_KEY + id).filter((f) => f && typeof f.id === 'string' && f.features);
    $('who-id').textContent = id;
    $('who-id').title = id;
    // A link's id is replaced by the one now rating, so a reload keeps this participant.
    const url = new URL(window.location.href);
    if (url.searchParams.has('participant_id') && url.searchParams.get('participant_id') !== id) {
      url.searchParams.set('participant_id', id);
      window.history.replaceState(null, '', url.pathname + url.search + url.hash);
    }
    show('rating-view');
    updateStatus();
    loadNext();
  }

  // A tablet keeps the queue and the rated-face list of its current participant only.
  function forgetOtherParticipants(id) {
    const stale = [];
    try {
      for (let i = 0; i < window.localStorage.length; i++) {
        const k = window.localStorage.key(i);
        if ((k.startsWith(QUEUE_KEY) && k !== QUEUE_KEY + id) || (k.startsWith(SEEN_KEY) && k !== SEEN_KEY + id)) stale.push(k);
      }
    } catch (e) { /* no localStorage: the page keeps its lists in memory */ }
    for (const k of stale) S.storage.removeItem(k);
  }

  // Shows the participant form; `error` (with the rejected `value`) explains why.
  function askParticipant(error, value) {
    clearTimeout(state.nextTimer);
    closeInput();
    state.participant = null;
    const input = $('participant-input');
    input.value = value || '';
    showIdError(error || '');
    show('participant-view');
    input.focus();
  }

  function showIdError(message) {
    const e = $('participant-error');
    e.textContent = message;
    e.classList.toggle('hidden', !message);
    $('participant-input').setAttribute('aria-invalid', message ? 'true' : 'false');
  }

  // ---- the face queue -------------------------------------------------------------------
  function seen() { return new Set(readList(SEEN_KEY + state.participant)); }

  function markSeen(faceId) {
    const list = readList(SEEN_KEY + state.participant);
    if (!list.includes(faceId)) list.push(faceId);
    writeList(SEEN_KEY + state.participant, list.slice(-MAX_SEEN));
  }

  // Faces this participant has rated here (sent or not): never offered again.
  function ratedHere() {
    const ids = seen();
    for (const r of outbox()) if (r.participant_id === state.participant) ids.add(r.face_id);
    return ids;
  }

  function saveQueue() {
    if (!state.participant) return;
    try {
      writeList(QUEUE_KEY + state.participant, state.queue);
    } catch (e) {
      // Storage full: keep the faces without their drawings (they load from the server).
      writeList(QUEUE_KEY + state.participant, state.queue.map((f) => ({ id: f.id, features: f.features })));
    }
  }

  function imageUrlOf(face) {
    return S.renderUrl(face.features, { size: 360 });
  }

  // Asks the server for this participant's next faces and makes them the queue (the face
  // on screen stays first), then fetches the drawings it lacks. Resolves to {kind: 'ok'},
  // {kind: 'complete', empty} or {kind: 'error', message}. One refill at a time.
  function refill() {
    const participant = state.participant;
    if (state.refilling && state.refillingFor === participant) return state.refilling;
    const run = (state.refilling || Promise.resolve()).catch(() => {}).then(() => refillOnce(participant));
    state.refilling = run;
    state.refillingFor = participant;
    run.finally(() => { if (state.refilling === run) state.refilling = null; });
    return run;
  }

  async function refillOnce(participant) {
    if (state.participant !== participant) return { kind: 'stale' };
    // Send what is queued first, so the server does not offer a face already rated here.
    if (outbox().length > 0) await flush();
    const count = Math.max(1, state.prefetch);
    let res;
    try {
      res = await S.api('/v1/survey/next?participant_id=' + encodeURIComponent(participant) + '&count=' + count +
        '&tablet_id=' + encodeURIComponent(tabletId()));
    } catch (e) {
      if (state.participant !== participant) return { kind: 'stale' };
      if (e.status === 404 && e.problem && e.problem.type === 'urn:smiled:problem:survey-complete') {
        if (outbox().length === 0) setOnline(true);
        state.queue = state.queue.filter((f) => state.face && f.id === state.face.id);
        saveQueue();
        const rated = Number(S.storage.getItem(COUNT_KEY + participant) || 0);
        const empty = typeof e.problem.faces === 'number' ? e.problem.faces === 0 : rated === 0;
        return { kind: 'complete', empty: empty };
      }
      if (e.status === 401 || e.status === 403) {
        // With tokens configured survey/next needs the ingest token, as POST /v1/responses.
        state.authError = true;
        setOnline(false, e.message);
        return { kind: 'error', message: 'Not authorised to ask for faces: open the page with ?token=… (an ingest token) — retrying…' };
      }
      if (e.status === 0 || e.status >= 500 || e.status === 429) setOnline(false, e.message);
      return { kind: 'error', message: e.status === 0 ? 'Cannot reach the server — retrying…' : 'The server answered ' + e.message + ' — retrying…' };
    }
    if (state.participant !== participant) return { kind: 'stale' };
    state.authError = false;
    if (outbox().length === 0) setOnline(true);
    const body = res.status === 204 || !res.body ? {} : res.body;
    const offered = Array.isArray(body.faces) ? body.faces : (body.face ? [body.face] : []);
    const done = ratedHere();
    const known = new Map(state.queue.map((f) => [f.id, f]));
    const onScreen = state.face && state.queue.length > 0 && state.queue[0].id === state.face.id ? [state.queue[0]] : [];
    const fresh = offered
      .filter((f) => f && typeof f.id === 'string' && f.features && !done.has(f.id) && !onScreen.some((o) => o.id === f.id))
      .map((f) => ({ id: f.id, features: f.features, svg: known.has(f.id) ? known.get(f.id).svg : undefined }));
    state.queue = onScreen.concat(fresh);
    saveQueue();
    if (state.prefetch > 0) fetchDrawings(participant);
    if (state.queue.length > 0) return { kind: 'ok' };
    // Every face offered was rated here: all are, unless the server may have more.
    if (offered.length < count) return { kind: 'complete', empty: false };
    return { kind: 'error', message: 'Sending your last ratings…' };
  }

  // Fetches the SVG of every queued face that lacks it (a few at a time), saving as it goes.
  async function fetchDrawings(participant) {
    const missing = state.queue.filter((f) => !f.svg);
    const one = async (face) => {
      try {
        const r = await fetch(imageUrlOf(face), { credentials: 'same-origin' });
        if (!r.ok) return;
        const text = await r.text();
        if (state.participant !== participant) return;
        face.svg = text;
      } catch (e) { /* offline: this face loads from the server when shown */ }
    };
    for (let i = 0; i < missing.length; i += 4) {
      await Promise.all(missing.slice(i, i + 4).map(one));
      if (state.participant !== participant) return;
      saveQueue();
    }
  }

  // Tops the queue up in the background when it runs low and the server may be there.
  function maybeRefill() {
    if (!state.participant || state.refilling || state.prefetch === 0) return;
    const waiting = state.queue.length - (state.face ? 1 : 0);
    if (waiting < Math.ceil(state.prefetch / 2)) refill();
  }

  // The next face to show: the queue's first that has not been rated here.
  function queueHead() {
    const done = ratedHere();
    const before = state.queue.length;
    state.queue = state.queue.filter((f) => !done.has(f.id));
    if (state.queue.length !== before) saveQueue();
    return state.queue[0] || null;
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
    if (state.focusFace) {
      state.focusFace = false;
      $('face-image').focus();
    }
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

  function showDone(empty) {
    $('done-title').textContent = empty ? 'Nothing to rate yet' : 'Thank you!';
    $('done-text').textContent = empty
      ? 'There are no faces on the server yet. Ask the researcher to add some, then check again.'
      : 'You have rated every face we have for now.';
    show('done-view');
    $('done-title').focus();
  }

  async function loadNext() {
    clearTimeout(state.nextTimer);
    if (!state.participant) return;
    closeInput();
    const participant = state.participant;
    let face = state.prefetch > 0 ? queueHead() : null;
    if (!face) {
      if (state.prefetch === 0) state.queue = [];
      const r = await refill();
      if (state.participant !== participant || r.kind === 'stale') return;
      face = queueHead();
      if (!face) {
        if (r.kind === 'complete') showDone(r.empty);
        else waitForFace(r.message || 'Waiting for the next face…');
        return;
      }
    }
    showFace(face);
    maybeRefill();
  }

  // Shows the face's image (its stored drawing, else from the server); input opens once it
  // is painted (two animation frames after the load: the first runs before the paint).
  function showFace(face) {
    closeInput();
    const seq = state.faceSeq;
    const img = $('face-image');
    if (state.imageUrl) URL.revokeObjectURL(state.imageUrl);
    state.imageUrl = face.svg ? URL.createObjectURL(new Blob([face.svg], { type: 'image/svg+xml' })) : null;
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
      if (seq !== state.faceSeq) return;
      if (face.svg) {
        face.svg = undefined;  // a damaged drawing: load it from the server instead
        showFace(face);
        return;
      }
      // Offline with this face's drawing not fetched yet: rate one that has it meanwhile.
      if (state.queue.some((f) => f.svg && f.id !== face.id)) {
        state.queue = state.queue.filter((f) => f.id !== face.id).concat([face]);
        saveQueue();
        loadNext();
        return;
      }
      waitForFace('Could not load the face image — retrying…');
    };
    img.removeAttribute('src');  // the same URL again must load (and fire onload) again
    img.alt = 'Face ' + face.id + ', to rate';
    img.src = state.imageUrl || imageUrlOf(face);
    $('face-caption').textContent = 'Face ' + face.id;
    show('rating-view');
    // The new face is at the top of the screen, whatever was scrolled before.
    window.scrollTo(0, 0);
    $('main').scrollTop = 0;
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
    markSeen(response.face_id);
    state.queue = state.queue.filter((f) => f.id !== response.face_id);
    saveQueue();
    const countKey = COUNT_KEY + state.participant;
    S.storage.setItem(countKey, String(Number(S.storage.getItem(countKey) || 0) + 1));
    $('face-waiting').textContent = 'Loading the next face…';
    $('face-waiting').classList.remove('hidden');
    closeInput();
    state.focusFace = true;
    flush();
    loadNext();
  }

  // ---- wiring ---------------------------------------------------------------------------
  function startFromUrl() {
    const url = new URL(window.location.href);
    const prefetch = Number.parseInt(url.searchParams.get('prefetch') || '', 10);
    if (Number.isInteger(prefetch) && prefetch >= 0) state.prefetch = Math.min(prefetch, MAX_PREFETCH);
    const fromUrl = url.searchParams.get('participant_id');
    const stored = S.storage.getItem(PARTICIPANT_KEY);
    if (fromUrl !== null) {
      // An id in the link is used only when valid; else the page says why and asks.
      const id = fromUrl.trim();
      const problem = idProblem(id);
      if (problem) askParticipant('The link\u2019s participant id is not valid. ' + problem, fromUrl);
      else setParticipant(id);
    } else if (stored && !idProblem(stored)) {
      setParticipant(stored);
    } else {
      askParticipant();
    }
  }

  function registerServiceWorker() {
    if (!('serviceWorker' in navigator)) return;  // e.g. plain http on a LAN address
    navigator.serviceWorker.register('sw.js').catch(() => { /* the page works without it */ });
  }

  async function main() {
    $('participant-form').addEventListener('submit', (ev) => {
      ev.preventDefault();
      const id = $('participant-input').value.trim();
      const problem = idProblem(id);
      if (problem) {
        showIdError(problem);
        $('participant-input').focus();
        return;
      }
      showIdError('');
      setParticipant(id);
    });
    $('participant-input').addEventListener('input', () => showIdError(''));
    $('participant-anonymous').addEventListener('click', () => setParticipant('anon-' + uuid().slice(0, 13)));
    $('change-participant').addEventListener('click', () => askParticipant());
    $('next-participant').addEventListener('click', () => askParticipant());
    $('check-again').addEventListener('click', () => { show('rating-view'); loadNext(); });
    $('rating-form').addEventListener('submit', submitRating);
    $('retry-now').addEventListener('click', () => {
      state.retryMs = 1000;
      clearTimeout(state.retryTimer);
      state.retryTimer = null;
      flush().then(() => { if (!state.face && state.participant && $('done-view').classList.contains('hidden')) loadNext(); });
    });
    window.addEventListener('online', () => { state.retryMs = 1000; flush(); });
    document.addEventListener('visibilitychange', () => { if (!document.hidden) flush(); });

    registerServiceWorker();
    updateStatus();
    await loadConfig();
    buildQuestions();
    startFromUrl();
    flush();
  }

  main();
})();
