#!/usr/bin/python3
r"""check_openapi.py — checks smiled's OpenAPI 3.1 document and real responses against it.

Needs only the Python standard library and python3-jsonschema (Debian 12: 4.10.3, which has
Draft 2020-12). Run it with /usr/bin/python3.

Usage
-----
  check_openapi.py structure OPENAPI
      Structural validation of the document: the OpenAPI 3.1 object model (allowed and
      required fields of every object, response-code keys, parameter rules, path templates
      vs path parameters), every $ref resolves locally, every schema is a valid JSON Schema
      2020-12 schema (Draft202012Validator.check_schema; regex patterns compile; `required`
      names exist), every example validates against its schema, operationIds are unique, and
      smiled's conventions: every operation documents its errors as application/problem+json
      `Problem` (500 and 503 always; 401/403 when a role is needed; 400/411/413/415/422 when
      it takes a body; 404 when it has path parameters (except PUT); 422 for /v1/ query parameters),
      every response declares X-Request-Id, and `security` agrees with `x-smiled-role`.

  check_openapi.py routes OPENAPI [ROUTES|-]
      Compares the routes the server registers with the document's operations, both ways.
      ROUTES (a path, or "-"/absent for stdin) has one route a line:
          METHOD /path/{param} [ROLE]
      e.g. `GET /v1/rigs/{id}/smiles client` (as `smiled routes` prints them). Blank lines
      and lines starting with '#' are ignored. Parameter names do not have to match (only a
      note is printed); ROLE, when present, must equal the operation's x-smiled-role
      (none, client, ingest, admin).

  check_openapi.py validate OPENAPI CAPTURES... [--require-coverage]
      Validates captured responses. CAPTURES are files or directories (searched
      recursively for *.json and *.jsonl). A *.json file holds one capture object or an
      array of them; a *.jsonl file one capture a line. A capture is
          {"method": "GET", "path": "/v1/smiles?level=High", "status": 200,
           "content_type": "application/json", "body": <JSON value, or text>,
           "headers": {...}}                        (headers optional)
      The operation is found by method and path (the query string is ignored; literal path
      segments win over templates), then the response by status (exact, then 4XX-style,
      then default), then the media type (parameters such as charset ignored). JSON bodies
      (application/json, application/problem+json, *+json) are validated against the
      schema, reporting each failure with its JSON path ($.points[2].dental_show); a string
      body of a JSON media type is parsed first. image/svg+xml bodies must parse as XML with
      an <svg> root. A method the path lacks must be a 405 Problem; a path the document lacks
      must be a 404 Problem. When `headers` is given, X-Request-Id and every required
      response header must be present. --require-coverage also fails if some operation has
      no captured 2xx response.

  check_openapi.py selftest [OPENAPI]
      Runs the checks above on built-in samples (DESIGN §6 examples) and deliberately broken
      documents, captures and route lists, and fails unless every good sample passes and
      every broken one is caught. OPENAPI defaults to proto/openapi.json next to this repo.

Writing captures from an integration script (curl + jq, both Debian): keep the body as raw
text; the validator parses it according to the content type.
    code_ct=$(curl -s -o "$tmp/body" -w '%{http_code} %{content_type}' "$BASE/v1/smiles?level=High")
    jq -n --arg m GET --arg p "/v1/smiles?level=High" --argjson s "${code_ct%% *}" \
          --arg ct "${code_ct#* }" --rawfile b "$tmp/body" \
          '{method:$m, path:$p, status:$s, content_type:$ct, body:$b}' > "$CAPTURES/smiles-1.json"

Exit status: 0 all good, 1 check failures, 2 usage or input errors (unreadable file, bad JSON).

For CTest (from the source dir):
  /usr/bin/python3 tests/openapi/check_openapi.py selftest proto/openapi.json
  /usr/bin/python3 tests/openapi/check_openapi.py structure proto/openapi.json
  smiled routes | /usr/bin/python3 tests/openapi/check_openapi.py routes proto/openapi.json -
  /usr/bin/python3 tests/openapi/check_openapi.py validate proto/openapi.json CAPTURE_DIR
"""

import copy
import json
import os
import re
import sys
import tempfile
import warnings
import xml.etree.ElementTree as ET

# Newer jsonschema (>= 4.18, e.g. from pip) deprecates RefResolver but keeps it working.
warnings.simplefilter("ignore", DeprecationWarning)

try:
    import jsonschema
    from jsonschema import Draft202012Validator, FormatChecker, RefResolver
except ImportError:  # pragma: no cover
    sys.stderr.write("check_openapi.py: needs python3-jsonschema (Debian) for Draft 2020-12\n")
    sys.exit(2)

HTTP_METHODS = ("get", "put", "post", "delete", "options", "head", "patch", "trace")
ROLES = ("none", "client", "ingest", "admin")
DIALECT_2020_12 = "https://json-schema.org/draft/2020-12/schema"
PROBLEM_MEDIA = "application/problem+json"
PROBLEM_REF = "#/components/schemas/Problem"

# Fields each OpenAPI 3.1 object may have (specification extensions `x-...` always may).
ALLOWED = {
    "openapi": {"openapi", "info", "jsonSchemaDialect", "servers", "paths", "webhooks",
                "components", "security", "tags", "externalDocs"},
    "info": {"title", "summary", "description", "termsOfService", "contact", "license", "version"},
    "license": {"name", "identifier", "url"},
    "contact": {"name", "url", "email"},
    "server": {"url", "description", "variables"},
    "components": {"schemas", "responses", "parameters", "examples", "requestBodies", "headers",
                   "securitySchemes", "links", "callbacks", "pathItems"},
    "path-item": {"$ref", "summary", "description", "servers", "parameters"} | set(HTTP_METHODS),
    "operation": {"tags", "summary", "description", "externalDocs", "operationId", "parameters",
                  "requestBody", "responses", "callbacks", "deprecated", "security", "servers"},
    "parameter": {"name", "in", "description", "required", "deprecated", "allowEmptyValue",
                  "style", "explode", "allowReserved", "schema", "example", "examples", "content"},
    "request-body": {"description", "content", "required"},
    "media-type": {"schema", "example", "examples", "encoding"},
    "response": {"description", "headers", "content", "links"},
    "header": {"description", "required", "deprecated", "allowEmptyValue", "style", "explode",
               "allowReserved", "schema", "example", "examples", "content"},
    "example": {"summary", "description", "value", "externalValue"},
    "security-scheme": {"type", "description", "name", "in", "scheme", "bearerFormat", "flows",
                        "openIdConnectUrl"},
    "tag": {"name", "description", "externalDocs"},
    "reference": {"$ref", "summary", "description"},
}
STYLES = {"path": {"matrix", "label", "simple"}, "query": {"form", "spaceDelimited",
                                                           "pipeDelimited", "deepObject"},
          "header": {"simple"}, "cookie": {"form"}}
MEDIA_RE = re.compile(r"^[A-Za-z0-9!#$&^_.+*-]+/[A-Za-z0-9!#$&^_.+*-]+(\s*;.*)?$")
CODE_RE = re.compile(r"^[1-5](?:[0-9][0-9]|XX)$")
COMPONENT_NAME_RE = re.compile(r"^[a-zA-Z0-9._-]+$")
RFC3339_RE = re.compile(r"^\d{4}-(0[1-9]|1[0-2])-(0[1-9]|[12]\d|3[01])[Tt]([01]\d|2[0-3]):[0-5]\d:"
                        r"([0-5]\d|60)(\.\d+)?([Zz]|[+-]([01]\d|2[0-3]):[0-5]\d)$")
