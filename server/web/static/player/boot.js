// The player's module (player.js) imports three.js from /vendor/three/, which a server built
// without it (scripts/install-deps.sh not run) does not have: the module graph then fails to
// load, its script element gets an error event, and this plain script says why (the page
// would sit idle otherwise). Resource errors do not bubble: listened for while capturing.
(function () {
  'use strict';
  window.addEventListener('error', function (ev) {
    if (!ev.target || ev.target.id !== 'player-module') return;
    var s = document.getElementById('status');
    s.textContent = 'The player could not load three.js: this server was built without it ' +
      '(run scripts/install-deps.sh, then rebuild smiled).';
    s.classList.add('error');
    document.body.dataset.state = 'error';
  }, true);
})();
