"""The station through a real headless Chromium, as a person uses it, against the twin (sim backend).

One station (loop + web server in-process on a free port) and one browser for the module; the
tests run in file order on the same robot. Distances and feet come from the sim's ground truth,
read inside the loop's tick (spider/station/harness.Probe), never from what the page shows.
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
from spider_eval.station_harness import browser, open_panel, running_station

DOCS = Path(__file__).resolve().parents[1] / "docs"


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    with running_station(tmp_path_factory.mktemp("station")) as (station, session, probe, base):
        with browser() as b:
            page = open_panel(b, base, station.token)
            yield {"station": station, "session": session, "probe": probe, "base": base, "browser": b, "page": page}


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


def test_holding_forward_walks_at_least_0_3_m_in_5_s_and_stop_stops_within_one_cycle(rig):
    page, probe, session = rig["page"], rig["probe"], rig["session"]
    wait_standing(probe, session)
    _, start, _ = probe.latest()
    page.mouse.move(*centre(page, "[data-drive=forward]"))
    page.mouse.down()
    probe.wait_sim(5.0)
    _, end, _ = probe.latest()
    page.mouse.up()  # held longer than a click: releasing stops
    walked = float(np.hypot(*(end[:2] - start[:2])))
    assert walked >= 0.3, walked
    probe.wait_sim(cycle_s(session))
    assert moved_during(probe, 1.0) < 0.01
    # click to latch, then the always-on-screen stop (space bar)
    page.click("[data-drive=forward]")
    probe.wait_sim(2.0)
    assert moved_during(probe, 0.5) > 0.02  # still walking after the click: latched
    page.keyboard.press(" ")
    probe.wait_sim(cycle_s(session))
    assert moved_during(probe, 1.0) < 0.01


def test_the_joystick_drives_the_twin_sideways(rig):
    page, probe, session = rig["page"], rig["probe"], rig["session"]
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


def test_servo_power_off_collapses_the_stance_and_on_stands_it_up(rig):
    page, probe, session = rig["page"], rig["probe"], rig["session"]
    wait_standing(probe, session)
    standing_z = probe.latest()[2]
    page.click("#power")
    page.wait_for_function("document.getElementById('power').textContent === 'servos OFF'", timeout=10000)
    assert not session.stream.latest.powered  # the button shows what the loop reports
    probe.wait_sim(2.0)
    assert probe.latest()[2] < 0.6 * standing_z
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
    leg = 0  # L1
    foot = np.array(page.evaluate(f"station.last.state.feet[{leg}]"))
    # lift it: side view, same reach, 4 cm up (selecting it first in the top view)
    at = page.evaluate(f"station.legs.topToClient({foot[0]}, {foot[1]})")
    page.mouse.click(at["x"], at["y"])
    assert page.evaluate("station.legs.selected") == leg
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


def test_after_20_s_of_walking_map_lidar_and_matcher_views_draw(rig):
    page, probe, session = rig["page"], rig["probe"], rig["session"]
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
    dark = page.evaluate("""(pts) => { const g = document.getElementById('map').getContext('2d');
        return pts.filter(([x, y]) => { if (x < 0 || y < 0 || x >= 640 || y >= 480) return false;
          const d = g.getImageData(x, y, 1, 1).data; return d[0] < 30 && d[1] < 30 && d[2] < 40; }).length; }""", pts)
    inside = sum(0 <= x < 640 and 0 <= y < 480 for x, y in pts)
    assert inside > 20 and dark >= 0.8 * inside, (dark, inside)  # a few may sit under the drawn scan or robot
    green = page.evaluate("""(() => { const d = document.getElementById('lidar').getContext('2d').getImageData(0, 0, 300, 300).data;
        let n = 0; for (let i = 0; i < d.length; i += 4) if (d[i + 1] > 200 && d[i] < 120) n++; return n; })()""")
    assert green > 300
    for cid in ("correlation", "score"):
        distinct = page.evaluate(f"""(() => {{ const d = document.getElementById('{cid}').getContext('2d').getImageData(0, 0, 200, 200).data;
            const s = new Set(); for (let i = 0; i < d.length; i += 4) s.add(d[i]); return s.size; }})()""")
        assert distinct > 8, (cid, distinct)
    page.check("#map-scan")
    page.click("#mapping")
    page.wait_for_function("station.last.state.mapping", timeout=10000)
    # save the map: ROS map_server files into the run folder, and a download
    page.click("#save-map")
    page.wait_for_selector("#saved a", timeout=10000)
    yaml_text = page.request.get(rig["base"] + "/download/station_map.yaml").text()
    assert "resolution" in yaml_text and (Path(session.out_dir) / "station_map.pgm").is_file()
    assert httpx.get(rig["base"] + "/download/station_map.yaml").status_code == 403  # not without the cookie
    # a click on the map is a goal (at the pointer's world coordinates)
    box = page.locator("#map").bounding_box()
    page.mouse.click(box["x"] + 320, box["y"] + 240)
    assert page.locator("#map-xy").inner_text().startswith("goal x")
    nav = session.stack.navigator  # the goal reached the navigator through the command stack
    end = time.monotonic() + 10.0
    while nav.goal is None and not nav.goals and time.monotonic() < end:
        time.sleep(0.05)
    assert nav.goal is not None or nav.goals, "the map click did not reach the navigator"
    page.keyboard.press("Space")  # a person's Stop cancels the goal
    end = time.monotonic() + 10.0
    while nav.active and time.monotonic() < end:
        time.sleep(0.05)
    assert not nav.active
    page.screenshot(path=str(DOCS / "station.png"), full_page=True)  # the picture in docs/station.md and the README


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


def test_a_silent_page_trips_the_watchdog_and_the_robot_stops(rig):
    page, probe, session = rig["page"], rig["probe"], rig["session"]
    wait_standing(probe, session)
    page.click("[data-drive=forward]")
    probe.wait_sim(1.5)
    trips = rig["station"].panel.watchdog_trips
    page.evaluate("() => { station._send = station.send; station.send = () => {}; }")  # the page keeps its socket but goes quiet
    probe.wait_sim(0.5 + cycle_s(session))
    assert rig["station"].panel.watchdog_trips == trips + 1
    assert moved_during(probe, 1.0) < 0.01
    page.evaluate("() => { station.send = station._send; }")


def test_a_second_browser_watches_until_it_takes_control_and_closing_the_controlling_page_stops_the_robot(rig):
    page, probe, session, station = rig["page"], rig["probe"], rig["session"], rig["station"]
    wait_standing(probe, session)
    second = open_panel(rig["browser"], rig["base"], station.token)
    second.wait_for_function("document.getElementById('control').textContent.startsWith('watching')")
    second.click("[data-drive=forward]")
    assert moved_during(probe, 2.0) < 0.01
    assert station.rejected.get("not_in_control", 0) >= 1
    second.click("#take-control")
    second.wait_for_function("station.last.state.panel.in_control")
    page.wait_for_function("!station.last.state.panel.in_control")
    second.click("[data-drive=forward]")
    probe.wait_sim(1.5)
    assert moved_during(probe, 0.5) > 0.02
    second.context.close()  # the controlling page goes away
    probe.wait_sim(cycle_s(session))
    assert moved_during(probe, 1.0) < 0.01
