"""Arguments shared by pedloc's subcommands (one home, below every command module).

The command modules (``cli``, ``evaluate.cli``, ``replay``, ``demo``, ``simulate.cli``)
import these; nothing here imports a command module, so no import cycle can form.
"""

from __future__ import annotations

import argparse
import math

from .config import Config
from .errors import ConfigError
from .solvers import DEFAULT_METHOD, METHODS

__all__ = ["add_method_arg", "add_topic_args", "check_stop_radius", "config_with_topics",
           "finite_float", "positive_float"]


def add_method_arg(parser: argparse.ArgumentParser) -> None:
    """``--method NAME``, one of the registered methods."""
    parser.add_argument(
        "--method", default=DEFAULT_METHOD, choices=sorted(METHODS),
        help=f"localisation method (default: {DEFAULT_METHOD})")


def add_topic_args(parser: argparse.ArgumentParser) -> None:
    """The ROS topic overrides of ``dataset.toml``'s ``[ros]``."""
    group = parser.add_argument_group("ROS bags (override dataset.toml's [ros])")
    name = _ros_name
    group.add_argument("--wrench-topic", type=name, help="geometry_msgs/msg/WrenchStamped topic")
    group.add_argument("--pose-topic", type=name, help="TransformStamped or PoseStamped topic")
    group.add_argument("--joint-states-topic", type=name, help="sensor_msgs/msg/JointState topic")
    group.add_argument("--tf-topic", type=name, help="tf2_msgs/msg/TFMessage topic")
    group.add_argument("--tf-parent", type=name,
                       help="parent frame of the transform read from /tf")
    group.add_argument("--tf-child", type=name, help="child frame of the transform read from /tf")
    group.add_argument("--joint-prefix",
                       help="prefix of the arm's joint names in the joint states (one arm of two)")


def _ros_name(text: str) -> str:
    """An argparse type: a topic or frame name, not empty (as ``[ros]`` requires)."""
    if not text.strip():
        raise argparse.ArgumentTypeError(f"expected a topic or frame name, got {text!r}")
    return text


def config_with_topics(config: Config, args: argparse.Namespace) -> Config:
    """The configuration with the command line's topic overrides."""
    return config.with_ros(
        wrench_topic=getattr(args, "wrench_topic", None),
        pose_topic=getattr(args, "pose_topic", None),
        joint_states_topic=getattr(args, "joint_states_topic", None),
        tf_topic=getattr(args, "tf_topic", None),
        tf_parent=getattr(args, "tf_parent", None),
        tf_child=getattr(args, "tf_child", None),
        joint_prefix=getattr(args, "joint_prefix", None),
    )


def finite_float(text: str) -> float:
    """An argparse type: a finite number (``nan`` and ``inf`` are refused)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def positive_float(text: str) -> float:
    """An argparse type: a finite number above zero."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def check_stop_radius(args: argparse.Namespace) -> None:
    """Refuse ``--stop-radius-cm`` with a method that gives no running estimates to stop on.

    The paper's method fits at the threshold only and rates no estimate with a 95 %
    radius (:attr:`pedloc.StreamingLocalizer.rates_estimate`), so the option would do
    nothing.

    Raises
    ------
    ConfigError
        Naming the option and the method.
    """
    if getattr(args, "stop_radius_cm", None) is not None and args.method == "paper":
        raise ConfigError("--stop-radius-cm: the paper's method gives no running estimate "
                          "with a 95 % radius to stop on (it fits at the threshold only); "
                          "use --method fused")
