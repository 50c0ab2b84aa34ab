#!/usr/bin/env python3
"""roslaunch ``env-loader`` of this package for remote machines (``<machine env-loader=...>``).

roslaunch runs ``<env-loader> <command> [args...]`` on the remote machine over ssh; this sources the checkout's
``tools/env.sh`` (project venv first on PATH, catkin workspace, PYTHONPATH) in bash and execs the command, so
node shebangs (``#!/usr/bin/env python3``) find rospy, torch and the messages. Standard library only: it runs
under whatever ``python3`` the remote login finds. The checkout must be at the same path on every machine
(or pass the path with the ``env_loader`` launch argument).
"""

import os
import sys
from pathlib import Path

ENV_SCRIPT = Path(__file__).resolve().parents[3] / "tools" / "env.sh"


def main(argv=None) -> int:
    """Exec ``argv`` (default ``sys.argv[1:]``) in bash after sourcing ``tools/env.sh``; never returns on success."""
    args = list(sys.argv[1:] if argv is None else argv)
    if not args:
        print(f"usage: {Path(__file__).name} COMMAND [ARGS...]  (sources {ENV_SCRIPT}, then execs COMMAND)",
              file=sys.stderr)
        return 2
    if not ENV_SCRIPT.is_file():
        print(f"{Path(__file__).name}: {ENV_SCRIPT} not found (run tools/bootstrap.sh on this machine)",
              file=sys.stderr)
        return 2
    os.execvp("bash", ["bash", "-c", 'source "$0" && exec "$@"', str(ENV_SCRIPT), *args])
    return 127  # not reached


if __name__ == "__main__":
    sys.exit(main())
