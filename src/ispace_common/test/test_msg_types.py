"""Message classes by type name: both name forms, and unknown names refused with a reason."""

from __future__ import annotations

import pytest
from geometry_msgs.msg import Twist
from ispace_common.msg_types import import_message_type, split_type_name
from sensor_msgs.msg import CompressedImage


def test_both_name_forms_and_the_inverse() -> None:
    assert import_message_type('geometry_msgs/msg/Twist') is Twist
    assert import_message_type('geometry_msgs/Twist') is Twist
    assert import_message_type('sensor_msgs/msg/CompressedImage') is CompressedImage
    assert split_type_name('a/b') == ('a', 'msg', 'b')


@pytest.mark.parametrize('name', ['geometry_msgs/msg/Nope', 'no_such_pkg/msg/X', 'Twist',
                                  'a/b/c/d', '/msg/Twist', 'geometry_msgs/msg/__name__'])
def test_unknown_or_malformed_names_are_refused(name: str) -> None:
    with pytest.raises(LookupError, match=r'message type|not a message class'):
        import_message_type(name)
