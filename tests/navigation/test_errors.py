"""NavState / NavError: readable values, the code lists trees write, and their meanings."""

import json

import pytest

from navigation.errors import (
    GOAL_ERRORS,
    MOTION_ERRORS,
    NavError,
    NavState,
    as_error,
    parse_codes,
)


def test_codes_are_their_readable_lower_case_names():
    for e in NavError:
        assert e.value == e.name.lower() and str(e) == e.value and e.meaning
    assert json.dumps({"error": NavError.DEADLOCK, "state": NavState.FAILED}) == (
        '{"error": "deadlock", "state": "failed"}'
    )


def test_parse_codes_reads_tree_lists_and_names_the_unknown_word():
    assert parse_codes("DEADLOCK;PROGRESS_TIMEOUT") == {
        NavError.DEADLOCK,
        NavError.PROGRESS_TIMEOUT,
    }
    assert parse_codes(" no_path , goal_in_collision ") == {
        NavError.NO_PATH,
        NavError.GOAL_IN_COLLISION,
    }
    assert parse_codes("") == frozenset()
    with pytest.raises(ValueError, match="'OSCILLATING'.*known: NONE"):
        parse_codes("DEADLOCK;OSCILLATING")


def test_as_error_and_the_recovery_groups_do_not_overlap_on_goal_errors():
    assert as_error("GOAL_IN_COLLISION") is NavError.GOAL_IN_COLLISION
    assert as_error("deadlock") is NavError.DEADLOCK and as_error("") is NavError.NONE
    with pytest.raises(ValueError, match="goal_blocked"):
        as_error("goal_blocked")
    assert not GOAL_ERRORS & MOTION_ERRORS
