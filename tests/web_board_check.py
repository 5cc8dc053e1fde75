"""Plays one episode of the web board in a real browser (headless Chromium through Playwright),
as a participant would: the mouse and a finger on the page, the keyboard of a desk.

    web_board_check.py URL OUT_DIR CHROMIUM

The task is tests/person.rs's diamond: the robot presses first (yellow or red), the human then
presses the one next colour, the robot presses green into the goal. On the way: a wrong press
(it must buzz), a state gathering held by touch across its 1 s delay (screenshot), 200 holds of
the robot gathering button (the press -> screen round trip, timed in the page), a second tab
(view only), a reload of the participant's tab mid-episode (the session goes on). Writes
OUT_DIR/result.json and the screenshots; exits non-zero with a message on the first failure.
"""

import json
import os
import sys
import tempfile
import time

from playwright.sync_api import sync_playwright

URL, OUT, CHROMIUM = sys.argv[1], sys.argv[2], sys.argv[3]
# Playwright drives this machine's Chromium and never downloads one. Everything a browser
# would fetch on its own (updates, sync, field trials, QUIC probes) is off: the machines that
# run the tests have a closed network that refuses those connections, which would only slow
# the page down and make it flaky.
FLAGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--autoplay-policy=no-user-gesture-required",
]
result = {}


def log(msg):
    print(f"[web-board check] {msg}", flush=True)


def state(page, expr):
    return page.evaluate(f"() => {expr}")


def wait(page, expr, timeout_s=60):
    page.wait_for_function(f"() => {expr}", timeout=timeout_s * 1000)


def centre(page, selector):
    box = page.locator(selector).bounding_box()
    return box["x"] + box["width"] / 2, box["y"] + box["height"] / 2


def hold_with_mouse(page, selector):
    x, y = centre(page, selector)
    page.mouse.move(x, y)
    page.mouse.down()


def main():
    os.makedirs(OUT, exist_ok=True)
    # A fresh --user-data-dir, removed afterwards.
    with tempfile.TemporaryDirectory(prefix="aware-chromium-", ignore_cleanup_errors=True) as profile:
        play(profile)


