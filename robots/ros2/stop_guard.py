"""A stop guard in its own process: zero ``/cmd_vel`` when it goes silent or the executive dies.

The executive's watchdog is a thread of the executive, so a SIGKILL, a segfault or an out-of-memory
kill of that process leaves the robot on its last command (the TurtleBot3 base holds it). This
guard is a separate, small process that subscribes the same command topic and, like
``twist_mux``'s per-input timeouts, publishes a zero command when a non-zero command is not
followed by another within ``timeout_s`` (wall clock). Started by ``bridge-inspect ros executive``
(in its own session, so neither Ctrl-C in the terminal nor a kill of the executive's process
group reaches it), it also watches its parent: when the parent is gone it publishes zeros at once,
waits for them to be delivered and exits.

Run on its own: ``python -m robots.ros2.stop_guard`` or ``bridge-inspect ros stop-guard``
(``--ros-args`` accepted; parameters ``cmd_vel_topic``, ``twist_stamped``, ``timeout_s``,
``frame_id``).
"""

from __future__ import annotations

import argparse
import os
import select
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from robots.ros2 import check_domain_id, keep_dds_local

READY = "stop_guard ready"
"""First line the guard writes on ``--ready-fd`` once it subscribes and publishes."""


@dataclass(frozen=True)
class StopGuardConfig:
    """What the guard watches and how fast it reacts."""

    cmd_vel_topic: str = "/cmd_vel"
    twist_stamped: bool = True
    """``geometry_msgs/TwistStamped`` (Jazzy TurtleBot3 default); False for plain ``Twist``."""
    timeout_s: float = 2.0
    """Zero after a non-zero command followed by silence this long (wall clock, s). Twice the
    executive's longest gap after a moving command measured on a loaded 2-core machine (1.02 s;
    10 Hz ticks, slower ones while a frame is processed): a working mission is rarely
    interrupted, and then only until its next command. A dead executive is answered through
    ``parent_pid`` at once instead."""
    frame_id: str = "base_footprint"
    """``header.frame_id`` of a stamped zero."""
    period_s: float = 0.02
    """How often the guard looks at the clock and its parent (s)."""
    zero_repeats: int = 3
    """Zeros sent per trip, ``period_s`` apart (one lost message must not leave the robot
    moving)."""
    parent_pid: int | None = None
    """Exit (after zeros) when this process is gone; None watches nothing."""
    domain_id: int | None = None
    node_name: str = "stop_guard"

    def __post_init__(self) -> None:
        if not self.timeout_s > 0:
            raise ValueError(f"stop guard timeout {self.timeout_s}: must be > 0")
        if not self.period_s > 0:
            raise ValueError(f"stop guard period {self.period_s}: must be > 0")


class StopLogic:
    """The guard's decisions on a clock the caller gives (pure; no DDS, no threads' clock).

    ``on_command`` for every command seen on the topic (its own zeros included: a zero disarms);
    ``poll(now)`` returns how many zeros to send now.
    """

    def __init__(self, timeout_s: float, zero_repeats: int = 3) -> None:
        self.timeout_s = timeout_s
        self.zero_repeats = max(1, int(zero_repeats))
        self._moving_since: float | None = None
        self._last_cmd = -float("inf")
        self._owed = 0
        self.trips = 0
        """How many times the topic went silent after a non-zero command."""

    def on_command(self, v: float, w: float, now: float) -> None:
        self._last_cmd = now
        if v != 0.0 or w != 0.0:
            self._moving_since = now
            self._owed = 0  # someone commands again: a pending burst of zeros is void
        else:
            self._moving_since = None

    @property
    def armed(self) -> bool:
        """True while the last command seen was non-zero."""
        return self._moving_since is not None

    def poll(self, now: float) -> int:
        """Zeros to publish now (0 or 1): one when the silence after a non-zero command passes
        ``timeout_s``, then one per poll until ``zero_repeats`` were sent."""
        if self._moving_since is not None and now - self._last_cmd > self.timeout_s:
            self._moving_since = None
            self.trips += 1
            self._owed = self.zero_repeats
        if self._owed > 0:
            self._owed -= 1
            return 1
        return 0


def parent_gone(parent_pid: int | None, was_parent: bool) -> bool:
    """Whether the watched process ended: for our own parent, we were re-parented (robust to pid
    reuse); for another pid, it no longer exists."""
    if parent_pid is None:
        return False
    if was_parent:
        return os.getppid() != parent_pid
    try:
        os.kill(parent_pid, 0)
    except ProcessLookupError:
        return True
    except PermissionError:
        return False
    return False


