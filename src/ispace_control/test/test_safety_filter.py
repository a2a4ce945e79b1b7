"""The safety filter among other robots: barriers, least change, keeping right, the workspace."""

from __future__ import annotations

import math

import numpy as np
import pytest
from ispace_control.safety_filter import (
    Clearance,
    Neighbour,
    SafetyConfig,
    filter_command,
    predict,
)

CFG = SafetyConfig(body_radius=0.12, margin=0.06, offset=0.05, gamma=4.0, keep_right=0.0)
REACH = 0.12 + 0.12 + 0.06  # [m] the least distance between two centres


def _u(pose, v, omega, cfg=CFG):
    """The steered point's velocity of a command."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    lat = cfg.offset * omega
    return c * v - s * lat, s * v + c * lat


def _rows(pose, others, cfg=CFG):
    px = pose[0] + cfg.offset * math.cos(pose[2])
    py = pose[1] + cfg.offset * math.sin(pose[2])
    out = []
    for o in others:
        dx, dy = px - o.x, py - o.y
        h = dx * dx + dy * dy - (cfg.body_radius + o.radius + cfg.margin + cfg.offset) ** 2
        out.append((2 * dx, 2 * dy, -cfg.gamma * h / 2))
    return out


def test_no_robot_in_range_leaves_the_command_as_it_is():
    f = filter_command((0.0, 0.0, 0.0), 0.3, 0.2, [Neighbour(3.0, 0.0, 0.12)], cfg=CFG)
    assert (f.v, f.omega, f.active, f.worst) == (0.3, 0.2, False, math.inf)


def test_a_robot_far_ahead_leaves_the_command_and_reports_its_gap():
    f = filter_command((0.0, 0.0, 0.0), 0.3, 0.0, [Neighbour(1.2, 0.0, 0.12)], cfg=CFG)
    assert (f.v, f.omega, f.active) == (0.3, 0.0, False)
    assert f.worst == pytest.approx(1.2 - REACH)


def test_head_on_close_the_speed_towards_it_is_cut_to_the_barrier_exactly():
    """One active barrier: the least change is the projection onto its line (analytic)."""
    pose, other = (0.0, 0.0, 0.0), Neighbour(0.4, 0.0, 0.12)
    f = filter_command(pose, 0.3, 0.0, [other], cfg=CFG)
    assert f.active
    (a, b, c), = _rows(pose, [other])
    ux, uy = _u(pose, f.v, f.omega)
    assert a * ux + b * uy == pytest.approx(c, abs=1e-9)  # on the line: the barrier is tight
    # the projection of the nominal u = (0.3, 0) onto a.u = c, with a along -x
    assert ux == pytest.approx(c / a) and uy == pytest.approx(0.0, abs=1e-12)
    assert 0 < f.v < 0.3 and f.omega == pytest.approx(0.0, abs=1e-9)


def test_moving_away_is_never_changed():
    f = filter_command((0.0, 0.0, math.pi), 0.3, 0.0, [Neighbour(0.4, 0.0, 0.12)], cfg=CFG)
    assert (f.v, f.omega, f.active) == (0.3, 0.0, False)


def test_a_standing_robot_keeps_standing_unless_it_is_too_close():
    f = filter_command((0.0, 0.0, 0.0), 0.0, 0.0, [Neighbour(0.4, 0.0, 0.12)], cfg=CFG)
    assert (f.v, f.omega, f.active) == (0.0, 0.0, False)
    # closer than the barrier allows: it moves away (backs up), never towards the other
    f = filter_command((0.0, 0.0, 0.0), 0.0, 0.0, [Neighbour(0.3, 0.0, 0.12)], cfg=CFG)
    assert f.active and f.v < 0


def test_between_two_robots_every_barrier_holds():
    pose = (0.0, 0.0, 0.3)
    others = [Neighbour(0.42, 0.05, 0.12), Neighbour(0.1, 0.42, 0.12)]
    f = filter_command(pose, 0.4, 1.0, others, cfg=CFG)
    ux, uy = _u(pose, f.v, f.omega)
    assert f.active
    for a, b, c in _rows(pose, others):
        assert a * ux + b * uy >= c - 1e-9


@pytest.mark.parametrize('seed', range(5))
def test_the_answer_is_the_least_change_that_keeps_the_barriers(seed):
    """Against a brute-force search of the steered point's velocity on a fine grid."""
    rng = np.random.default_rng(seed)
    pose = (0.0, 0.0, float(rng.uniform(-np.pi, np.pi)))
    others = [Neighbour(float(r * np.cos(a)), float(r * np.sin(a)), 0.12)
              for r, a in zip(rng.uniform(0.36, 0.6, 3), rng.uniform(-np.pi, np.pi, 3),
                                  strict=True)]
    v, omega = float(rng.uniform(-0.3, 0.3)), float(rng.uniform(-2, 2))
    f = filter_command(pose, v, omega, others, cfg=CFG)
    nominal = np.array(_u(pose, v, omega))
    got = np.array(_u(pose, f.v, f.omega))
    grid = np.stack(np.meshgrid(np.linspace(-0.6, 0.6, 601), np.linspace(-0.6, 0.6, 601)), -1)
    ok = np.ones(grid.shape[:2], bool)
    for a, b, c in _rows(pose, others):
        ok &= grid[..., 0] * a + grid[..., 1] * b >= c
    assert ok.any()
    best = np.min(np.linalg.norm(grid[ok] - nominal, axis=-1))
    assert np.linalg.norm(got - nominal) <= best + 1e-9
    assert np.linalg.norm(got - nominal) >= best - 2.5e-3  # within the grid's spacing


