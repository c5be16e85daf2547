"""The station's "adapt" button: Intelligent Trial and Error on the station's own robot, in a real headless Chromium.

A damaged twin (L1 and L3 missing) in `spider station` (in-process, as spider.cli.station builds it)
with a small real repertoire built here. The adaptation measures itself on SLAM; the tests measure
on the sim's ground truth, read inside the loop's tick (spider_eval/station_harness.Probe).
"""

from __future__ import annotations

import os
import shutil
import time
from dataclasses import replace
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pytest

from spider.adaptation.free_heading import FREE_THRESH, choose_heading
from spider.cli.main import main
from spider.paths import DEFAULT_DESCRIPTION
from spider.robot.description import load_description
from spider.station.adapt_runner import AdaptConfig
from spider_eval.station_harness import browser, open_panel, running_station

DAMAGE = ("L1", "L3")
SHOTS = os.environ.get("SPIDER_SHOTS")  # a folder to keep the screenshots in (they are looked at by hand)


def _grid(free_box, shape=(80, 80), res=0.05):
    """An occupancy grid (int8, -1 unknown): ``free_box`` (row0, row1, col0, col1) free, a wall ring around it."""
    d = np.full(shape, -1, dtype=np.int8)
    r0, r1, c0, c1 = free_box
    d[r0 - 1:r1 + 1, c0 - 1:c1 + 1] = 100
    d[r0:r1, c0:c1] = 0
    return d, res, (0.0, 0.0, 0.0)


def test_the_trial_heading_is_the_robots_own_when_free_else_the_longest_free_ray_else_none():
    # a corridor along +y: 0.6 m wide, 3 m long; the robot at its lower end
    d, res, origin = _grid((10, 70, 30, 42))
    pose = np.array([1.8, 0.8, 0.0])  # facing the corridor's wall (+x): 0.3 m to it
    heading, detail = choose_heading(d, res, origin, pose, need_m=1.0, radius_m=0.2)
    assert detail["ahead_m"] < 0.2 and heading == pytest.approx(np.pi / 2, abs=0.1), detail  # turn toward the corridor
    facing = np.array([1.8, 0.8, np.pi / 2])
    assert choose_heading(d, res, origin, facing, need_m=1.0, radius_m=0.2)[0] == facing[2]  # no turn: it is free
    assert choose_heading(d, res, origin, facing, need_m=3.5, radius_m=0.2)[0] is None  # longer than the corridor
    assert choose_heading(d, res, origin, facing, need_m=1.0, radius_m=0.35)[0] is None  # the footprint does not fit
    unknown = d.copy()
    unknown[40:, :] = -1  # the far half never seen: a ray ends where the map does not know
    h, det = choose_heading(unknown, res, origin, facing, need_m=2.0, radius_m=0.2)
    assert h is None and det["longest_m"] < 1.3
    half = d.copy()
    half[10:70, 30:42] = FREE_THRESH  # seen, but not more likely free than not: not free
    assert choose_heading(half, res, origin, facing, need_m=0.5, radius_m=0.2)[0] is None


def test_a_named_repertoire_that_is_not_there_is_one_clean_line(tmp_path, capsys):
    missing = tmp_path / "none"
    assert main(["station", "--repertoire", str(missing), "--out", str(tmp_path / "o"), "--bind", "127.0.0.1:0"]) == 2
    assert capsys.readouterr().err.splitlines()[0] == (f"spider station: error: --repertoire {missing}: no archive.npz there "
                                                       "(build one with `spider repertoire --out DIR`)")
    assert not (tmp_path / "o").exists()
    assert main(["station", "--adapt-budget-s", "0", "--out", str(tmp_path / "o"), "--bind", "127.0.0.1:0"]) == 2
    assert capsys.readouterr().err.splitlines()[0] == "spider station: error: --adapt-budget-s must be > 0 s, got 0"


