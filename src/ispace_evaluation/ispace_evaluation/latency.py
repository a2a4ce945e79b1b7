"""A run's latency figures (no ROS imports): stage times, capture-to-command, keep-up.

From the callback times of one process (:class:`~ispace_common.executors.CallbackTimer`)
or the monitor's arrivals of each capture stamp at each stage; the summary's
``latency_ms``, ``latency_p90_ms``, ``frame_latency_ms``, ``capture_to_command_ms``,
``frames_keep_up`` and the planner's figures (README.md, "ispace run").
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Stage:
    """A node on a frame's way from the camera to the command.

    :param name: the stage's name in the figures (the graph entry's, e.g. ``planner``).
    :param fqn: the node's fully qualified name (its callbacks' key in :data:`CallbackTimes`).
    :param work: the last parts of the topic names (or ``timer``) of its work callbacks.
    :param command_path: whether the command waits for it (the planner's field does not).
    """

    name: str
    fqn: str
    work: tuple[str, ...]
    command_path: bool

# (fully qualified node name, last part of the topic name or 'timer') -> durations [s]
CallbackTimes = Mapping[tuple[str, str], Sequence[float]]
# event -> capture stamp [ns] -> (sim time, wall time) [s] of its first arrival (the monitor)
Arrivals = Mapping[str, Mapping[int, tuple[float, float]]]


def _quantile_ms(values: Sequence[float], q: float) -> float:
    return round(float(np.quantile(values, q)) * 1e3, 3) if values else 0.0


def stage_latency(times: CallbackTimes, stages: Sequence[Stage], *,
                  q: float) -> dict[str, float]:
    """The ``q`` quantile [ms] of each stage's work, their total, by stage name.

    A stage's figure is the sum over its work callbacks (see the graph's ``work``).
    """
    out = {s.name: round(sum(_quantile_ms(times.get((s.fqn, key), []), q) for key in s.work), 3)
           for s in stages}
    out['total'] = round(sum(out.values()), 3)
    return out


def latency_figures(times: CallbackTimes, stages: Sequence[Stage],
                    frames: Sequence[float]) -> dict[str, Any]:
    """The summary's ``latency_ms`` (medians) and ``latency_p90_ms`` of one process.

    Each stage's figure is its work callbacks' time; ``stages`` their sum, ``command_path``
    that sum without the stages off the command's way; ``total`` the quantile of each
    frame's own capture-to-command time (``frames``, :func:`frame_latency`).
    """
    latency = stage_latency(times, stages, q=0.5)
    off_path = [latency[s.name] for s in stages if not s.command_path]
    latency['command_path'] = round(latency['total'] - sum(off_path), 3)
    # The tail: frames whose edge map changed make the planner re-solve.
    p90 = stage_latency(times, stages, q=0.9)
    out: dict[str, Any] = {}
    for key, figures, q in (('latency_ms', latency, 0.5), ('latency_p90_ms', p90, 0.9)):
        out[key] = {**figures, 'total': _quantile_ms(frames, q) if frames else None,
                    'stages': figures['total']}
    return out


def frame_latency(arrivals: Arrivals, ticks: Mapping[int, float], *, uplink_holds: bool,
                  downlink_holds: bool,
                  stepping: Mapping[int, float] | None = None) -> list[float]:
    """Each commanded frame's capture-to-command time [s] of wall clock, in stamp order.

    From the wall time its capture tick (the /clock tick of its stamp) was heard to the
    wall time its command was heard on the robot's ``cmd_vel``. A link that holds messages
    (a delay or a jitter) is left out: for the uplink the time from the frame's arrival at
    the relay (the site's stream) to the tick at which the relay released it (the tick of
    its arrival at the NC), for the downlink the time from ``nc/cmd_vel`` on. A frame not
    seen at every point it needs is not counted.

    :param ticks: sim time [ns] of each /clock tick -> wall time [s] it was heard.
    :param stepping: lockstep: sim time [ns] of each tick -> wall time [s] spent stepping
        the simulation up to it (with the executor's last look for ready callbacks before
        each step), left out too: each hop between nodes waits for the next tick there, and
        the steps are the simulated world's time, not the NC's.
    """
    out = []
    frame, image = arrivals.get('frame', {}), arrivals.get('image', {})
    sent, delivered = arrivals.get('sent', {}), arrivals.get('delivered', {})

    def span(a: tuple[int, float], b: tuple[int, float]) -> float | None:
        """Wall time from point a to point b, each (tick [ns], wall [s]), less the steps."""
        if stepping is None:
            return b[1] - a[1]
        if a[0] not in stepping or b[0] not in stepping:
            return None
        return b[1] - a[1] - (stepping[b[0]] - stepping[a[0]])

    def point(times: Mapping[int, tuple[float, float]], stamp: int) -> tuple[int, float]:
        sim, wall = times[stamp]
        return round(sim * 1e9), wall

    for stamp in sorted(delivered):
        if stamp not in ticks:
            continue
        start = (stamp, ticks[stamp])
        spans: list[float | None] = []
        if uplink_holds:
            if stamp not in frame or stamp not in image:
                continue
            released = point(image, stamp)[0]
            if released not in ticks:
                continue
            spans.append(span(start, point(frame, stamp)))
            start = (released, ticks[released])
        if downlink_holds:
            if stamp not in sent:
                continue
            spans.append(span(start, point(sent, stamp)))
        else:
            spans.append(span(start, point(delivered, stamp)))
        if all(d is not None for d in spans):
            out.append(sum(d for d in spans if d is not None))
    return out


def frame_latency_figures(frames: Sequence[float]) -> dict[str, Any]:
    """The summary's ``frame_latency_ms``: quantiles of :func:`frame_latency`'s times.

    ``halves``: the medians of the first and of the second half of the frames (a backlog
    that grows makes the second the larger).
    """
    if not frames:
        return {'p50': None, 'p90': None, 'max': None, 'n': 0, 'halves': None}
    half = len(frames) // 2
    halves = ([_quantile_ms(frames[:half], 0.5), _quantile_ms(frames[half:], 0.5)]
              if half else None)
    return {'p50': _quantile_ms(frames, 0.5), 'p90': _quantile_ms(frames, 0.9),
            'max': round(max(frames) * 1e3, 3), 'n': len(frames), 'halves': halves}


def planner_figures(stats: Mapping[str, object] | None) -> dict[str, Any]:
    """The summary's planner keys from its solve figures (``PlannerNode.solve_stats``).

    ``planner_incremental_share``: of the new edge maps solved, the share re-solved from the
    last field ('unchanged' or 'corrected'); ``planner_skipped_maps``: byte-identical maps
    not solved; ``planner_solves``: new maps solved by kind; ``planner_ms``: every solve's
    time, median and p90. None (or empty) without figures.
    """
    stats = stats or {}
    kinds = {key.removeprefix('maps_'): int(str(v)) for key, v in stats.items()
             if key.startswith('maps_') and key != 'maps_skipped'}
    solved = sum(kinds.values())
    incremental = kinds.get('unchanged', 0) + kinds.get('corrected', 0)

    def ms(key: str) -> float | None:
        value = str(stats.get(key, ''))
        return round(float(value), 3) if value else None

    skipped = stats.get('maps_skipped')
    return {'planner_incremental_share': round(incremental / solved, 4) if solved else None,
            'planner_skipped_maps': int(str(skipped)) if skipped is not None else None,
            'planner_solves': kinds,
            'planner_ms': {'p50': ms('solve_ms_p50'), 'p90': ms('solve_ms_p90')}}


def keep_up(frames: int | None, processed: int | None) -> float | None:
    """The summary's ``frames_keep_up``: frames the NC's perception processed per frame taken."""
    if processed is None or frames is None or frames <= 0:
        return None
    return round(processed / frames, 4)


def stamp_keep_up(stamps: Iterable[int], rate: float) -> float | None:
    """``frames_keep_up`` from the capture stamps [ns] of the frames perception processed.

    Their number over the frames a camera at ``rate`` [Hz] captures from the first of them to
    the last (None: fewer than two), so that frames before the perception process started
    or after the run ended do not count, nor frames of the site's best-effort stream the
    watching process missed.
    """
    seen = sorted(set(stamps))
    if len(seen) < 2:
        return None
    captured = round((seen[-1] - seen[0]) * 1e-9 * rate) + 1
    return round(len(seen) / captured, 4)


def _gaps(arrivals: Arrivals, first: str | None, then: str, *, clock: int,
          minus: float = 0.0) -> list[float]:
    """Per capture stamp: its arrival at ``then`` minus its arrival at ``first`` [s].

    :param first: None: the capture stamp itself (sim time).
    :param clock: 0 for sim time, 1 for wall time.
    :param minus: subtracted from each gap (a link's set delay).
    """
    later = arrivals.get(then, {})
    if first is None:
        return [t[0] - stamp * 1e-9 - minus for stamp, t in later.items()]
    earlier = arrivals.get(first, {})
    return [t[clock] - earlier[stamp][clock] - minus for stamp, t in later.items()
            if stamp in earlier]


def capture_to_command(arrivals: Arrivals) -> dict[str, float | int | None]:
    """The summary's ``capture_to_command_ms``: frame capture to its command at the robot.

    From each ``cmd_vel`` stamp (its pose's capture time) to its arrival, in sim time, so
    the links' delays are in it: median, p90, max and how many commands.
    """
    ages = _gaps(arrivals, None, 'delivered', clock=0)
    if not ages:
        return {'p50': None, 'p90': None, 'max': None, 'n': 0}
    return {'p50': _quantile_ms(ages, 0.5), 'p90': _quantile_ms(ages, 0.9),
            'max': round(max(ages) * 1e3, 3), 'n': len(ages)}


def stamp_latency(arrivals: Arrivals, *, uplink_delay: float, downlink_delay: float,
                  frames: Sequence[float]) -> dict[str, Any]:
    """``latency_ms`` and ``latency_p90_ms`` of a run with one process per node.

    Each stage's figure is what it adds to a frame's way beyond the link delays set, from
    the arrivals of one capture stamp at consecutive stages: ``uplink`` (render, relay and
    transport: capture to the NC's image, less the uplink delay; sim time, to the /clock
    period), ``perception`` (image to pose), ``planner`` (edge map to field), ``control``
    (pose to ``nc/cmd_vel``), ``downlink`` (``nc/cmd_vel`` to ``cmd_vel``, less the downlink
    delay), their sum ``stages`` and ``command_path`` (without the planner, which is off the
    command's way); ``total`` the quantile of each frame's own capture-to-command time
    (``frames``, :func:`frame_latency`). None: no stamp seen at both ends.
    """
    stages = {
        'uplink': _gaps(arrivals, None, 'image', clock=0, minus=uplink_delay),
        'perception': _gaps(arrivals, 'image', 'pose', clock=1),
        'planner': _gaps(arrivals, 'edges', 'field', clock=1),
        'control': _gaps(arrivals, 'pose', 'sent', clock=1),
        'downlink': _gaps(arrivals, 'sent', 'delivered', clock=0, minus=downlink_delay),
    }
    out: dict[str, Any] = {}
    for key, q in (('latency_ms', 0.5), ('latency_p90_ms', 0.9)):
        figures: dict[str, float | None] = {
            name: _quantile_ms(gaps, q) if gaps else None for name, gaps in stages.items()}
        total = round(sum(v for v in figures.values() if v is not None), 3)
        figures['total'] = _quantile_ms(frames, q) if frames else None
        figures['command_path'] = round(total - (figures['planner'] or 0.0), 3)
        figures['stages'] = total
        out[key] = figures
    return out
