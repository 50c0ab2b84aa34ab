"""Where the package's shared files are: the source tree, a catkin devel space or an install space.

Config, launch, lcmtypes and the default model are package *share* files. In the source tree they sit next to
``src/``; after ``catkin_make install`` they are under ``<install>/share/dmp_recognition`` while this module is under
``<install>/lib/python3/dist-packages``. :func:`package_root` finds the right folder without importing ROS:
``$DMP_RECOGNITION_ROOT`` if set, else the source tree this module belongs to, else ``rospkg``'s path of the
package (``$ROS_PACKAGE_PATH``), else an error that says what to set.
"""

from __future__ import annotations

import functools
import os
from pathlib import Path

PACKAGE = "dmp_recognition"


class PackageNotFoundError(RuntimeError):
    """The package's share folder (the one with package.xml) cannot be found."""


def _is_package_root(p: Path) -> bool:
    return (p / "package.xml").is_file() and (p / "config").is_dir()


@functools.lru_cache(maxsize=1)
def package_root() -> Path:
    """The package's share folder: the one holding package.xml, config/, launch/ and lcmtypes/."""
    env = os.environ.get("DMP_RECOGNITION_ROOT")
    if env:
        p = Path(env).expanduser().resolve()
        if not _is_package_root(p):
            raise PackageNotFoundError(f"DMP_RECOGNITION_ROOT={env} holds no package.xml and config/")
        return p
    source = Path(__file__).resolve().parents[2]  # <repo>/src/dmp_recognition/paths.py -> <repo>
    if _is_package_root(source):
        return source
    try:
        import rospkg  # plain Python library (no ROS runtime); present wherever ROS is

        p = Path(rospkg.RosPack().get_path(PACKAGE))
        if _is_package_root(p):
            return p
    except Exception:  # rospkg missing, or the package is not on ROS_PACKAGE_PATH
        pass
    raise PackageNotFoundError(
        f"cannot find the {PACKAGE} share folder: source the workspace (setup.bash) so that ROS_PACKAGE_PATH "
        f"names it, or set DMP_RECOGNITION_ROOT to the folder holding its package.xml"
    )


def config_dir() -> Path:
    """The package's ``config/`` folder (default YAML files)."""
    return package_root() / "config"


def share_path(relative: str | os.PathLike) -> Path:
    """``relative`` resolved against the package's share folder; an absolute path is returned as it is."""
    p = Path(relative).expanduser()
    return p if p.is_absolute() else package_root() / p