class StopGuard:
    """The guard's node: subscription, publisher and the loop that applies ``StopLogic``."""

    def __init__(self, config: StopGuardConfig, ros_args: Sequence[str] = ()) -> None:
        self.config = config
        self.ros_args = list(ros_args)
        self.logic = StopLogic(config.timeout_s, config.zero_repeats)
        self.zeros_sent = 0
        self.commands_seen = 0
        self.exit_reason = ""
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._node: Any = None
        self._context: Any = None
        self._executor: Any = None
        self.topic = config.cmd_vel_topic

    def setup(self) -> None:
        """Create the node (parameters and remaps from ``ros_args`` apply), sub and pub."""
        keep_dds_local()
        import rclpy
        from geometry_msgs.msg import Twist, TwistStamped
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        from robots.ros2.params import declare_config, init_context

        self._context = Context()
        init_context(self._context, self.ros_args, check_domain_id(self.config.domain_id))
        node = rclpy.create_node(self.config.node_name, context=self._context)
        self._node = node
        self.config = declare_config(
            node, self.config, ("cmd_vel_topic", "twist_stamped", "timeout_s", "frame_id")
        )
        self.logic.timeout_s = self.config.timeout_s
        self._type = TwistStamped if self.config.twist_stamped else Twist
        self._pub = node.create_publisher(self._type, self.config.cmd_vel_topic, 10)
        node.create_subscription(self._type, self.config.cmd_vel_topic, self._on_cmd, 10)
        self.topic = self._pub.topic_name
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(node)

    def _on_cmd(self, msg: Any) -> None:
        twist = getattr(msg, "twist", msg)
        with self._lock:
            self.commands_seen += 1
            self.logic.on_command(float(twist.linear.x), float(twist.angular.z), time.monotonic())

    def publish_zero(self) -> None:
        from geometry_msgs.msg import TwistStamped

        msg = self._type()
        if isinstance(msg, TwistStamped):
            msg.header.stamp = self._node.get_clock().now().to_msg()
            msg.header.frame_id = self.config.frame_id
        self._pub.publish(msg)  # a fresh message is all zeros
        self.zeros_sent += 1

    def stop(self) -> None:
        """Ask ``run()`` to send its final zeros and return (signal handlers call this)."""
        self._stop.set()

    def run(self) -> str:
        """Guard until the parent is gone or ``stop()``; returns why it ended."""
        cfg = self.config
        was_parent = cfg.parent_pid is not None and cfg.parent_pid == os.getppid()
        next_poll = time.monotonic()
        while not self._stop.is_set():
            self._executor.spin_once(timeout_sec=max(0.0, next_poll - time.monotonic()))
            now = time.monotonic()
            if now < next_poll:
                continue
            next_poll = now + cfg.period_s
            if parent_gone(cfg.parent_pid, was_parent):
                self.exit_reason = f"parent {cfg.parent_pid} gone"
                break
            with self._lock:
                trips = self.logic.trips
                owed = self.logic.poll(now)
                tripped = self.logic.trips != trips
            if owed:
                self.publish_zero()
            if tripped:
                _say(
                    f"stop_guard: {self.topic} silent for {cfg.timeout_s:g} s after a non-zero "
                    "command: zero sent"
                )
        else:
            self.exit_reason = "stopped"
        self._final_zeros()
        return self.exit_reason

    def _final_zeros(self) -> None:
        """Zeros whatever the last command was, waited for (bounded): the guard's last word."""
        from rclpy.duration import Duration

        for _ in range(max(1, self.config.zero_repeats)):
            self.publish_zero()
            time.sleep(self.config.period_s)
        try:
            self._pub.wait_for_all_acked(Duration(seconds=0.5))
        except Exception:  # best effort: the zeros are on the wire
            pass

    def close(self) -> None:
        if self._executor is not None:
            self._executor.shutdown(timeout_sec=0.5)
        if self._node is not None:
            self._node.destroy_node()
            self._node = None
        if self._context is not None and self._context.ok():
            self._context.shutdown()