def test_keep_right_turns_a_head_on_meeting_to_the_right():
    cfg = SafetyConfig(keep_right=3.0, keep_right_range=1.0)
    coming = Neighbour(0.8, 0.0, 0.12, -0.2, 0.0)
    f = filter_command((0.0, 0.0, 0.0), 0.3, 0.0, [coming], cfg=cfg)
    assert f.active and f.omega < 0  # heading +x, its right is -y: a right (clockwise) turn
    # one behind adds nothing, nor one that stands (the field leads round it)
    f = filter_command((0.0, 0.0, 0.0), 0.3, 0.0, [Neighbour(-0.8, 0.0, 0.12, 0.2)], cfg=cfg)
    assert not f.active
    f = filter_command((0.0, 0.0, 0.0), 0.3, 0.0, [Neighbour(0.8, 0.0, 0.12)], cfg=cfg)
    assert not f.active


def _meet(cfg, starts, goals, *, steps=600, dt=0.05):
    """Unicycles driven to their goals by a proportional law through the filter.

    :returns: the least distance between two centres, the farthest from its goal at the
        end, and each robot's lowest and highest y on the way.
    """
    poses = [list(p) for p in starts]
    least = math.inf
    lowest = [p[1] for p in poses]
    highest = [p[1] for p in poses]
    velocity = [(0.0, 0.0)] * len(poses)
    for _ in range(steps):
        commands = []
        for i, (x, y, th) in enumerate(poses):
            gx, gy = goals[i]
            dist = math.hypot(gx - x, gy - y)
            err = math.atan2(math.sin(math.atan2(gy - y, gx - x) - th),
                             math.cos(math.atan2(gy - y, gx - x) - th))
            v = min(0.25, dist) * max(0.0, math.cos(err))
            others = [Neighbour(p[0], p[1], 0.12, *velocity[j])
                      for j, p in enumerate(poses) if j != i]
            f = filter_command((x, y, th), v, 2.0 * err, others, cfg=cfg)
            scale = max(1.0, abs(f.v) / 0.45, abs(f.omega) / 4.5)
            commands.append((f.v / scale, f.omega / scale))
        velocity = [(v * math.cos(p[2]), v * math.sin(p[2]))
                    for p, (v, _) in zip(poses, commands, strict=True)]
        for p, (v, w) in zip(poses, commands, strict=True):
            p[0] += v * math.cos(p[2]) * dt
            p[1] += v * math.sin(p[2]) * dt
            p[2] += w * dt
        lowest = [min(a, p[1]) for a, p in zip(lowest, poses, strict=True)]
        highest = [max(a, p[1]) for a, p in zip(highest, poses, strict=True)]
        for i in range(len(poses)):
            for j in range(i + 1, len(poses)):
                least = min(least, math.hypot(poses[i][0] - poses[j][0],
                                              poses[i][1] - poses[j][1]))
    left = max(math.hypot(p[0] - g[0], p[1] - g[1]) for p, g in zip(poses, goals, strict=True))
    return least, left, lowest, highest


