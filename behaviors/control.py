"""Composites and decorators py_trees lacks, with BehaviorTree.CPP / Nav2 semantics.

``RecoveryNode``, ``RoundRobin`` and ``RateController`` follow Nav2's ``nav2_behavior_tree``; the
rest (``ReactiveSequence``, ``RetryUntilSuccessful``, ``Repeat``, ``Timeout`` ...) are the
BehaviorTree.CPP v4 spellings, so a tree written for Groot2 / Nav2 reads the same here.
Time-based nodes read the *mission* clock (the robot's), never the wall clock.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Any

import py_trees
from py_trees.common import Status
from py_trees.ports import PortsMixin

from behaviors.world_model import mission_now

NO_PORTS: dict = {}


def _tick_child(child: py_trees.behaviour.Behaviour) -> Iterator[py_trees.behaviour.Behaviour]:
    yield from child.tick()


class RecoveryNode(PortsMixin, py_trees.composites.Composite):
    """Nav2 RecoveryNode: tick the first child; on failure tick the second (the recovery) and, if
    it succeeds, try the first again, at most ``number_of_retries`` times."""

    INPUT_PORTS = NO_PORTS
    OUTPUT_PORTS = NO_PORTS

    def __init__(
        self,
        name: str,
        children: Sequence[py_trees.behaviour.Behaviour] | None = None,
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

    INPUT_PORTS = NO_PORTS
    OUTPUT_PORTS = NO_PORTS

    def __init__(
        self,
        name: str,
        children: Sequence[py_trees.behaviour.Behaviour] | None = None,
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
        if self.status == Status.INVALID:  # Nav2: restart the period only when halted (IDLE)
            self.initialise()
        now = mission_now()
        due = self._first or self.decorated.status == Status.RUNNING
        due = due or now - self._start_s >= self.period_s - 1e-9
        if due:
            self._first = False
            yield from self.decorated.tick()
            status = self.decorated.status
            if status == Status.SUCCESS:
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


class ReactiveSequence(PortsMixin, py_trees.composites.Sequence):
    """BT.CPP ReactiveSequence: every tick starts again from the first child (guards re-checked);
    children after a running one are halted."""

    INPUT_PORTS = NO_PORTS
    OUTPUT_PORTS = NO_PORTS

    def __init__(
        self,
        name: str,
        children: Sequence[py_trees.behaviour.Behaviour] | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(name=name, memory=False, children=list(children or []), **kwargs)


class ReactiveFallback(PortsMixin, py_trees.composites.Selector):
    """BT.CPP ReactiveFallback: every tick starts again from the first child."""

    INPUT_PORTS = NO_PORTS
    OUTPUT_PORTS = NO_PORTS

    def __init__(
        self,
        name: str,
        children: Sequence[py_trees.behaviour.Behaviour] | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(name=name, memory=False, children=list(children or []), **kwargs)


class RetryUntilSuccessful(PortsMixin, py_trees.decorators.Decorator):
    """BT.CPP RetryUntilSuccessful: re-run a failing child up to ``num_attempts`` times
    (-1: forever); SUCCESS as soon as the child succeeds."""

    INPUT_PORTS = NO_PORTS
    OUTPUT_PORTS = NO_PORTS

    def __init__(
        self, name: str, child: py_trees.behaviour.Behaviour, num_attempts: int = 1, **kwargs: Any
    ) -> None:
        super().__init__(name=name, child=child, **kwargs)
        self.num_attempts = int(num_attempts)
        self.attempts = 0

    def initialise(self) -> None:
        self.attempts = 0

    def update(self) -> Status:
        status = self.decorated.status
        if status == Status.FAILURE:
            self.attempts += 1
            if 0 <= self.num_attempts <= self.attempts:
                return Status.FAILURE
            return Status.RUNNING  # the decorator restarts the child on the next tick
        return status


class Repeat(PortsMixin, py_trees.decorators.Decorator):
    """BT.CPP Repeat: run a succeeding child ``num_cycles`` times (-1: until it fails);
    FAILURE as soon as the child fails."""

    INPUT_PORTS = NO_PORTS
    OUTPUT_PORTS = NO_PORTS

    def __init__(
        self, name: str, child: py_trees.behaviour.Behaviour, num_cycles: int = -1, **kwargs: Any
    ) -> None:
        super().__init__(name=name, child=child, **kwargs)
        self.num_cycles = int(num_cycles)
        self.cycles = 0

    def initialise(self) -> None:
        self.cycles = 0

    def update(self) -> Status:
        status = self.decorated.status
        if status == Status.SUCCESS:
            self.cycles += 1
            if 0 <= self.num_cycles <= self.cycles:
                return Status.SUCCESS
            return Status.RUNNING
        return status


class KeepRunningUntilFailure(PortsMixin, py_trees.decorators.Decorator):
    """BT.CPP KeepRunningUntilFailure: SUCCESS of the child becomes RUNNING (restart next tick)."""

    INPUT_PORTS = NO_PORTS
    OUTPUT_PORTS = NO_PORTS

    def update(self) -> Status:
        status = self.decorated.status
        return Status.RUNNING if status == Status.SUCCESS else status


class ForceSuccess(PortsMixin, py_trees.decorators.Decorator):
    """BT.CPP ForceSuccess: FAILURE becomes SUCCESS."""

    INPUT_PORTS = NO_PORTS
    OUTPUT_PORTS = NO_PORTS

    def update(self) -> Status:
        status = self.decorated.status
        return Status.SUCCESS if status == Status.FAILURE else status


class ForceFailure(PortsMixin, py_trees.decorators.Decorator):
    """BT.CPP ForceFailure: SUCCESS becomes FAILURE."""

    INPUT_PORTS = NO_PORTS
    OUTPUT_PORTS = NO_PORTS

    def update(self) -> Status:
        status = self.decorated.status
        return Status.FAILURE if status == Status.SUCCESS else status


class Timeout(PortsMixin, py_trees.decorators.Decorator):
    """BT.CPP Timeout: FAILURE (child halted) when the child runs longer than ``msec``
    milliseconds of mission time."""

    INPUT_PORTS = NO_PORTS
    OUTPUT_PORTS = NO_PORTS

    def __init__(
        self, name: str, child: py_trees.behaviour.Behaviour, msec: int = 5000, **kwargs: Any
    ) -> None:
        super().__init__(name=name, child=child, **kwargs)
        self.duration_s = float(msec) / 1000.0
        self._start_s = 0.0

    def initialise(self) -> None:
        self._start_s = mission_now()

    def update(self) -> Status:
        status = self.decorated.status
        if status == Status.RUNNING and mission_now() - self._start_s >= self.duration_s - 1e-9:
            self.feedback_message = f"timed out after {self.duration_s:.1f} s"
            return Status.FAILURE
        return status


class AlwaysSuccess(PortsMixin, py_trees.behaviour.Behaviour):
    INPUT_PORTS = NO_PORTS
    OUTPUT_PORTS = NO_PORTS

    def update(self) -> Status:
        return Status.SUCCESS


class AlwaysFailure(PortsMixin, py_trees.behaviour.Behaviour):
    INPUT_PORTS = NO_PORTS
    OUTPUT_PORTS = NO_PORTS

    def update(self) -> Status:
        return Status.FAILURE


CONTROL_NODES: dict[str, type] = {
    cls.__name__: cls
    for cls in (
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
"""BT.CPP / Nav2 control nodes by tag (Sequence, Fallback, Parallel, Inverter come from py_trees'
parser itself)."""
