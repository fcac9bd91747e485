#!/usr/bin/env python3
"""Independent reader of a cartlab recording, for the Rust tests.

Usage: read_mcap.py FILE

Iterates every message with the official `mcap` package (CRCs validated), parses each as
JSON and validates it against its channel's JSON schema with the `jsonschema` package, then
prints one JSON line: {"counts": {topic: n}, "messages": total, "schemas": {topic: name}}.
Exits non-zero, with the reason on stderr, on any failure.
"""

import json
import sys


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
            if channel.message_encoding != "json":
                raise SystemExit(f"{topic}: message encoding {channel.message_encoding!r}, expected 'json'")
            if schema is None or schema.encoding != "jsonschema":
                raise SystemExit(f"{topic}: no jsonschema schema")
            v = validators.get(channel.id)
            if v is None:
                doc = json.loads(schema.data)
                cls = jsonschema.validators.validator_for(doc)
                cls.check_schema(doc)
                v = cls(doc)
                validators[channel.id] = v
                schemas[topic] = schema.name
            try:
                value = json.loads(message.data)
            except ValueError as e:
                raise SystemExit(f"{topic} message at log time {message.log_time}: not JSON: {e}")
            errors = sorted(v.iter_errors(value), key=lambda e: list(e.path))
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
        session = None
        for m in reader.iter_metadata():
            if m.name == "session":
                session = dict(m.metadata)
    print(json.dumps({"counts": counts, "messages": total, "schemas": schemas, "session": session}))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