TEMPLATE_RE = re.compile(r"\{([^{}/]+)\}")


# ----------------------------------------------------------------------------- helpers

def load_json(path):
    try:
        with open(path, "r", encoding="utf-8") as f:
            return json.load(f)
    except (OSError, ValueError) as e:
        raise InputError("%s: %s" % (path, e))


class InputError(Exception):
    pass


def json_path(parts):
    out = "$"
    for p in parts:
        if isinstance(p, int):
            out += "[%d]" % p
        elif re.match(r"^[A-Za-z_][A-Za-z0-9_]*$", str(p)):
            out += "." + str(p)
        else:
            out += "[%s]" % json.dumps(p)
    return out


def pointer_unescape(tok):
    return tok.replace("~1", "/").replace("~0", "~")


def pointer_escape(tok):
    return str(tok).replace("~", "~0").replace("/", "~1")


def resolve_pointer(doc, ref):
    """Resolves a local "#/a/b" reference; raises KeyError if it does not resolve."""
    if not ref.startswith("#"):
        raise KeyError("not a local reference")
    node = doc
    frag = ref[1:]
    if frag == "":
        return node
    if not frag.startswith("/"):
        raise KeyError("not a JSON pointer")
    for tok in frag[1:].split("/"):
        tok = pointer_unescape(tok)
        if isinstance(node, dict) and tok in node:
            node = node[tok]
        elif isinstance(node, list) and tok.isdigit() and int(tok) < len(node):
            node = node[int(tok)]
        else:
            raise KeyError(ref)
    return node


def deref(doc, node, seen=None):
    """Follows OAS Reference objects ({"$ref": ...}) to the target object."""
    seen = seen or set()
    while isinstance(node, dict) and "$ref" in node and isinstance(node["$ref"], str):
        r = node["$ref"]
        if r in seen:
            raise KeyError("reference cycle at " + r)
        seen.add(r)
        node = resolve_pointer(doc, r)
    return node


def base_media(ct):
    return (ct or "").split(";")[0].strip().lower()


def is_json_media(mt):
    mt = base_media(mt)
    return mt == "application/json" or mt.endswith("+json")


def format_checker():
    fc = FormatChecker()

    @fc.checks("date-time", raises=())
    def _date_time(value):  # jsonschema's own check needs a package Debian may lack
        if not isinstance(value, str):
            return True
        return bool(RFC3339_RE.match(value))
    return fc


def _no_remote(uri):
    raise jsonschema.exceptions.RefResolutionError("remote reference %s not fetched" % uri)


class Schemas:
    """Validators for schemas that live inside (and $ref into) the OpenAPI document."""

    def __init__(self, doc):
        self.doc = doc
        self.resolver = RefResolver(base_uri="", referrer=doc,
                                    handlers={"http": _no_remote, "https": _no_remote})
        self.fc = format_checker()

    def errors(self, schema, instance):
        v = Draft202012Validator(schema, resolver=self.resolver, format_checker=self.fc)
        try:
            errs = sorted(v.iter_errors(instance),
                          key=lambda e: ([str(p) for p in e.absolute_path], e.message))
        except jsonschema.exceptions.RefResolutionError as e:
            return [("$", "schema reference does not resolve: %s" % e)]
        except (jsonschema.exceptions.UnknownType, jsonschema.exceptions.SchemaError,
                re.error, TypeError) as e:
            return [("$", "the schema itself is broken: %s" % str(e).splitlines()[0])]
        except Exception as e:  # e.g. referencing.exceptions.Unresolvable on jsonschema >= 4.18
            return [("$", "cannot validate: %s: %s" % (type(e).__name__, str(e).splitlines()[0]))]
        out = []
        for e in errs:
            out.extend(flatten_error(e))
        return out


def flatten_error(e):
    """A readable list of (json_path, message) for an error, descending into oneOf/anyOf."""
    if e.context and e.validator in ("oneOf", "anyOf"):
        # Report the branch that got furthest (deepest path), which is usually the intended one.
        best = jsonschema.exceptions.best_match(e.context)
        if best is not None:
            return flatten_error(best) + [(json_path(e.absolute_path),
                                           "(no %s branch matched)" % e.validator)]
    return [(json_path(e.absolute_path), "%s [%s]" % (e.message, e.validator))]


# ----------------------------------------------------------------------------- structure

class Report:
    def __init__(self):
        self.errors = []
        self.notes = []

    def err(self, where, msg):
        self.errors.append("%s: %s" % (where, msg))

    def note(self, where, msg):
        self.notes.append("%s: %s" % (where, msg))


def check_keys(rep, where, obj, kind, required=()):
    if not isinstance(obj, dict):
        rep.err(where, "%s object must be a JSON object" % kind)
        return False
    for k in obj:
        if k not in ALLOWED[kind] and not k.startswith("x-"):
            rep.err(where, "%s object has an unknown field %r" % (kind, k))
    for k in required:
        if k not in obj:
            rep.err(where, "%s object lacks required field %r" % (kind, k))
    return True


