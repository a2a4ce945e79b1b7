"""What travels with each sample besides its CDR bytes: the ROS type and the QoS to mirror.

The far bridge republishes a sample with the type and the publishers' reliability,
durability and depth its near bridge saw, so a best-effort image stays best effort and a
latched grid stays latched. They travel as the sample's Zenoh attachment, one short ASCII
line (readable in any Zenoh tool)::

    ispace/1;type=nav_msgs/msg/OccupancyGrid;reliability=reliable;durability=transient_local;depth=1

The fields are all required, in this order; anything else (another version, a missing,
extra or repeated field, a malformed type name, a depth out of range, bytes that are not
ASCII) is refused with :data:`BAD_METADATA`: a bridge takes no sample it cannot republish
as its publisher meant it.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from ispace_common.validation import InvalidInputError

VERSION = 'ispace/1'
BAD_METADATA = 'bad_metadata'
MAX_DEPTH = 1000  # history depth carried at most
VOLATILE_DEPTH = 10  # of a volatile topic whose publishers' depth is unknown
MAX_LENGTH = 512  # bytes of an attachment at most
RELIABILITIES = ('reliable', 'best_effort')
DURABILITIES = ('volatile', 'transient_local')
_FIELDS = ('type', 'reliability', 'durability', 'depth')
_TYPE = re.compile(r'[A-Za-z][A-Za-z0-9_]*/msg/[A-Za-z][A-Za-z0-9_]*')
_DEPTH = re.compile(r'[1-9][0-9]{0,3}')


@dataclass(frozen=True)
class SampleMeta:
    """The ROS type and QoS of a linked topic's publishers.

    :param msgtype: ``'pkg/msg/Type'``.
    :param reliable: reliable (else best effort).
    :param latched: transient local (else volatile).
    :param depth: keep-last history depth, 1 to :data:`MAX_DEPTH`.
    :raises InvalidInputError: a malformed type name or a depth out of range.
    """

    msgtype: str
    reliable: bool
    latched: bool
    depth: int

    def __post_init__(self) -> None:
        if not _TYPE.fullmatch(self.msgtype):
            raise InvalidInputError(BAD_METADATA, f'type {self.msgtype!r} is not pkg/msg/Type')
        if not 1 <= self.depth <= MAX_DEPTH:
            raise InvalidInputError(BAD_METADATA, f'depth {self.depth} is not in '
                                                  f'[1, {MAX_DEPTH}]')


def carried_depth(offered: int, *, latched: bool) -> int:
    """The depth carried for publishers that offer ``offered`` (at most :data:`MAX_DEPTH`).

    0 is unknown (Fast DDS reports no depth in the graph): a latched topic keeps its last
    sample (every latched topic of the loop has depth 1), others :data:`VOLATILE_DEPTH`.
    """
    if offered <= 0:
        return 1 if latched else VOLATILE_DEPTH
    return min(offered, MAX_DEPTH)


def encode(meta: SampleMeta) -> bytes:
    """The attachment of a sample of ``meta``."""
    reliability = RELIABILITIES[0] if meta.reliable else RELIABILITIES[1]
    durability = DURABILITIES[1] if meta.latched else DURABILITIES[0]
    values = (meta.msgtype, reliability, durability, str(meta.depth))
    pairs = (f'{k}={v}' for k, v in zip(_FIELDS, values, strict=True))
    return ';'.join([VERSION, *pairs]).encode('ascii')


def _refuse(text: str) -> InvalidInputError:
    return InvalidInputError(BAD_METADATA, f'sample metadata {text}')


def decode(data: bytes | None) -> SampleMeta:
    """The metadata of an attachment made by :func:`encode`.

    :raises InvalidInputError: (reason :data:`BAD_METADATA`) anything else, or none.
    """
    if data is None:
        raise _refuse('missing (no attachment)')
    if len(data) > MAX_LENGTH:
        raise _refuse(f'of {len(data)} bytes (at most {MAX_LENGTH})')
    try:
        text = data.decode('ascii')
    except UnicodeDecodeError:
        raise _refuse('is not ASCII') from None
    version, *pairs = text.split(';')
    if version != VERSION:
        raise _refuse(f'version {version[:40]!r} is not {VERSION!r}')
    keys = [p.split('=', 1)[0] for p in pairs]
    if keys != list(_FIELDS) or not all('=' in p for p in pairs):
        raise _refuse(f'fields {keys} are not {list(_FIELDS)}')
    msgtype, reliability, durability, depth = (p.split('=', 1)[1] for p in pairs)
    if reliability not in RELIABILITIES:
        raise _refuse(f'reliability {reliability!r} is not one of {RELIABILITIES}')
    if durability not in DURABILITIES:
        raise _refuse(f'durability {durability!r} is not one of {DURABILITIES}')
    if not _DEPTH.fullmatch(depth):
        raise _refuse(f'depth {depth!r} is not a number from 1 to {MAX_DEPTH}')
    return SampleMeta(msgtype, reliability == RELIABILITIES[0],
                      durability == DURABILITIES[1], int(depth))
