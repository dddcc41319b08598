"""The shape every long-running action leaf shares, after Nav2's ``bt_action_node``: ``start()``
when the leaf begins (it may end the action at once), ``step()`` once per tick returning a typed
``Outcome`` (RUNNING, SUCCEEDED, or FAILED with a ``NavError`` code), ``cancel()`` when the leaf
is halted. The base does the rest the same way for every leaf: the code goes to the leaf's
``error_code`` output port (``NONE`` on success) for ``NavErrorIs`` to branch on, the outcome's
text to ``feedback_message``, and the robot is stopped whenever the leaf ends or is halted.

A leaf keeps only what is its own (the goal it follows, the beliefs it updates); why it failed is
a code, not a sentence to parse."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from behaviors.base import MissionBehaviour, Status
from navigation.errors import NavError, NavState

__all__ = ["RUNNING", "SUCCEEDED", "ActionLeaf", "Outcome", "failed"]


@dataclass(frozen=True)
class Outcome:
    """What one ``start()`` or ``step()`` of an action leaf decided."""

    state: NavState
    """RUNNING (tick again), SUCCEEDED or FAILED."""
    error: NavError | None = None
    """Why it FAILED; None for RUNNING and SUCCEEDED, and for a failure of a leaf without an
    ``error_code`` port that has no code for it (an image that never passes its checks)."""
    message: str = ""
    """Text for people (``feedback_message``); empty: the message stays as it was."""

    @staticmethod
    def running(message: str = "") -> Outcome:
        return Outcome(NavState.RUNNING, None, message)

    @staticmethod
    def succeeded(message: str = "") -> Outcome:
        return Outcome(NavState.SUCCEEDED, None, message)


RUNNING = Outcome(NavState.RUNNING)
SUCCEEDED = Outcome(NavState.SUCCEEDED)


def failed(error: NavError | None, message: str = "") -> Outcome:
    """A FAILED outcome with ``error`` as its code (None only for a leaf without a code port)."""
    return Outcome(NavState.FAILED, error, message)


_STATUS = {
    NavState.RUNNING: Status.RUNNING,
    NavState.SUCCEEDED: Status.SUCCESS,
    NavState.FAILED: Status.FAILURE,
}


class ActionLeaf(MissionBehaviour):
    """A leaf that runs an action over several ticks. Subclasses write ``step()`` and, where
    they need them, ``start()`` and ``cancel()``; they do not override ``initialise``,
    ``update`` or ``terminate``.

    - ``start()`` runs when the leaf begins (py_trees' ``initialise``): just-in-time set-up. A
      non-RUNNING outcome ends the action on that same tick without a ``step()`` (fail fast: no
      goal, nothing to do).
    - ``step()`` runs every tick while the action runs (``update``); quick, never blocking.
    - ``cancel()`` runs when the leaf is halted (``terminate(INVALID)``): pre-empted while
      RUNNING by its parent (a reactive sequence whose condition failed, a timeout), or reset
      by its parent after it finished. ``self.status`` still holds the status it had then
      (RUNNING when pre-empted). The robot is already stopped.

    ``last_outcome`` keeps the outcome of the latest tick (None before the first)."""

    def __init__(self, name: str = "", **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        self.last_outcome: Outcome | None = None
        self._first: Outcome | None = None

    def start(self) -> Outcome:
        """Begin the action; RUNNING to go on with ``step()`` on this same tick."""
        return RUNNING

    def step(self) -> Outcome:
        """One tick of the action."""
        raise NotImplementedError(f"{type(self).__name__}.step()")

    def cancel(self) -> None:
        """Undo what the action started outside this leaf (a navigator's goal); the default
        has nothing to undo."""

    def initialise(self) -> None:
        first = self.start()
        self._first = None if first.state is NavState.RUNNING else first
        if first.message:
            self.feedback_message = first.message

    def update(self) -> Status:
        outcome = self._first if self._first is not None else self.step()
        self._first = None
        return self._conclude(outcome)

    def _conclude(self, outcome: Outcome) -> Status:
        """Apply ``outcome``: message, code on the ``error_code`` port, status."""
        self.last_outcome = outcome
        if outcome.message:
            self.feedback_message = outcome.message
        if outcome.state is NavState.RUNNING:
            return Status.RUNNING
        if "error_code" in self.output_ports():
            if outcome.state is NavState.SUCCEEDED:
                code = NavError.NONE
            elif outcome.error is None:  # a leaf with a code port must say why it failed
                raise ValueError(
                    f"<{type(self).__name__} name='{self.name}'> failed without a code "
                    "for its error_code port"
                )
            else:
                code = outcome.error
            self.out("error_code", code)
        return _STATUS[outcome.state]

    def terminate(self, new_status: Status) -> None:
        self.stop_robot()
        if new_status == Status.INVALID:
            self.cancel()
