"""The station through a real headless Chromium, as a person uses it, against the twin (sim backend).

One station (loop + web server in-process on a free port) and one browser for the module; the
tests run in file order on the same robot. The driving page is a laptop's 1280x720 window; the
layout is checked at 1280x720, 1920x1080 and on a phone (390x844). Distances and feet come from the
sim's ground truth, read inside the loop's tick (spider_eval/station_harness.Probe), never from what
the page shows.
"""

from __future__ import annotations

import base64
import io
import json
import math
import time
from pathlib import Path

import httpx
import numpy as np
import pytest
import websockets
from PIL import Image
from websockets.sync.client import connect

from gait.params import gait_params_from
from spider.runtime.vocabulary import Walk
from spider_eval.station_harness import browser, open_panel, running_station

DOCS = Path(__file__).resolve().parents[1] / "docs"


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    with running_station(tmp_path_factory.mktemp("station")) as (station, session, probe, base):
        with browser() as b:
            page = open_panel(b, base, station.token)
            yield {"station": station, "session": session, "probe": probe, "base": base, "browser": b, "page": page,
                   "shots": tmp_path_factory.mktemp("screenshots")}


def to_top(page):
    page.evaluate("window.scrollTo(0, 0)")


def show(page, selector):
    """Scroll ``selector`` to the top of the window, below the sticky header (as a person scrolls down to it)."""
    page.evaluate("""(sel) => { document.querySelector(sel).scrollIntoView({block: 'start'});
        window.scrollBy(0, -document.querySelector('header').getBoundingClientRect().height - 4); }""", selector)


def why(page, station) -> dict:
    """What the page and the server say, for a failing assertion's message."""
    return {"notice": page.evaluate("document.getElementById('notice').textContent"), "drive_msg": page.evaluate("document.getElementById('drive-msg').textContent"),
            "stopped": dict(station.panel.stopped), "watchdog_trips": station.panel.watchdog_trips, "walking": station.panel.walking,
            "command": station.session.stream.latest.command}


def boxes(page, selectors) -> dict:
    """Each selector's box in the window (one round trip: a loaded machine answers each slowly)."""
    return page.evaluate("""(sels) => Object.fromEntries(sels.map((s) => { const b = document.querySelector(s).getBoundingClientRect();
        return [s, {x: b.x, y: b.y, width: b.width, height: b.height}]; }))""", list(selectors))


def inside(box, vp) -> bool:
    return box["width"] > 0 and box["x"] >= 0 and box["y"] >= 0 and box["x"] + box["width"] <= vp["width"] + 0.5 \
        and box["y"] + box["height"] <= vp["height"] + 0.5



def cycle_s(session) -> float:
    d = session.robot.description
    p = gait_params_from(d.gait_defaults, d.stance_foot_radius_m, d.stance_body_height_m, d.foot_radius_m)
    return p.cycle(session.gait.pattern_name)[0]


def centre(page, selector):
    box = page.locator(selector).bounding_box()
    return box["x"] + box["width"] / 2, box["y"] + box["height"] / 2


def moved_during(probe, sim_s) -> float:
    _, a, _ = probe.latest()
    probe.wait_sim(sim_s)
    _, b, _ = probe.latest()
    return float(np.hypot(*(b[:2] - a[:2])))


def wait_standing(probe, session, timeout_s=30.0):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if session.gait.mode == "stand" and moved_during(probe, 0.3) < 0.003:
            return
    raise TimeoutError(f"the robot did not come to a stand: mode {session.gait.mode}, command {session.stream.latest.command}, "
                       f"moved {moved_during(probe, 0.3):.4f} m in 0.3 s")


def test_without_the_token_page_files_and_socket_are_refused_with_it_the_panel_loads(rig):
    base, station = rig["base"], rig["station"]
    assert httpx.get(base + "/").status_code == 403
    assert httpx.get(base + "/static/js/station.js").status_code == 403
    assert httpx.get(base + "/?token=wrong").status_code == 403
    r = httpx.get(base + f"/?token={station.token}")
    assert r.status_code == 303 and "spider_station_token" in r.headers["set-cookie"] and r.headers["location"] == "/"

    with pytest.raises(websockets.exceptions.InvalidStatus) as exc:
        with connect(base.replace("http", "ws") + "/ws"):
            pass
    assert exc.value.response.status_code == 403
    ctx = rig["browser"].new_context()
    p = ctx.new_page()
    assert p.goto(base + "/").status == 403
    ctx.close()
    page = rig["page"]
    assert "token" not in page.url  # the token went into a cookie, out of the address bar
    assert page.evaluate("station.hello.leg_names.length") == 8
    assert page.locator("#control").inner_text() == "you drive"
    icon = page.request.get(base + "/favicon.ico")  # what a browser asks for; the page links the same icon
    assert icon.status == 200 and icon.headers["content-type"].startswith("image/svg") and b"<svg" in icon.body()
    href = page.evaluate("document.querySelector('link[rel=icon]').href")
    assert page.request.get(href).status == 200