# --- the executive's side: a child process ----------------------------------------------------------
class StopGuardProcess:
    """A guard started as a child of this process, in its own session (``start_new_session``):
    it outlives a SIGKILL of this process by exactly as long as it takes to stop the robot."""

    def __init__(self, proc: subprocess.Popen[bytes], ready_fd: int) -> None:
        self.proc = proc
        self._ready_fd = ready_fd

    @staticmethod
    def start(
        cmd_vel_topic: str,
        twist_stamped: bool = True,
        timeout_s: float = StopGuardConfig.timeout_s,
        frame_id: str = "base_footprint",
        domain_id: int | None = None,
        ready_timeout_s: float = 20.0,
    ) -> StopGuardProcess:
        """Spawn the guard watching this process and wait (bounded) until it is subscribed."""
        rfd, wfd = os.pipe()
        argv = [
            sys.executable, "-m", "robots.ros2.stop_guard",
            "--topic", cmd_vel_topic, "--timeout", repr(float(timeout_s)),
            "--frame-id", frame_id, "--parent-pid", str(os.getpid()), "--ready-fd", str(wfd),
        ]  # fmt: skip
        if not twist_stamped:
            argv.append("--twist")
        if domain_id is not None:
            argv += ["--domain-id", str(domain_id)]
        try:
            proc = subprocess.Popen(
                argv, stdin=subprocess.DEVNULL, pass_fds=(wfd,), start_new_session=True
            )
        finally:
            os.close(wfd)
        guard = StopGuardProcess(proc, rfd)
        guard._wait_ready(ready_timeout_s)
        return guard

    def _wait_ready(self, timeout_s: float) -> None:
        end = time.monotonic() + timeout_s
        buf = b""
        try:
            while READY.encode() not in buf:
                left = end - time.monotonic()
                if left <= 0 or not select.select([self._ready_fd], [], [], left)[0]:
                    self.stop()
                    raise RuntimeError(f"stop guard not ready within {timeout_s:g} s")
                chunk = os.read(self._ready_fd, 256)
                if not chunk:  # it exited before saying ready
                    rc = self.proc.wait(timeout=5.0)
                    raise RuntimeError(f"stop guard exited with status {rc} before it was ready")
                buf += chunk
        finally:
            os.close(self._ready_fd)

    def stop(self, timeout_s: float = 5.0) -> int | None:
        """SIGTERM (it sends its final zeros and exits), kill after ``timeout_s``."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        return self.proc.returncode


def _say(line: str) -> None:
    """One line on stderr; nothing when nobody reads it any more (the parent's pipe died)."""
    try:
        print(line, file=sys.stderr, flush=True)
    except OSError:
        pass


# --- command line -----------------------------------------------------------------------------------
def add_arguments(p: argparse.ArgumentParser) -> None:
    """The guard's options (shared by ``python -m robots.ros2.stop_guard`` and ``ros stop-guard``)."""
    d = StopGuardConfig()
    p.add_argument("--topic", default=d.cmd_vel_topic, help="command topic to guard")
    p.add_argument(
        "--twist", action="store_true", help="geometry_msgs/Twist instead of TwistStamped"
    )
    p.add_argument(
        "--timeout",
        type=float,
        default=d.timeout_s,
        metavar="S",
        help=f"zero after S s of silence following a non-zero command (default {d.timeout_s:g})",
    )
    p.add_argument("--frame-id", default=d.frame_id, help="frame_id of a stamped zero")
    p.add_argument(
        "--parent-pid",
        type=int,
        default=None,
        metavar="PID",
        help="send zeros and exit when PID ends",
    )
    p.add_argument("--ready-fd", type=int, default=None, help=argparse.SUPPRESS)
    p.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID")
    p.add_argument(
        "--ros-args",
        dest="ros_args",
        nargs=argparse.REMAINDER,
        default=None,
        help="standard ROS arguments (-r, -p, --params-file); must come last",
    )


def run_from_args(args: argparse.Namespace) -> int:
    """Build the guard from parsed options, run it until its parent ends or SIGINT/SIGTERM."""
    cfg = StopGuardConfig(
        cmd_vel_topic=args.topic,
        twist_stamped=not args.twist,
        timeout_s=args.timeout,
        frame_id=args.frame_id,
        parent_pid=args.parent_pid,
        domain_id=check_domain_id(args.domain_id),
    )
    guard = StopGuard(cfg, args.ros_args or ())
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda s, f: guard.stop())
    try:
        guard.setup()
        line = (
            f"{READY}: {guard.topic} {'TwistStamped' if guard.config.twist_stamped else 'Twist'}"
            f", timeout {guard.config.timeout_s:g} s"
        )
        if args.ready_fd is not None:  # started by the executive: it needs no more than this
            os.write(args.ready_fd, (line + "\n").encode())
            os.close(args.ready_fd)
        else:
            _say(line)
        reason = guard.run()
        if reason != "stopped" or args.ready_fd is None:
            _say(
                f"stop_guard: {reason}: zeros sent ({guard.logic.trips} timeouts, "
                f"{guard.zeros_sent} zeros, {guard.commands_seen} commands seen)"
            )
    finally:
        guard.close()
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m robots.ros2.stop_guard",
        description="Publish a zero command when /cmd_vel goes silent after a non-zero command, "
        "or when the watched parent process ends.",
    )
    add_arguments(p)
    args = p.parse_args(argv)
    try:
        return run_from_args(args)
    except ValueError as exc:
        print(f"stop_guard: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
