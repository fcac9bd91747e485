"""A Foxglove WebSocket client written from the public protocol description (Foxglove's
ws-protocol spec, "Foxglove WebSocket protocol v1"), independent of the server's code: it
negotiates the subprotocol, reads `serverInfo` and `advertise`, subscribes by topic, decodes
binary Message Data frames (opcode 0x01, u32 subscription id, u64 log time in ns, little
endian, then the payload) and validates JSON payloads against the JSON schemas the server
advertised.

The spec names the subprotocol `foxglove.websocket.v1`; the Foxglove SDK's servers negotiate
the same protocol under the name `foxglove.sdk.v1`, so both are offered (the v1.1 schema-table
variant is not: its advertisements leave the schema out).

Modes (one JSON report on stdout at the end):
  watch URL SECONDS TOPIC...   read for SECONDS, validating a sample of every topic's messages
  stall URL SECONDS TOPIC...   subscribe, read nothing for SECONDS, then read what is left
  compare REPORT REC.mcap      a watch report against the session's recording: the same
                               schemas, and the same bytes at the same log time
"""

import json
import socket
import struct
import sys
import time
from urllib.parse import urlparse

import jsonschema
from mcap.reader import make_reader
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
OP_MESSAGE_DATA = 0x01
# Validate the first messages of a topic and one in this many after (validating every one in
# Python would make this client the slow one at 1 kHz).
VALIDATE_FIRST = 200
VALIDATE_EVERY = 25
# Messages of each topic kept verbatim (log time, payload) for `compare`.
RAW_KEPT = 20


def handshake(ws, topics):
    """serverInfo and advertise, then a subscription to each of `topics`; returns the
    serverInfo, {subscription id: channel} and {topic: compiled validator}."""
    info = None
    channels = {}
    deadline = time.monotonic() + 10
    while info is None or not all(t in channels for t in topics):
        if time.monotonic() > deadline:
            raise SystemExit(f"no advertisement of {topics} (got {sorted(channels)})")
        msg = ws.recv(timeout=10)
        if isinstance(msg, bytes):
            continue
        m = json.loads(msg)
        if m.get("op") == "serverInfo":
            info = m
        elif m.get("op") == "advertise":
            for c in m["channels"]:
                channels[c["topic"]] = c
    subs = {}
    validators = {}
    for sub_id, topic in enumerate(topics, start=1):
        c = channels[topic]
        subs[sub_id] = c
        if c.get("schemaEncoding") == "jsonschema":
            schema = json.loads(c["schema"])
            cls = jsonschema.validators.validator_for(schema)
            cls.check_schema(schema)
            validators[topic] = cls(schema)
    ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": i, "channelId": c["id"]} for i, c in subs.items()]}))
    return info, channels, subs, validators


def decode(frame):
    if len(frame) < 13 or frame[0] != OP_MESSAGE_DATA:
        return None
    sub_id, log_time = struct.unpack_from("<IQ", frame, 1)
    return sub_id, log_time, frame[13:]


class Report:
    def __init__(self, info, channels, subs):
        self.info = info
        self.advertised = {t: {k: c.get(k) for k in ("encoding", "schemaName", "schemaEncoding", "schema")} for t, c in channels.items()}
        self.subs = subs
        self.topics = {}
        self.errors = []

    def take(self, frame, validators):
        d = decode(frame)
        if d is None:
            return
        sub_id, log_time, payload = d
        c = self.subs.get(sub_id)
        if c is None:
            self.errors.append(f"a message on unknown subscription {sub_id}")
            return
        topic = c["topic"]
        t = self.topics.setdefault(topic, {"count": 0, "validated": 0, "ticks": [], "offsets_ns": [], "samples": [], "raw": []})
        t["count"] += 1
        if len(t["raw"]) < RAW_KEPT:
            t["raw"].append([log_time, payload.decode()])
        try:
            msg = json.loads(payload)
        except ValueError as e:
            self.errors.append(f"{topic}: not JSON: {e}")
            return
        n = t["count"]
        if topic in validators and (n <= VALIDATE_FIRST or n % VALIDATE_EVERY == 0):
            errs = [e.message for e in validators[topic].iter_errors(msg)]
            if errs:
                self.errors.append(f"{topic} message {n}: {errs[:3]}")
            t["validated"] += 1
        if "tick" in msg:
            t["ticks"].append(msg["tick"])
        if "t_s" in msg:
            # The log time is the session's start plus t_s: the same offset on every message.
            t["offsets_ns"].append(log_time - round(msg["t_s"] * 1e9))
        if len(t["samples"]) < 50 and topic != "/control/tick":
            t["samples"].append(msg)
        t["last_log_time"] = log_time

    def dump(self, **extra):
        out = {
            "server": {k: self.info.get(k) for k in ("name", "capabilities")},
            "advertised": self.advertised,
            "errors": self.errors,
            "topics": {},
        }
        for topic, t in self.topics.items():
            ticks = t["ticks"]
            out["topics"][topic] = {
                "count": t["count"],
                "validated": t["validated"],
                "first_tick": ticks[0] if ticks else None,
                "last_tick": ticks[-1] if ticks else None,
                "increasing": all(a < b for a, b in zip(ticks, ticks[1:])),
                "max_gap_ticks": max((b - a for a, b in zip(ticks, ticks[1:])), default=0),
                "offset_spread_ns": (max(t["offsets_ns"]) - min(t["offsets_ns"])) if t["offsets_ns"] else None,
                "offset_ns": min(t["offsets_ns"]) if t["offsets_ns"] else None,
                "last_log_time": t.get("last_log_time"),
                "samples": t["samples"],
                "raw": t["raw"],
            }
        out.update(extra)
        print(json.dumps(out))