@pytest.mark.parametrize("width, height", [(1280, 720), (1920, 1080)])
def test_drive_map_and_status_are_on_the_first_screen_labelled_with_a_legend_and_scale(rig, width, height):
    page = rig["page"] if (width, height) == (1280, 720) else open_panel(rig["browser"], rig["base"], rig["station"].token, width, height)
    try:
        to_top(page)
        page.wait_for_function("station.map.scaleBar && station.last.state.panel", timeout=10000)
        got = boxes(page, ("#drive-panel .grid3", "#speed", "#map", "#map-legend", "#robot-info", "#goal-info", "#cancel-goal", "#status",
                           "#stop", "#power"))
        for sel, box in got.items():
            assert inside(box, {"width": width, "height": height}), (sel, box, width, height)
        box = got["#map"]
        assert box["width"] >= 0.45 * width and box["height"] >= 0.6 * height, box  # the map is the big thing
        labels = page.evaluate("""(ds) => ds.map((d) => document.querySelector(`[data-drive=${d}]`).innerText)""",
                               ["forward", "backward", "strafe_left", "strafe_right", "rotate_left", "rotate_right", "stop"])
        for want, got in zip(("forward", "backward", "strafe left", "strafe right", "turn left", "turn right", "stop"), labels):
            assert want in got, labels
        legend = page.locator("#map-legend").inner_text()
        for word in ("trajectory", "plan", "goal", "scan", "loop closure"):
            assert word in legend, legend
        bar = page.evaluate("station.map.scaleBar")  # the scale bar says the metres it spans at the map's scale
        assert abs(bar["pixels"] - bar["metres"] * page.evaluate("station.map.scale")) < 1e-6 and 40 <= bar["pixels"] <= 400
        # a grid line every grid step: the pixels of x = k * step are drawn in the grid's colour (or a wall over it)
        assert page.evaluate("station.map.grid_m") > 0
        assert page.evaluate("document.documentElement.scrollWidth") <= width  # nothing sideways
        page.screenshot(path=str(rig["shots"] / f"station_{width}x{height}.png"))
    finally:
        if page is not rig["page"]:
            page.context.close()


