"""Link keys: made from names, parsed back, and refused when a name cannot be a key part."""

from __future__ import annotations

import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from ispace_zenoh.keys import (
    LinkKey,
    LinkKeyError,
    key_expr,
    key_topic,
    parse_key,
    ugv_keys,
)

_TOKEN = st.from_regex(r'[A-Za-z_][A-Za-z0-9_]{0,12}', fullmatch=True)
SITES = st.from_regex(r'[A-Za-z0-9][A-Za-z0-9_.-]{0,20}', fullmatch=True)
UGVS = st.from_regex(r'[A-Za-z][A-Za-z0-9_]{0,12}', fullmatch=True)
TOPICS = st.lists(_TOKEN, min_size=1, max_size=5).map('/'.join)


@given(SITES, UGVS, TOPICS)
def test_a_key_parses_back_to_its_names(site: str, ugv: str, topic: str) -> None:
    key = key_expr(site, ugv, topic)
    assert key == f'ispace/{site}/{ugv}/{topic}'
    assert parse_key(key) == LinkKey(site, ugv, topic)


@given(UGVS, TOPICS)
def test_the_ugv_namespace_is_dropped_and_root_topics_keep_their_name(ugv: str,
                                                                       topic: str) -> None:
    assert key_topic(f'/{ugv}/{topic}', ugv) == topic
    assume(not topic.startswith(f'{ugv}/'))  # that one is in the namespace
    assert key_topic(f'/{topic}', ugv) == topic


def test_the_loop_topics() -> None:
    assert key_expr('lab', 'ugv0', key_topic('/ugv0/cmd_vel', 'ugv0')) == \
        'ispace/lab/ugv0/cmd_vel'
    assert key_expr('lab', 'ugv0', key_topic('/camera/image_raw/compressed', 'ugv0')) == \
        'ispace/lab/ugv0/camera/image_raw/compressed'
    assert key_topic('/ugv1/cmd_vel', 'ugv0') == 'ugv1/cmd_vel'  # another robot's topic
    assert ugv_keys('lab', 'ugv0') == 'ispace/lab/ugv0/**'


@pytest.mark.parametrize('site', ['', 'a/b', '*', '**', '$*', 'a b', '-lead', 'x' * 64, '@adv',
                                  'caf\u00e9'])
def test_bad_site_names_are_refused(site: str) -> None:
    with pytest.raises(LinkKeyError, match='site'):
        key_expr(site, 'ugv0', 'cmd_vel')


@pytest.mark.parametrize('ugv', ['', '0ugv', 'a/b', '*', 'a-b', 'a.b', 'x' * 64])
def test_bad_ugv_names_are_refused(ugv: str) -> None:
    with pytest.raises(LinkKeyError, match='UGV'):
        key_expr('lab', ugv, 'cmd_vel')


@pytest.mark.parametrize('topic', ['', '/cmd_vel', 'cmd_vel/', 'a//b', 'a/*', 'a/**', '1abc',
                                   'a/@adv', 'a b', 'a/$*', 'x' * 256])
def test_bad_topics_are_refused(topic: str) -> None:
    with pytest.raises(LinkKeyError, match='topic'):
        key_expr('lab', 'ugv0', topic)


@pytest.mark.parametrize('key', ['', 'ispace', 'ispace/lab', 'ispace/lab/ugv0',
                                 'other/lab/ugv0/cmd_vel', 'ispace/lab/ugv0/', 'ispace//ugv0/x',
                                 'ispace/lab/*/cmd_vel', 'ispace/lab/ugv0/a/**'])
def test_other_keys_do_not_parse(key: str) -> None:
    with pytest.raises(LinkKeyError):
        parse_key(key)


def test_a_relative_ros_name_has_no_key() -> None:
    with pytest.raises(LinkKeyError, match='fully qualified'):
        key_topic('cmd_vel', 'ugv0')
