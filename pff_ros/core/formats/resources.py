"""Where the package's files are: ``config/`` (device profiles, the part library,
parameter YAML) and ``msg_docs/`` (the strategy JSON Schema), in a source tree or an
install."""

from __future__ import annotations

import os
from pathlib import Path

#: The strategy JSON Schema's file name in ``msg_docs/``.
SCHEMA_FILE = "strategy.schema.json"


def config_dir() -> Path:
    """The ``config/`` directory: ``$PFF_ROS_CONFIG``, the source tree, or the
    installed ``share/pff_ros/config`` (ament index, then the Python prefix)."""
    env = os.environ.get("PFF_ROS_CONFIG")
    if env:
        return Path(env)
    here = Path(__file__).resolve().parents[3] / "config"
    if (here / "parts.yaml").is_file():
        return here
    try:
        from ament_index_python.packages import get_package_share_directory

        share = Path(get_package_share_directory("pff_ros")) / "config"
        if share.is_dir():
            return share
    except Exception:  # noqa: BLE001 - not installed through ament: fall through
        pass
    import sys

    return Path(sys.prefix) / "share" / "pff_ros" / "config"


def schema_path() -> Path:
    """``msg_docs/strategy.schema.json`` of the source tree, or of the installed share."""
    here = Path(__file__).resolve().parents[3] / "msg_docs" / SCHEMA_FILE
    if here.is_file():
        return here
    return config_dir().parent / "msg_docs" / SCHEMA_FILE
