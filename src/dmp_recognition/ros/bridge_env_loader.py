#!/usr/bin/env python3
"""roslaunch ``env-loader`` of this package for remote machines (``<machine env-loader=...>``).

roslaunch runs ``<env-loader> <command> [args...]`` on the remote machine over ssh; this sources the package's
environment script in bash and execs the command, so node shebangs find rospy, torch and the messages:

- ``$DMP_RECOGNITION_ENV_SCRIPT`` when set;
- in a source checkout, its ``tools/env.sh`` (project venv first on PATH, catkin workspace, PYTHONPATH);
- in a catkin install or devel space (this file is installed under ``share/dmp_recognition``), the space's
  ``setup.bash`` (installed node scripts already start the Python they were built with).

The first ``tools/env.sh`` or ``setup.bash`` found in this file's folders, walking up, is used. Standard library
only: it runs under whatever ``python3`` the remote login finds. The checkout or install must be at the same path
on every machine (or pass the path with the ``env_loader`` launch argument).
"""

import os
import sys
from pathlib import Path

ENV_OVERRIDE = "DMP_RECOGNITION_ENV_SCRIPT"


def find_env_script(start: Path | None = None) -> Path | None:
    """The environment script for ``start`` (default: this file): the override, else the nearest ancestor's
    ``tools/env.sh`` or ``setup.bash``; None when there is none."""
    env = os.environ.get(ENV_OVERRIDE)
    if env:
        return Path(env)
    here = (start or Path(__file__)).resolve()
    for folder in here.parents:
        for candidate in (folder / "tools" / "env.sh", folder / "setup.bash"):
            if candidate.is_file():
                return candidate
    return None


def main(argv=None) -> int:
    """Exec ``argv`` (default ``sys.argv[1:]``) in bash after sourcing the environment script; never returns on
    success, 2 when there is no command or no script."""
    args = list(sys.argv[1:] if argv is None else argv)
    script = find_env_script()
    name = Path(__file__).name
    if not args:
        print(
            f"usage: {name} COMMAND [ARGS...]  (sources {script or 'the package environment'}, then execs COMMAND)",
            file=sys.stderr,
        )
        return 2
    if script is None or not script.is_file():
        print(
            f"{name}: no environment script found ({script or 'no tools/env.sh or setup.bash above ' + __file__}"
            f"; run tools/bootstrap.sh or install the workspace on this machine, or set {ENV_OVERRIDE})",
            file=sys.stderr,
        )
        return 2
    os.execvp("bash", ["bash", "-c", 'source "$0" && exec "$@"', str(script), *args])
    return 127  # not reached


if __name__ == "__main__":
    sys.exit(main())