@pytest.fixture(scope="module")
def repertoire(tmp_path_factory):
    """A real small repertoire of the intact robot (as tests/test_adapt.py): its own patterns and random custom gaits."""
    from spider.adaptation.map_elites import Archive, save_archive
    from spider.session.repertoire import RepertoireConfig, evaluate_batch, seed_genomes

    desc = load_description()
    genomes = np.concatenate([seed_genomes(desc), np.random.default_rng(1).random((12, 45))])
    archive = Archive(genome_size=45)
    for g, r in zip(genomes, evaluate_batch(genomes, RepertoireConfig(duration_s=1.5, warmup_s=0.5), desc)):
        archive.add(g, np.asarray(r["contact"]), r["performance"])
    out = tmp_path_factory.mktemp("repertoire")
    save_archive(archive, out / "archive.npz")
    return out


@pytest.fixture(scope="module")
def damaged(tmp_path_factory):
    path = tmp_path_factory.mktemp("robot") / "damaged.yaml"
    shutil.copy(DEFAULT_DESCRIPTION, path)
    with path.open("a") as f:
        f.write("\nfaults:\n" + "".join(f"  - {{leg: {leg}, kind: missing}}\n" for leg in DAMAGE))
    return path


@pytest.fixture(scope="module")
def rig(tmp_path_factory, repertoire, damaged):
    cfg = AdaptConfig(budget_s=40.0, walk_s=3.0)
    with running_station(tmp_path_factory.mktemp("station"), description=damaged, repertoire=repertoire, adapt=cfg) as (
            station, session, probe, base):
        with browser() as b:
            page = open_panel(b, base, station.token)
            yield {"station": station, "session": session, "probe": probe, "base": base, "browser": b, "page": page,
                   "shots": Path(SHOTS) if SHOTS else tmp_path_factory.mktemp("shots")}


def shot(rig, name):
    rig["page"].evaluate("document.getElementById('adapt').scrollIntoView({block: 'center'})")
    rig["page"].screenshot(path=str(rig["shots"] / f"{name}.png"))


def wait_for(cond, timeout_s, what):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        v = cond()
        if v:
            return v
        time.sleep(0.1)
    raise TimeoutError(what)


def truth_since(probe, t0):
    with probe.lock:
        t = np.array(probe.t)
        poses = np.array(probe.pose)
    return t[t >= t0], poses[t >= t0]


def free_clearance(grid, xy):
    """Distance [m] from world point ``xy`` to the nearest cell of ``grid`` that is not free (negative: not in a free cell)."""
    from scipy import ndimage

    d = np.asarray(grid.data)
    free = (d >= 0) & (d < FREE_THRESH)
    dist = ndimage.distance_transform_edt(free) * grid.resolution
    r = int(np.floor((xy[1] - grid.origin[1]) / grid.resolution))
    c = int(np.floor((xy[0] - grid.origin[0]) / grid.resolution))
    if not (0 <= r < d.shape[0] and 0 <= c < d.shape[1]) or not free[r, c]:
        return -1.0
    return float(dist[r, c] - 0.5 * grid.resolution)


def centre(page, selector):
    box = page.locator(selector).bounding_box()
    return box["x"] + box["width"] / 2, box["y"] + box["height"] / 2


def test_facing_a_near_wall_the_trial_turns_to_free_space_first_and_stop_mid_trial_ends_it_within_1_s_for_good(rig):
    page, station, session, probe = rig["page"], rig["station"], rig["session"], rig["probe"]
    runner = station.adapt
    # the person turns the robot toward the room's west wall (-x, about 1.5 m away): not free for a 1.6 m walk
    page.evaluate("window.scrollTo(0, 0)")
    page.mouse.move(*centre(page, "[data-drive=rotate_left]"))
    page.mouse.down()
    try:
        wait_for(lambda: abs(session.stream.latest.pose[2]) > 2.7, 150, "did not turn around")
    finally:
        page.mouse.up()
    probe.wait_sim(1.5)
    cfg = runner.cfg
    runner.cfg = replace(cfg, walk_s=7.0)  # a longer trial: 1.6 m, more than the wall leaves ahead
    try:
        _turn_then_stop(rig, runner, probe, session, page)
    finally:
        runner.cfg = cfg


