"""Composites and decorators with BehaviorTree.CPP v4 / Nav2 semantics, on py_trees.

``RecoveryNode``, ``RoundRobin`` and ``RateController`` follow Nav2's ``nav2_behavior_tree``; the
rest (``Sequence``, ``Fallback``, ``Parallel``, ``Delay``, ``ReactiveSequence``,
``RetryUntilSuccessful``, ``Repeat``, ``Timeout`` ...) are the BehaviorTree.CPP v4 spellings, so
a tree written for Groot2 / Nav2 reads the same here (``Script``, ``ScriptCondition`` and the
pre/post-conditions are in ``behaviors.scripting``). Time-based nodes read the *mission* clock
(the robot's), never the wall clock.

SKIPPED (see ``behaviors.scripting`` for how a skip is reported): decorators pass a skip
through (their child skipped: they are skipped); a Sequence or Fallback all of whose children
were skipped is skipped itself; ``Parallel`` counts a skipped child neither as a success nor as
a failure.

Constructor arguments (constants in the tree file) are declared in ``PARAMS`` with the same
``port()`` helper as ports, so ``bridge-inspect tree nodes`` and the loader know their types,
defaults, ranges and descriptions.
"""

from __future__ import annotations

from collections.abc import Iterator
from collections.abc import Sequence as _Seq
from typing import Any, ClassVar

import py_trees
from py_trees.common import Status
from py_trees.ports import PortInformation, PortsMixin

from behaviors.base import port
from behaviors.beliefs import mission_now
from behaviors.scripting import (
    Script,
    ScriptCondition,
    skip_status,
    was_skipped,
)

NO_PORTS: dict = {}


# --- SKIPPED (see behaviors.scripting) ---------------------------------------------------------
def _skip_aware(
    node: py_trees.composites.Composite, ticks: Iterator[Any], done: Status
) -> Iterator[py_trees.behaviour.Behaviour]:
    """Relay a Sequence/Fallback tick; when it ends in ``done`` with every child skipped, the
    composite is skipped itself (BT.CPP: all children SKIPPED -> SKIPPED)."""
    node.skipped = False  # type: ignore[attr-defined]
    for n in ticks:
        if n is node and node.status == done and node.children:
            if all(was_skipped(c) for c in node.children):
                node.skipped = True  # type: ignore[attr-defined]
                node.status = skip_status(node)
        yield n


# --- composites -----------------------------------------------------------------------------------
class Sequence(PortsMixin, py_trees.composites.Sequence):
    """BT.CPP Sequence: children in order until one fails; a RUNNING child is resumed (not the
    ones before it) on the next tick; a failure restarts from the first child next time."""

    INPUT_PORTS = NO_PORTS
    OUTPUT_PORTS = NO_PORTS
    PARAMS: ClassVar[dict[str, PortInformation]] = {
        "memory": port(bool, True, "resume at the running child (false: restart every tick)")
    }

    def __init__(
        self,
        name: str,
        children: _Seq[py_trees.behaviour.Behaviour] | None = None,
        memory: bool = True,
        **kwargs: Any,
    ) -> None:
        super().__init__(name=name, memory=memory, children=list(children or []), **kwargs)

    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        yield from _skip_aware(self, super().tick(), Status.SUCCESS)


class Fallback(PortsMixin, py_trees.composites.Selector):
    """BT.CPP Fallback: children in order until one succeeds; FAILURE when all fail."""

    INPUT_PORTS = NO_PORTS
    OUTPUT_PORTS = NO_PORTS
    PARAMS: ClassVar[dict[str, PortInformation]] = {
        "memory": port(bool, True, "resume at the running child (false: restart every tick)")
    }
    SKIP_AS_FAILURE = True

    def __init__(
        self,
        name: str,
        children: _Seq[py_trees.behaviour.Behaviour] | None = None,
        memory: bool = True,
        **kwargs: Any,
    ) -> None:
        super().__init__(name=name, memory=memory, children=list(children or []), **kwargs)

    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        yield from _skip_aware(self, super().tick(), Status.FAILURE)


