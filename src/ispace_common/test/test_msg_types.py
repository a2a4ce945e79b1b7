"""Message classes by type name: both name forms, and unknown names refused with a reason."""

from __future__ import annotations

import sys

import pytest
from geometry_msgs.msg import Twist
from ispace_common.msg_types import (
    EXTRA_PACKAGES_ENV,
    MESSAGE_PACKAGES,
    check_type_name,
    import_message_type,
    split_type_name,
)
from sensor_msgs.msg import CompressedImage


def test_both_name_forms_and_the_inverse() -> None:
    assert import_message_type('geometry_msgs/msg/Twist') is Twist
    assert import_message_type('geometry_msgs/Twist') is Twist
    assert import_message_type('sensor_msgs/msg/CompressedImage') is CompressedImage
    assert split_type_name('a/b') == ('a', 'msg', 'b')


@pytest.mark.parametrize('name', ['geometry_msgs/msg/Nope', 'no_such_pkg/msg/X', 'Twist',
                                  'a/b/c/d', '/msg/Twist', 'geometry_msgs/msg/__name__',
                                  'geometry_msgs/srv/Twist', 'geometry_msgs/msg/Twist.x'])
def test_unknown_or_malformed_names_are_refused(name: str) -> None:
    with pytest.raises(LookupError, match=r'message type|not a message class'):
        import_message_type(name)


@pytest.mark.parametrize('name', ['this/msg/Zen', 'antigravity/msg/X', 'os/msg/System',
                                  'ispace_common/msg/X', 'rclpy/msg/Node'])
def test_a_package_off_the_allow_list_is_never_imported(name: str) -> None:
    package = name.split('/')[0]
    before = package in sys.modules
    with pytest.raises(LookupError, match='not an allowed message package'):
        import_message_type(name)
    assert (package in sys.modules) == before  # refused before any import


def test_the_allow_list_holds_every_declared_message_package() -> None:
    import re
    from pathlib import Path
    src = Path(__file__).resolve().parents[2]
    declared = set()
    for xml in src.glob('ispace_*/package.xml'):
        declared |= set(re.findall(r'<(?:exec_)?depend>([a-z_]+_(?:msgs|interfaces))<',
                                   xml.read_text()))
    assert declared and declared <= MESSAGE_PACKAGES


def test_the_environment_adds_packages(monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(LookupError):
        check_type_name('my_robot_msgs/msg/Status')
    monkeypatch.setenv(EXTRA_PACKAGES_ENV, 'my_robot_msgs, bad-name')
    assert check_type_name('my_robot_msgs/msg/Status') == ('my_robot_msgs', 'Status')
    with pytest.raises(LookupError):
        check_type_name('bad-name/msg/X')
