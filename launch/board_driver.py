#!/usr/bin/env python3
"""A reference driver of the board's line protocol, version 2 (standard library only).

It starts a launcher whose board speaks the protocol on the launcher's stdin/stdout
(`backend = "lines"`, `stdio = "inherit"`, as in launch/lab.toml), plays the first episode
as a careful participant would, then ends the session by closing its input (the episode
running then is marked aborted), and waits for the launcher:

    python3 launch/board_driver.py aware launch launch/lab.toml --participants 1 --episodes 1

How it plays: it reads each episode's `task` and `board` lines; before each move it holds
the state gathering button until the state display appears (`screen state ...`), checks
that the display's taken edge (`edge=`, an index into the task line) ends in that state and
has the display's `last` colour, releases it, then presses the first next colour when it is
its turn, or waits for the robot's press (`sound`) when it is the robot's.

The protocol (see the README, "The line protocol"): in, one line each — `hello <version>`,
`press <colour>`, `hold <task|state|robot>`, `release <task|state|robot>`, `leave`; out —
`hello aware-board 2`, `rules ...`, `episode P K start`, `task ...`, `board human|robot ...`,
`screen task|state ...|robot ...|blank`, `shown <kind>`, `sound`, `buzz`,
`episode P K end mistakes=M time=T score=S`, `episode P K aborted mistakes=M time=T`.
"""

import queue
import subprocess
import sys
import threading
import time


def parse_task(line):
    """`task states=N start=S goal=G edges=F>T:actor:colour,...` as a dict."""
    fields = dict(word.split("=", 1) for word in line.split()[1:])
    edges = []
    for e in fields["edges"].split(","):
        ends, actor, colour = e.split(":")
        frm, to = ends.split(">")
        edges.append((int(frm), int(to), actor, colour))
    return {"states": int(fields["states"]), "start": int(fields["start"]),
            "goal": int(fields["goal"]), "edges": edges}


def parse_state(line):
    """`screen state S turn=T last=C next=C,C edge=I` as a dict."""
    words = line.split()
    fields = dict(w.split("=", 1) for w in words[3:])
    fields["state"] = int(words[2])
    fields["next"] = [c for c in fields["next"].split(",") if c]
    return fields


class Board:
    def __init__(self, command):
        self.proc = subprocess.Popen(command, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     text=True, bufsize=1)
        self.lines = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.put(line.rstrip("\n"))
        self.lines.put(None)

    def send(self, line):
        print(f"> {line}", flush=True)
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()

    def expect(self, *starts, timeout=60.0, end_ok=False):
        """The next line that starts with one of `starts` (the others are shown, skipped);
        with `end_ok`, `None` when the board's output ends first."""
        deadline = time.monotonic() + timeout
        while True:
            try:
                line = self.lines.get(timeout=max(deadline - time.monotonic(), 0.01))
            except queue.Empty:
                sys.exit(f"driver: no {starts} within {timeout} s")
            if line is None:
                if end_ok:
                    return None
                sys.exit(f"driver: the board's output ended while waiting for {starts}")
            print(f"< {line}", flush=True)
            if line.startswith(starts):
                return line


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    board = Board(sys.argv[1:])
    hello = board.expect("hello ")
    version = int(hello.split()[2])
    if version < 2:
        sys.exit(f"driver: the board speaks protocol {version}; this driver needs 2")
    print(f"driver: the board speaks protocol {version}", flush=True)
    board.send("hello 2")
    rules = dict(w.split("=", 1) for w in board.expect("rules ").split()[1:])
    start = board.expect("episode ")
    who = " ".join(start.split()[1:3])
    task = parse_task(board.expect("task "))
    human = board.expect("board human").split()[2].split(",")
    board.expect("board robot")
    print(f"driver: episode {who}: {task['states']} states, {len(task['edges'])} edges; "
          f"the human board is {human}", flush=True)
    time.sleep(int(rules["preview_ms"]) / 1000 / 10 + 0.1)  # the preview (at x10 here)
    while True:
        board.send("hold state")
        line = board.expect("screen state", f"episode {who} end")
        if line.startswith("episode"):
            break
        s = parse_state(line)
        board.send("release state")
        if s["edge"] != "-":
            frm, to, actor, colour = task["edges"][int(s["edge"])]
            assert to == s["state"] and colour == s["last"], f"the taken edge {s} is not {frm}>{to}"
            print(f"driver: came into {to} from {frm} by the {actor}'s {colour}", flush=True)
        if s["turn"] == "human":
            board.send(f"press {s['next'][0]}")
            time.sleep(0.05)
        else:
            line = board.expect("sound", f"episode {who} end")
            if line.startswith("episode"):
                break
    if not line.startswith(f"episode {who} end"):
        line = board.expect(f"episode {who} end")
    print(f"driver: {line}", flush=True)
    # The next episode begins; the person leaves during it: the end of the input.
    nxt = board.expect("episode ", timeout=30, end_ok=True)
    if nxt is not None and nxt.endswith("start"):
        board.proc.stdin.close()
        aborted = board.expect("episode ")
        print(f"driver: left: {aborted}", flush=True)
    code = board.proc.wait(timeout=60)
    print(f"driver: the launcher exited with {code}", flush=True)
    sys.exit(code)


if __name__ == "__main__":
    main()
