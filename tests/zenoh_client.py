"""A Python client of a running aware session over Zenoh (eclipse-zenoh), as a lab's own
script would be: it reads the live belief in its named JSON form and, with --press, takes the
board's part for a moment: it presses a button of the running episode and then leaves, which
ends the session.

    python zenoh_client.py --connect tcp/127.0.0.1:7447 --site lab [--press] [--estimates N]

It holds the liveliness token aware/<site>/bridge/python, so a bridge with
wait_for = ["python"] begins the session once it is there. It prints one JSON line at the end:
what it received and what it pressed.
"""

import argparse
import json
import sys
import threading
import time

import zenoh


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--connect", required=True)
    ap.add_argument("--site", default="lab")
    ap.add_argument("--estimates", type=int, default=20, help="stop after this many estimates")
    ap.add_argument("--press", action="store_true", help="press a button, then leave")
    ap.add_argument("--timeout", type=float, default=60.0)
    args = ap.parse_args()

    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("connect/endpoints", json.dumps([args.connect]))
    conf.insert_json5("listen/endpoints", "[]")
    conf.insert_json5("scouting/multicast/enabled", "false")
    # The package's shared memory (on by default; aware's bridge has none) leaves a segment in
    # /dev/shm at every run, even a clean one: off.
    conf.insert_json5("transport/shared_memory/enabled", "false")
    site = args.site
    done = threading.Event()
    lock = threading.Lock()
    seen = {"estimates": 0, "estimate_keys": [], "events": 0, "kinds": [], "pressed": None,
            "echoed": False, "left": False, "p_state_sums": []}
    task = {}

    with zenoh.open(conf) as session:
        buttons = session.declare_publisher(f"aware/{site}/json/board/buttons")

        def press(body):
            buttons.put(json.dumps(body))

        def on_graph(sample):
            t = json.loads(sample.payload.to_string())
            with lock:
                task[(t["participant"], t["episode"])] = t

        def on_event(sample):
            e = json.loads(sample.payload.to_string())
            with lock:
                seen["events"] += 1
                if e["kind"] not in seen["kinds"]:
                    seen["kinds"].append(e["kind"])
                if not args.press:
                    return
                if e["kind"] == "preview_end" and seen["pressed"] is None:
                    t = task.get((e["participant"], e["episode"]))
                    colour = "red"
                    if t is not None:
                        human = [x for x in t["edges"]
                                 if x["from"] == t["start"] and x["actor"] == "human"]
                        if human:
                            colour = human[0]["colour"]
                    seen["pressed"] = colour
                    press({"kind": "press", "colour": colour})
                elif (e["kind"] == "human_press" and seen["pressed"] is not None
                      and e.get("colour") == seen["pressed"] and not seen["left"]):
                    seen["echoed"] = True
                    seen["left"] = True
                    press({"kind": "leave"})
                elif e["kind"] in ("episode_end", "aborted") and seen["left"]:
                    done.set()

        def on_estimate(sample):
            m = json.loads(sample.payload.to_string())
            with lock:
                seen["estimates"] += 1
                seen["estimate_keys"] = sorted(m.keys())
                seen["p_state_sums"].append(round(sum(m["p_state"]), 6))
                if not args.press and seen["estimates"] >= args.estimates:
                    done.set()

        subs = [
            session.declare_subscriber(f"aware/{site}/json/task/graph", on_graph),
            session.declare_subscriber(f"aware/{site}/json/task/events", on_event),
            session.declare_subscriber(f"aware/{site}/json/belief/estimate", on_estimate),
        ]
        token = session.liveliness().declare_token(f"aware/{site}/bridge/python")
        finished = done.wait(args.timeout)
        time.sleep(0.2)
        token.undeclare()
        for s in subs:
            s.undeclare()
        with lock:
            seen["finished"] = finished
            seen["p_state_sums"] = seen["p_state_sums"][:5]
            print(json.dumps(seen), flush=True)
    return 0 if finished else 1


if __name__ == "__main__":
    sys.exit(main())