def drain(ws, report, validators, seconds):
    """Takes binary frames into `report` for `seconds` or until the server goes quiet or
    closes; returns the close reason, or None."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        try:
            frame = ws.recv(timeout=max(0.01, end - time.monotonic()))
        except TimeoutError:
            return None
        except ConnectionClosed as e:
            return str(e)
        if isinstance(frame, bytes):
            report.take(frame, validators)
    return None


def watch(url, seconds, topics):
    with connect(url, subprotocols=SUBPROTOCOLS, open_timeout=10, max_size=None) as ws:
        info, channels, subs, validators = handshake(ws, topics)
        report = Report(info, channels, subs)
        closed = drain(ws, report, validators, seconds)
        report.dump(subprotocol=ws.subprotocol, closed=closed)


def stall(url, seconds, topics):
    # A small receive buffer and a small frame queue: the kernel and the library stop taking
    # data almost at once, as a hung viewer's would.
    u = urlparse(url)
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 16 * 1024)
    sock.connect((u.hostname, u.port))
    with connect(url, sock=sock, subprotocols=SUBPROTOCOLS, open_timeout=10, max_size=None, max_queue=4) as ws:
        info, channels, subs, _ = handshake(ws, topics)
        report = Report(info, channels, subs)
        subscribed_at = time.time_ns()
        time.sleep(seconds)
        resumed_at = time.time_ns()
        closed = drain(ws, report, {}, 5)
        report.dump(subscribed_at_ns=subscribed_at, resumed_at_ns=resumed_at, closed=closed)


def compare(report_path, mcap_path):
    report = json.load(open(report_path))
    schemas, messages = {}, {}
    with open(mcap_path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            if channel.message_encoding != "json":
                # The 3D scene's protobuf: tests/foxglove_live.rs compares its bytes itself.
                continue
            schemas[channel.topic] = (schema.name, schema.encoding, schema.data.decode(), channel.message_encoding)
            messages.setdefault((channel.topic, message.log_time), []).append(message.data.decode())
    mismatches, compared = [], 0
    for topic, a in report["advertised"].items():
        if topic not in schemas:
            continue
        if (a["schemaName"], a["schemaEncoding"], a["schema"], a["encoding"]) != schemas[topic]:
            mismatches.append(f"{topic}: advertised {a['schemaName']} differs from the recording's {schemas[topic][0]}")
    for topic, t in report["topics"].items():
        for log_time, payload in t["raw"]:
            recorded = messages.get((topic, log_time), [])
            if topic in schemas:
                compared += 1
                if payload not in recorded:
                    mismatches.append(f"{topic} at {log_time}: live {payload[:80]!r}, recorded {str(recorded)[:80]!r}")
    print(json.dumps({"recorded_topics": sorted(schemas), "compared": compared, "mismatches": mismatches}))


if __name__ == "__main__":
    mode, *args = sys.argv[1:]
    if mode == "compare":
        compare(*args)
    else:
        url, seconds, *topics = args
        {"watch": watch, "stall": stall}[mode](url, float(seconds), topics)
