#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""Checks protocol/cutaway-protocol.schema.json: it is a valid draft 2020-12 schema, every JSON
line of protocol/PROTOCOL.md's examples validates, its request types are the ones PROTOCOL.md's
table lists, every request type has a result schema that its ack examples meet, and bad messages
and results (unknown type or field, out of range, wrong type) do not validate.
Run with Debian's /usr/bin/python3 (python3-jsonschema). Exit 77 (skip) when jsonschema is missing
and CUTAWAY_REQUIRE_DATA is unset."""
import json
import os
import re
import sys

root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
try:
    import jsonschema
except ImportError:
    print("schema check skipped: python3-jsonschema is not installed")
    sys.exit(1 if os.environ.get("CUTAWAY_REQUIRE_DATA") else 77)

schema = json.load(open(os.path.join(root, "protocol/cutaway-protocol.schema.json")))
jsonschema.Draft202012Validator.check_schema(schema)
v = jsonschema.Draft202012Validator(schema)
doc = open(os.path.join(root, "protocol/PROTOCOL.md")).read()

examples = []
for block in re.findall(r"```json\n(.*?)```", doc, re.S):
    examples += [json.loads(line) for line in block.splitlines() if line.startswith("{")]
failures = 0
for e in examples:
    errs = sorted(v.iter_errors(e), key=lambda x: x.path)
    if errs:
        failures += 1
        print(f"FAIL {json.dumps(e)[:100]}: {errs[0].message[:200]}")
requests_section = doc.split("\n## Requests")[1].split("\n## ")[0]  # the request table (not the error codes')
table = set(re.findall(r"^\| `([a-z_]+)` \|", requests_section, re.M))
# A type renamed lists its old name second (enum), still valid.
in_schema = {d["properties"]["type"].get("const") or d["properties"]["type"]["enum"][0]
             for k, d in schema["$defs"].items() if k.startswith("req_")}
shown = {e["type"] for e in examples if e["type"] not in ("ack", "error", "event")}
if in_schema != table:
    failures += 1
    print(f"FAIL schema request types {sorted(in_schema ^ table)} differ from PROTOCOL.md's table")
if shown != table:
    failures += 1
    print(f"FAIL request types without an example: {sorted(table - shown)}")
# Every request type has a result schema, and every ack example's result validates against the
# result of the example request with its id.
results = {k[len("result_"):] for k in schema["$defs"] if k.startswith("result_")} - {"moved", "empty"}
if results != table:
    failures += 1
    print(f"FAIL result schemas {sorted(results ^ table)} differ from PROTOCOL.md's request types")
by_id = {e["id"]: e["type"] for e in examples if e["type"] not in ("ack", "error", "event")}


def result_validator(t):
    return jsonschema.Draft202012Validator({"$defs": schema["$defs"], "$ref": f"#/$defs/result_{t}"})


acks = [e for e in examples if e["type"] == "ack"]
for e in acks:
    t = by_id.get(e["id"])
    errs = list(result_validator(t).iter_errors(e["result"])) if t else ["no request example has this id"]
    if errs:
        failures += 1
        print(f"FAIL ack {e['id']} ({t}): {str(getattr(errs[0], 'message', errs[0]))[:200]}")
bad_results = [
    ("pick", {"part": -2, "opacity": 0}),
    ("pick", {"part": 1}),
    ("cut", {}),
    ("orbit", {"view": {"right": [1, 0, 0], "up": [0, 0, 1]}}),
    ("open_volume", {"dims": [1, 2], "range": [0, 1], "units": "", "extent": [1, 1, 1], "center": [0, 0, 0],
                     "histogram": {"bins": [1], "lo": 0, "hi": 1, "stride": 1}, "view": {"right": [1, 0, 0], "up": [0, 0, 1], "forward": [0, 1, 0]}}),
    ("hello", {"version": 2}),
    ("window", {"parts": 3}),
]
for t, r in bad_results:
    if result_validator(t).is_valid(r):
        failures += 1
        print(f"FAIL accepted a bad {t} result: {json.dumps(r)}")
bad = [
    {"type": "event", "event": "progress", "body": {"id": 3, "fraction": 2}},
    {"type": "event", "event": "loading", "body": {"id": 3}},
    {"type": "event", "event": "loaded", "body": {"id": 3, "name": "x"}},
    {"id": 1, "type": "warp"},
    {"id": 1, "type": "zoom", "factor": 0},
    {"id": 1, "type": "zoom", "factor": "2"},
    {"id": 1, "type": "zoom", "factor": 2, "speed": 1},
    {"id": -1, "type": "render_still"},
    {"type": "render_still"},
    {"id": 1, "type": "size", "width": 9000, "height": 10},
    {"id": 1, "type": "cut", "cut": {"slabs": {"axis": "w", "count": 2}}},
    {"id": 1, "type": "layout", "layout": {"progress": 2}},
    {"id": 1, "type": "pick", "x": 1.5, "y": 0},
    {"id": 1, "type": "set_scene", "scene": {"volume": "phantom:64", "colour": 1}},
    {"type": "error", "id": 1, "code": "oops", "field": "x", "message": "y"},
]
for b in bad:
    if v.is_valid(b):
        failures += 1
        print(f"FAIL accepted a bad message: {json.dumps(b)}")
print(f"{len(examples)} PROTOCOL.md examples ({len(acks)} acks checked against their request's result), "
      f"{len(bad)} bad messages, {len(bad_results)} bad results: {'ok' if not failures else str(failures) + ' failure(s)'}")
sys.exit(1 if failures else 0)
