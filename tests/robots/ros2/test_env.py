"""robots.ros2's environment handling: DDS stays local by default; a sourced system Jazzy of
another Python version does not shadow the venv's rclpy wheels."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from robots.ros2 import check_domain_id

ROOT = Path(__file__).resolve().parents[3]


def _python(code: str, env: dict[str, str]) -> str:
    full = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "AMENT_PREFIX_PATH")}
    full.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
    full.update(env)
    res = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, env=full, capture_output=True, text=True, timeout=60
    )
    assert res.returncode == 0, res.stderr[-2000:]
    return res.stdout.strip()


def test_discovery_defaults_to_localhost_but_the_user_wins() -> None:
    code = "import robots.ros2, os; print(os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'])"
    assert _python(code, {}) == "LOCALHOST"
    assert _python(code, {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}) == "SUBNET"


def test_domain_ids() -> None:
    assert check_domain_id(None) is None and check_domain_id(42) == 42
    with pytest.raises(ValueError, match="ROS domain id 233 outside 0..232"):
        check_domain_id(233)


def test_a_sourced_jazzy_of_another_python_does_not_shadow_the_wheels(tmp_path: Path) -> None:
    # what `source /opt/ros/jazzy/setup.bash` of Ubuntu 24.04 (Python 3.12) puts in the env
    other = "3.12" if sys.version_info[:2] != (3, 12) else "3.11"
    prefix = tmp_path / "opt" / "ros" / "jazzy"
    site = prefix / "lib" / f"python{other}" / "site-packages"
    (site / "rclpy").mkdir(parents=True)
    (site / "rclpy" / "__init__.py").write_text(
        "raise ImportError('system rclpy for another python')\n"
    )
    (prefix / "share" / "ament_index").mkdir(parents=True)
    code = (
        "import robots.ros2, rclpy, os, sys; "
        "print(rclpy.__file__.startswith(sys.prefix)); "
        "print(os.environ['AMENT_PREFIX_PATH'].split(os.pathsep)[0] == sys.prefix)"
    )
    out = _python(code, {"PYTHONPATH": str(site), "AMENT_PREFIX_PATH": str(prefix)})
    assert out.splitlines() == ["True", "True"]
