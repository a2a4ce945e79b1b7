"""``ispace record``, ``ispace replay`` and ``ispace bag info``: rosbag2 bags without rosbag2.

Exit status: 0 on success, 1 when a run failed at run time, 2 on a usage error, an existing
output bag, or a missing, truncated or corrupt bag (with a message on standard error).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from ispace_common.signals import stop_on_signals

from ispace_bag.bag import STORAGES, BagError
from ispace_bag.reader import format_info, read_info
from ispace_bag.replay import DEFAULT_CLOCK_HZ, parse_remaps


def _domain_default() -> int:
    try:
        return int(os.environ.get('ROS_DOMAIN_ID', 0))
    except ValueError:
        return 0


def _add_domain(p: argparse.ArgumentParser) -> None:
    p.add_argument('--domain-id', type=int, default=_domain_default(),
                   help='ROS domain id (0-232; default $ROS_DOMAIN_ID or 0)')


def _error(text: str) -> int:
    print(f'error: {text}', file=sys.stderr)
    return 2


@contextmanager
def _ros(domain_id: int) -> Iterator[tuple[object, object]]:
    """An rclpy Context on ``domain_id`` and an executor, heard by this machine's processes.

    SIGINT/SIGTERM are left to the caller (rclpy installs no handler).
    """
    # Record and replay are separate processes that must hear the others on this machine.
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    context = Context()
    # args=[]: our --remap old:=new must not reach rcl as a global remap rule
    rclpy.init(args=[], context=context, domain_id=domain_id,
               signal_handler_options=SignalHandlerOptions.NO)
    executor = SingleThreadedExecutor(context=context)
    try:
        yield context, executor
    finally:
        executor.shutdown()
        rclpy.try_shutdown(context=context)


def _record(args: argparse.Namespace) -> int:
    """Record topics into a new bag until SIGINT/SIGTERM or ``--duration``.

    On a signal the messages already received are written and the bag is closed (exit 0);
    a write error (a full disk) ends the recording with exit status 2.
    """
    from ispace_bag.record import Recorder

    out = Path(args.output)
    if out.exists() or out.is_symlink():
        return _error(f'{out} exists already: not overwriting it')
    if args.duration is not None and args.duration <= 0:
        return _error(f'--duration must be > 0, got {args.duration}')
    from rclpy.parameter import Parameter

    with stop_on_signals() as stopped, _ros(args.domain_id) as (context, executor):
        try:
            recorder = Recorder(out, topics=args.topics, exclude=args.exclude or (),
                                storage=args.storage, context=context,
                                parameter_overrides=[Parameter('use_sim_time',
                                                               value=args.use_sim_time)])
        except BagError as exc:
            return _error(str(exc))
        executor.add_node(recorder)
        print(f'recording into {out} ({args.storage}); Ctrl-C to stop', file=sys.stderr)
        deadline = None if args.duration is None else time.monotonic() + args.duration
        try:
            while (not stopped() and recorder.failure is None
                   and (deadline is None or time.monotonic() < deadline)):
                executor.spin_once(timeout_sec=0.05)
            recorder.drain(executor)
            counts = recorder.counts
            recorder.close()
        except BagError as exc:
            recorder.abort()
            return _error(str(exc))
        except BaseException:
            recorder.abort()  # nothing half-written is left behind
            raise
        finally:
            executor.remove_node(recorder)
            recorder.destroy_node()
    total = sum(counts.values())
    print(f'wrote {out}: {total} messages on {len(counts)} topics')
    for topic, n in sorted(counts.items()):
        print(f'  {topic}: {n}')
    if not counts:
        print('warning: no topic matched: the bag is empty', file=sys.stderr)
    return 0


def _replay(args: argparse.Namespace) -> int:
    """Play a bag into the graph."""
    from ispace_bag.replay import Player

    if args.delay < 0:
        return _error(f'--delay must be >= 0, got {args.delay}')
    try:
        remap = parse_remaps(args.remap or ())
    except BagError as exc:
        return _error(str(exc))
    with stop_on_signals() as stopped, _ros(args.domain_id) as (context, executor):
        try:
            player = Player(Path(args.bag), rate=args.rate, loop=args.loop, topics=args.topics,
                            exclude=args.exclude or (), start_offset=args.start_offset,
                            clock_hz=args.clock, remap=remap, context=context)
        except BagError as exc:
            return _error(str(exc))
        executor.add_node(player)
        try:
            print(f'playing {args.bag}: {len(player.topics)} topics at rate {args.rate}'
                  + (' (loop)' if args.loop else ''), file=sys.stderr)
            # let subscribers in other processes discover the publishers first
            start = time.monotonic() + args.delay
            while not stopped() and time.monotonic() < start:
                executor.spin_once(timeout_sec=0.05)
            if not stopped():
                player.start()
                while not stopped() and not player.finished.is_set():
                    executor.spin_once(timeout_sec=0.05)
            player.stop()
        finally:
            executor.remove_node(player)
            player.destroy_node()
    if player.error is not None:
        return _error(str(player.error))
    loops = f' in {player.loops_done} full loops' if args.loop else ''
    print(f'published {sum(player.published.values())} messages{loops}')
    return 0


def _bag_info(args: argparse.Namespace) -> int:
    """Print the topics, types, counts and times of a bag (every message checked)."""
    try:
        info = read_info(Path(args.bag), check=not args.no_check)
    except BagError as exc:
        return _error(str(exc))
    print(format_info(info))
    return 0


def add_record_command(subparsers: argparse._SubParsersAction) -> None:
    """Register ``record`` on the ``ispace`` CLI's subparsers (group ``ispace.commands``)."""
    rec = subparsers.add_parser('record', help='record topics into a rosbag2 (MCAP by default)',
                                description=_record.__doc__)
    rec.add_argument('output', metavar='OUT', help='bag folder to create (must not exist)')
    rec.add_argument('--topics', nargs='+', metavar='T',
                     help='topics to record (default: every topic seen)')
    rec.add_argument('--exclude', nargs='+', metavar='REGEX',
                     help='skip the topics these regular expressions match (anywhere)')
    rec.add_argument('--storage', choices=sorted(STORAGES), default='mcap',
                     help='storage plugin (default mcap)')
    rec.add_argument('--duration', type=float, metavar='S',
                     help='stop after S seconds of wall time (default: at SIGINT/SIGTERM)')
    rec.add_argument('--use-sim-time', action='store_true',
                     help='stamp messages with /clock time instead of the system time')
    _add_domain(rec)
    rec.set_defaults(func=_record)


