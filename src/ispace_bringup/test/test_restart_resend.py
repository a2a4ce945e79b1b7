"""When a restarted planner or control is sent the goals again."""

from ispace_bringup.process_runner import (
    GOAL_RESEND,
    GOAL_RESEND_FOR,
    START_TIMEOUT,
    RestartResend,
)

OLD, NEW = b'old', b'new'


def test_no_resend_before_the_restarted_nodes_are_active_then_for_a_while_after() -> None:
    # The restarted reader is matched at once, but its manager still reports the nodes as
    # they were: a goal sent now would reach an inactive node.
    resend = RestartResend(10.0, {OLD})
    heard_active = [0.0]  # wall time of the manager's newest all-active report

    def active_since(since: float) -> bool:
        return heard_active[0] > since

    assert not resend.due(10.5, 0.0, {OLD, NEW}, active_since)
    assert not resend.due(12.0, 0.0, {OLD, NEW}, active_since)
    heard_active[0] = 13.0
    assert resend.due(13.1, 0.0, {OLD, NEW}, active_since)
    assert not resend.due(13.1 + GOAL_RESEND / 2, 13.1, {OLD, NEW}, active_since)
    assert resend.due(13.1 + GOAL_RESEND, 13.1, {OLD, NEW}, active_since)
    assert not resend.over(13.1 + GOAL_RESEND_FOR)
    assert resend.over(13.2 + GOAL_RESEND_FOR)


def test_an_active_report_without_a_new_reader_is_not_the_restarted_node() -> None:
    resend = RestartResend(10.0, {OLD})
    assert not resend.due(11.0, 0.0, {OLD}, lambda since: True)
    assert not resend.over(11.0 + GOAL_RESEND_FOR)


def test_the_goals_go_out_anyway_after_the_start_timeout() -> None:
    resend = RestartResend(10.0, {OLD})
    assert not resend.due(10.0 + START_TIMEOUT, 0.0, {OLD}, lambda since: False)
    assert resend.due(10.1 + START_TIMEOUT, 0.0, {OLD}, lambda since: False)
