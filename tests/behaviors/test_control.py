"""RecoveryNode, RoundRobin, RateController and the BT.CPP decorators, ticked by hand with
py_trees' scripted StatusQueue leaves (Nav2 semantics, counted tick by tick)."""

from __future__ import annotations

import py_trees
from py_trees.behaviours import StatusQueue
from py_trees.common import Status

from behaviors.control import (
    ForceSuccess,
    KeepRunningUntilFailure,
    RateController,
    ReactiveSequence,
    RecoveryNode,
    Repeat,
    RetryUntilSuccessful,
    RoundRobin,
    Timeout,
)
from behaviors.testing import make_world, tick_until

S, F, R = Status.SUCCESS, Status.FAILURE, Status.RUNNING


class Counter(py_trees.behaviour.Behaviour):
    """Returns ``status`` and counts ticks / terminations."""

    def __init__(self, name: str, status: Status = S) -> None:
        super().__init__(name)
        self.status_to_return = status
        self.ticks = 0
        self.terminated: list[Status] = []

    def update(self) -> Status:
        self.ticks += 1
        return self.status_to_return

    def terminate(self, new_status: Status) -> None:
        self.terminated.append(new_status)


def q(name: str, *statuses: Status, eventually: Status | None = None) -> StatusQueue:
    return StatusQueue(name, queue=list(statuses), eventually=eventually)


def test_recovery_node_retries_main_after_each_successful_recovery() -> None:
    main = q("main", F, F, S)
    rec = Counter("rec", S)
    node = RecoveryNode("r", children=[main, rec], number_of_retries=2)
    node.tick_once()  # main fails -> recovery in the same tick succeeds -> RUNNING, retry next tick
    assert (node.status, rec.ticks, node.retries) == (R, 1, 1)
    node.tick_once()  # main fails again -> second recovery
    assert (node.status, rec.ticks, node.retries) == (R, 2, 2)
    node.tick_once()  # main succeeds
    assert node.status == S


def test_recovery_node_fails_when_retries_are_used_up() -> None:
    main = Counter("main", F)
    rec = Counter("rec", S)
    node = RecoveryNode("r", children=[main, rec], number_of_retries=2)
    for _ in range(3):
        node.tick_once()
    assert node.status == F
    assert (main.ticks, rec.ticks) == (3, 2)


def test_recovery_node_fails_when_recovery_fails_and_resets_on_new_activation() -> None:
    node = RecoveryNode("r", children=[Counter("main", F), Counter("rec", F)], number_of_retries=5)
    node.tick_once()
    assert node.status == F
    node2 = RecoveryNode(
        "r2", children=[q("m", F, S, F, S), Counter("rec", S)], number_of_retries=1
    )
    node2.tick_once()
    node2.tick_once()
    assert node2.status == S
    node2.tick_once()  # a fresh activation gets its retry budget back
    assert (node2.status, node2.retries) == (R, 1)


def test_recovery_node_running_recovery_keeps_node_running() -> None:
    rec = q("rec", R, R, S)
    node = RecoveryNode("r", children=[q("main", F, S), rec], number_of_retries=1)
    statuses = []
    for _ in range(4):
        node.tick_once()
        statuses.append(node.status)
    assert statuses == [R, R, R, S]


def test_round_robin_moves_on_to_the_next_child_each_activation() -> None:
    a, b, c = Counter("a", S), Counter("b", S), Counter("c", S)
    rr = RoundRobin("rr", children=[a, b, c])
    for _ in range(4):
        rr.tick_once()
        assert rr.status == S
    assert (a.ticks, b.ticks, c.ticks) == (2, 1, 1)


def test_round_robin_failing_child_hands_over_in_the_same_tick_and_all_fail() -> None:
    a, b = Counter("a", F), Counter("b", S)
    rr = RoundRobin("rr", children=[a, b])
    rr.tick_once()
    assert rr.status == S and (a.ticks, b.ticks) == (1, 1)
    rr2 = RoundRobin("rr2", children=[Counter("x", F), Counter("y", F)])
    rr2.tick_once()
    assert rr2.status == F


def test_rate_controller_ticks_child_at_its_rate_on_the_mission_clock() -> None:
    wm = make_world()
    child = Counter("c", S)
    rc = RateController("rc", child=child, hz=2.0)  # every 0.5 s of robot time
    n = 0
    for _ in range(20):  # 2 s at 10 Hz
        rc.tick_once()
        n += 1
        wm.services.robot.step(0.1)
    assert child.ticks == 4  # t = 0, 0.5, 1.0, 1.5
    assert rc.status == R


def test_rate_controller_ticks_a_running_child_every_tick() -> None:
    make_world()
    child = q("c", R, R, R, S)
    rc = RateController("rc", child=child, hz=0.1)
    for _ in range(4):
        rc.tick_once()
    assert rc.status == S


def test_retry_until_successful_and_repeat_counts() -> None:
    make_world()
    flaky = q("f", F, F, S)
    retry = RetryUntilSuccessful("retry", child=flaky, num_attempts=3)
    n = tick_until(retry, lambda: retry.status != R, max_ticks=10)
    assert (n, retry.status) == (3, S)
    always_fail = Counter("af", F)
    retry2 = RetryUntilSuccessful("retry2", child=always_fail, num_attempts=2)
    tick_until(retry2, lambda: retry2.status != R, max_ticks=10)
    assert (retry2.status, always_fail.ticks) == (F, 2)
    ok = Counter("ok", S)
    rep = Repeat("rep", child=ok, num_cycles=3)
    n = tick_until(rep, lambda: rep.status != R, max_ticks=10)
    assert (n, rep.status, ok.ticks) == (3, S, 3)
    rep_forever = Repeat("rf", child=q("x", S, S, F), num_cycles=-1)
    tick_until(rep_forever, lambda: rep_forever.status != R, max_ticks=10)
    assert rep_forever.status == F


def test_timeout_fails_a_child_running_too_long_in_robot_time() -> None:
    wm = make_world()
    child = Counter("c", R)
    to = Timeout("to", child=child, msec=1000)
    n = tick_until(to, lambda: to.status == F, max_ticks=50)
    assert n == 11  # t = 1.0 s at the 11th tick
    assert Status.INVALID in child.terminated
    assert abs(wm.services.robot.now() - 1.0) < 1e-9


def test_force_success_keep_running_and_reactive_sequence_halts_later_children() -> None:
    fs = ForceSuccess("fs", child=Counter("f", F))
    fs.tick_once()
    assert fs.status == S
    kr = KeepRunningUntilFailure("kr", child=q("k", S, S, F))
    kr.tick_once()
    kr.tick_once()
    assert kr.status == R
    kr.tick_once()
    assert kr.status == F
    guard = q("guard", S, F)
    worker = Counter("worker", R)
    seq = ReactiveSequence("rs", children=[guard, worker])
    seq.tick_once()
    assert seq.status == R
    seq.tick_once()  # the guard fails: the running worker is halted
    assert seq.status == F and Status.INVALID in worker.terminated