def iter_refs(node, where="#"):
    if isinstance(node, dict):
        if "$ref" in node and isinstance(node["$ref"], str):
            yield where, node["$ref"]
        for k, v in node.items():
            yield from iter_refs(v, where + "/" + pointer_escape(k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from iter_refs(v, "%s/%d" % (where, i))


def iter_schema_nodes(schema, where):
    """Every subschema of a JSON Schema (for lint checks)."""
    if isinstance(schema, bool) or not isinstance(schema, dict):
        return
    yield where, schema
    for k in ("items", "not", "if", "then", "else", "contains", "additionalProperties",
              "propertyNames", "unevaluatedItems", "unevaluatedProperties", "contentSchema"):
        if isinstance(schema.get(k), (dict, bool)):
            yield from iter_schema_nodes(schema[k], where + "/" + k)
    for k in ("allOf", "anyOf", "oneOf", "prefixItems"):
        if isinstance(schema.get(k), list):
            for i, s in enumerate(schema[k]):
                yield from iter_schema_nodes(s, "%s/%s/%d" % (where, k, i))
    for k in ("properties", "patternProperties", "$defs", "dependentSchemas"):
        if isinstance(schema.get(k), dict):
            for name, s in schema[k].items():
                yield from iter_schema_nodes(s, "%s/%s/%s" % (where, k, pointer_escape(name)))


def lint_schema(rep, doc, schema, where):
    """check_schema plus what the metaschema cannot see."""
    try:
        Draft202012Validator.check_schema(schema)
    except jsonschema.exceptions.SchemaError as e:
        rep.err(where, "not a valid JSON Schema 2020-12 schema: %s at %s"
                % (e.message, "/".join(str(p) for p in e.absolute_path) or "(root)"))
        return
    for w, s in iter_schema_nodes(schema, where):
        if "pattern" in s and isinstance(s["pattern"], str):
            try:
                re.compile(s["pattern"])
            except re.error as e:
                rep.err(w, "pattern does not compile: %s" % e)
        for pp in (s.get("patternProperties") or {}):
            try:
                re.compile(pp)
            except re.error as e:
                rep.err(w, "patternProperties key does not compile: %s" % e)
        if "$id" in s:
            rep.err(w, "$id inside the document would break local $ref resolution")
        req = s.get("required")
        if isinstance(req, list) and isinstance(s.get("properties"), dict):
            closed = s.get("additionalProperties") is False and not s.get("patternProperties")
            for name in req:
                if name not in s["properties"] and closed:
                    rep.err(w, "required %r is not among the properties of a closed object" % name)
        if "example" in s and doc.get("jsonSchemaDialect") == DIALECT_2020_12:
            rep.err(w, "`example` is not a 2020-12 keyword: use `examples` (an array)")


def check_examples(rep, schemas, where, schema, media):
    """Validates OAS-level example/examples of a media type, parameter or header."""
    if "example" in media and "examples" in media:
        rep.err(where, "example and examples are mutually exclusive")
    samples = []
    if "example" in media:
        samples.append(("example", media["example"]))
    for name, ex in (media.get("examples") or {}).items():
        ex = deref(schemas.doc, ex)
        if isinstance(ex, dict) and "value" in ex:
            samples.append(("examples/" + name, ex["value"]))
    for label, value in samples:
        for path, msg in schemas.errors(schema, value):
            rep.err(where + "/" + label, "example does not validate: %s: %s" % (path, msg))


def is_problem_schema(doc, schema):
    if not isinstance(schema, dict):
        return False
    if schema.get("$ref") == PROBLEM_REF:
        return True
    return any(is_problem_schema(doc, s) for s in schema.get("allOf", []))


def check_parameter(rep, schemas, where, p, path_template):
    doc = schemas.doc
    if not check_keys(rep, where, p, "parameter", ("name", "in")):
        return None
    loc = p.get("in")
    if loc not in STYLES:
        rep.err(where, "parameter `in` must be query, header, path or cookie")
        return None
    if ("schema" in p) == ("content" in p):
        rep.err(where, "a parameter has exactly one of schema and content")
    if loc == "path" and p.get("required") is not True:
        rep.err(where, "path parameters must be required: true")
    if "style" in p and p["style"] not in STYLES[loc]:
        rep.err(where, "style %r is not allowed in %s" % (p["style"], loc))
    if loc == "header" and p.get("name", "").lower() in ("accept", "content-type", "authorization"):
        rep.err(where, "header parameter %r is ignored by OpenAPI" % p["name"])
    if "schema" in p:
        lint_schema(rep, doc, p["schema"], where + "/schema")
        check_examples(rep, schemas, where, p["schema"], p)
    return (p.get("name"), loc)


def check_content(rep, schemas, where, content):
    if not isinstance(content, dict) or not content:
        rep.err(where, "content must be a non-empty map of media types")
        return
    for mt, media in content.items():
        w = where + "/" + pointer_escape(mt)
        if not MEDIA_RE.match(mt):
            rep.err(w, "%r is not a media type or range" % mt)
        if not check_keys(rep, w, media, "media-type"):
            continue
        if "schema" in media:
            lint_schema(rep, schemas.doc, media["schema"], w + "/schema")
            check_examples(rep, schemas, w, media["schema"], media)


def check_header(rep, schemas, where, h):
    h = deref(schemas.doc, h)
    if not check_keys(rep, where, h, "header"):
        return
    if "name" in h or "in" in h:
        rep.err(where, "header objects have no name/in")
    if ("schema" in h) == ("content" in h):
        rep.err(where, "a header has exactly one of schema and content")
    if "schema" in h:
        lint_schema(rep, schemas.doc, h["schema"], where + "/schema")


def check_response(rep, schemas, where, resp, code):
    doc = schemas.doc
    raw = resp
    try:
        resp = deref(doc, resp)
    except KeyError as e:
        rep.err(where, "unresolved response reference %s" % e)
        return
    if isinstance(raw, dict) and "$ref" in raw and \
            not raw["$ref"].startswith("#/components/responses/"):
        rep.err(where, "a response reference must point into #/components/responses/")
    if not check_keys(rep, where, resp, "response", ("description",)):
        return
    headers = resp.get("headers") or {}
    if not any(k.lower() == "x-request-id" for k in headers):
        rep.err(where, "response does not declare the X-Request-Id header")
    for name, h in headers.items():
        if name.lower() == "content-type":
            rep.err(where, "Content-Type must not be declared as a response header")
        check_header(rep, schemas, where + "/headers/" + pointer_escape(name), h)
    if "content" in resp:
        check_content(rep, schemas, where + "/content", resp["content"])
    if code[0] in "45":
        content = resp.get("content") or {}
        if list(content) != [PROBLEM_MEDIA]:
            rep.err(where, "error responses must be exactly %s" % PROBLEM_MEDIA)
        elif not is_problem_schema(doc, content[PROBLEM_MEDIA].get("schema")):
            rep.err(where, "error responses must use the Problem schema")
    if code in ("204", "304") and resp.get("content"):
        rep.err(where, "%s responses have no content" % code)


def required_error_codes(method, path, op, params):
    codes = {"500", "503"}
    if op.get("security"):
        codes |= {"401", "403"}
    if "requestBody" in op:
        codes |= {"400", "411", "413", "415", "422"}
    if method != "put" and any(loc == "path" for _, loc in params):
        codes.add("404")  # PUT creates or replaces: an unknown id is not an error
    if path.startswith("/v1/") and any(loc == "query" for _, loc in params):
        codes.add("422")
    return codes


def structure(doc):
    """Returns a Report of everything wrong with the document."""
    rep = Report()
    schemas = Schemas(doc)
    if not check_keys(rep, "#", doc, "openapi", ("openapi", "info")):
        return rep
    if not re.match(r"^3\.1\.\d+(-.+)?$", str(doc.get("openapi", ""))):
        rep.err("#/openapi", "must be an OpenAPI 3.1.x version string")
    if doc.get("jsonSchemaDialect", DIALECT_2020_12) != DIALECT_2020_12:
        rep.err("#/jsonSchemaDialect", "smiled's schemas are checked as plain 2020-12: set %s"
                % DIALECT_2020_12)
    if "paths" not in doc:
        rep.err("#", "no paths")
    info = doc.get("info")
    if check_keys(rep, "#/info", info, "info", ("title", "version")):
        lic = info.get("license")
        if lic is not None and check_keys(rep, "#/info/license", lic, "license", ("name",)):
            if "identifier" in lic and "url" in lic:
                rep.err("#/info/license", "identifier and url are mutually exclusive")
    for i, s in enumerate(doc.get("servers") or []):
        check_keys(rep, "#/servers/%d" % i, s, "server", ("url",))
    tag_names = set()
    for i, t in enumerate(doc.get("tags") or []):
        if check_keys(rep, "#/tags/%d" % i, t, "tag", ("name",)):
            if t["name"] in tag_names:
                rep.err("#/tags/%d" % i, "duplicate tag %r" % t["name"])
            tag_names.add(t["name"])

    # Every $ref in the document resolves locally.
    for where, r in iter_refs(doc):
        if not r.startswith("#/"):
            rep.err(where, "$ref %r is not local (the served document must stand alone)" % r)
            continue
        try:
            resolve_pointer(doc, r)
        except KeyError:
            rep.err(where, "$ref %r does not resolve" % r)

    comps = doc.get("components") or {}
    check_keys(rep, "#/components", comps, "components")
    for kind, entries in comps.items():
        if kind.startswith("x-") or not isinstance(entries, dict):
            continue
        for name in entries:
            if not COMPONENT_NAME_RE.match(name):
                rep.err("#/components/%s/%s" % (kind, name), "component names are [a-zA-Z0-9._-]+")
    for name, s in (comps.get("schemas") or {}).items():
        w = "#/components/schemas/" + pointer_escape(name)
        lint_schema(rep, doc, s, w)
        if isinstance(s, dict):
            for i, ex in enumerate(s.get("examples") or []):
                for path, msg in schemas.errors({"$ref": w}, ex):
                    rep.err("%s/examples/%d" % (w, i), "example does not validate: %s: %s"
                            % (path, msg))
    for name, p in (comps.get("parameters") or {}).items():
        check_parameter(rep, schemas, "#/components/parameters/" + name, deref(doc, p), None)
    for name, h in (comps.get("headers") or {}).items():
        check_header(rep, schemas, "#/components/headers/" + name, h)
    for name, r in (comps.get("responses") or {}).items():
        check_response(rep, schemas, "#/components/responses/" + name, r, "xxx")
    for code, r in (doc.get("x-smiled-edge-responses") or {}).items():
        if CODE_RE.match(code):
            check_response(rep, schemas, "#/x-smiled-edge-responses/" + code, r, code)
    schemes = comps.get("securitySchemes") or {}
    for name, sc in schemes.items():
        w = "#/components/securitySchemes/" + name
        if check_keys(rep, w, sc, "security-scheme", ("type",)):
            if sc["type"] == "http" and "scheme" not in sc:
                rep.err(w, "http security schemes need `scheme`")
            if sc["type"] not in ("apiKey", "http", "mutualTLS", "oauth2", "openIdConnect"):
                rep.err(w, "unknown security scheme type %r" % sc["type"])

    def check_security(where, sec):
        if not isinstance(sec, list):
            rep.err(where, "security must be an array")
            return
        for i, req in enumerate(sec):
            if not isinstance(req, dict):
                rep.err("%s/%d" % (where, i), "a security requirement is an object")
                continue
            for scheme, scopes in req.items():
                if scheme not in schemes:
                    rep.err("%s/%d" % (where, i), "unknown security scheme %r" % scheme)
                if not isinstance(scopes, list) or not all(isinstance(s, str) for s in scopes):
                    rep.err("%s/%d" % (where, i), "scopes/roles must be an array of strings")
    if "security" in doc:
        check_security("#/security", doc["security"])

    op_ids = {}
    paths = doc.get("paths") or {}
    if not isinstance(paths, dict):
        rep.err("#/paths", "paths must be an object")
        paths = {}
    normalized = {}
    for path, item in paths.items():
        pw = "#/paths/" + pointer_escape(path)
        if path.startswith("x-"):
            continue
        if not path.startswith("/"):
            rep.err(pw, "paths start with /")
        norm = TEMPLATE_RE.sub("{}", path)
        if norm in normalized:
            rep.err(pw, "same template as %r (only parameter names differ)" % normalized[norm])
        normalized[norm] = path
        if not check_keys(rep, pw, item, "path-item"):
            continue
        template_names = TEMPLATE_RE.findall(path)
        if len(set(template_names)) != len(template_names):
            rep.err(pw, "a path parameter name repeats")
        item_params = {}
        for i, p in enumerate(item.get("parameters") or []):
            key = check_parameter(rep, schemas, "%s/parameters/%d" % (pw, i), deref(doc, p), path)
            if key:
                item_params[key] = True
        methods = [m for m in item if m in HTTP_METHODS]
        if not methods:
            rep.err(pw, "path has no operations")
        for m in methods:
            o = item[m]
            ow = "%s/%s" % (pw, m)
            if not check_keys(rep, ow, o, "operation", ("responses",)):
                continue
            oid = o.get("operationId")
            if not oid:
                rep.err(ow, "no operationId")
            elif oid in op_ids:
                rep.err(ow, "operationId %r already used by %s" % (oid, op_ids[oid]))
            else:
                op_ids[oid] = "%s %s" % (m.upper(), path)
            if not o.get("summary"):
                rep.err(ow, "no summary")
            for t in o.get("tags") or []:
                if tag_names and t not in tag_names:
                    rep.err(ow, "tag %r is not declared in #/tags" % t)
            params = dict(item_params)
            for i, p in enumerate(o.get("parameters") or []):
                raw = p
                try:
                    p = deref(doc, p)
                except KeyError as e:
                    rep.err("%s/parameters/%d" % (ow, i), "unresolved %s" % e)
                    continue
                if isinstance(raw, dict) and "$ref" in raw and \
                        not raw["$ref"].startswith("#/components/parameters/"):
                    rep.err("%s/parameters/%d" % (ow, i),
                            "a parameter reference must point into #/components/parameters/")
                key = check_parameter(rep, schemas, "%s/parameters/%d" % (ow, i), p, path)
                if key is None:
                    continue
                if key in params and key not in item_params:
                    rep.err("%s/parameters/%d" % (ow, i), "duplicate parameter %s in %s" % key)
                params[key] = True
            path_params = {n for n, loc in params if loc == "path"}
            for n in template_names:
                if n not in path_params:
                    rep.err(ow, "path template {%s} has no path parameter" % n)
            for n in path_params - set(template_names):
                rep.err(ow, "path parameter %r is not in the path template" % n)
            if "requestBody" in o:
                rb = deref(doc, o["requestBody"])
                if check_keys(rep, ow + "/requestBody", rb, "request-body", ("content",)):
                    check_content(rep, schemas, ow + "/requestBody/content", rb["content"])
                    for mt, media in rb["content"].items():
                        sch = media.get("schema")
                        if is_json_media(mt) and isinstance(sch, dict):
                            target = deref(doc, sch)
                            if isinstance(target, dict) and target.get("type") == "object" and \
                                    target.get("additionalProperties") is not False:
                                rep.err(ow + "/requestBody", "JSON request bodies must be closed "
                                        "(additionalProperties: false)")
            resps = o.get("responses")
            if not isinstance(resps, dict) or not resps:
                rep.err(ow, "no responses")
                continue
            for code, r in resps.items():
                if code.startswith("x-"):
                    continue
                if code != "default" and not CODE_RE.match(code):
                    rep.err("%s/responses/%s" % (ow, code), "not a status code key")
                    continue
                check_response(rep, schemas, "%s/responses/%s" % (ow, code), r, code)
            if not any(c[0] in "123" for c in resps):
                rep.err(ow, "no success response")
            missing = required_error_codes(m, path, o, params) - set(resps)
            if missing:
                rep.err(ow, "missing error responses %s" % ", ".join(sorted(missing)))
            # Security and smiled's role annotation agree.
            if "security" not in o:
                rep.err(ow, "no explicit security (use [] for public routes)")
            else:
                check_security(ow + "/security", o["security"])
                role = o.get("x-smiled-role")
                if role not in ROLES:
                    rep.err(ow, "x-smiled-role must be one of %s" % ", ".join(ROLES))
                else:
                    granted = {s for req in o["security"] for ss in req.values() for s in ss}
                    if role == "none" and o["security"]:
                        rep.err(ow, "x-smiled-role none but security is not []")
                    if role != "none" and role not in granted:
                        rep.err(ow, "x-smiled-role %s is not in security" % role)
                    if not granted <= set(ROLES):
                        rep.err(ow, "security names unknown roles %s" % sorted(granted - set(ROLES)))
    return rep


# ----------------------------------------------------------------------------- routes

def doc_routes(doc):
    out = {}
    for path, item in (doc.get("paths") or {}).items():
        if not isinstance(item, dict):
            continue
        for m in HTTP_METHODS:
            if m in item:
                key = (m.upper(), TEMPLATE_RE.sub("{}", path))
                out[key] = (path, item[m].get("x-smiled-role"))
    return out


def parse_routes(text):
    routes = {}
    problems = []
    for n, line in enumerate(text.splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.split()
        if len(parts) not in (2, 3) or not parts[1].startswith("/"):
            problems.append("line %d: expected `METHOD /path [ROLE]`, got %r" % (n, line))
            continue
        method = parts[0].upper()
        path = parts[1].split("?")[0]
        role = parts[2].lower() if len(parts) == 3 else None
        key = (method, TEMPLATE_RE.sub("{}", path))
        if key in routes:
            problems.append("line %d: %s %s listed twice" % (n, method, path))
        routes[key] = (path, role)
    return routes, problems


def compare_routes(doc, text):
    """Returns (errors, notes) comparing a route listing with the document."""
    errors, notes = [], []
    registered, problems = parse_routes(text)
    errors.extend(problems)
    documented = doc_routes(doc)
    if not registered and not problems:
        errors.append("the route list is empty")
    for key in sorted(set(registered) - set(documented)):
        errors.append("registered but not documented: %s %s" % (key[0], registered[key][0]))
    for key in sorted(set(documented) - set(registered)):
        errors.append("documented but not registered: %s %s" % (key[0], documented[key][0]))
    for key in sorted(set(registered) & set(documented)):
        rpath, rrole = registered[key]
        dpath, drole = documented[key]
        if rpath != dpath:
            notes.append("%s %s is %s in the document (parameter names differ)"
                         % (key[0], rpath, dpath))
        if rrole is not None and rrole != drole:
            errors.append("%s %s: the server requires role %s, the document says %s"
                          % (key[0], rpath, rrole, drole))
    return errors, notes


# ----------------------------------------------------------------------------- validate

def template_regex(path):
    out, pos = "^", 0
    for m in TEMPLATE_RE.finditer(path):
        out += re.escape(path[pos:m.start()]) + "([^/]+)"
        pos = m.end()
    return re.compile(out + re.escape(path[pos:]) + "$")


class Matcher:
    def __init__(self, doc):
        self.doc = doc
        self.paths = []
        for p, item in (doc.get("paths") or {}).items():
            if isinstance(item, dict) and p.startswith("/"):
                literal = len(TEMPLATE_RE.sub("", p))
                self.paths.append((-literal, p, template_regex(p), item))
        self.paths.sort(key=lambda t: (t[0], t[1]))

    def match(self, path):
        """The best matching (template, path item) or (None, None); literals win."""
        from urllib.parse import unquote
        path = unquote(path.split("?")[0].split("#")[0])
        for _, p, rx, item in self.paths:
            if rx.match(path):
                return p, item
        return None, None


def find_response(responses, status):
    s = str(status)
    if s in responses:
        return s, responses[s]
    rng = s[0] + "XX"
    if rng in responses:
        return rng, responses[rng]
    if "default" in responses:
        return "default", responses["default"]
    return None, None


def find_media(content, ct):
    mt = base_media(ct)
    for k, v in content.items():
        if base_media(k) == mt:
            return k, v
    top = mt.split("/")[0] + "/*"
    for k, v in content.items():
        if base_media(k) in (top, "*/*"):
            return k, v
    return None, None


def validate_capture(doc, schemas, matcher, cap):
    """Returns (errors, operation key or None) for one capture."""
    errs = []
    if not isinstance(cap, dict):
        return ["a capture must be a JSON object"], None
    for k in ("method", "path", "status"):
        if k not in cap:
            errs.append("capture lacks %r" % k)
    if errs:
        return errs, None
    method = str(cap["method"]).lower()
    status = cap["status"]
    if not isinstance(status, int) or not 100 <= status <= 599:
        return ["status %r is not an HTTP status code" % (status,)], None
    ct = cap.get("content_type") or ""
    body = cap.get("body")
    template, item = matcher.match(str(cap["path"]))
    problem_schema = {"$ref": PROBLEM_REF}
    edge = doc.get("x-smiled-edge-responses") or {}
    head = False
    if template is not None and method == "options" and "options" not in item and status == 204:
        return [], None  # the edge answers OPTIONS on every path with 204 + Allow
    if template is not None and method == "head" and "head" not in item and "get" in item:
        method, head = "get", True  # HEAD of a GET route: its status and headers, no body
    if template is not None and method in item and str(status) in edge and \
            str(status) not in (item[method].get("responses") or {}):
        return validate_against(doc, schemas, deref(doc, edge[str(status)]),
                                "edge %s" % status, status, ct, body, cap, head), None
    if template is None and str(status) in edge and status != 404:
        return validate_against(doc, schemas, deref(doc, edge[str(status)]),
                                "edge %s" % status, status, ct, body, cap, head), None
    if template is None or method not in item:
        want = 404 if template is None else 405
        what = "no documented path matches" if template is None else \
            "the path has no %s operation" % method.upper()
        if status != want:
            return ["%s, so the answer must be a %d problem, not %d" % (what, want, status)], None
        if base_media(ct) != PROBLEM_MEDIA:
            return ["%d must be %s, not %r" % (status, PROBLEM_MEDIA, ct)], None
        return [("body %s: %s" % (p, m)) for p, m in schemas.errors(problem_schema,
                                                                   parse_body(body, errs))] + errs, \
            None
    op = item[method]
    key = "%s %s" % (method.upper(), template)
    code, resp = find_response(op.get("responses") or {}, status)
    if resp is None:
        return ["%s: status %d is not documented" % (key, status)], key
    return validate_against(doc, schemas, deref(doc, resp), key, status, ct, body, cap, head), key


def validate_against(doc, schemas, resp, key, status, ct, body, cap, head=False):
    """Errors of one captured answer against a (resolved) Response object."""
    errs = []
    content = resp.get("content") or {}
    headers = cap.get("headers")
    if isinstance(headers, dict):
        lower = {k.lower(): v for k, v in headers.items()}
        if "x-request-id" not in lower:
            errs.append("%s %d: no X-Request-Id header" % (key, status))
        for name, h in (resp.get("headers") or {}).items():
            h = deref(doc, h)
            if h.get("required") and name.lower() not in lower:
                errs.append("%s %d: required header %s missing" % (key, status, name))
    if not content or head:
        if body not in (None, "", b""):
            errs.append("%s %d: the document says no body, got one" % (key, status))
        return errs
    mkey, media = find_media(content, ct)
    if media is None:
        errs.append("%s %d: content type %r is not documented (documented: %s)"
                    % (key, status, ct, ", ".join(content)))
        return errs
    schema = media.get("schema")
    if is_json_media(mkey):
        value = parse_body(body, errs)
        if value is not _UNPARSED and schema is not None:
            for p, m in schemas.errors(schema, value):
                errs.append("%s %d %s: %s: %s" % (key, status, base_media(mkey), p, m))
    else:
        if not isinstance(body, str):
            errs.append("%s %d: a %s body must be captured as a string" % (key, status, mkey))
        elif base_media(mkey) == "image/svg+xml":
            try:
                root = ET.fromstring(body)
                if not root.tag.endswith("svg"):
                    errs.append("%s %d: SVG root element is <%s>" % (key, status, root.tag))
            except ET.ParseError as e:
                errs.append("%s %d: SVG is not well-formed XML: %s" % (key, status, e))
        elif base_media(mkey) == "text/html" and "<html" not in body.lower():
            errs.append("%s %d: HTML body has no <html> element" % (key, status))
    return errs


_UNPARSED = object()


def parse_body(body, errs):
    if isinstance(body, str):
        try:
            return json.loads(body)
        except ValueError as e:
            errs.append("body is not JSON: %s" % e)
            return _UNPARSED
    return body


def load_captures(paths):
    """Yields (label, capture) from files and directories."""
    files = []
    for p in paths:
        if os.path.isdir(p):
            for root, _, names in os.walk(p):
                for n in sorted(names):
                    if n.endswith(".json") or n.endswith(".jsonl"):
                        files.append(os.path.join(root, n))
        elif os.path.isfile(p):
            files.append(p)
        else:
            raise InputError("%s: no such file or directory" % p)
    for f in sorted(files):
        if f.endswith(".jsonl"):
            with open(f, "r", encoding="utf-8") as fh:
                for n, line in enumerate(fh, 1):
                    if line.strip():
                        try:
                            yield "%s:%d" % (f, n), json.loads(line)
                        except ValueError as e:
                            raise InputError("%s:%d: %s" % (f, n, e))
        else:
            data = load_json(f)
            if isinstance(data, list):
                for i, c in enumerate(data):
                    yield "%s[%d]" % (f, i), c
            else:
                yield f, data


def validate_all(doc, captures):
    """captures: iterable of (label, capture). Returns (failures, count, covered op keys)."""
    schemas = Schemas(doc)
    matcher = Matcher(doc)
    failures, count, covered = [], 0, set()
    for label, cap in captures:
        count += 1
        errs, key = validate_capture(doc, schemas, matcher, cap)
        for e in errs:
            failures.append("%s: %s" % (label, e))
        if key and not errs and isinstance(cap.get("status"), int) and 200 <= cap["status"] < 300:
            covered.add(key)
    return failures, count, covered


def all_operation_keys(doc):
    return {"%s %s" % (m.upper(), p) for p, item in (doc.get("paths") or {}).items()
            if isinstance(item, dict) for m in HTTP_METHODS if m in item}


# ----------------------------------------------------------------------------- selftest

F1 = {"lip_corner_angle": 8.0, "lip_corner_extension": 0.46, "dental_show": 0.08}
F2 = {"lip_corner_angle": 11.38, "lip_corner_extension": 0.4667, "dental_show": 0.2004}
NEUTRAL = {"lip_corner_angle": -1.66, "lip_corner_extension": 0.3525, "dental_show": 0.0027}


def cap(method, path, status, body, ct="application/json", **kw):
    c = {"method": method, "path": path, "status": status, "content_type": ct, "body": body}
    c.update(kw)
    return c


def problem(status, title, detail, **kw):
    p = {"type": "about:blank", "title": title, "status": status, "detail": detail}
    p.update(kw)
    return p


MODEL = {
    "version": 7, "created_at": "2026-12-12T10:20:00Z", "fingerprint": "sha256:3b5d",
    "data": {"faces": 64, "used": 61, "responses": 10234},
    "scaling": {"method": "minmax", "lower": dict(F1, lip_corner_angle=-8.0),
                "upper": dict(F2, lip_corner_angle=16.0)},
    "bins": [{"index": 0, "label": "None", "lower": 1.31, "upper": 2.74, "mean": 2.05,
              "faces": ["f000", "f001"]},
             {"index": 1, "label": "High", "lower": 4.9, "upper": 5.8, "mean": 5.2,
              "faces": ["f017"]}],
    "anova": {"ss_between": 88.1, "ss_within": 9.9, "df_between": 1, "df_within": 59,
              "f": 525.0, "p": 1e-30},
    "posthoc": {"method": "tukey-kramer", "pairs": [
        {"a": "None", "b": "High", "diff": 3.15, "q": 32.4, "p_adj": 1e-12, "significant": True}]},
    "excluded": [{"id": "f013", "se": 0.41, "reason": "se_outlier"}],
    "pvl": {"defaults": {"m": 8, "r": 0.495, "r_rule": "auto", "n": 6, "t": 0.3},
            "levels": {"High": {"positives": ["f017"], "kept": ["f017"]}}},
}
TRAINING = {"state": "idle", "serving_version": 7, "last_attempt": {
    "started_at": "2026-12-12T10:19:59Z", "finished_at": "2026-12-12T10:20:00Z",
    "outcome": "published", "version": 7, "reason": None, "rejected_k": []}}
SMILES = {"model_version": 7, "level": "High", "seed": 42,
          "params": {"m": 8, "r": 0.495, "n": 6, "t": 0.3}, "acceptance_rate": 0.38,
          "points": [F1, F2, F1]}


def good_captures():
    big_seed = dict(SMILES, seed=18446744073709551615)
    return [
        cap("GET", "/healthz", 200, {"status": "ok"}, headers={"X-Request-Id": "r1"}),
        cap("GET", "/readyz", 200, {"status": "ready", "model_version": 7}),
        cap("GET", "/readyz", 503, problem(503, "Not ready", "no model published yet",
                                           type="urn:smiled:problem:not-ready",
                                           checks={"database": "ok", "model": "none"}),
            ct="application/problem+json"),
        cap("GET", "/metrics", 200, "# TYPE smiled_up gauge\nsmiled_up 1\n",
            ct="text/plain; version=0.0.4; charset=utf-8"),
        cap("GET", "/v1/openapi.json", 200, {"openapi": "3.1.0", "info": {}, "paths": {}}),
        cap("PUT", "/v1/faces/f017", 201, {"id": "f017", "label": "sweep 3-3-2", "features": F1,
                                           "n": 0, "mean": None, "sd": None, "se": None,
                                           "status": "pending", "bin": None}),
        cap("GET", "/v1/faces", 200, {"faces": [
            {"id": "f017", "features": F1, "n": 152, "mean": 5.13, "sd": 1.02, "se": 0.083,
             "status": "used", "bin": "High", "x_future_field": 1}]}),
        cap("GET", "/v1/faces/f017.svg", 200,
            '<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 10 10"><circle r="1"/></svg>',
            ct="image/svg+xml"),
        cap("GET", "/v1/faces/nope", 404, problem(404, "Not Found", "no face 'nope'"),
            ct="application/problem+json"),
        cap("GET", "/v1/survey/next?participant_id=p-0042", 200,
            {"face": {"id": "f017", "features": F1}, "remaining": 3}),
        cap("GET", "/v1/survey/next?participant_id=p-0042", 404,
            problem(404, "Survey complete", "all faces rated",
                    type="urn:smiled:problem:survey-complete"), ct="application/problem+json"),
        cap("GET", "/v1/survey/config", 200, {"quality": {"min": 1, "max": 7},
                                              "intents": ["happy", "sad", "other"]}),
        cap("POST", "/v1/responses", 200, {"accepted": 1, "duplicates": 0}),
        cap("POST", "/v1/responses", 422, json.dumps(problem(
            422, "Unprocessable Content", "1 invalid item",
            errors=[{"path": "responses[0].quality", "message": "must be 1..7"}])),
            ct="application/problem+json"),
        cap("GET", "/v1/model", 200, dict(MODEL, training=TRAINING)),
        cap("GET", "/v1/model/versions", 200, {"versions": [
            {"version": 7, "created_at": "2026-12-12T10:20:00Z", "fingerprint": "x",
             "current": True}]}),
        cap("GET", "/v1/model/versions/7", 200, MODEL),
        cap("GET", "/v1/model/versions/7", 304, None, ct=""),
        cap("GET", "/v1/model/tradeoff?level=High", 200, {
            "model_version": 7, "level": "High", "auto_m": 8,
            "points": [{"m": 1, "precision": 1.0, "variety": 0.01},
                       {"m": 2, "precision": None, "variety": None}]}),
        cap("GET", "/v1/smiles?level=High&count=3&seed=42", 200, SMILES),
        cap("GET", "/v1/smiles?level=High&seed=18446744073709551615", 200, big_seed),
        cap("POST", "/v1/rigs", 201, {"id": "rig_5c1e", "name": "facecap",
                                      "blendshapes": ["mouthSmileLeft", "jawOpen"],
                                      "neutral": NEUTRAL}),
        cap("GET", "/v1/rigs", 200, {"rigs": [{"id": "rig_5c1e", "name": "facecap",
                                               "blendshape_count": 52}]}),
        cap("DELETE", "/v1/rigs/rig_5c1e", 204, "", ct=""),
        cap("POST", "/v1/rigs/rig_5c1e/solve", 200, {"solutions": [
            {"weights": {"mouthSmileLeft": 0.81, "mouthSmileRight": 0.81}, "achieved": F1,
             "residual": 3.1e-10, "reachable": True, "iterations": 6,
             "termination": "converged"}]}),
        cap("GET", "/v1/rigs/rig_5c1e/smiles?level=High&count=1&seed=7", 200, {
            "model_version": 7, "level": "High", "seed": 7, "rig": "rig_5c1e",
            "smiles": [{"point": F1, "weights": {"jawOpen": 0.1}, "residual": 0.0,
                        "reachable": True}]}),
        cap("GET", "/v1/render.svg?lip_corner_angle=8&lip_corner_extension=0.46&dental_show=0.08",
            200, '<?xml version="1.0"?><svg xmlns="http://www.w3.org/2000/svg"/>',
            ct="image/svg+xml"),
        cap("GET", "/survey/", 200, "<!doctype html><html><body>survey</body></html>",
            ct="text/html; charset=utf-8"),
        cap("GET", "/v1/smiles?level=High", 503, problem(
            503, "No model", "no model published", type="urn:smiled:problem:no-model",
            training=dict(TRAINING, serving_version=None, last_attempt=None)),
            ct="application/problem+json"),
        cap("DELETE", "/v1/faces/f017", 405, problem(405, "Method Not Allowed", "use GET or PUT"),
            ct="application/problem+json"),
        cap("GET", "/v1/nothing-here", 404, problem(404, "Not Found", "no such route"),
            ct="application/problem+json"),
        cap("GET", "/v1/smiles?" + "x" * 9000, 414, problem(414, "URI Too Long", "too long"),
            ct="application/problem+json"),
        cap("HEAD", "/healthz", 200, "", ct="application/json"),
        cap("OPTIONS", "/v1/faces/f017", 204, "", ct=""),
        cap("GET", "/survey", 308, "/survey/\n", ct="text/plain; charset=utf-8"),
        cap("GET", "/common/base.css", 200, "body{}", ct="text/css; charset=utf-8"),
        cap("GET", "/v1/render.svg", 304, None, ct=""),
    ]


def bad_captures():
    """(name, capture, substring the failure must contain)."""
    no_accepted = cap("POST", "/v1/responses", 200, {"duplicates": 0})
    seed_str = cap("GET", "/v1/smiles?level=High", 200, dict(SMILES, seed="42"))
    bad_point = dict(SMILES, points=[F1, dict(F1, dental_show="0.1")])
    extra_feature = dict(SMILES, points=[dict(F1, smile=1.0)])
    return [
        ("missing required field", no_accepted, "'accepted' is a required property"),
        ("wrong type (seed as string)", seed_str, "$.seed"),
        ("wrong type deep in an array", cap("GET", "/v1/smiles", 200, bad_point),
         "$.points[1].dental_show"),
        ("unknown field in a closed value type", cap("GET", "/v1/smiles", 200, extra_feature),
         "$.points[0]"),
        ("problem without title", cap("GET", "/v1/faces/x", 404,
                                      {"type": "about:blank", "status": 404, "detail": "x"},
                                      ct="application/problem+json"), "'title'"),
        ("error not problem+json", cap("GET", "/v1/faces/x", 404, {"error": "x"}),
         "content type"),
        ("undocumented status", cap("GET", "/healthz", 418, {"status": "ok"}), "not documented"),
        ("unknown route answered 200", cap("GET", "/v1/nothing", 200, {}), "404"),
        ("wrong content type", cap("GET", "/v1/model", 200, "<html></html>", ct="text/html"),
         "content type"),
        ("body is not JSON", cap("GET", "/healthz", 200, "ok"), "not JSON"),
        ("enum violated", cap("GET", "/v1/faces", 200, {"faces": [
            {"id": "f017", "features": F1, "n": 1, "mean": 5.0, "sd": None, "se": None,
             "status": "great", "bin": None}]}), "$.faces[0].status"),
        ("seed above 2^64-1", cap("GET", "/v1/smiles", 200, dict(SMILES, seed=2 ** 64)),
         "$.seed"),
        ("bad date-time", cap("GET", "/v1/model/versions", 200, {"versions": [
            {"version": 7, "created_at": "yesterday", "fingerprint": "x", "current": True}]}),
         "date-time"),
        ("SVG not XML", cap("GET", "/v1/render.svg", 200, "<svg", ct="image/svg+xml"), "XML"),
        ("missing X-Request-Id", cap("GET", "/healthz", 200, {"status": "ok"}, headers={}),
         "X-Request-Id"),
        ("body on 204", cap("DELETE", "/v1/rigs/r", 204, {"ok": True}, ct="application/json"),
         "no body"),
        ("edge answer not a problem", cap("GET", "/healthz", 431, "too large", ct="text/plain"),
         "content type"),
        ("body on HEAD", cap("HEAD", "/healthz", 200, {"status": "ok"}), "no body"),
    ]


def broken_docs(doc):
    """(name, mutated document, substring an error must contain)."""
    out = []
    d = copy.deepcopy(doc)
    d["components"]["schemas"]["Face"]["properties"]["features"] = {
        "$ref": "#/components/schemas/NoSuchThing"}
    out.append(("dangling $ref", d, "does not resolve"))
    d = copy.deepcopy(doc)
    d["paths"]["/healthz"]["get"]["operationId"] = d["paths"]["/readyz"]["get"]["operationId"]
    out.append(("duplicate operationId", d, "already used"))
    d = copy.deepcopy(doc)
    d["components"]["schemas"]["Health"]["properties"]["status"] = {"type": "strin"}
    out.append(("invalid schema", d, "not a valid JSON Schema"))
    d = copy.deepcopy(doc)
    del d["paths"]["/v1/smiles"]["get"]["responses"]["500"]
    out.append(("missing 500", d, "missing error responses 500"))
    d = copy.deepcopy(doc)
    d["paths"]["/v1/smiles"]["get"]["responses"]["422"] = {
        "description": "x", "headers": {"X-Request-Id": {"schema": {"type": "string"}}},
        "content": {"application/json": {"schema": {"type": "object"}}}}
    out.append(("error not a Problem", d, "error responses must be exactly"))
    d = copy.deepcopy(doc)
    d["paths"]["/v1/faces/{face_id}"] = d["paths"].pop("/v1/faces/{id}")
    out.append(("path template without its parameter", d, "has no path parameter"))
    d = copy.deepcopy(doc)
    d["paths"]["/healthz"]["get"]["respones"] = {}
    out.append(("unknown operation field", d, "unknown field 'respones'"))
    d = copy.deepcopy(doc)
    d["components"]["schemas"]["FacePut"]["required"].append("feature")
    out.append(("required name not a property", d, "required 'feature'"))
    d = copy.deepcopy(doc)
    d["components"]["schemas"]["SmilesResponse"]["examples"] = [{"seed": -1}]
    out.append(("example that does not validate", d, "example does not validate"))
    return out


def selftest(doc_path):
    doc = load_json(doc_path)
    failures = []
    ok = 0

    def expect(cond, what):
        nonlocal ok
        if cond:
            ok += 1
        else:
            failures.append(what)

    # 1. The real document is structurally sound, and broken ones are caught.
    rep = structure(doc)
    expect(not rep.errors, "structure of %s: %d errors:\n    %s"
           % (doc_path, len(rep.errors), "\n    ".join(rep.errors[:20])))
    for name, d, needle in broken_docs(doc):
        errs = structure(d).errors
        expect(any(needle in e for e in errs),
               "structure did not catch %s (wanted %r, got %s)" % (name, needle, errs[:3]))

    # 2. validate: good captures pass, broken ones fail with the JSON path, via files on disk.
    with tempfile.TemporaryDirectory(prefix="check_openapi.") as tmp:
        good = good_captures()
        for i, c in enumerate(good):
            with open(os.path.join(tmp, "good-%02d.json" % i), "w", encoding="utf-8") as f:
                json.dump(c, f)
        with open(os.path.join(tmp, "more.jsonl"), "w", encoding="utf-8") as f:
            f.write(json.dumps(cap("GET", "/healthz", 200, {"status": "ok"})) + "\n")
        fails, count, covered = validate_all(doc, load_captures([tmp]))
        expect(count == len(good) + 1, "validate read %d captures, wrote %d" % (count, len(good) + 1))
        expect(not fails, "validate rejected good captures:\n    " + "\n    ".join(fails))
        expect("GET /v1/smiles" in covered, "coverage does not count GET /v1/smiles")
        for name, c, needle in bad_captures():
            bad_dir = os.path.join(tmp, "bad")
            os.makedirs(bad_dir, exist_ok=True)
            path = os.path.join(bad_dir, "bad.json")
            with open(path, "w", encoding="utf-8") as f:
                json.dump(c, f)
            fails, _, _ = validate_all(doc, load_captures([path]))
            expect(any(needle in e for e in fails),
                   "validate did not catch %s (wanted %r, got %s)" % (name, needle, fails))

    # 3. routes: the document's own list passes; a missing and an extra route are caught.
    listing = ["%s %s %s" % (m, p, role) for (m, _), (p, role) in sorted(doc_routes(doc).items())]
    errs, _ = compare_routes(doc, "\n".join(listing))
    expect(not errs, "routes: the document's own route list fails: %s" % errs)
    renamed = [line.replace("/v1/rigs/{id}", "/v1/rigs/{rig_id}") for line in listing]
    errs, notes = compare_routes(doc, "# comment\n\n" + "\n".join(renamed))
    expect(not errs and any("parameter names differ" in n for n in notes),
           "routes: renamed parameters should pass with a note: %s %s" % (errs, notes))
    dropped = [line for line in listing if not line.startswith("GET /v1/smiles ")]
    errs, _ = compare_routes(doc, "\n".join(dropped))
    expect(errs == ["documented but not registered: GET /v1/smiles"],
           "routes: a missing route was not reported exactly: %s" % errs)
    extra = listing + ["PATCH /v1/faces/{id}", "GET /v1/secret"]
    errs, _ = compare_routes(doc, "\n".join(extra))
    expect(sorted(errs) == ["registered but not documented: GET /v1/secret",
                            "registered but not documented: PATCH /v1/faces/{id}"],
           "routes: extra routes were not reported exactly: %s" % errs)
    wrong_role = [line.replace("GET /v1/smiles client", "GET /v1/smiles none") for line in listing]
    errs, _ = compare_routes(doc, "\n".join(wrong_role))
    expect(len(errs) == 1 and "role" in errs[0], "routes: a role mismatch was not reported: %s"
           % errs)
    errs, _ = compare_routes(doc, "GET\n")
    expect(errs and "expected" in errs[0], "routes: a malformed line was not reported")

    for f in failures:
        print("SELFTEST FAIL: " + f)
    print("selftest: %d checks passed, %d failed" % (ok, len(failures)))
    return 1 if failures else 0


# ----------------------------------------------------------------------------- main

USAGE = """usage:
  check_openapi.py structure OPENAPI
  check_openapi.py routes OPENAPI [ROUTES|-]
  check_openapi.py validate OPENAPI CAPTURES... [--require-coverage]
  check_openapi.py selftest [OPENAPI]"""


def main(argv):
    if len(argv) < 2:
        print(USAGE, file=sys.stderr)
        return 2
    if argv[1] in ("-h", "--help"):
        print(__doc__)
        return 0
    mode, args = argv[1], argv[2:]
    try:
        if mode == "structure" and len(args) == 1:
            doc = load_json(args[0])
            rep = structure(doc)
            for n in rep.notes:
                print("note: " + n)
            for e in rep.errors:
                print("ERROR: " + e)
            nops = len(all_operation_keys(doc))
            nschemas = len((doc.get("components") or {}).get("schemas") or {})
            print("structure: %s: %d operations, %d component schemas, %d errors"
                  % (args[0], nops, nschemas, len(rep.errors)))
            return 1 if rep.errors else 0
        if mode == "routes" and len(args) in (1, 2):
            doc = load_json(args[0])
            if len(args) == 1 or args[1] == "-":
                text = sys.stdin.read()
            else:
                try:
                    with open(args[1], "r", encoding="utf-8") as f:
                        text = f.read()
                except OSError as e:
                    raise InputError("%s: %s" % (args[1], e))
            errs, notes = compare_routes(doc, text)
            for n in notes:
                print("note: " + n)
            for e in errs:
                print("ERROR: " + e)
            print("routes: %d documented operations, %d errors"
                  % (len(doc_routes(doc)), len(errs)))
            return 1 if errs else 0
        if mode == "validate" and len(args) >= 2:
            require_cov = "--require-coverage" in args
            args = [a for a in args if a != "--require-coverage"]
            doc = load_json(args[0])
            fails, count, covered = validate_all(doc, load_captures(args[1:]))
            for f in fails:
                print("FAIL: " + f)
            uncovered = sorted(all_operation_keys(doc) - covered)
            if require_cov:
                for u in uncovered:
                    print("ERROR: no 2xx capture for " + u)
            if count == 0:
                print("ERROR: no captures found in " + " ".join(args[1:]))
            print("validate: %d captures, %d failures, %d/%d operations covered by a 2xx"
                  % (count, len(fails), len(covered), len(all_operation_keys(doc))))
            return 1 if fails or count == 0 or (require_cov and uncovered) else 0
        if mode == "selftest" and len(args) <= 1:
            default = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..",
                                   "proto", "openapi.json")
            return selftest(args[0] if args else os.path.normpath(default))
    except InputError as e:
        print("check_openapi.py: %s" % e, file=sys.stderr)
        return 2
    print(USAGE, file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv))