class ReactiveSequence(Sequence):
    """BT.CPP ReactiveSequence: every tick starts again from the first child (guards re-checked);
    children after a running one are halted."""

    PARAMS: ClassVar[dict[str, PortInformation]] = {}

    def __init__(
        self,
        name: str,
        children: _Seq[py_trees.behaviour.Behaviour] | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(name=name, memory=False, children=children, **kwargs)


class ReactiveFallback(Fallback):
    """BT.CPP ReactiveFallback: every tick starts again from the first child."""

    PARAMS: ClassVar[dict[str, PortInformation]] = {}

    def __init__(
        self,
        name: str,
        children: _Seq[py_trees.behaviour.Behaviour] | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(name=name, memory=False, children=children, **kwargs)


class Parallel(PortsMixin, py_trees.composites.Composite):
    """BT.CPP v4 Parallel: ticks every child not yet completed, every tick. SUCCESS as soon as
    ``success_count`` children succeeded, FAILURE as soon as ``failure_count`` failed or success
    can no longer be reached; the children still running are then halted. A negative count
    counts from the number of children (-1: all, -2: all but one). A skipped child counts
    neither way, except that with a negative ``success_count`` it counts towards "all"."""

    INPUT_PORTS = NO_PORTS
    OUTPUT_PORTS = NO_PORTS
    PARAMS: ClassVar[dict[str, PortInformation]] = {
        "success_count": port(int, -1, "successes that make it succeed (-1: all children)"),
        "failure_count": port(int, 1, "failures that make it fail (-1: all children)"),
    }

    def __init__(
        self,
        name: str,
        children: _Seq[py_trees.behaviour.Behaviour] | None = None,
        success_count: int = -1,
        failure_count: int = 1,
        **kwargs: Any,
    ) -> None:
        super().__init__(name=name, children=list(children or []), **kwargs)
        self.success_count, self.failure_count = int(success_count), int(failure_count)
        n = len(self.children)
        for what, k in (
            ("success_count", self.success_count),
            ("failure_count", self.failure_count),
        ):
            if k == 0 or self._threshold(k) > n:
                raise ValueError(
                    f"Parallel '{name}': {what}={k} can never be reached with {n} children"
                )
        self._done: dict[int, Status] = {}
        self._skipped: set[int] = set()

    def _threshold(self, k: int) -> int:
        return max(len(self.children) + k + 1, 0) if k < 0 else k

    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        self.skipped = False
        if self.status != Status.RUNNING:
            self._done, self._skipped = {}, set()
            for child in self.children:
                if child.status != Status.INVALID:
                    child.stop(Status.INVALID)
            self.initialise()
        n = len(self.children)
        need_s, need_f = self._threshold(self.success_count), self._threshold(self.failure_count)
        for i, child in enumerate(self.children):
            if i in self._done:
                continue
            self.current_child = child
            yield from child.tick()
            if was_skipped(child):
                self._skipped.add(i)
            else:
                self._skipped.discard(i)
                if child.status in (Status.SUCCESS, Status.FAILURE):
                    self._done[i] = child.status
            ok = sum(1 for s in self._done.values() if s == Status.SUCCESS)
            bad = len(self._done) - ok
            all_in = self.success_count < 0 and ok + len(self._skipped) >= need_s
            if ok >= need_s or all_in:
                self._finish(Status.SUCCESS)
                yield self
                return
            if n - bad < need_s or bad >= need_f:
                self._finish(Status.FAILURE)
                yield self
                return
        if len(self._skipped) == n:
            self.skipped = True
            self.status = skip_status(self)
        else:
            self.status = Status.RUNNING
        yield self

    def _finish(self, status: Status) -> None:
        for child in self.children:
            if child.status == Status.RUNNING:
                child.stop(Status.INVALID)
        self.stop(status)


# --- decorators -----------------------------------------------------------------------------------
class BtDecorator(PortsMixin, py_trees.decorators.Decorator):
    """A decorator that passes a skipped child's skip on (BT.CPP v4); subclasses implement
    ``decide(child_status)``."""

    INPUT_PORTS = NO_PORTS
    OUTPUT_PORTS = NO_PORTS
    PARAMS: ClassVar[dict[str, PortInformation]] = {}

    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        self.skipped = False
        yield from super().tick()

    def update(self) -> Status:
        if was_skipped(self.decorated):
            self.skipped = True
            return skip_status(self)
        return self.decide(self.decorated.status)

    def decide(self, status: Status) -> Status:
        return status


class Inverter(BtDecorator, py_trees.decorators.Inverter):
    """BT.CPP Inverter: SUCCESS and FAILURE swap; RUNNING (and a skip) pass."""

    def decide(self, status: Status) -> Status:
        if status == Status.SUCCESS:
            return Status.FAILURE
        return Status.SUCCESS if status == Status.FAILURE else status


class Delay(BtDecorator):
    """BT.CPP Delay: RUNNING for ``delay_msec`` milliseconds of mission time after it starts,
    then ticks the child and returns its status; the next activation waits again."""

    PARAMS: ClassVar[dict[str, PortInformation]] = {
        "delay_msec": port(int, None, "wait before the child is ticked (ms)", ge=0)
    }

    def __init__(
        self, name: str, child: py_trees.behaviour.Behaviour, delay_msec: int = 0, **kwargs: Any
    ) -> None:
        super().__init__(name=name, child=child, **kwargs)
        if int(delay_msec) < 0:
            raise ValueError(f"Delay '{name}': delay_msec must be >= 0")
        self.delay_s = int(delay_msec) / 1000.0
        self._start_s = 0.0

    def initialise(self) -> None:
        self._start_s = mission_now()

    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        self.skipped = False
        if self.status != Status.RUNNING:
            self.initialise()
        if mission_now() - self._start_s < self.delay_s - 1e-9:
            self.status = Status.RUNNING
            yield self
            return
        yield from self.decorated.tick()
        status = self.update()
        if status != Status.RUNNING:
            self.stop(status)
        self.status = status
        yield self


def _tick_child(child: py_trees.behaviour.Behaviour) -> Iterator[py_trees.behaviour.Behaviour]:
    yield from child.tick()


class RecoveryNode(PortsMixin, py_trees.composites.Composite):
    """Nav2 RecoveryNode: tick the first child; on failure tick the second (the recovery) and, if
    it succeeds, try the first again, at most ``number_of_retries`` times."""

    PARAMS: ClassVar[dict[str, PortInformation]] = {
        "number_of_retries": port(int, 1, "recoveries before it fails", ge=0)
    }

    INPUT_PORTS = NO_PORTS
    OUTPUT_PORTS = NO_PORTS

    def __init__(
        self,
        name: str,
        children: _Seq[py_trees.behaviour.Behaviour] | None = None,
        number_of_retries: int = 1,
        **kwargs: Any,
    ) -> None:
        super().__init__(name=name, children=list(children or []), **kwargs)
        number_of_retries = int(number_of_retries)  # XML attributes arrive as text
        if len(self.children) != 2:
            raise ValueError(
                f"RecoveryNode '{name}' needs exactly 2 children, got {len(self.children)}"
            )
        if number_of_retries < 0:
            raise ValueError(f"RecoveryNode '{name}': number_of_retries must be >= 0")
        self.number_of_retries = int(number_of_retries)
        self.retries = 0

    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        main, recovery = self.children
        if self.status != Status.RUNNING:
            self.retries = 0
            for child in self.children:
                if child.status != Status.INVALID:
                    child.stop(Status.INVALID)
            self.current_child = main
            self.initialise()
        while True:
            current = self.current_child
            assert current is not None
            child = current
            yield from _tick_child(child)
            if child is main:
                if child.status == Status.SUCCESS:
                    self.stop(Status.SUCCESS)
                    break
                if child.status == Status.RUNNING:
                    self.status = Status.RUNNING
                    break
                if self.retries >= self.number_of_retries:
                    self.feedback_message = f"failed after {self.retries} recoveries"
                    self.stop(Status.FAILURE)
                    break
                self.current_child = recovery  # recover within the same tick, as Nav2 does
                continue
            # the recovery child
            if child.status == Status.RUNNING:
                self.status = Status.RUNNING
                break
            if child.status == Status.FAILURE:
                self.feedback_message = "recovery failed"
                self.stop(Status.FAILURE)
                break
            self.retries += 1
            recovery.stop(Status.INVALID)
            main.stop(Status.INVALID)
            self.current_child = main
            self.status = Status.RUNNING  # retry the main child on the next tick
            break
        yield self


class RoundRobin(PortsMixin, py_trees.composites.Composite):
    """Nav2 RoundRobin: tick one child per activation, moving on to the next child each time;
    a failing child hands over to the next one in the same tick; FAILURE when all have failed."""

    PARAMS: ClassVar[dict[str, PortInformation]] = {}
    SKIP_AS_FAILURE = True

    INPUT_PORTS = NO_PORTS
    OUTPUT_PORTS = NO_PORTS

    def __init__(
        self,
        name: str,
        children: _Seq[py_trees.behaviour.Behaviour] | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(name=name, children=list(children or []), **kwargs)
        self.next_index = 0
        self.failures = 0

    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        if not self.children:
            self.stop(Status.FAILURE)
            yield self
            return
        if self.status != Status.RUNNING:
            self.failures = 0
            self.current_child = self.children[self.next_index % len(self.children)]
            self.initialise()
        while True:
            child = self.current_child
            assert child is not None
            yield from _tick_child(child)
            index = self.children.index(child)
            if child.status == Status.RUNNING:
                self.status = Status.RUNNING
                break
            self.next_index = (index + 1) % len(self.children)
            if child.status == Status.SUCCESS:
                self.failures = 0
                self.stop(Status.SUCCESS)
                break
            self.failures += 1
            if self.failures >= len(self.children):
                self.failures = 0
                self.stop(Status.FAILURE)
                break
            self.current_child = self.children[self.next_index]
        yield self

    def stop(self, new_status: Status = Status.INVALID) -> None:
        py_trees.composites.Composite.stop(self, new_status)


class RateController(PortsMixin, py_trees.decorators.Decorator):
    """Nav2 RateController: tick the child at most ``hz`` times per second of mission time (a
    RUNNING child is ticked every tick); between ticks the decorator is RUNNING."""

    PARAMS: ClassVar[dict[str, PortInformation]] = {
        "hz": port(float, 1.0, "most ticks of the child per second of mission time", gt=0.0)
    }

    INPUT_PORTS = NO_PORTS
    OUTPUT_PORTS = NO_PORTS

    def __init__(
        self, name: str, child: py_trees.behaviour.Behaviour, hz: float = 1.0, **kwargs: Any
    ) -> None:
        super().__init__(name=name, child=child, **kwargs)
        hz = float(hz)
        if hz <= 0:
            raise ValueError(f"RateController '{name}': hz must be > 0")
        self.period_s = 1.0 / float(hz)
        self._start_s = 0.0
        self._first = True

    def initialise(self) -> None:
        self._start_s = mission_now()
        self._first = True

    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        self.skipped = False
        if self.status == Status.INVALID:  # Nav2: restart the period only when halted (IDLE)
            self.initialise()
        now = mission_now()
        due = self._first or self.decorated.status == Status.RUNNING
        due = due or now - self._start_s >= self.period_s - 1e-9
        if due:
            self._first = False
            yield from self.decorated.tick()
            status = self.decorated.status
            if was_skipped(self.decorated):
                self.skipped = True
                status = skip_status(self)
            elif status == Status.SUCCESS:
                self._start_s = now
            if status == Status.RUNNING:
                self.status = Status.RUNNING
            else:
                self.stop(status)
        else:
            self.status = Status.RUNNING
        yield self

    def update(self) -> Status:
        return self.decorated.status


class RetryUntilSuccessful(BtDecorator):
    """BT.CPP RetryUntilSuccessful: re-run a failing child up to ``num_attempts`` times
    (-1: forever); SUCCESS as soon as the child succeeds."""

    PARAMS: ClassVar[dict[str, PortInformation]] = {
        "num_attempts": port(int, 1, "attempts before it fails (-1: forever)", ge=-1)
    }

    def __init__(
        self, name: str, child: py_trees.behaviour.Behaviour, num_attempts: int = 1, **kwargs: Any
    ) -> None:
        super().__init__(name=name, child=child, **kwargs)
        self.num_attempts = int(num_attempts)
        self.attempts = 0

    def initialise(self) -> None:
        self.attempts = 0

    def decide(self, status: Status) -> Status:
        if status == Status.FAILURE:
            self.attempts += 1
            if 0 <= self.num_attempts <= self.attempts:
                return Status.FAILURE
            return Status.RUNNING  # the decorator restarts the child on the next tick
        return status


class Repeat(BtDecorator):
    """BT.CPP Repeat: run a succeeding child ``num_cycles`` times (-1: until it fails);
    FAILURE as soon as the child fails."""

    PARAMS: ClassVar[dict[str, PortInformation]] = {
        "num_cycles": port(int, -1, "successes to repeat (-1: until the child fails)", ge=-1)
    }

    def __init__(
        self, name: str, child: py_trees.behaviour.Behaviour, num_cycles: int = -1, **kwargs: Any
    ) -> None:
        super().__init__(name=name, child=child, **kwargs)
        self.num_cycles = int(num_cycles)
        self.cycles = 0

    def initialise(self) -> None:
        self.cycles = 0

    def decide(self, status: Status) -> Status:
        if status == Status.SUCCESS:
            self.cycles += 1
            if 0 <= self.num_cycles <= self.cycles:
                return Status.SUCCESS
            return Status.RUNNING
        return status


class KeepRunningUntilFailure(BtDecorator):
    """BT.CPP KeepRunningUntilFailure: SUCCESS of the child becomes RUNNING (restart next tick)."""

    def decide(self, status: Status) -> Status:
        return Status.RUNNING if status == Status.SUCCESS else status


class ForceSuccess(BtDecorator):
    """BT.CPP ForceSuccess: FAILURE becomes SUCCESS."""

    def decide(self, status: Status) -> Status:
        return Status.SUCCESS if status == Status.FAILURE else status


class ForceFailure(BtDecorator):
    """BT.CPP ForceFailure: SUCCESS becomes FAILURE."""

    def decide(self, status: Status) -> Status:
        return Status.FAILURE if status == Status.SUCCESS else status


class Timeout(BtDecorator):
    """BT.CPP Timeout: FAILURE (child halted) when the child runs longer than ``msec``
    milliseconds of mission time."""

    PARAMS: ClassVar[dict[str, PortInformation]] = {
        "msec": port(int, 5000, "longest the child may run (ms of mission time)", ge=0)
    }

    def __init__(
        self, name: str, child: py_trees.behaviour.Behaviour, msec: int = 5000, **kwargs: Any
    ) -> None:
        super().__init__(name=name, child=child, **kwargs)
        self.duration_s = float(msec) / 1000.0
        self._start_s = 0.0

    def initialise(self) -> None:
        self._start_s = mission_now()

    def decide(self, status: Status) -> Status:
        if status == Status.RUNNING and mission_now() - self._start_s >= self.duration_s - 1e-9:
            self.feedback_message = f"timed out after {self.duration_s:.1f} s"
            return Status.FAILURE
        return status


class AlwaysSuccess(PortsMixin, py_trees.behaviour.Behaviour):
    """BT.CPP AlwaysSuccess: SUCCESS at once."""

    INPUT_PORTS = NO_PORTS
    OUTPUT_PORTS = NO_PORTS

    def update(self) -> Status:
        return Status.SUCCESS


class AlwaysFailure(PortsMixin, py_trees.behaviour.Behaviour):
    """BT.CPP AlwaysFailure: FAILURE at once."""

    INPUT_PORTS = NO_PORTS
    OUTPUT_PORTS = NO_PORTS

    def update(self) -> Status:
        return Status.FAILURE


CONTROL_NODES: dict[str, type] = {
    cls.__name__: cls
    for cls in (
        Sequence,
        Fallback,
        Parallel,
        Inverter,
        Delay,
        Script,
        ScriptCondition,
        RecoveryNode,
        RoundRobin,
        RateController,
        ReactiveSequence,
        ReactiveFallback,
        RetryUntilSuccessful,
        Repeat,
        KeepRunningUntilFailure,
        ForceSuccess,
        ForceFailure,
        Timeout,
        AlwaysSuccess,
        AlwaysFailure,
    )
}
CONTROL_NODES["Selector"] = Fallback  # py_trees' name for a Fallback
"""BT.CPP / Nav2 control nodes by tag (``Selector`` is an alias of ``Fallback``)."""
