#!/usr/bin/env python3
"""Independent reader of a cartlab recording, for the Rust tests.

Usage: read_mcap.py FILE

Iterates every message with the official `mcap` package (CRCs validated), parses each as
JSON and validates it against its channel's JSON schema with the `jsonschema` package, then
prints one JSON line: {"counts": {topic: n}, "messages": total, "schemas": {topic: name}}.
Exits non-zero, with the reason on stderr, on any failure.

It also checks what the viewers need (src/record/schema.rs): every schema walks as
Foxglove's and Lichtblick's parser walks it (`"type": "object"` with `properties`, one type per
field, no `$ref`/`anyOf`/`allOf`, `oneOf` only of numeric constants, array items of a scalar
or object type), and the least `message_start_time` over the chunk indexes (the viewers'
timeline start) is the statistics' message start. JSON has no NaN: a `null` element of an
array (a non-finite per-channel value) is read as NaN before validation, as cartlab reads it;
a `null` anywhere else fails.

A protobuf channel (the 3D scene's `foxglove.SceneUpdate` and `foxglove.FrameTransforms`)
must carry a `protobuf` schema of a `foxglove.` type, and each of its messages must parse with
the class `mcap-protobuf-support` builds from that schema's descriptor set.
"""

import json
import math
import sys

SCALARS = ("boolean", "string", "number", "integer")


def viewer_walk(schema, path):
    """The viewers' parseJsonSchema walk, as a list of what it would reject."""
    if schema.get("type") != "object":
        return [f"{path}: type {schema.get('type')!r}, the viewers need 'object'"]
    if not isinstance(schema.get("properties"), dict):
        return [f"{path}: no properties"]
    errs = []
    for name, field in schema["properties"].items():
        p = f"{path}.{name}"
        for key in ("$ref", "anyOf", "allOf"):
            if key in field:
                errs.append(f"{p}: {key}")
        if isinstance(field.get("oneOf"), list):
            if not all(isinstance(a.get("const"), (int, float)) for a in field["oneOf"]):
                errs.append(f"{p}: oneOf alternatives must be numeric constants")
            continue
        t = field.get("type")
        if t in SCALARS:
            if t == "string" and field.get("contentEncoding") not in (None, "base64"):
                errs.append(f"{p}: contentEncoding {field.get('contentEncoding')!r}")
        elif t == "object":
            errs += viewer_walk(field, p)
        elif t == "array":
            items = field.get("items")
            it = items.get("type") if isinstance(items, dict) else None
            if it == "object":
                errs += viewer_walk(items, p)
            elif it not in SCALARS:
                errs.append(f"{p}: array items of type {it!r}")
        else:
            errs.append(f"{p}: type {t!r}")
    return errs


def nan_elements(value):
    """`null` array elements read as NaN (JSON has no NaN); nothing else changes."""
    if isinstance(value, list):
        return [math.nan if v is None else nan_elements(v) for v in value]
    if isinstance(value, dict):
        return {k: nan_elements(v) for k, v in value.items()}
    return value


def main(argv):
    if len(argv) != 2:
        print("usage: read_mcap.py FILE", file=sys.stderr)
        return 2
    try:
        import jsonschema
        from mcap.reader import make_reader
    except ImportError as e:
        print(f"missing Python package: {e}", file=sys.stderr)
        return 3

    counts = {}
    schemas = {}
    validators = {}
    total = 0
    with open(argv[1], "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        for schema, channel, message in reader.iter_messages():
            topic = channel.topic
            if channel.message_encoding == "protobuf":
                check_protobuf(topic, schema, message, validators, channel.id)
                schemas[topic] = schema.name
                counts[topic] = counts.get(topic, 0) + 1
                total += 1
                continue
            if channel.message_encoding != "json":
                raise SystemExit(f"{topic}: message encoding {channel.message_encoding!r}, expected 'json'")
            if schema is None or schema.encoding != "jsonschema":
                raise SystemExit(f"{topic}: no jsonschema schema")
            v = validators.get(channel.id)
            if v is None:
                doc = json.loads(schema.data)
                cls = jsonschema.validators.validator_for(doc)
                cls.check_schema(doc)
                rejected = viewer_walk(doc, schema.name)
                if rejected:
                    raise SystemExit(f"{topic}: the viewers would reject its schema: {rejected[:3]}")
                v = cls(doc)
                validators[channel.id] = v
                schemas[topic] = schema.name
            try:
                value = json.loads(message.data)
            except ValueError as e:
                raise SystemExit(f"{topic} message at log time {message.log_time}: not JSON: {e}")
            errors = sorted(v.iter_errors(nan_elements(value)), key=lambda e: list(e.path))
            if errors:
                raise SystemExit(
                    f"{topic} message at log time {message.log_time} fails its schema: "
                    f"{errors[0].message} at {list(errors[0].path)}"
                )
            if message.log_time != message.publish_time:
                raise SystemExit(f"{topic}: log time {message.log_time} != publish time {message.publish_time}")
            counts[topic] = counts.get(topic, 0) + 1
            total += 1
        summary = reader.get_summary()
        if summary is None or summary.statistics is None:
            raise SystemExit("no summary statistics")
        if summary.statistics.message_count != total:
            raise SystemExit(f"statistics say {summary.statistics.message_count} messages, read {total}")
        if total > 0 and summary.chunk_indexes:
            first = min(c.message_start_time for c in summary.chunk_indexes)
            if first != summary.statistics.message_start_time:
                raise SystemExit(
                    f"the chunk indexes start at {first} ns, the statistics at "
                    f"{summary.statistics.message_start_time} ns: the viewers' timeline would start at the first"
                )
        session = None
        for m in reader.iter_metadata():
            if m.name == "session":
                session = dict(m.metadata)
    print(json.dumps({"counts": counts, "messages": total, "schemas": schemas, "session": session}))
    return 0


def check_protobuf(topic, schema, message, decoders, channel_id):
    """Fails unless `message` parses as its schema's foxglove protobuf type."""
    if schema is None or schema.encoding != "protobuf" or not schema.name.startswith("foxglove."):
        raise SystemExit(f"{topic}: a protobuf channel needs a foxglove protobuf schema")
    decode = decoders.get(channel_id)
    if decode is None:
        from mcap_protobuf.decoder import DecoderFactory

        decode = DecoderFactory().decoder_for("protobuf", schema)
        if decode is None:
            raise SystemExit(f"{topic}: no protobuf decoder for {schema.name}")
        decoders[channel_id] = decode
    try:
        decode(message.data)
    except Exception as e:  # noqa: BLE001 - any parse failure is the finding
        raise SystemExit(f"{topic} message at log time {message.log_time}: not a {schema.name}: {e}")
    if message.log_time != message.publish_time:
        raise SystemExit(f"{topic}: log time {message.log_time} != publish time {message.publish_time}")


if __name__ == "__main__":
    sys.exit(main(sys.argv))
