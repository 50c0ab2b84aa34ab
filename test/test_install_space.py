"""The package as ROS users deploy it: ``catkin_make install`` into a temporary workspace, then every launch file
resolves its nodes from the install space alone, and ``demo.launch`` run from there publishes decisions.

The environment of the launched processes is the install space's ``setup.bash`` only: no source tree on
PYTHONPATH, no devel space, no project venv on PATH (the installed scripts start the Python they were built
with), working directory outside the checkout.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from dmp_recognition.local_ports import free_port

ROOT = Path(__file__).resolve().parents[1]
SKIP_ENTRIES = {"build", ".venv", ".git", ".ci", ".pytest_cache", ".ruff_cache", ".hypothesis", "test"}
BUILD_TIMEOUT_S = 600
RUN_TIMEOUT_S = 120
LAUNCH_FILES = {
    "demo.launch": (),
    "demo_replay.launch": ("log:=/nonexistent.lcmlog",),
    "recognition.launch": (),
    "replay.launch": ("log:=/nonexistent.lcmlog",),
    "replay_bag.launch": ("bag:=/nonexistent.bag",),
    "inspection.launch": ("aggregator:=false",),
    "icub_controller.launch": (),
}

pytestmark = pytest.mark.skipif(shutil.which("catkin_make") is None, reason="catkin_make not installed (catkin)")


def wait_for_master(uri: str, timeout_s: float) -> None:
    """Wait until the ROS master at ``uri`` answers (raises AssertionError after ``timeout_s``)."""
    import xmlrpc.client

    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            xmlrpc.client.ServerProxy(uri).getPid("/test")
            return
        except OSError:
            time.sleep(0.2)
    raise AssertionError(f"no ROS master at {uri} after {timeout_s:g} s")


def clean_env(extra: dict | None = None) -> dict:
    """This process's environment without anything that points into the checkout or its workspace."""
    env = {
        k: v
        for k, v in os.environ.items()
        if k
        not in (
            "PYTHONPATH",
            "ROS_PACKAGE_PATH",
            "CMAKE_PREFIX_PATH",
            "LD_LIBRARY_PATH",
            "PKG_CONFIG_PATH",
            "ROS_MASTER_URI",
            "DMP_RECOGNITION_ROOT",
            "VIRTUAL_ENV",
        )
    }
    venv_bin = str(Path(sys.executable).parent)
    env["PATH"] = os.pathsep.join(
        p for p in env.get("PATH", "").split(os.pathsep) if p and p != venv_bin and not p.startswith(str(ROOT))
    )
    env.update(extra or {})
    return env


def in_space(setup: Path, command: str, env: dict, **kw) -> subprocess.CompletedProcess:
    """Run ``command`` in bash after sourcing ``setup`` (a catkin space's setup.bash)."""
    return subprocess.run(
        ["bash", "-c", f'source "{setup}" && {command}'], env=env, capture_output=True, text=True, **kw
    )


