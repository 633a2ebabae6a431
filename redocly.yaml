# Redocly CLI configuration for proto/openapi.json. It sits at the repository root because
# Redocly looks for redocly.yaml only in the current folder: `redocly lint
# proto/openapi.json` run from the root uses it. ctest openapi.redocly runs
# `redocly lint --config redocly.yaml proto/openapi.json` with the pinned CLI
# (tests/openapi/redocly/package-lock.json); any error or warning fails it. The recommended
# ruleset, with the plugin that knows `x-smiled-edge-responses`.
telemetry: off
extends:
  - recommended
plugins:
  - ./tests/openapi/redocly-smiled-plugin.mjs  # relative to this file
rules:
  # The web pages are served at /survey/, /dashboard/ and /player/ on purpose: each is a
  # directory whose HTML loads its assets by relative URL (`survey.css`,
  # `../common/base.css`), so the trailing slash is their canonical URL, and `/survey`,
  # `/dashboard`, `/player` answer 308 to it. The built-in rule cannot except a path, so it is
  # replaced by the same check for every other path.
  no-path-trailing-slash: off
  rule/no-path-trailing-slash-except-pages:
    subject:
      type: Paths
    message: 'A path should not have a trailing slash (only the web pages /survey/, /dashboard/ and /player/ do).'
    severity: error
    assertions:
      notPattern: '/^(?!\/(survey|dashboard|player)\/$).*\/$/'
  # `/survey`, `/dashboard` and `/player` exist only to redirect (308) to the pages above: they have no
  # 2xx by design. Every other operation must still have one.
  operation-2xx-response: off
  rule/operation-2xx-response-except-redirects:
    subject:
      type: Responses
    where:
      - subject:
          type: Operation
          property: operationId
        assertions:
          notPattern: '/^redirect(Survey|Dashboard|Player)$/'
    message: Operation must have at least one `2XX` response (only the page redirects have none).
    severity: warn
    assertions:
      requireAny: ['200', '201', '202', '203', '204', '205', '206', '2XX']