def play(profile):
    with sync_playwright() as p:
        context = p.chromium.launch_persistent_context(
            profile, executable_path=CHROMIUM, headless=True, args=FLAGS,
            viewport={"width": 1180, "height": 720}, has_touch=True)
        page = context.pages[0] if context.pages else context.new_page()
        response = page.goto(URL)
        result["page_bytes"] = len(response.body())
        wait(page, "window.aware.role === 'participant' && window.aware.episode !== null")
        episode = state(page, "window.aware.episode")
        board = episode["task"]["human_board"]
        shown = page.eval_on_selector_all(".colour", "bs => bs.map(b => b.dataset.colour)")
        assert shown == board, f"the board's buttons {shown} are not the task's layout {board}"
        # The preview: the task display, with its countdown.
        wait(page, "document.getElementById('countdown').style.display === 'block'", 10)
        page.locator("#screen").screenshot(path=os.path.join(OUT, "task-display.png"))
        # The whole page during the preview, cut to what it shows (the README's picture).
        page.screenshot(path=os.path.join(OUT, "page-preview.png"),
                        clip={"x": 0, "y": 0, "width": 1080, "height": 570})
        log(f"preview shown ({episode['preview_ms']} ms); screenshots written")

        # A second tab is a view, not a second participant.
        viewer = context.new_page()
        viewer.goto(URL)
        wait(viewer, "window.aware.role === 'viewer' && window.aware.episode !== null")
        viewer.locator(".colour").first.dispatch_event("pointerdown")
        result["second_tab"] = state(viewer, "window.aware.role")
        # Even a page that sends a press by hand is refused: the board, not the page, decides.
        answer = viewer.evaluate("""() => new Promise((done) => {
            const ws = new WebSocket(`ws://${location.host}/ws`);
            ws.onopen = () => { ws.send(JSON.stringify({ t: "hello", tab: "intruder" }));
                                ws.send(JSON.stringify({ t: "press", colour: "red" })); };
            ws.onmessage = (e) => { const m = JSON.parse(e.data);
                                    if (m.t === "refused") { ws.close(); done(m.why); } };
            setTimeout(() => done(null), 10000);
        })""")
        assert answer, "a second tab's press was not refused"
        result["second_tab_press"] = answer
        viewer.close()
        log(f"a second tab views only; its press: {answer}")

        wait(page, "!(performance.now() < window.aware.previewUntil)", 40)
        # The robot presses first: its sound.
        wait(page, "window.aware.audio.some(a => a.kind === 'sound')", 30)
        log("the robot pressed (sound)")

        # A wrong press with the mouse: brown is no edge of the task. It buzzes.
        page.click('.colour[data-colour="brown"]')
        wait(page, "window.aware.audio.some(a => a.kind === 'buzz')", 10)
        log("a wrong press buzzed")

        # The state gathering, held by a finger across its 1 s delay.
        cdp = context.new_cdp_session(page)
        x, y = centre(page, '.gather[data-kind="state"]')
        cdp.send("Input.dispatchTouchEvent", {"type": "touchStart", "touchPoints": [{"x": x, "y": y}]})
        t0 = time.monotonic()
        wait(page, "window.aware.screen && window.aware.screen.content === 'state'", 10)
        held_s = time.monotonic() - t0
        screen = state(page, "window.aware.screen")
        page.locator("#screen").screenshot(path=os.path.join(OUT, "state-display.png"))
        page.screenshot(path=os.path.join(OUT, "page.png"))
        caption = state(page, "document.getElementById('caption').textContent")
        cdp.send("Input.dispatchTouchEvent", {"type": "touchEnd", "touchPoints": []})
        wait(page, "window.aware.held === null && window.aware.screen.content === 'blank'", 10)
        result["state_display"] = {"screen": screen, "caption": caption, "held_s": held_s}
        log(f"state display after {held_s:.2f} s of holding: {caption}")
        assert screen["turn"] == "human", screen
        assert held_s >= 0.9, f"the state display came after {held_s:.2f} s, before its 1 s delay"

        # Round trips: 200 holds of the robot gathering button (its display is immediate).
        page.evaluate("() => { window.aware.samples = []; }")
        for i in range(200):
            hold_with_mouse(page, '.gather[data-kind="robot"]')
            wait(page, f"window.aware.samples.length >= {2 * i + 1}", 10)
            if i == 0:
                page.locator("#screen").screenshot(path=os.path.join(OUT, "robot-display.png"))
            page.mouse.up()
            wait(page, f"window.aware.samples.length >= {2 * i + 2}", 10)
        samples = state(page, "window.aware.samples")
        holds = sorted(s["ms"] for s in samples if s["what"] == "hold robot")
        q = lambda xs, f: xs[min(len(xs) - 1, int(f * len(xs)))]
        result["round_trip_ms"] = {"n": len(holds), "p50": q(holds, 0.5), "p99": q(holds, 0.99),
                                   "max": holds[-1]}
        log(f"press -> screen over {len(holds)} holds: p50 {q(holds, 0.5):.2f} ms, "
            f"p99 {q(holds, 0.99):.2f} ms")

        # The socket alone (the board answers a ping without the graph), for comparison.
        pings = sorted(page.evaluate("async () => { const xs = []; "
                                     "for (let i = 0; i < 200; i++) xs.push(await window.aware.ping()); "
                                     "return xs; }"))
        result["socket_round_trip_ms"] = {"n": len(pings), "p50": q(pings, 0.5),
                                          "p99": q(pings, 0.99), "max": pings[-1]}
        log(f"page -> board -> page without the graph over {len(pings)} pings: "
            f"p50 {q(pings, 0.5):.2f} ms, p99 {q(pings, 0.99):.2f} ms")

        # The right press, on the desk's keypad.
        colour = screen["next"][0]
        key = {0: "7", 1: "8", 2: "9", 3: "4", 4: "5", 5: "6", 6: "1", 7: "2", 8: "3"}[board.index(colour)]
        page.keyboard.press(f"Numpad{key}")
        wait(page, f"window.aware.samples.some(s => s.what === 'press')", 10)
        log(f"pressed {colour} with keypad {key}")

        # A reload mid-episode: the same tab goes on as the participant, where the session is.
        page.reload()
        wait(page, "window.aware.role === 'participant' && window.aware.episode !== null")
        again = state(page, "window.aware.episode")
        assert (again["participant"], again["episode"]) == (episode["participant"], episode["episode"])
        result["reload"] = {"role": state(page, "window.aware.role"), "episode": again["episode"]}
        log("reloaded: the episode goes on")

        # The robot presses green into the goal: the episode's end with its score.
        wait(page, "window.aware.end !== null", 60)
        end = state(page, "window.aware.end")
        result["end"] = end
        page.locator("#screen").screenshot(path=os.path.join(OUT, "end.png"))
        log(f"episode over: {end}")
        # Idle: the page stays open while the test measures the graph's CPU.
        result["idle_page_open"] = True
        with open(os.path.join(OUT, "result.json"), "w") as f:
            json.dump(result, f, indent=1)
        print("READY-FOR-IDLE", flush=True)
        sys.stdin.readline()
        context.close()


if __name__ == "__main__":
    main()
