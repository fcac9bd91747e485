#!/usr/bin/env python3
"""Rebuilds, from a cartlab recording alone, the controller settings in force at every tick,
and checks them against what the controller computed — without any of cartlab's code.

Usage: rebuild_settings.py FILE

Sources: the session metadata (`settings`, the resolved settings the session started with,
and `x_max_m`) and every applied `/control/params` message (each carries the complete settings
in force after it, and `x_max_m`). For every `/control/tick` with its `/cart/state`:

- the controller kind, x_d and x_max in force equal the tick's;
- h = x_max − x1 (the barrier of spec §3) equals the tick's `h`;
- V = ηᵀ P_ε η (the RES-CLF of spec §2) equals the tick's `v`, with η = [x1 − x_d, ẋ1],
  E = diag(1/ε, 1), P_ε = E P E and P the CARE solution of the double integrator
  Fᵀ P + P F − P G Gᵀ P + Q = 0, in closed form: P = [[b·c − q12, b], [b, c]] with
  b = √q11 and c = √(2b + q22);
- u_qp lies within [u_min, u_max] in force (every kind with input-bound rows);
- every applied `set NAME = VALUE` intent shows VALUE in the settings recorded after it.

Prints one JSON line with what was checked; exits 1 with the first mismatch on stderr.
"""

import json
import math
import sys

NAMES = {
    "x_d": lambda s, xm: s["y_d"][0],
    "x_max": lambda s, xm: xm,
    "delta1_max": lambda s, xm: s["uncertainty"]["delta1_max"],
    "delta2_max": lambda s, xm: s["uncertainty"]["delta2_max"],
    "delta2_min": lambda s, xm: s["uncertainty"]["delta2_min"],
    "p1": lambda s, xm: s["barrier"].get("p1"),
    "p2": lambda s, xm: s["barrier"].get("p2"),
    "lambda": lambda s, xm: s["barrier"].get("lambda"),
    "gamma": lambda s, xm: s["barrier"].get("gamma"),
    "epsilon": lambda s, xm: s["epsilon"],
    "slack_weight": lambda s, xm: s["slack_weight"],
    "u_min": lambda s, xm: s["u_min"][0],
    "u_max": lambda s, xm: s["u_max"][0],
    "a_max": lambda s, xm: s["a_max"],
    "q1": lambda s, xm: s["q"][0],
    "q2": lambda s, xm: s["q"][3],
}

WITHOUT_INPUT_BOUNDS = {"clf-qp"}


def clf_v(s, x1, v1):
    q11, q12, q22 = s["q"][0], s["q"][1], s["q"][3]
    b = math.sqrt(q11)
    c = math.sqrt(2.0 * b + q22)
    a = b * c - q12
    eps = s["epsilon"]
    e1, e2 = (x1 - s["y_d"][0]) / eps, v1
    return a * e1 * e1 + 2.0 * b * e1 * e2 + c * e2 * e2


def fail(msg):
    print(msg, file=sys.stderr)
    sys.exit(1)


def close(a, b, rel=1e-9, abs_=1e-12):
    return abs(a - b) <= max(abs_, rel * max(abs(a), abs(b)))


def main(argv):
    from mcap.reader import make_reader

    start = None
    params, ticks, states = [], {}, {}
    with open(argv[1], "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        for rec in reader.iter_metadata():
            if rec.name == "session":
                start = (json.loads(rec.metadata["settings"]), float(rec.metadata["x_max_m"]))
        f.seek(0)
        topics = ["/control/params", "/control/tick", "/cart/state"]
        for _schema, channel, message in make_reader(f).iter_messages(topics=topics):
            m = json.loads(message.data)
            if channel.topic == "/control/params" and m["applied"]:
                params.append(m)
            elif channel.topic == "/control/tick":
                ticks[m["tick"]] = m
            elif channel.topic == "/cart/state":
                states[m["tick"]] = m
    if start is None:
        fail("no session metadata with `settings` and `x_max_m`")
    params.sort(key=lambda p: p["tick"])

    # Every applied `set NAME = VALUE` shows VALUE in the settings recorded after it.
    edits = 0
    for p in params:
        if p.get("settings") is None:
            fail(f"/control/params at tick {p['tick']} has no settings")
        intent = p["intent"]
        if intent.startswith("set {"):
            pairs = intent[len("set {"):-1].split(", ")
        elif intent.startswith("set "):
            pairs = [intent[len("set "):]]
        else:
            continue
        for pair in pairs:
            name, value = pair.split(" = ")
            got = NAMES[name](p["settings"], p["x_max_m"])
            if got is None or not close(got, float(value)):
                fail(f"tick {p['tick']}: `{intent}` applied but the recorded settings say {name} = {got}")
            edits += 1

    settings, x_max = start
    i = 0
    checked = 0
    worst_v, worst_h = 0.0, 0.0
    kinds = set()
    for tick in sorted(ticks):
        while i < len(params) and params[i]["tick"] <= tick:
            settings, x_max = params[i]["settings"], params[i]["x_max_m"]
            i += 1
        t, st = ticks[tick], states.get(tick)
        if st is None:
            continue
        x1, v1 = st["x_m"][0], st["v_m_s"][0]
        if None in (x1, v1, t["v"], t["h"]):
            continue
        if t["controller"] != settings["kind"]:
            fail(f"tick {tick}: the tick ran {t['controller']}, the recording says {settings['kind']}")
        if not close(t["x_d_m"], settings["y_d"][0]) or not close(t["x_max_m"], x_max):
            fail(f"tick {tick}: x_d/x_max {t['x_d_m']}/{t['x_max_m']} vs rebuilt {settings['y_d'][0]}/{x_max}")
        h = x_max - x1
        worst_h = max(worst_h, abs(h - t["h"]))
        if not close(h, t["h"], 1e-9, 1e-12):
            fail(f"tick {tick}: h = {t['h']}, rebuilt {h}")
        v = clf_v(settings, x1, v1)
        worst_v = max(worst_v, abs(v - t["v"]) / max(1.0, abs(v)))
        if not close(v, t["v"], 1e-9, 1e-9):
            fail(f"tick {tick}: V = {t['v']}, rebuilt {v} (q {settings['q']}, eps {settings['epsilon']})")
        if settings["kind"] not in WITHOUT_INPUT_BOUNDS and not t["fallback"]:
            lo, hi = settings["u_min"][0], settings["u_max"][0]
            if not (lo - 1e-6 <= t["u_qp_n"] <= hi + 1e-6):
                fail(f"tick {tick}: u_qp {t['u_qp_n']} N outside the rebuilt [{lo}, {hi}] N")
        kinds.add(settings["kind"])
        checked += 1
    print(json.dumps({"ticks_checked": checked, "edits_checked": edits, "params": len(params),
                      "worst_v_rel_err": worst_v, "worst_h_err_m": worst_h, "kinds": sorted(kinds)}))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