def _turn_then_stop(rig, runner, probe, session, page):
    """Adapt facing the wall: the trial turns first; STOP while it walks out."""
    snap = session.stream.latest
    need = runner.cfg.speed_mps * runner.cfg.walk_s + runner.cfg.margin_m
    ahead = choose_heading(snap.map.data, snap.map.resolution, tuple(snap.map.origin), snap.pose, need, runner.radius_m)[1]["ahead_m"]
    assert ahead < need, ahead
    t_click = probe.latest()[0]
    page.click("#adapt")
    page.wait_for_function("station.adapt.text.includes('turning toward the free space')", timeout=30000)
    page.wait_for_function("station.adapt.text.includes('walking out')", timeout=90000)  # mid-trial: walking out
    heading = runner.view()["heading"]
    assert abs(float(np.angle(np.exp(1j * (session.stream.latest.pose[2] - heading))))) < 0.15  # it faces the chosen heading
    probe.wait_sim(1.0)
    _, a, _ = probe.latest()
    probe.wait_sim(0.5)
    _, b, _ = probe.latest()
    assert np.hypot(*(b[:2] - a[:2])) > 0.005, runner.view()  # it is walking
    page.click("#stop")
    t_stop = probe.latest()[0]
    page.wait_for_function("station.adapt.state === 'stopped'", timeout=10000)
    view = runner.view()
    assert view["reason"] == "stopped by the person", view
    assert "stopped by the person" in page.evaluate("station.adapt.text")
    probe.wait_sim(max(0.0, t_stop + 1.0 - probe.latest()[0]) + 2.0)  # from 1 s after the click on, the robot stands; 2 s later nothing has restarted it
    t, poses = truth_since(probe, t_stop + 1.0)
    moved = float(np.hypot(*(poses[:, :2] - poses[0, :2]).T).max())
    assert moved < 0.01, (moved, view)
    assert runner.view()["state"] == "stopped" and not runner.source.active
    assert session.gait.mode == "stand"
    t, poses = truth_since(probe, t_click)  # and it stayed inside the area it had mapped
    clear = np.array([free_clearance(runner.start_map, p[:2]) for p in poses])
    assert clear.min() >= runner.radius_m - 0.06, (clear.min(), runner.radius_m)
    shot(rig, "adapt_stopped")


def test_adapt_tries_gaits_on_the_station_robot_inside_the_mapped_area_and_the_chosen_gait_walks_faster(rig, damaged):
    page, station, session, probe = rig["page"], rig["station"], rig["session"], rig["probe"]
    runner = station.adapt
    assert page.evaluate("document.getElementById('adapt').disabled") is False
    assert "candidates" in page.evaluate("document.getElementById('adapt').title")
    wait_for(lambda: session.stream.latest.map is not None and probe.latest()[0] > 8.0, 60, "no map")  # a few scans mapped
    before = session.gait.params
    t_click = probe.latest()[0]
    page.click("#adapt")
    page.wait_for_function("station.adapt.text.includes('trial 1')", timeout=30000)
    shot(rig, "adapt_running")
    page.wait_for_function("['done', 'stopped'].includes(station.adapt.state)", timeout=240000)
    shot(rig, "adapt_done")
    view = runner.view()
    text = page.evaluate("station.adapt.text")
    assert view["state"] == "done", view
    assert "adapted" in text and "why it ended" in text and "prior's best left" in text and "measured" in text, text
    trials = view["trials"]
    assert len(trials) > 0, view  # it walked at least one trial
    assert len(trials) <= 15 and view["robot_s"] <= 40.0, view  # within the trial limit and the test's budget
    # the robot stayed inside the area it had mapped when adapt was pressed: its footprint (the real one, from the truth)
    # within the free cells of that map, up to SLAM's few centimetres
    t, poses = truth_since(probe, t_click)
    clear = np.array([free_clearance(runner.start_map, p[:2]) for p in poses])
    assert clear.min() >= runner.radius_m - 0.06, (clear.min(), poses[int(np.argmin(clear))], runner.radius_m)
    assert np.hypot(*(poses[:, :2] - poses[0, :2]).T).max() > 0.1  # and it did walk
    assert session.loop.record.falls == 0
    # the chosen gait is on the running robot, and its description is a download that `spider run --description` loads
    chosen = view["best"]["label"]
    assert view["applied"] == chosen and session.gait.params != before and session.gait.params.pattern == "custom"
    links = page.evaluate("[...document.querySelectorAll('#adapt-files a')].map((a) => a.getAttribute('href'))")
    assert "/download/adapt_description.yaml" in links and "/download/adapt_gait.yaml" in links, links
    body = page.request.get(rig["base"] + "/download/adapt_description.yaml")
    assert body.status == 200
    adapted_path = rig["shots"] / "adapt_description.yaml"
    adapted_path.write_bytes(body.body())
    adapted = load_description(adapted_path)
    assert adapted.faults == load_description(damaged).faults
    assert adapted.gait_params() == session.gait.params
    # on the twin's ground truth (the adaptation saw only SLAM): 8 s forward on the damaged robot, adapted against before
    from spider_sim.envs.gait_eval import evaluate_gait_settings

    mine = evaluate_gait_settings({}, description=adapted, duration_s=8.0, warmup_s=1.0)
    old = evaluate_gait_settings({}, description=load_description(damaged), duration_s=8.0, warmup_s=1.0)
    assert not mine["fell"]
    assert mine["speed_mps"] > old["speed_mps"] + 0.01 and mine["performance"] > old["performance"], (mine, old, trials)


