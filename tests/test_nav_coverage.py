"""The exploration score: the share of the reachable free area a map knows (nav.coverage)."""

import numpy as np

from nav.coverage import mapped_free_share, observable_free

RES = 0.05


def _two_rooms(door_m: float) -> np.ndarray:
    """A 6 x 3 m box split by a wall at x = 3 m with a door of ``door_m`` (0 = sealed); 0 free, 100 wall."""
    g = np.zeros((60, 120), dtype=np.int8)
    g[[0, -1], :] = 100
    g[:, [0, -1]] = 100
    g[:, 60] = 100
    if door_m > 0:
        n = int(round(door_m / RES))
        g[30 - n // 2:30 - n // 2 + n, 60] = 0
    return g


def test_a_sealed_room_is_not_reachable_free_area():
    g = _two_rooms(0.0)
    seen = observable_free(g, RES, (30, 30), robot_radius_m=0.3, range_m=12.0)
    assert seen[1:-1, 1:60].all()  # the start room, wall to wall
    assert not seen[:, 61:].any()  # the other room: no way in, no line of sight


def test_a_door_narrower_than_the_body_shows_only_what_is_seen_through_it():
    g = _two_rooms(0.3)  # the body (0.3 m radius) does not fit through 0.3 m
    seen = observable_free(g, RES, (30, 30), robot_radius_m=0.3, range_m=12.0)
    far = seen[1:-1, 61:-1]
    assert 0.05 < far.mean() < 0.97  # a fan of the far room seen through the door, not all of it
    assert not seen[1:8, 61:68].any()  # the far room's corner just behind the wall: no line of sight
    wide = observable_free(_two_rooms(1.0), RES, (30, 30), robot_radius_m=0.3, range_m=12.0)
    assert wide[1:-1, 61:-1].all()  # through a 1 m door the robot walks in: all of it


def test_a_wall_drawn_one_cell_thicker_is_mapped_area_not_unexplored():
    g = _two_rooms(1.0)
    m = g.copy()
    wall = g == 100
    thick = wall.copy()
    thick[1:, :] |= wall[:-1, :]
    thick[:, 1:] |= wall[:, :-1]  # every wall one cell thicker (on one side)
    m[thick] = 100
    strict = mapped_free_share(g, RES, (0, 0), m, RES, (0, 0))
    assert strict < 0.99
    assert mapped_free_share(g, RES, (0, 0), m, RES, (0, 0), wall_tolerance_cells=1) == 1.0
    m[20:40, 20:40] = -1  # unknown stays unmapped with any tolerance
    share = mapped_free_share(g, RES, (0, 0), m, RES, (0, 0), wall_tolerance_cells=1)
    assert abs(share - (1 - 400 / (g == 0).sum())) < 1e-9
