"""The operator console's speed: what a WebSocket client gets, and the goal round trip.

For each world: a live loop (paced to the wall clock, every robot sent its world goal) with
the console attached, one aiohttp WebSocket client for ``--seconds`` after a warm-up. It
counts the view frames and edge maps per robot and the state messages, sends a goal at a
state message whenever none is pending and times its ``ack``, and reads each perception's
frames processed (does the loop keep up with a console beside it?).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import logging
import statistics
import time
from collections import Counter
from typing import Any

import aiohttp
from ispace_bringup.config import RunConfig
from ispace_bringup.live import live_loop
from ispace_console.cli import attach_console
from ispace_console.protocol import unpack_binary
from ispace_console.server import ServerThread

WARMUP = 4.0  # [s] before counting: the first frames, edge maps and fields


async def _client(url: str, seconds: float, robots: list[str]) -> dict[str, Any]:
    kinds: Counter[tuple[str, str]] = Counter()
    states, acks, sent = 0, [], None
    async with aiohttp.ClientSession() as session, session.ws_connect(url) as ws:
        t0 = time.monotonic()
        while (now := time.monotonic()) - t0 < WARMUP + seconds:
            msg = await ws.receive(timeout=5)
            now = time.monotonic()
            counting = now - t0 > WARMUP
            if msg.type == aiohttp.WSMsgType.BINARY:
                header, _ = unpack_binary(msg.data)
                kinds[header['kind'], header['robot']] += counting
                continue
            data = json.loads(msg.data)
            if data['type'] in ('ack', 'refused') and sent is not None:
                acks.append(now - sent)
                sent = None
            elif data['type'] == 'state':
                states += counting
                if sent is None and counting:
                    goal = data['robots'][robots[0]]['goal']
                    if goal is not None:  # the same goal again: taken, nothing changes
                        sent = time.monotonic()
                        await ws.send_str(json.dumps({'type': 'goal', 'robot': robots[0],
                                                      'x': goal[0], 'y': goal[1]}))
    return {'kinds': kinds, 'states': states, 'acks': acks}


def measure(world: str, seconds: float) -> dict[str, Any]:
    """One world's figures (see the module)."""
    graph = live_loop(RunConfig(world=world), world_goals=True)
    console = attach_console(graph)
    graph.start()
    server = ServerThread(console.server.app())
    try:
        perception = {r: graph.node('perception', r) for r in graph.robots}
        before = {r: n.frames_processed for r, n in perception.items()}
        t0 = time.monotonic()
        got = asyncio.run(_client(server.url.rstrip('/') + '/ws', seconds, graph.robots))
        wall = time.monotonic() - t0
        processed = min((n.frames_processed - before[r]) / wall for r, n in perception.items())
    finally:
        server.close()
        graph.close()
    frames = [got['kinds']['frame', r] / seconds for r in graph.robots]
    edges = [got['kinds']['edges', r] / seconds for r in graph.robots]
    acks = sorted(got['acks'])
    return {'world': world, 'robots': len(graph.robots), 'frames': min(frames),
            'edges': min(edges), 'states': got['states'] / seconds,
            'processed': processed, 'n': len(acks),
            'p50': 1e3 * statistics.median(acks) if acks else float('nan'),
            'p90': 1e3 * acks[int(0.9 * (len(acks) - 1))] if acks else float('nan'),
            'max': 1e3 * acks[-1] if acks else float('nan')}


def main() -> None:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--worlds', nargs='+', default=['default', 'crossing', 'fig28'])
    parser.add_argument('--seconds', type=float, default=15.0, help='counted [s] per world')
    args = parser.parse_args()
    logging.disable(logging.WARNING)
    print('| world | UGVs | view frames/s (least robot) | edge maps/s | states/s | '
          'perception frames/s (least) | goal acks | ack p50 / p90 / max [ms] |')
    print('|---|---|---|---|---|---|---|---|')
    for world in args.worlds:
        r = measure(world, args.seconds)
        print(f"| `{r['world']}` | {r['robots']} | {r['frames']:.2f} | {r['edges']:.2f} | "
              f"{r['states']:.2f} | {r['processed']:.2f} | {r['n']} | "
              f"{r['p50']:.1f} / {r['p90']:.1f} / {r['max']:.1f} |", flush=True)


if __name__ == '__main__':
    main()
