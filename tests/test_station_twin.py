"""The shadow twin and lost legs in the station, through a real headless Chromium at 1280x720, as a person uses them.

A damaged twin (L3's tibia and foot missing) with the shadow twin on: the person latches "forward", the
alarm line says damage and the diagnosis names L3, the L3 leg is highlighted in the legs view, the
twin's paths and residual strip have points; "acknowledge" clears the highlight, and a reload (a
second page too) agrees. A nominal twin walking forward as long: no alarm line. Marking L2 lost from
the legs view folds it: in the twin (sim truth, read in the loop's tick) L2's foot leaves the floor
and stays off while the robot walks; restoring puts it back on the floor.
"""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from spider_eval.station_harness import browser, open_panel, running_station
from fault_descriptions import description_with

DOCS = Path(__file__).resolve().parents[1] / "docs"
FAULTS = [{"leg": "L3", "kind": "missing"}]  # unambiguous at 0.1 m/s (a limp L3 femur turns the robot 0.0298 rad a window: borderline)
WALK_S = 25.0  # sim seconds of walking forward in both runs (the damaged one alarms within about 10 s)


class Feet:
    """Inline observer (loop thread): each tick's sim time, foot centre heights [m] and foot contacts (sim truth)."""

    def __init__(self, robot) -> None:
        self.robot, self.lock = robot, threading.Lock()
        self.t, self.z, self.contact = [], [], []

    def publish(self, snap) -> None:
        z, c = self.robot.foot_sites()[:, 2].copy(), self.robot.foot_contacts().copy()
        with self.lock:
            self.t.append(snap.t)
            self.z.append(z)
            self.contact.append(c)

    def close(self) -> None:
        pass

    def since(self, t0: float):
        with self.lock:
            keep = [i for i, t in enumerate(self.t) if t >= t0]
            return np.array([self.z[i] for i in keep]), np.array([self.contact[i] for i in keep])


def stand(page, probe, session, timeout_s=30.0):
    page.keyboard.press(" ")
    end = time.monotonic() + timeout_s
    while session.gait.mode != "stand":
        assert time.monotonic() < end, session.gait.mode
        time.sleep(0.05)


def latch_forward(page):
    page.evaluate("window.scrollTo(0, 0)")
    page.click("[data-drive=forward]")
    page.wait_for_function("station.last.state.panel.walking", timeout=10000)


@pytest.fixture(scope="module")
def chromium():
    with browser() as b:
        yield b


@pytest.fixture  # its own station, stopped after its test: one loaded machine runs one station at a time
def damaged(tmp_path_factory, chromium):
    tmp = tmp_path_factory.mktemp("twin_damaged")
    desc = description_with(tmp, FAULTS, "damaged")
    with running_station(tmp, shadow=True, description=desc) as (station, session, probe, base):
        page = open_panel(chromium, base, station.token)
        yield {"station": station, "session": session, "probe": probe, "base": base, "browser": chromium, "page": page,
               "shots": tmp_path_factory.mktemp("twin_shots")}
        page.context.close()


@pytest.fixture(scope="module")
def nominal(tmp_path_factory, chromium):
    tmp = tmp_path_factory.mktemp("twin_nominal")
    with running_station(tmp, shadow=True) as (station, session, probe, base):
        feet = session.stream.attach(Feet(session.robot))
        page = open_panel(chromium, base, station.token)
        yield {"station": station, "session": session, "probe": probe, "base": base, "browser": chromium, "feet": feet,
               "page": page, "shots": tmp_path_factory.mktemp("nominal_shots")}
        page.context.close()


def alarm_leg(page) -> str:
    return page.evaluate("document.getElementById('legs-top').dataset.alarmLeg || ''")