def test_while_adapt_drives_the_watchdog_a_closed_page_a_take_over_and_a_watchers_stop_each_end_it(tmp_path):
    """The panel counts the adaptation's walking as moving, so every stop rule of the panel applies to it, and ends it."""
    from spider.adaptation.ite import Candidate
    from spider.session.options import RunOptions
    from spider.session.session import build
    from spider.station.adapt_runner import AdaptRunner
    from spider.station.panel_source import WATCHDOG_S, PanelSource
    from spider.runtime.vocabulary import Stop

    clock = [100.0]
    panel = PanelSource(None, clock=lambda: clock[0])
    session = build(RunOptions(backend="sim", out=tmp_path / "run", progress=False), persons=[panel])
    try:
        runner = AdaptRunner(session, panel, [Candidate({"pattern": "tetrapod"}, np.full(8, 0.5), 0.1, "c0")])
        assert runner.source in session.stack.sources and session.stack.sources[-1] is runner.source  # the lowest rank

        def adapting():
            runner.baseline = (panel.interventions, panel.stopped["seq"])
            runner.source.execute([("stand", 60.0)])
            assert panel.autonomous()

        cases = [("watchdog", lambda: clock.__setitem__(0, clock[0] + WATCHDOG_S + 0.1)),
                 ("the driving page was closed", lambda: panel.controller_gone("closed", None)),
                 ("another page took control", lambda: panel.controller_gone("take_over", 2)),
                 ("STOP on a watching page", lambda: panel.stop_from_watcher(3))]
        for why, act in cases:
            panel.heard()
            adapting()
            act()
            assert panel.command(0.0) == Stop()  # the panel (a person source, above the adaptation) holds Stop
            assert runner.source.command(0.0) == Stop()
            assert runner.source.aborted is not None and runner.source.aborted.startswith("stopped by the person (")
            assert why in runner.source.aborted and not runner.source.active and not panel.autonomous()
        panel.heard()
        adapting()
        panel.submit("stop", {})  # the drive panel's own Stop
        assert runner.source.command(0.0) == Stop() and runner.source.aborted == "stopped by the person"
    finally:
        session.robot.close()


def test_without_a_repertoire_the_adapt_button_is_disabled_and_its_tooltip_says_how_to_get_one(rig, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no runs/repertoire here, and (below) no shipped data/repertoire: an install without it
    import spider.paths

    monkeypatch.setattr(spider.paths, "REPERTOIRE_DIR", tmp_path / "data" / "repertoire")
    with running_station(tmp_path) as (station, session, probe, base):
        if True:  # the module's browser (Playwright's sync API runs one at a time), a page on this second station
            page = open_panel(rig["browser"], base, station.token)
            page.wait_for_function("document.getElementById('adapt').title.length > 0", timeout=10000)
            assert page.evaluate("document.getElementById('adapt').disabled") is True
            tip = page.evaluate("document.getElementById('adapt').title")
            assert tip == (f"no gait repertoire in {tmp_path / 'data' / 'repertoire'}: build one with `spider repertoire --out runs/repertoire`, "
                           "or start the station with --repertoire DIR"), tip
            assert "spider repertoire --out" in page.locator("#adapt-info").inner_text()
            assert station.adapt.start() == {"ok": False, "reason": tip}  # nor does a message start it