def add_replay_command(subparsers: argparse._SubParsersAction) -> None:
    """Register ``replay`` on the ``ispace`` CLI's subparsers (group ``ispace.commands``)."""
    play = subparsers.add_parser('replay', help='play a bag (like ros2 bag play)',
                                 description=_replay.__doc__)
    play.add_argument('bag', metavar='BAG', help='bag folder')
    play.add_argument('--rate', type=float, default=1.0, metavar='R',
                      help='speed factor (default 1)')
    play.add_argument('--loop', action='store_true', help='replay until interrupted')
    play.add_argument('--topics', nargs='+', metavar='T', help='topics to play (default all)')
    play.add_argument('--exclude', nargs='+', metavar='REGEX',
                      help='do not play the topics these regular expressions match')
    play.add_argument('--start-offset', type=float, default=0.0, metavar='S',
                      help='skip the first S seconds of the bag')
    play.add_argument('--clock', type=float, nargs='?', const=DEFAULT_CLOCK_HZ,
                      metavar='HZ', help='publish /clock from the bag time at HZ '
                      f'(default {DEFAULT_CLOCK_HZ:g} Hz when given without a value)')
    play.add_argument('--remap', nargs='+', metavar='OLD:=NEW', help='publish OLD as NEW')
    play.add_argument('--delay', type=float, default=0.5, metavar='S',
                      help='wait S seconds of wall time before playing, so that subscribers '
                      'in other processes are discovered (default 0.5)')
    _add_domain(play)
    play.set_defaults(func=_replay)


def add_bag_command(subparsers: argparse._SubParsersAction) -> None:
    """Register ``bag`` (``bag info``) on the ``ispace`` CLI's subparsers (``ispace.commands``)."""
    bag = subparsers.add_parser('bag', help='inspect bags')
    bag_sub = bag.add_subparsers(dest='bag_command', required=True)
    info = bag_sub.add_parser('info', help='topics, types, counts, start, end, duration',
                              description=_bag_info.__doc__)
    info.add_argument('bag', metavar='BAG', help='bag folder')
    info.add_argument('--no-check', action='store_true',
                      help='read the metadata only (do not read every message)')
    info.set_defaults(func=_bag_info)