@pytest.mark.timeout(1800)  # the diagnosis's wall time on a loaded machine (see below)
def test_l3_missing_walking_forward_raises_a_damage_alarm_naming_l3_and_acknowledge_clears_its_highlight(damaged):
    page, probe, session, station = damaged["page"], damaged["probe"], damaged["session"], damaged["station"]
    assert page.locator("#twin-state").inner_text() != "twin off"
    assert page.locator("#twin-alarm").is_hidden() and alarm_leg(page) == ""
    t0 = probe.latest()[0]
    latch_forward(page)
    page.wait_for_selector("#twin-alarm", state="visible", timeout=120000)
    t_alarm = probe.latest()[0]
    assert t_alarm - t0 < WALK_S, (t0, t_alarm)
    text = page.locator("#twin-alarm-text").inner_text()
    assert text.lower().startswith("damage at ") and " s: " in text, text
    assert page.locator("#twin-alarm").get_attribute("data-kind") == "damage"
    drawn = page.evaluate("station.twin.drawn")  # walking: the twin's window on the map and the residual strip have points
    assert drawn["predicted"] >= 5 and drawn["estimated"] >= 5, drawn
    # the strip gains a point per residual window (0.5 s): the alarm can come before ten of them on a quiet machine
    page.wait_for_function("Number(document.querySelector('#twin-plot').dataset.points) >= 10", timeout=60000)
    assert page.locator("#twin-plot-box").is_visible() and "twin predicted" in page.locator("#map-legend").inner_text()
    page.click("#map-centre")  # as a person looks closer: the twin's 5 s window is half a metre
    box = page.locator("#map").bounding_box()
    page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    for _ in range(6):
        page.mouse.wheel(0, -100)
    page.wait_for_timeout(300)
    # docs/station.md and the README show this screen: SPIDER_DOCS_SHOTS=1 refreshes docs/station.png, else it goes to tmp
    shot = DOCS / "station.png" if os.environ.get("SPIDER_DOCS_SHOTS") else damaged["shots"] / "station_twin_alarm.png"
    page.screenshot(path=str(shot))
    # the diagnosis replays the last 5 s under 64 hypotheses in a worker thread: seconds of CPU, minutes of wall time when
    # the machine is loaded (the station's own real-time threads come first). The person stands the robot and closes the
    # page meanwhile (a headless browser drawing the panel at 10 Hz is most of a core); the server keeps the alarm.
    stand(page, probe, session)
    page.goto("about:blank")
    end = time.monotonic() + 1200
    while not (session.stream.latest.twin.get("diagnosis") or {}).get("ranked"):
        assert time.monotonic() < end, session.stream.latest.twin.get("diagnosis")
        time.sleep(1.0)
    page.goto(damaged["base"] + "/")
    page.wait_for_function("window.station && station.last.state && station.hello && station.twin.last", timeout=60000)
    # standing 3 s, the twin clears the alarm: the server keeps it listed, unacknowledged
    page.wait_for_function("document.getElementById('twin-alarm-text').textContent.includes('(cleared)')", timeout=30000)
    page.wait_for_function("document.getElementById('twin-diagnosis').textContent.startsWith('diagnosis: ')", timeout=10000)
    diag = page.locator("#twin-diagnosis").inner_text()
    ranked = session.stream.latest.twin["diagnosis"]["ranked"]
    assert ranked[0]["fault"].startswith("L3"), ranked[:3]
    assert diag.startswith(f"diagnosis: {ranked[0]['fault'].replace('.', ' ')} {ranked[0]['p']:.2f}, "), (diag, ranked[:3])
    assert diag.count(",") >= 2, diag  # the top three
    page.wait_for_function("document.getElementById('legs-top').dataset.alarmLeg === 'L3'", timeout=10000)
    assert page.locator("#twin-leg").inner_text() == "L3: twin alarm"
    page.evaluate("document.getElementById('legs-panel').scrollIntoView({block: 'start'})")
    page.screenshot(path=str(damaged["shots"] / "twin_alarm_legs.png"))
    page.evaluate("window.scrollTo(0, 0)")
    # acknowledge: the highlight goes; the server keeps the acknowledgement
    latched = dict(station.twin_latch.view()["alarm"])
    page.click("#twin-ack")
    page.wait_for_function("document.getElementById('legs-top').dataset.alarmLeg === ''", timeout=10000)
    assert station.panel.acknowledged == {"t_s": latched["t_s"], "kind": latched["kind"]}
    assert page.locator("#twin-leg").inner_text() == ""
    # once the twin clears it (3 s standing), an acknowledged alarm is gone; a reload and a second page agree
    page.wait_for_function("station.twin.alarm && !station.twin.active", timeout=60000)
    page.wait_for_selector("#twin-alarm", state="hidden", timeout=5000)
    page.reload()
    page.wait_for_function("window.station && station.last.state && station.hello && station.twin.last !== null", timeout=30000)
    other = open_panel(damaged["browser"], damaged["base"], station.token)  # a second page (watching)
    try:
        for p in (page, other):
            p.wait_for_timeout(600)  # a few state frames
            assert alarm_leg(p) == "" and p.locator("#twin-leg").inner_text() == "" and p.locator("#twin-alarm").is_hidden()
            assert p.evaluate("station.twin.alarm.t_s") == latched["t_s"]  # the page knows the alarm: acknowledged and cleared
        other.screenshot(path=str(damaged["shots"] / "twin_acked_second_page.png"))
    finally:
        other.context.close()
    # a new alarm shows again: walk on until the twin raises another one
    latch_forward(page)
    page.wait_for_function("(t) => station.twin.alarm && station.twin.alarm.t_s !== t", arg=latched["t_s"], timeout=120000)
    page.wait_for_timeout(300)
    stand(page, probe, session)
    assert page.locator("#twin-alarm").is_visible() and page.locator("#twin-alarm.acked").count() == 0
    assert page.locator("#twin-ack").is_visible() and "(acknowledged)" not in page.locator("#twin-alarm-text").inner_text()


