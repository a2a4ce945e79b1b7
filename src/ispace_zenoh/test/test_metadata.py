"""Sample metadata: encoded, decoded back, and refused when malformed."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st
from ispace_common.validation import InvalidInputError
from ispace_zenoh.metadata import (
    BAD_METADATA,
    MAX_DEPTH,
    SampleMeta,
    carried_depth,
    decode,
    encode,
)

TYPES = st.from_regex(r'[A-Za-z][A-Za-z0-9_]{0,10}/msg/[A-Za-z][A-Za-z0-9_]{0,10}',
                      fullmatch=True)
METAS = st.builds(SampleMeta, TYPES, st.booleans(), st.booleans(),
                  st.integers(1, MAX_DEPTH))
GOOD = b'ispace/1;type=nav_msgs/msg/OccupancyGrid;reliability=reliable;' \
    b'durability=transient_local;depth=1'


@given(METAS)
def test_metadata_round_trips(meta: SampleMeta) -> None:
    assert decode(encode(meta)) == meta


def test_the_wire_form_is_one_readable_line() -> None:
    assert encode(SampleMeta('nav_msgs/msg/OccupancyGrid', True, True, 1)) == GOOD


@pytest.mark.parametrize('data', [
    None, b'', b'ispace/1', GOOD.replace(b'ispace/1', b'ispace/2'),
    GOOD.replace(b';depth=1', b''), GOOD + b';extra=1', GOOD.replace(b'type', b'kind'),
    GOOD.replace(b'reliable', b'sometimes'), GOOD.replace(b'transient_local', b'persistent'),
    GOOD.replace(b'depth=1', b'depth=0'), GOOD.replace(b'depth=1', b'depth=1001'),
    GOOD.replace(b'depth=1', b'depth=-1'), GOOD.replace(b'depth=1', b'depth=01'),
    GOOD.replace(b'depth=1', b'depth=1e3'), GOOD.replace(b'depth=1', b'depth'),
    GOOD.replace(b'nav_msgs/msg/OccupancyGrid', b'nav_msgs/OccupancyGrid'),
    GOOD.replace(b'nav_msgs/msg/OccupancyGrid', b'../msg/x'),
    GOOD.replace(b'nav_msgs', b'n\xc3\xa4v_msgs'), GOOD + b'x' * 600,
    b';'.join(GOOD.split(b';')[::-1]),
])
def test_malformed_metadata_is_refused(data: bytes | None) -> None:
    with pytest.raises(InvalidInputError) as err:
        decode(data)
    assert err.value.reason == BAD_METADATA


@given(st.binary(max_size=200))
def test_random_bytes_decode_or_are_refused_never_crash(data: bytes) -> None:
    try:
        meta = decode(data)
    except InvalidInputError as exc:
        assert exc.reason == BAD_METADATA
    else:
        assert encode(meta) == data


def test_unknown_depths_are_carried_as_the_loop_uses_them() -> None:
    assert carried_depth(0, latched=True) == 1
    assert carried_depth(0, latched=False) == 10
    assert carried_depth(5, latched=False) == 5
    assert carried_depth(10**6, latched=False) == MAX_DEPTH
