#!/usr/bin/env python3
"""Writes the committed seed corpora under tests/fuzz/corpus/ (run from anywhere):
small synthetic GLBs built here (a plain one, a sparse-target one, and broken ones), compact
rigs, and request bodies. Deterministic: rerunning gives the same files. No third-party
asset is copied (../shared/rigs/facecap.glb has its own licence)."""
import json
import os
import struct

HERE = os.path.dirname(os.path.abspath(__file__))
CORPUS = os.path.join(HERE, "corpus")

# A tiny face: upper lip, lower lip, two mouth corners, left pupil, a spare vertex.
POSITIONS = [(0, -4, 1), (0, -4.5, 1), (2, -4.1, 0), (-2, -4.1, 0), (3, 3, 0), (0, 0, 3),
             (-3, 3, 0)]
TARGETS = {
    "mouthSmile_L": [(0, 0, 0), (0, 0, 0), (0.8, 0.9, -1), (0, 0, 0), (0, 0, 0), (0, 0, 0),
                     (0, 0, 0)],
    "jawOpen": [(0, 0, 0), (0, -3, -1), (-0.4, -1, 0), (0.4, -1, 0), (0, 0, 0), (0, 0, 0),
                (0, 0, 0)],
}
INDICES = [0, 1, 2, 0, 1, 3, 4, 5, 6]


def pad(b, fill=b"\0"):
    while len(b) % 4:
        b += fill
    return b


def pack_glb(doc, bin_chunk):
    js = pad(json.dumps(doc, separators=(",", ":")).encode(), b" ")
    out = struct.pack("<III", 0x46546C67, 2, 0)
    out += struct.pack("<II", len(js), 0x4E4F534A) + js
    if bin_chunk:
        b = pad(bin_chunk)
        out += struct.pack("<II", len(b), 0x004E4942) + b
    return out[:8] + struct.pack("<I", len(out)) + out[12:]


def glb(sparse=False):
    bin_chunk = b""
    views, accessors = [], []

    def add(data, component, count, typ, extra=None):
        nonlocal bin_chunk
        bin_chunk = pad(bin_chunk)
        views.append({"buffer": 0, "byteOffset": len(bin_chunk), "byteLength": len(data)})
        bin_chunk += data
        acc = {"bufferView": len(views) - 1, "componentType": component, "count": count,
               "type": typ}
        acc.update(extra or {})
        accessors.append(acc)
        return len(accessors) - 1

    def vec3(points):
        data = b"".join(struct.pack("<fff", *p) for p in points)
        lo = [min(p[i] for p in points) for i in range(3)]
        hi = [max(p[i] for p in points) for i in range(3)]
        return add(data, 5126, len(points), "VEC3", {"min": lo, "max": hi})

    prim = {"attributes": {"POSITION": vec3(POSITIONS)}, "mode": 4,
            "indices": add(struct.pack("<%dI" % len(INDICES), *INDICES), 5125, len(INDICES),
                           "SCALAR")}
    targets = []
    for name, deltas in TARGETS.items():
        if sparse and name == "jawOpen":
            moved = [i for i, d in enumerate(deltas) if d != (0, 0, 0)]
            idx = struct.pack("<%dH" % len(moved), *moved)
            vals = b"".join(struct.pack("<fff", *deltas[i]) for i in moved)
            bin_chunk = pad(bin_chunk)
            views.append({"buffer": 0, "byteOffset": len(bin_chunk), "byteLength": len(idx)})
            bin_chunk += idx
            iv = len(views) - 1
            bin_chunk = pad(bin_chunk)
            views.append({"buffer": 0, "byteOffset": len(bin_chunk), "byteLength": len(vals)})
            bin_chunk += vals
            vv = len(views) - 1
            accessors.append({"componentType": 5126, "count": len(deltas), "type": "VEC3",
                              "sparse": {"count": len(moved),
                                         "indices": {"bufferView": iv, "componentType": 5123},
                                         "values": {"bufferView": vv}}})
            targets.append({"POSITION": len(accessors) - 1})
        else:
            targets.append({"POSITION": vec3(deltas)})
    prim["targets"] = targets
    doc = {
        "asset": {"version": "2.0", "generator": "smiled tests/fuzz/make_seeds.py"},
        "scene": 0,
        "scenes": [{"name": "seed", "nodes": [0]}],
        "nodes": [{"name": "root", "children": [1, 2], "translation": [0, 0.5, 0]},
                  {"name": "head", "mesh": 0, "scale": [1, 1, 1]},
                  {"name": "eye", "translation": [-3, 3, 0]}],
        "meshes": [{"name": "face", "primitives": [prim],
                    "extras": {"targetNames": list(TARGETS)}}],
        "accessors": accessors,
        "bufferViews": views,
    }
    doc["buffers"] = [{"byteLength": len(pad(bin_chunk))}]
    return pack_glb(doc, bin_chunk)