@pytest.fixture(scope="module")
def install_space(tmp_path_factory) -> Path:
    """``catkin_make install`` of a copy of the package (as a user's clone; test/ left out, so nothing installed
    can come from it)."""
    ws = tmp_path_factory.mktemp("ws")
    pkg = ws / "src" / "dmp_recognition"
    pkg.mkdir(parents=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    for entry in ROOT.iterdir():
        if entry.name in SKIP_ENTRIES:
            continue
        if entry.is_dir():
            shutil.copytree(entry, pkg / entry.name, ignore=ignore)
        else:
            shutil.copy2(entry, pkg / entry.name)
    python = sys.executable  # the venv's python: rospy (system site packages) next to torch and lcm
    env = clean_env({"PATH": f"{Path(python).parent}{os.pathsep}{clean_env()['PATH']}"})
    ros = sorted(Path("/opt/ros").glob("*/setup.bash")) if Path("/opt/ros").is_dir() else []
    pre = f'source "{ros[0]}" && ' if ros else ""
    r = subprocess.run(
        ["bash", "-c", f"{pre}catkin_make install -DPYTHON_EXECUTABLE={python} -DCATKIN_ENABLE_TESTING=OFF"],
        cwd=ws,
        env=env,
        capture_output=True,
        text=True,
        timeout=BUILD_TIMEOUT_S,
    )
    assert r.returncode == 0, f"catkin_make install failed:\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    return ws / "install"


def test_install_space_holds_the_share_files_and_programs(install_space):
    share = install_space / "share" / "dmp_recognition"
    for rel in (
        "package.xml",
        "config/recognizer.yaml",
        "config/vz4000.yaml",
        "lcmtypes/marker_frame_t.lcm",
        "msg/Decision.msg",
        "srv/SetThreshold.srv",
        "cfg/Recognizer.cfg",
        "models/reaching_paper/metadata.json",
        "models/reaching_paper/weights.pt",
        "launch/demo.launch",
        "src/dmp_recognition/ros/bridge_env_loader.py",
    ):
        assert (share / rel).is_file(), rel
    assert not (share / "test").exists()
    assert not any(p.is_symlink() for p in share.rglob("*")), "share files must be copies"
    lib = install_space / "lib" / "dmp_recognition"
    for script in sorted(p.name for p in (ROOT / "scripts").iterdir() if p.is_file()) + ["bridge_run.py"]:
        exe = lib / script
        assert exe.is_file() and os.access(exe, os.X_OK), script
    # installed Python scripts start the build's interpreter, not whatever python3 is first on PATH
    first = (lib / "recognizer_node").read_text().splitlines()[0]
    assert first == f"#!{sys.executable}", first
    assert (
        install_space / "lib" / "python3" / "dist-packages" / "dmp_recognition" / "cfg" / "RecognizerConfig.py"
    ).is_file()


def test_package_root_and_default_model_resolve_in_the_install_space(install_space, tmp_path):
    code = (
        "from dmp_recognition.paths import package_root; from dmp_recognition.ros import params;"
        "print(package_root()); print(params.package_root())"
    )
    r = in_space(install_space / "setup.bash", f"{sys.executable} -c '{code}'", clean_env(), cwd=tmp_path, timeout=60)
    assert r.returncode == 0, r.stderr
    share = str((install_space / "share" / "dmp_recognition").resolve())
    assert r.stdout.split() == [share, share]


RESOLVE_NODES = """
import sys, roslaunch.config, roslaunch.node_args, roslaunch.xmlloader, rospkg
launch = rospkg.RosPack().get_path("dmp_recognition") + "/launch/" + sys.argv[1]
cfg = roslaunch.config.ROSLaunchConfig()
roslaunch.xmlloader.XmlLoader().load(launch, cfg, argv=["roslaunch", *sys.argv[2:]], verbose=False)
cfg.assign_machines()
for n in cfg.nodes:
    print(n.name, roslaunch.node_args.create_local_process_args(n, n.machine)[0])
"""


@pytest.mark.parametrize("name", sorted(LAUNCH_FILES))
def test_every_node_of_every_launch_file_is_found_in_the_install_space(install_space, tmp_path, name):
    """roslaunch resolves each node's executable in the install space (else "Cannot locate node")."""
    script = tmp_path / "resolve.py"
    script.write_text(RESOLVE_NODES)
    args = " ".join(LAUNCH_FILES[name])
    r = in_space(
        install_space / "setup.bash", f"{sys.executable} {script} {name} {args}", clean_env(), cwd=tmp_path, timeout=120
    )
    assert r.returncode == 0, r.stderr[-3000:]
    resolved = dict(line.split(" ", 1) for line in r.stdout.splitlines() if line.strip())
    assert resolved, f"{name} declares no node"
    for node_name, exe in resolved.items():
        assert exe.startswith(str(install_space)), f"{name} {node_name}: {exe}"


def test_demo_launch_from_the_install_space_publishes_decisions(install_space, tmp_path):
    port = free_port()
    env = clean_env(
        {"ROS_MASTER_URI": f"http://127.0.0.1:{port}", "ROS_HOME": str(tmp_path / "ros_home"), "ROS_IP": "127.0.0.1"}
    )
    setup = install_space / "setup.bash"
    launch = subprocess.Popen(
        [
            "bash",
            "-c",
            f'source "{setup}" && exec roslaunch -p {port} dmp_recognition '
            f"demo.launch speed:=2.0 limit:=6 loop:=true wait:=true",
        ],
        env=env,
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    try:
        wait_for_master(env["ROS_MASTER_URI"], 60)
        r = in_space(setup, "rostopic echo -n 2 /recognizer/decision", env, cwd=tmp_path, timeout=RUN_TIMEOUT_S)
        assert r.returncode == 0, r.stderr
        assert r.stdout.count("behaviour:") == 2 and "object:" in r.stdout, r.stdout
        assert "frame_id" in r.stdout
    finally:
        os.killpg(launch.pid, signal.SIGINT)
        try:
            out, _ = launch.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(launch.pid, signal.SIGKILL)
            out, _ = launch.communicate()
    assert "Cannot locate node" not in out and "start-up error" not in out, out[-3000:]