def test_a_head_on_swap_passes_on_the_right_and_keeps_the_distance():
    cfg = SafetyConfig()
    least, left, lowest, highest = _meet(cfg, [(0.0, 0.0, 0.0), (2.0, 0.0, math.pi)],
                                         [(2.0, 0.0), (0.0, 0.0)])
    assert least >= 2 * 0.12 + cfg.margin - 0.01
    assert left < 0.05  # both arrived
    # the one heading +x went round the other on its right (-y), and the other likewise
    assert lowest[0] < -0.05 and highest[1] > 0.05


def test_an_antipodal_ring_of_five_circulates_and_every_robot_arrives():
    cfg = SafetyConfig()
    angles = [2 * math.pi * k / 5 for k in range(5)]
    starts = [(math.cos(a), math.sin(a), a + math.pi) for a in angles]
    goals = [(-math.cos(a), -math.sin(a)) for a in angles]
    least, left, _, _ = _meet(cfg, starts, goals, steps=1200)
    assert least >= 2 * 0.12 + cfg.margin - 0.01
    assert left < 0.05


def test_predict_moves_the_others_along_their_velocity():
    (o,) = predict([Neighbour(1.0, 2.0, 0.1, 0.5, -0.25)], 0.4)
    assert (o.x, o.y, o.radius, o.vx, o.vy) == pytest.approx((1.2, 1.9, 0.1, 0.5, -0.25))
    (o,) = predict([Neighbour(1.0, 2.0, 0.1, 0.5, -0.25)], -1.0)  # never backwards
    assert (o.x, o.y) == (1.0, 2.0)


def test_clearance_is_the_distance_to_the_blocked_cells_and_its_gradient():
    blocked = np.zeros((60, 60), bool)
    blocked[:, :5] = True  # a wall on the left: x < 0.05 m at 0.01 m per cell
    c = Clearance.of(blocked, resolution=0.01, origin=(0.0, 0.0))
    d, gx, gy = c.at(0.205, 0.305)  # cell (30, 20): 16 cells from the wall's last column
    assert d == pytest.approx(0.16, abs=1e-6)
    assert gx == pytest.approx(1.0, abs=1e-3) and gy == pytest.approx(0.0, abs=1e-3)
    d, _, gy = c.at(0.205, 0.005)  # next to the map's lower border: it counts as blocked
    assert d == pytest.approx(0.01, abs=1e-6) and gy > 0.4  # one-sided at the border


def test_the_workspace_barrier_keeps_a_sideways_push_off_a_wall():
    """Keeping right of a robot ahead must not drive this one into the wall on its right.

    The centre moves along its heading only: it may close in on the wall no faster than the
    tracker's own command does (the field's passages may be narrower than the margin).
    """
    blocked = np.zeros((100, 200), bool)
    blocked[:38, :] = True  # the centre may not go below y = 0.38 m (0.01 m per cell)
    clearance = Clearance.of(blocked, resolution=0.01, origin=(0.0, 0.0))
    cfg = SafetyConfig(keep_right=3.0, keep_right_range=1.0)
    pose = (0.5, 0.42, -0.3)  # 4.5 cm above the blocked cells, heading a little at them
    others = [Neighbour(0.8, 0.55, 0.12, -0.2)]  # coming, ahead on the left
    d, gx, gy = clearance.at(pose[0], pose[1])
    assert d == pytest.approx(0.045, abs=1e-3) and gy == pytest.approx(1.0, abs=1e-3)

    def closing(v):  # the centre's speed up the clearance's gradient [m/s]
        return v * (gx * math.cos(pose[2]) + gy * math.sin(pose[2]))

    free = filter_command(pose, 0.3, 0.0, others, cfg=cfg)
    kept = filter_command(pose, 0.3, 0.0, others, cfg=cfg, clearance=clearance)
    assert closing(free.v) < closing(0.3) - 0.03  # the push alone speeds it at the wall
    assert closing(kept.v) >= closing(0.3) - 1e-9  # with the barrier: no faster than tracked
    assert kept.active and kept.omega < 0  # it still keeps right


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match='offset'):
        SafetyConfig(offset=0.0)
    with pytest.raises(ValueError, match='margin'):
        SafetyConfig(margin=-0.1)