COMPACT = {
    "name": "tiny", "units": "cm", "up": [0, 1, 0],
    "control_points": {"upper_lip": [0, -4, 1], "lower_lip": [0, -4.5, 1],
                       "mouth_corner_left": [2, -4.1, 0], "mouth_corner_right": [-2, -4.1, 0],
                       "pupil_left": [3, 3, 0], "pupil_right": [-3, 3, 0]},
    "blendshapes": [
        {"name": "mouthSmileLeft", "source_name": "mouthSmile_L",
         "deltas": {"mouth_corner_left": [0.8, 0.9, -1]}},
        {"name": "mouthSmileRight", "deltas": {"mouth_corner_right": [-0.8, 0.9, -1]}},
        {"name": "jawOpen", "deltas": {"lower_lip": [0, -3, -1],
                                       "mouth_corner_left": [-0.4, -1, 0]}}],
    "correctives": [{"name": "smile_jaw", "shapes": ["mouthSmileLeft", "jawOpen"],
                     "deltas": {"mouth_corner_left": [0.1, 0.2, 0]}}],
}
FEATURES = {"lip_corner_angle": 8.0, "lip_corner_extension": 0.46, "dental_show": 0.08}
RESPONSE = {"id": "0d9f3c5e-7a51-4c1e-9b1e-2f6a9c1d4e77", "face_id": "f000",
            "participant_id": "p-0042", "quality": 6, "intent": "happy",
            "created_at": "2026-12-12T10:15:00Z"}


def dumps(v):
    return json.dumps(v, separators=(",", ":")).encode()


def write(target, name, data):
    d = os.path.join(CORPUS, target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(data)


def main():
    plain, sparse = glb(), glb(sparse=True)
    write("glb", "plain.glb", plain)
    write("glb", "sparse.glb", sparse)
    write("glb", "truncated.glb", plain[: len(plain) // 2])
    write("glb", "json-only.glb", plain[:12] + plain[12:20] + plain[20:60])
    write("glb", "bad-magic.glb", b"glTX" + plain[4:])
    write("glb", "not-glb.bin", b"\x00\x01\x02\x03 not a GLB at all")

    rig = dumps(COMPACT)
    write("compact_rig", "tiny.json", rig)
    no_corr = dict(COMPACT)
    del no_corr["correctives"]
    write("compact_rig", "no-correctives.json", dumps(no_corr))
    write("compact_rig", "unknown-point.json", rig.replace(b'"lower_lip":[0,-3', b'"chin":[0,-3'))
    write("compact_rig", "truncated.json", rig[: len(rig) // 2])
    write("compact_rig", "nan.json", rig.replace(b"[0.8,0.9,-1]", b"[NaN,0.9,-1]"))
    write("compact_rig", "empty.json", b"{}")

    targets = [FEATURES, {"lip_corner_angle": 20, "lip_corner_extension": 0.5,
                          "dental_show": 0.2}]
    options = {"blendshapes": ["mouthSmileLeft", "mouthSmileRight", "jawOpen"],
               "symmetric": [["mouthSmileLeft", "mouthSmileRight"]],
               "regularization": 0.001, "max_iterations": 50,
               "w0": {"jawOpen": 0.1}, "feature_weights": {"dental_show": 2}}
    write("api_rigs", "solve.bin", b"\0" + dumps({"rig": COMPACT, "targets": targets,
                                                   "options": options}))
    write("api_rigs", "solve-bad-names.bin",
          b"\0" + dumps({"rig": COMPACT, "targets": targets[:1],
                         "options": {"blendshapes": ["nope"], "symmetric": [["a", "a"]]}}))
    write("api_rigs", "solve-no-rig.bin", b"\0" + dumps({"targets": targets}))
    write("api_rigs", "create.bin", b"\1" + rig)
    write("api_rigs", "create-bad.bin", b"\1" + dumps({"control_points": [], "name": 7}))
    write("api_rigs", "glb.bin", b"\2" + plain)
    write("api_rigs", "glb-sparse.bin", b"\2" + sparse)
    write("api_rigs", "glb-truncated.bin", b"\2" + plain[:100])

    write("api_ingest", "responses.json", dumps({"responses": [RESPONSE]}))
    other = dict(RESPONSE, id="1d9f3c5e-7a51-4c1e-9b1e-2f6a9c1d4e77", face_id="f001",
                 quality=2, intent="sad", created_at="2026-12-12T10:15:00.123+01:00")
    write("api_ingest", "responses-two.json", dumps({"responses": [RESPONSE, other]}))
    bad = dict(RESPONSE, quality=99, intent="bored", face_id="no such face", extra=1)
    write("api_ingest", "responses-bad.json", dumps({"responses": [bad, 3, None]}))
    write("api_ingest", "face.json", dumps({"features": FEATURES, "label": "sweep 3-3-2"}))
    write("api_ingest", "face-bad.json",
          dumps({"features": {"lip_corner_angle": "8", "dental_show": -1}, "label": 5}))
    write("api_ingest", "deep.json", b"[" * 100 + b"]" * 100)
    write("api_ingest", "truncated.json", b'{"responses":[{"id":"0d9f')


if __name__ == "__main__":
    main()
