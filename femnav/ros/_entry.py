"""``femnav-ros``: the console script, importable without ROS (it says what is missing)."""

from __future__ import annotations

import sys

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    """Run the ROS 2 node (``femnav-ros --ros-args -p goal:=[x,y] ...``).

    Needs the ``[ros]`` extra on Python >= 3.12: ``pip install "femnav[ros]"``.
    """
    try:
        from ._node import run
    except ImportError as exc:
        print(f"femnav-ros: ROS 2 cannot be imported ({exc}). It needs Python >= 3.12 and the "
              f'ROS wheels: pip install "femnav[ros]" (this is Python '
              f"{sys.version_info.major}.{sys.version_info.minor})", file=sys.stderr)
        return 2
    return run(sys.argv if argv is None else argv)