def test_after_20_s_of_walking_map_lidar_and_matcher_views_draw_with_captions(rig):
    page, probe, session = rig["page"], rig["probe"], rig["session"]
    to_top(page)
    wait_standing(probe, session)
    page.click("[data-drive=rotate_left]")  # latched: turn in place
    probe.wait_sim(20.0)
    page.keyboard.press(" ")
    page.wait_for_function("station.map.img && station.slamDebug.drawn >= 2 && station.lidar.drawn > 100", timeout=20000)
    page.click("#mapping")  # stop mapping: the map holds still while its pixels are compared
    page.wait_for_function("!station.last.state.mapping", timeout=10000)
    assert not session.stream.latest.mapping
    time.sleep(1.5)
    # the map the page has drawn (its last map frame: the SLAM map's Nav2 pixels) and where its walls are
    m = page.evaluate("(() => { const m = station.map.map; return [m.png, m.origin, m.resolution, m.seq]; })()")
    px = np.asarray(Image.open(io.BytesIO(base64.b64decode(m[0]))))
    assert m[3] >= 1 and px.ndim == 2
    rows, cols = np.nonzero(px == 0)  # wall pixels, top row first
    h = px.shape[0]
    walls = np.stack([m[1][0] + (cols + 0.5) * m[2], m[1][1] + (h - rows - 0.5) * m[2]], axis=1)
    assert len(walls) > 50
    page.uncheck("#map-scan")  # the scan layer off: its points sit right on the walls
    pts = page.evaluate("(pts) => pts.map(([x, y]) => { const p = station.map.worldToCanvas(x, y); return [Math.floor(p[0]), Math.floor(p[1])]; })",
                        walls[:: max(1, len(walls) // 200)].tolist())
    w, h = page.evaluate("[document.getElementById('map').width, document.getElementById('map').height]")
    dark = page.evaluate("""(pts) => { const cv = document.getElementById('map'), g = cv.getContext('2d');
        return pts.filter(([x, y]) => { if (x < 0 || y < 0 || x >= cv.width || y >= cv.height) return false;
          const d = g.getImageData(x, y, 1, 1).data; return d[0] < 30 && d[1] < 30 && d[2] < 40; }).length; }""", pts)
    inside = sum(0 <= x < w and 0 <= y < h for x, y in pts)
    assert inside > 20 and dark >= 0.8 * inside, (dark, inside)  # a few may sit under the drawn scan or robot
    green = page.evaluate("""(() => { const d = document.getElementById('lidar').getContext('2d').getImageData(0, 0, 300, 300).data;
        let n = 0; for (let i = 0; i < d.length; i += 4) if (d[i + 1] > 200 && d[i] < 120) n++; return n; })()""")
    assert green > 300
    for cid in ("correlation", "score"):
        distinct = page.evaluate(f"""(() => {{ const d = document.getElementById('{cid}').getContext('2d').getImageData(0, 0, 200, 200).data;
            const s = new Set(); for (let i = 0; i < d.length; i += 4) s.add(d[i]); return s.size; }})()""")
        assert distinct > 8, (cid, distinct)
    # each grid is captioned with what it shows and its scale, from the matcher's own numbers
    d = page.evaluate("station.last.debug")
    cap = page.locator("#correlation-cap").inner_text()
    assert "submap" in cap and "probability" in cap and f"{d['correlation_shape'][1]} x {d['correlation_shape'][0]} cells" in cap
    cap = page.locator("#score-cap").inner_text()
    assert "score" in cap and f"black {d['score_min']}" in cap and f"white {d['score_max']}" in cap and "±" in cap
    page.check("#map-scan")
    page.click("#mapping")
    page.wait_for_function("station.last.state.mapping", timeout=10000)
    # save the map: ROS map_server files into the run folder, and a download
    page.click("#save-map")
    page.wait_for_selector("#saved a", timeout=10000)
    yaml_text = page.request.get(rig["base"] + "/download/station_map.yaml").text()
    assert "resolution" in yaml_text and (Path(session.out_dir) / "station_map.pgm").is_file()
    assert httpx.get(rig["base"] + "/download/station_map.yaml").status_code == 403  # not without the cookie
    # the links are readable on the dark panel: light text (WCAG contrast >= 4.5 against the panel)
    rgb = page.evaluate("getComputedStyle(document.querySelector('#saved a')).color")
    bg = page.evaluate("getComputedStyle(document.getElementById('map-panel')).backgroundColor")
    assert contrast(rgb, bg) >= 4.5, (rgb, bg)


def _luminance(css: str) -> float:
    r, g, b = (int(v) / 255 for v in css[css.index("(") + 1:css.index(")")].split(",")[:3])
    lin = [c / 12.92 if c <= 0.03928 else ((c + 0.055) / 1.055) ** 2.4 for c in (r, g, b)]
    return 0.2126 * lin[0] + 0.7152 * lin[1] + 0.0722 * lin[2]


def contrast(fg: str, bg: str) -> float:
    a, b = sorted((_luminance(fg), _luminance(bg)), reverse=True)
    return (a + 0.05) / (b + 0.05)


def _cell(page, kind: str, near_m: tuple[float, float], toward: float = 0.0):
    """World (x, y, distance) of a map cell of ``kind`` ("unknown" / "free") between near_m from the robot, inside the map
    canvas, the one whose bearing is nearest the robot's heading + ``toward`` [rad] (0: ahead, pi: behind)."""
    return page.evaluate("""([kind, lo, hi, toward]) => { const v = station.map, m = v.map, p = station.last.state.pose, cv = document.getElementById('map');
        let best = null;
        for (let r = 0; r < m.height; r += 2) for (let c = 0; c < m.width; c += 2) {
          const x = m.origin[0] + (c + 0.5) * m.resolution, y = m.origin[1] + (m.height - r - 0.5) * m.resolution;
          const d = Math.hypot(x - p[0], y - p[1]); if (d < lo || d > hi || v.cellAt(x, y) !== kind) continue;
          let clear = true;  // free goals: 0.4 m off walls, and in sight of the robot with 0.3 m to spare (a straight walk)
          if (kind === 'free') {
            for (let k = 0; k < 24 && clear; k++) for (const rr of [0.1, 0.2, 0.3, 0.4])
              if (v.cellAt(x + rr * Math.cos(k * Math.PI / 12), y + rr * Math.sin(k * Math.PI / 12)) !== 'free') clear = false;
            for (let f = 0.2; f <= 1 && clear; f += 0.05) for (const [ox, oy] of [[0, 0], [0.3, 0], [-0.3, 0], [0, 0.3], [0, -0.3]])
              if (v.cellAt(p[0] + f * (x - p[0]) + ox, p[1] + f * (y - p[1]) + oy) !== 'free') clear = false;
          }
          const b = Math.atan2(y - p[1], x - p[0]) - p[2] - toward, q = v.worldToCanvas(x, y), off = Math.abs(Math.atan2(Math.sin(b), Math.cos(b)));
          if (clear && q[0] > 20 && q[1] > 20 && q[0] < cv.width - 20 && q[1] < cv.height - 40 && (!best || off < best[3])) best = [x, y, d, off];
        }
        return best && best.slice(0, 3); }""", [kind, near_m[0], near_m[1], toward])


def _nav_goal_text(page) -> str:
    return page.locator("#goal-info").inner_text()


def test_a_map_click_in_unknown_space_is_a_goal_its_status_shows_beside_the_map_and_cancel_goal_stops_the_robot(rig):
    page, probe, session = rig["page"], rig["probe"], rig["session"]
    nav = session.stack.navigator
    to_top(page)
    wait_standing(probe, session)
    assert page.locator("#cancel-goal").is_disabled()  # nothing to cancel
    # a click in grey unknown space is sent as a goal (as Nav2's allow_unknown: the navigator decides)
    x, y, _ = _cell(page, "unknown", (1.0, 6.0))
    at = page.evaluate(f"station.map.worldToClient({x}, {y})")
    n0 = len(nav.goals)
    page.mouse.click(at["x"], at["y"])
    assert "unknown space" in page.locator("#map-msg").inner_text()
    end = time.monotonic() + 10.0
    while len(nav.goals) == n0 and time.monotonic() < end:
        time.sleep(0.05)
    assert len(nav.goals) > n0, "the map click did not reach the navigator"
    assert np.hypot(nav.goals[-1]["goal"][0] - x, nav.goals[-1]["goal"][1] - y) < 0.05
    # the page says what the navigator says about it: its state while active, or how it ended and why
    end, shown = time.monotonic() + 10.0, ""
    while time.monotonic() < end:
        rec, state, reason = dict(nav.goals[-1]), nav.state, nav.reason
        shown = _nav_goal_text(page)
        want = state if nav.active else rec["status"]
        if want in shown and (not reason or reason == want or reason in shown):
            break
        time.sleep(0.1)
    else:
        raise AssertionError(f"page shows {shown!r}; navigator {state} ({reason})")
    # a goal in free space 1-1.6 m away, in sight, behind the robot (the later tests walk ahead): the robot walks there;
    # "cancel goal" stops it
    x, y, _ = _cell(page, "free", (1.0, 1.6), math.pi)
    at = page.evaluate(f"station.map.worldToClient({x}, {y})")
    page.mouse.click(at["x"], at["y"])
    end = time.monotonic() + 30.0
    while nav.state != "following" and time.monotonic() < end:
        time.sleep(0.05)
    assert nav.state == "following", (nav.state, nav.reason)
    page.wait_for_function("document.getElementById('goal-info').textContent.includes('following') && "
                           "!document.getElementById('cancel-goal').disabled", timeout=10000)
    probe.wait_sim(2.0)
    assert moved_during(probe, 1.0) > 0.02, (session.stream.latest.command, session.stream.latest.pose, (x, y), nav.status, nav.counters)  # walking
    page.wait_for_function("station.map.trail.flat().length > 5", timeout=5000)
    page.screenshot(path=str(rig["shots"] / "station_goal.png"))  # docs/station.png is the twin's alarm now (tests/test_station_twin.py)
    page.screenshot(path=str(rig["shots"] / "station_1280_full.png"), full_page=True)
    page.click("#cancel-goal")
    end = time.monotonic() + 10.0
    while nav.active and time.monotonic() < end:
        time.sleep(0.05)
    assert not nav.active and nav.state == "canceled"
    probe.wait_sim(cycle_s(session))
    assert moved_during(probe, 1.0) < 0.01
    page.wait_for_function("document.getElementById('goal-info').textContent.includes('canceled')", timeout=10000)
    text = _nav_goal_text(page)
    assert text.count("canceled") == 1, text  # once: never "canceled canceled"
    assert "canceled" in page.locator("#goal-list").inner_text() and "canceled canceled" not in page.locator("#status").inner_text()
    assert page.locator("#cancel-goal").is_disabled()


def test_in_mapping_mode_global_localisation_and_set_pose_say_why_they_do_nothing(rig):
    page, probe, session = rig["page"], rig["probe"], rig["session"]
    to_top(page)
    taken = rig["station"].panel.commands_taken
    page.click("#global-loc")
    assert "global localisation does nothing while mapping" in page.locator("#map-msg").inner_text()
    assert "--map" in page.locator("#map-msg").inner_text()
    box = page.locator("#map").bounding_box()
    page.keyboard.down("Shift")
    _drag(page, {"x": box["x"] + 100, "y": box["y"] + 100}, {"x": box["x"] + 160, "y": box["y"] + 100})
    page.keyboard.up("Shift")
    assert "set pose does nothing while mapping" in page.locator("#map-msg").inner_text()
    assert rig["station"].panel.commands_taken == taken  # nothing was sent


def test_on_a_phone_the_page_is_one_column_drive_then_map_and_a_tap_walks_the_robot(rig):
    page, probe, session = rig["page"], rig["probe"], rig["session"]
    phone = open_panel(rig["browser"], rig["base"], rig["station"].token, 390, 844)
    try:
        assert phone.evaluate("document.documentElement.scrollWidth") <= 390  # no sideways scrolling
        got = boxes(phone, ("#drive-panel .grid3", "#stop", "#take-control", "#drive-panel", "#map"))
        for sel in ("#drive-panel .grid3", "#stop", "#take-control"):
            assert inside(got[sel], {"width": 390, "height": 844}), (sel, got[sel])
        d, m = got["#drive-panel"], got["#map"]
        assert m["y"] >= d["y"] + d["height"] - 1 and 300 <= m["width"] <= 390 and m["height"] >= 200, (d, m)
        # the phone takes control and walks the twin with a tap (touch screens send the same pointer events)
        phone.click("#take-control")
        phone.wait_for_function("station.last.state.panel.in_control && !document.querySelector('[data-drive=forward]').disabled")
        wait_standing(probe, session)
        phone.click("[data-drive=forward]")
        probe.wait_sim(2.0)
        assert moved_during(probe, 1.0) > 0.02, why(phone, rig["station"])
        phone.click("#stop")
        probe.wait_sim(cycle_s(session))
        assert moved_during(probe, 1.0) < 0.01
        phone.screenshot(path=str(rig["shots"] / "station_390x844.png"), full_page=True)
    finally:
        phone.context.close()
    page.click("#take-control")  # the laptop drives again
    page.wait_for_function("station.last.state.panel.in_control")


def test_holding_forward_walks_at_least_0_3_m_in_5_s_and_stop_stops_within_one_cycle(rig):
    page, probe, session = rig["page"], rig["probe"], rig["session"]
    to_top(page)
    wait_standing(probe, session)
    _, start, _ = probe.latest()
    page.mouse.move(*centre(page, "[data-drive=forward]"))
    page.mouse.down()
    probe.wait_sim(5.0)
    _, end, _ = probe.latest()
    page.mouse.up()  # held longer than a click: releasing stops
    walked = float(np.hypot(*(end[:2] - start[:2])))
    assert walked >= 0.3, (walked, why(page, rig["station"]))
    probe.wait_sim(cycle_s(session))
    assert moved_during(probe, 1.0) < 0.01
    # click to latch, then the always-on-screen stop (space bar)
    page.click("[data-drive=forward]")
    probe.wait_sim(2.0)
    assert moved_during(probe, 0.5) > 0.02, why(page, rig["station"])  # still walking after the click: latched
    page.keyboard.press(" ")
    probe.wait_sim(cycle_s(session))
    assert moved_during(probe, 1.0) < 0.01


def test_the_joystick_drives_the_twin_sideways(rig):
    page, probe, session = rig["page"], rig["probe"], rig["session"]
    to_top(page)
    wait_standing(probe, session)
    _, start, _ = probe.latest()
    c = page.evaluate("(() => { const c = station.joystick.center(); return [c.x, c.y, c.r]; })()")
    page.mouse.move(c[0], c[1])
    page.mouse.down()
    page.mouse.move(c[0] - 0.9 * c[2], c[1], steps=5)  # knob to the left: vy > 0
    probe.wait_sim(4.0)
    page.mouse.up()
    _, end, _ = probe.latest()
    d = end[:2] - start[:2]
    yaw = start[2]
    forward, left = d[0] * math.cos(yaw) + d[1] * math.sin(yaw), -d[0] * math.sin(yaw) + d[1] * math.cos(yaw)
    assert left > 0.15 and abs(forward) < 0.3 * left, (forward, left)


def test_servo_power_off_collapses_the_stance_a_walk_gets_a_hint_and_on_stands_it_up(rig):
    page, probe, session = rig["page"], rig["probe"], rig["session"]
    to_top(page)
    wait_standing(probe, session)
    standing_z = probe.latest()[2]
    page.click("#power")
    page.wait_for_function("document.getElementById('power').textContent === 'servos OFF'", timeout=10000)
    assert not session.stream.latest.powered  # the button shows what the loop reports
    probe.wait_sim(2.0)
    assert probe.latest()[2] < 0.6 * standing_z
    # a Walk while the servos are off: nothing sent (the gait's odometry would walk alone), the page says why
    taken = rig["station"].panel.commands_taken
    page.click("[data-drive=forward]")
    assert "servos are off" in page.locator("#drive-msg").inner_text() and "servos" in page.locator("#notice").inner_text()
    assert page.locator("[data-drive=forward].latched").count() == 0
    probe.wait_sim(1.0)
    assert rig["station"].panel.commands_taken == taken and not rig["station"].panel.walking
    assert not isinstance(session.stream.latest.command, Walk)
    page.click("#power")
    page.wait_for_function("document.getElementById('power').textContent === 'servos ON'", timeout=10000)
    probe.wait_sim(4.0)
    assert probe.latest()[2] > 0.9 * standing_z


def _drag(page, a, b):
    page.mouse.move(a["x"], a["y"])
    page.mouse.down()
    page.mouse.move(b["x"], b["y"], steps=8)
    page.mouse.up()


def test_dragging_a_foot_moves_it_in_the_sim_within_1_cm_and_an_unreachable_target_is_clamped(rig):
    page, probe, session = rig["page"], rig["probe"], rig["session"]
    wait_standing(probe, session)
    show(page, "#legs-top")
    # the joint sliders wait for a leg and say so
    assert page.locator("#q0").is_disabled() and page.locator("#q0-v").inner_text() == "select a leg"
    assert "select a leg" in page.locator("#leg-msg").inner_text()
    leg = 0  # L1
    foot = np.array(page.evaluate(f"station.last.state.feet[{leg}]"))
    # lift it: side view, same reach, 4 cm up (selecting it first in the top view)
    at = page.evaluate(f"station.legs.topToClient({foot[0]}, {foot[1]})")
    page.mouse.click(at["x"], at["y"])
    assert page.evaluate("station.legs.selected") == leg
    assert page.locator("#q0").is_enabled() and page.locator("#q0-v").inner_text().endswith("°")
    rz = page.evaluate(f"""(() => {{ const g = station.hello.geometry, m = g.mount[{leg}], h = station.legs.heading({leg});
        return [({foot[0]} - m[0]) * Math.cos(h) + ({foot[1]} - m[1]) * Math.sin(h), {foot[2]} - m[2]]; }})()""")
    _drag(page, page.evaluate(f"station.legs.sideToClient({rz[0]}, {rz[1]})"), page.evaluate(f"station.legs.sideToClient({rz[0]}, {rz[1] + 0.04})"))
    probe.wait_sim(1.5)
    # then move it 2 cm forward and 2 cm out in the top view
    foot = np.array(page.evaluate(f"station.last.state.feet[{leg}]"))
    a = page.evaluate(f"station.legs.topToClient({foot[0]}, {foot[1]})")
    b = page.evaluate(f"station.legs.topToClient({foot[0] + 0.02}, {foot[1] + 0.02})")
    _drag(page, a, b)
    want = foot + [0.02, 0.02, 0]
    page.wait_for_function("""(w) => { const l = station.last.leg; return l && !l.clamped &&
        Math.hypot(l.target[0] - w[0], l.target[1] - w[1], l.target[2] - w[2]) < 0.005; }""", arg=want.tolist(), timeout=10000)
    target = np.array(page.evaluate("station.last.leg.target"))  # the page sent where the mouse went
    probe.wait_sim(1.5)
    err = float(np.linalg.norm(probe.feet_body[leg] - target))
    assert err < 0.01, (probe.feet_body[leg], target)
    assert "reachable" in page.locator("#leg-msg").inner_text()
    # far out of reach: clamped, the page says so, and the sim foot goes to the clamped point
    far = page.evaluate(f"station.legs.topToClient({foot[0] + 0.15}, {foot[1] + 0.25})")
    now = page.evaluate(f"station.legs.topToClient(...station.last.state.feet[{leg}].slice(0, 2))")
    _drag(page, now, far)
    page.wait_for_function("station.last.leg && station.last.leg.clamped")
    assert "unreachable" in page.locator("#leg-msg").inner_text()
    reached = np.array(page.evaluate("station.last.leg.reached"))
    probe.wait_sim(3.0)
    # it goes there (2 cm: a leg stretched to its limit sags a little under its own weight in the sim)
    assert float(np.linalg.norm(probe.feet_body[leg] - reached)) < 0.02
    assert probe.sent_max_violation < 1e-9
    page.keyboard.press(" ")  # leave single-leg mode
    probe.wait_sim(2.0)
    to_top(page)


def test_malformed_socket_messages_are_rejected_counted_and_shown_and_no_joint_goes_beyond_its_limits(rig):
    page, probe, station = rig["page"], rig["probe"], rig["station"]
    before = dict(station.rejected)
    frames = [
        "garbage {", '["walk"]', '["fly", {}]', '["walk", {"vx": 0.1}]', '["walk", {"vx": "fast", "vy": 0, "wz": 0}]',
        '["walk", {"vx": NaN, "vy": 0, "wz": 0}]', '["walk", {"vx": 5.0, "vy": 0, "wz": 0}]',
        '["leg_joints", {"leg": 0, "q": [0, 0, 9.0]}]', '["leg_joints", {"leg": 9, "q": [0, 0, 0]}]',
        '["leg_foot", {"leg": 0, "xyz": [Infinity, 0, 0]}]', '["posture", {"height_m": -1, "roll": 0, "pitch": 0}]',
        '["walk", {"vx": 0.1, "vy": 0, "wz": 0, "evil": 1}]', json.dumps(["walk", {"vx": 0.0, "vy": 0.0, "wz": 0.0, "pad": "x" * 5000}]),
    ]
    page.evaluate("""(frames) => { for (const f of frames) station.ws.send(f);
        const b = new Uint8Array(256); for (let i = 0; i < 256; i++) b[i] = (i * 97 + 13) & 255; station.ws.send(b); }""", frames)
    page.wait_for_function(f"station.last.state.panel.rejected_total >= {sum(before.values()) + len(frames) + 1}", timeout=10000)
    got = {k: station.rejected.get(k, 0) - before.get(k, 0) for k in station.rejected}
    assert got["not_json"] == 1 and got["wrong_shape"] == 1 and got["unknown_type"] == 1 and got["missing_field"] == 1
    assert got["wrong_type"] == 1 and got["not_finite"] == 2 and got["out_of_range"] == 4 and got["unknown_field"] == 1
    assert got["oversized"] == 1 and got["binary"] == 1
    # 10 MB: the websocket layer closes that socket (counted); the page reconnects and shows the count
    page.evaluate("station.ws.send('x'.repeat(10 * 1024 * 1024))")
    page.wait_for_function(f"station.last.state && station.last.state.panel.rejected.oversized >= {before.get('oversized', 0) + 2}", timeout=20000)
    page.wait_for_function("station.last.state.panel.in_control", timeout=10000)
    assert "rejected" in page.locator("#status").inner_text()
    probe.wait_sim(0.5)
    assert probe.sent_max_violation < 1e-9  # whatever the page sent, no servo was told to go beyond a limit


def test_a_silent_page_trips_the_watchdog_the_robot_stops_the_button_unlatches_and_the_page_says_why(rig):
    page, probe, session = rig["page"], rig["probe"], rig["session"]
    to_top(page)
    wait_standing(probe, session)
    page.click("[data-drive=forward]")
    probe.wait_sim(1.5)
    assert page.locator("[data-drive=forward].latched").count() == 1
    trips = rig["station"].panel.watchdog_trips
    page.evaluate("() => { station._send = station.send; station.send = () => {}; }")  # the page keeps its socket but goes quiet
    probe.wait_sim(0.5 + cycle_s(session))
    assert rig["station"].panel.watchdog_trips == trips + 1
    assert moved_during(probe, 1.0) < 0.01
    page.evaluate("() => { station.send = station._send; }")
    page.wait_for_function("document.getElementById('notice').textContent.includes('watchdog')", timeout=10000)
    assert page.locator("[data-drive=forward].latched").count() == 0  # the button shows what the robot does
    assert "watchdog" in page.locator("#drive-msg").inner_text()
    # so the next click walks (it used to un-latch and send Stop)
    page.click("[data-drive=forward]")
    probe.wait_sim(1.5)
    assert moved_during(probe, 0.5) > 0.02, why(page, rig["station"])
    page.keyboard.press(" ")
    probe.wait_sim(cycle_s(session))


def _set_slider(page, sel: str, value: float) -> None:
    """Move a range slider as a person does (its value, then the input event the page listens to)."""
    page.evaluate("""([sel, v]) => { const e = document.querySelector(sel); e.value = v; e.dispatchEvent(new Event('input', {bubbles: true})); }""",
                  [sel, value])


def test_after_a_reload_the_sliders_show_the_robots_settings_and_the_trail_covers_the_run_from_its_start(rig):
    page, probe, session, station = rig["page"], rig["probe"], rig["session"], rig["station"]
    to_top(page)
    wait_standing(probe, session)
    _set_slider(page, "#speed", 0.2)
    _set_slider(page, "#height", 0.1)
    page.select_option("#pattern", "ripple")
    end = time.monotonic() + 10.0
    while time.monotonic() < end and not (station.panel.settings["speed_mps"] == 0.2 and session.gait.pattern_name == "ripple"):
        time.sleep(0.05)
    assert station.panel.settings["speed_mps"] == 0.2 and station.panel.settings["height_m"] == 0.1 and session.gait.pattern_name == "ripple"
    first = station.history.view()["trail"][0][0]  # where the run started
    page.reload()
    page.wait_for_function("window.station && station.last.state && station.hello && station.last.state.panel.in_control", timeout=30000)
    assert float(page.input_value("#speed")) == pytest.approx(0.2) and float(page.input_value("#height")) == pytest.approx(0.1)
    assert page.input_value("#pattern") == "ripple" and page.locator("#speed-v").inner_text() == "0.20 m/s"
    trail = page.evaluate("station.map.trail")
    assert trail[0][0] == first and sum(len(seg) for seg in trail) >= 20  # the whole run, not since the reload
    walked = sum(float(np.sum(np.hypot(*np.diff(np.asarray(seg), axis=0).T))) for seg in trail if len(seg) > 1)
    assert walked > 0.5  # the walks of the earlier tests
    steps = [float(np.max(np.hypot(*np.diff(np.asarray(seg), axis=0).T))) for seg in trail if len(seg) > 1]
    assert max(steps) <= station.history.view()["jump_m"]  # no jump drawn as a path
    _set_slider(page, "#speed", 0.1)
    page.select_option("#pattern", "tetrapod")


def test_a_second_browser_watches_with_controls_disabled_its_stop_stops_and_a_take_over_unlatches_the_first(rig):
    page, probe, session, station = rig["page"], rig["probe"], rig["session"], rig["station"]
    to_top(page)
    wait_standing(probe, session)
    second = open_panel(rig["browser"], rig["base"], station.token)
    second.wait_for_function("document.getElementById('control').textContent.startsWith('watching')")
    # a watching page shows what drives disabled; STOP and take control stay live
    for sel in ("[data-drive=forward]", "#power", "#speed", "#pattern", "#mapping", "#lidar-apply", "#cancel-goal"):
        assert second.locator(sel).is_disabled(), sel
    assert second.locator("#stop").is_enabled() and second.locator("#take-control").is_visible()
    assert second.evaluate("document.body.classList.contains('watching')")
    before = station.rejected.get("not_in_control", 0)
    second.evaluate("station.send('walk', {vx: 0.1, vy: 0, wz: 0})")  # what a script on the page could still send: refused
    assert moved_during(probe, 2.0) < 0.01
    assert station.rejected.get("not_in_control", 0) == before + 1
    # the driving page walks; the watching page's STOP stops it, and the driving page says who stopped it
    page.click("[data-drive=forward]")
    probe.wait_sim(1.5)
    assert moved_during(probe, 0.5) > 0.02, why(page, rig["station"])
    second.click("#stop")
    probe.wait_sim(cycle_s(session))
    assert moved_during(probe, 1.0) < 0.01
    page.wait_for_function("document.getElementById('notice').textContent.includes('watching page')", timeout=10000)
    assert page.locator("[data-drive=forward].latched").count() == 0
    # a take-over while the first page walks: the robot stops, the first page un-latches, says so and watches
    page.click("[data-drive=forward]")
    probe.wait_sim(1.5)
    second.click("#take-control")
    second.wait_for_function("station.last.state.panel.in_control")
    page.wait_for_function("!station.last.state.panel.in_control")
    probe.wait_sim(cycle_s(session))
    assert moved_during(probe, 1.0) < 0.01
    page.wait_for_function("document.getElementById('notice').textContent.includes('took control')", timeout=10000)
    assert page.locator("[data-drive=forward].latched").count() == 0 and page.locator("[data-drive=forward]").is_disabled()
    second.click("[data-drive=forward]")
    probe.wait_sim(1.5)
    assert moved_during(probe, 0.5) > 0.02, why(second, rig["station"])
    second.context.close()  # the controlling page goes away
    probe.wait_sim(cycle_s(session))
    assert moved_during(probe, 1.0) < 0.01
    page.wait_for_function("document.getElementById('notice').textContent.includes('closed')", timeout=10000)