def test_a_nominal_robot_walking_forward_as_long_shows_no_alarm_line(nominal):
    page, probe, session = nominal["page"], nominal["probe"], nominal["session"]
    page.wait_for_function("document.getElementById('twin-state').textContent !== 'twin off'", timeout=10000)
    page.evaluate("""station.twin.seen = 0; station.on('state', (s) => {
        if (!document.getElementById('twin-alarm').hidden) station.twin.seen++; })""")
    latch_forward(page)
    probe.wait_sim(WALK_S, timeout_s=240)
    twin = session.stream.latest.twin
    assert twin["residual"] is not None and twin["alarms"] == 0, twin["alarm"]
    assert page.evaluate("station.twin.seen") == 0 and page.locator("#twin-alarm").is_hidden()
    assert page.locator("#twin-state").inner_text().startswith("quiet: ")
    assert int(page.locator("#twin-plot").get_attribute("data-points")) >= 10
    page.screenshot(path=str(nominal["shots"] / "twin_quiet.png"))
    stand(page, probe, session)


def test_marking_l2_lost_from_the_legs_view_lifts_its_foot_off_the_floor_while_walking_and_restoring_puts_it_back(nominal):
    page, probe, session, feet = nominal["page"], nominal["probe"], nominal["session"], nominal["feet"]
    leg = 1  # L2
    page.evaluate("document.getElementById('legs-top').scrollIntoView({block: 'center'})")
    assert page.locator("#leg-lost").is_disabled()  # select a leg first
    foot = page.evaluate(f"station.last.state.feet[{leg}]")
    at = page.evaluate(f"station.legs.topToClient({foot[0]}, {foot[1]})")
    page.mouse.click(at["x"], at["y"])
    page.keyboard.press(" ")  # a click on a foot holds it where it is (single-leg mode): stand again
    assert page.evaluate("station.legs.selected") == leg
    page.wait_for_function("document.getElementById('leg-lost').textContent === 'mark L2 lost' && !document.getElementById('leg-lost').disabled",
                           timeout=10000)
    page.click("#leg-lost")
    page.wait_for_function("document.getElementById('leg-lost').textContent === 'restore L2'", timeout=10000)
    page.wait_for_function("station.last.state.status.lost_legs.includes(1)", timeout=30000)
    page.wait_for_function("document.getElementById('lost-info').textContent === 'lost: L2'", timeout=5000)
    assert page.locator("#q1").is_disabled()  # a folded leg is not driven by hand
    # the status text redraws at 10 Hz at most: wait for the redraw that has the folded leg
    page.wait_for_function("document.getElementById('status').innerText.includes('lost legs L2')", timeout=10000)
    assert "margin " in page.locator("#status").inner_text()
    page.wait_for_timeout(1500)  # the fold slews at the single-leg joint speed
    page.evaluate("document.getElementById('legs-panel').scrollIntoView({block: 'start'})")
    page.screenshot(path=str(nominal["shots"] / "l2_lost_legs_view.png"))
    t0 = probe.latest()[0]
    start = probe.latest()[1]
    latch_forward(page)
    probe.wait_sim(6.0, timeout_s=120)
    z, contact = feet.since(t0 + 1.0)
    walked = float(np.hypot(*(probe.latest()[1][:2] - start[:2])))
    assert walked > 0.3, walked
    assert z[:, leg].min() > 0.03 and not contact[:, leg].any(), (z[:, leg].min(), contact[:, leg].sum())
    assert contact[:, [0, 2, 3]].any(axis=0).all()  # the other left legs still step
    margin = page.evaluate("station.last.state.status.stability_margin_m")
    assert margin is not None and margin > 0, margin
    stand(page, probe, session)
    # restore it: back on the floor, walking on all eight
    page.click("#leg-lost")
    page.wait_for_function("document.getElementById('leg-lost').textContent === 'mark L2 lost'", timeout=10000)
    page.wait_for_function("!station.last.state.status.lost_legs.includes(1)", timeout=30000)
    t1 = probe.latest()[0]
    latch_forward(page)
    probe.wait_sim(6.0, timeout_s=120)
    z, contact = feet.since(t1 + 1.0)
    assert contact[:, leg].mean() > 0.3 and z[:, leg].min() < 0.02, (contact[:, leg].mean(), z[:, leg].min())
    page.wait_for_function("document.getElementById('lost-info').textContent === 'no leg lost'", timeout=5000)
    stand(page, probe, session)
