"""The well-known channels of a cartlab recording, read with the `mcap` reader and decoded
from the file's own schemas (`mcap-protobuf-support` builds the protobuf classes from the
FileDescriptorSet each schema record carries; nothing of cartlab's or the Foxglove SDK's code).

Usage: read_scene.py REC.mcap
Prints one JSON object: the channels' encodings and schema names, and, by log time (ns, as
text), each /scene update's entities (id, frame, frame_locked, first cube's x and colour,
first arrow's length and direction, texts), each /tf transform's child frame and x, each
/events/log message, and the /sim/truth, /control/tick and /events messages to compare with.
"""

import json
import sys

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory


def entity(e):
    out = {"id": e.id, "frame": e.frame_id, "frame_locked": e.frame_locked, "texts": [t.text for t in e.texts]}
    if e.cubes:
        c = e.cubes[0]
        out["cube_x"] = c.pose.position.x
        out["cube_color"] = [c.color.r, c.color.g, c.color.b, c.color.a]
    if e.arrows:
        a = e.arrows[0]
        out["arrow_length"] = a.shaft_length + a.head_length
        # Rotated half a turn about z (quaternion z = 1) the arrow points along -x.
        out["arrow_sign"] = -1 if abs(a.pose.orientation.z) > 0.5 else 1
    return out


def main(path):
    report = {"channels": {}, "scene": [], "tf": [], "log": [], "truth": {}, "tick": {}, "events": []}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        for ch in summary.channels.values():
            schema = summary.schemas.get(ch.schema_id)
            report["channels"][ch.topic] = {
                "message_encoding": ch.message_encoding,
                "schema_name": schema.name if schema else None,
                "schema_encoding": schema.encoding if schema else None,
            }
        for _schema, ch, msg, decoded in reader.iter_decoded_messages(topics=["/scene", "/tf"], log_time_order=True):
            t = str(msg.log_time)
            if ch.topic == "/scene":
                report["scene"].append({"t": t, "entities": [entity(e) for e in decoded.entities]})
            else:
                report["tf"].append(
                    {"t": t, "frames": [[tr.parent_frame_id, tr.child_frame_id, tr.translation.x] for tr in decoded.transforms]}
                )
        f.seek(0)
        reader = make_reader(f)
        for _schema, ch, msg in reader.iter_messages(topics=["/events/log", "/sim/truth", "/control/tick", "/events"]):
            t = str(msg.log_time)
            body = json.loads(msg.data)
            if ch.topic == "/events/log":
                report["log"].append({"t": t, "msg": body})
            elif ch.topic == "/sim/truth":
                report["truth"][t] = {"x_m": body["x_m"], "table_accel_m_s2": body.get("table_accel_m_s2")}
            elif ch.topic == "/control/tick":
                report["tick"][t] = {"x_max_m": body["x_max_m"], "x_d_m": body["x_d_m"], "safety": body["safety"]}
            else:
                report["events"].append({"t": t, "msg": body})
    print(json.dumps(report))


if __name__ == "__main__":
    main(sys.argv[1])
