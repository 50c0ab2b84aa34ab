"""tools/lcm_spy.sh: the type jar built from lcmtypes/ with the lcm wheel's lcm-gen and lcm.jar decodes what the
Python side (driver) encodes, so lcm-spy shows the package's messages field by field; without Java it skips with
one clear line."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "tools" / "lcm_spy.sh"

DECODE_JAVA = """
import java.io.*;
import java.nio.file.*;
import dmp_recognition_lcm.marker_frame_t;
public class Decode {
    public static void main(String[] a) throws Exception {
        byte[] b = Files.readAllBytes(Paths.get(a[0]));
        marker_frame_t m = new marker_frame_t(b);
        System.out.println(m.sequence + " " + m.num_markers + " " + String.join(",", m.name) + " " + m.frame_id);
    }
}
"""


def test_type_jar_decodes_python_encoded_frames(tmp_path):
    if not all(shutil.which(t) for t in ("java", "javac", "jar")):
        pytest.skip("no Java development kit (java, javac, jar)")
    env = dict(os.environ, LCM_SPY_BUILD_DIR=str(tmp_path / "spy"))
    env.pop("DISPLAY", None)
    r = subprocess.run(["bash", str(SCRIPT), "--build-only"], env=env, capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr
    jar = Path(r.stdout.strip().splitlines()[-1])
    assert jar.is_file()
    from dmp_recognition.testing.recognizer_testing import frame_message

    data = frame_message(
        42, 1_700_000_000_000_000, 1.5, {"wrist": (0.1, 0.2, 0.3), "LO": (float("nan"),) * 3}, frame_id="world"
    ).encode()
    (tmp_path / "frame.bin").write_bytes(data)
    (tmp_path / "Decode.java").write_text(DECODE_JAVA)
    import lcm

    lcm_jar = Path(lcm.__file__).resolve().parent.parent / "share" / "java" / "lcm.jar"
    cp = f"{lcm_jar}:{jar}"
    r = subprocess.run(
        ["java", "-cp", cp, str(tmp_path / "Decode.java"), str(tmp_path / "frame.bin")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["42", "2", "wrist,LO", "world"]
    # second run: up to date, nothing rebuilt; without a display the GUI is not started
    r = subprocess.run(["bash", str(SCRIPT)], env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "built" not in r.stdout and "no display" in r.stdout


def test_without_java_it_skips_with_one_line(tmp_path):
    bindir = tmp_path / "bin"
    bindir.mkdir()
    for tool in ("bash", "python", "lcm-gen", "dirname", "cat"):
        found = shutil.which(tool)
        if found:
            (bindir / tool).symlink_to(found)
    env = dict(os.environ, PATH=str(bindir))
    r = subprocess.run([shutil.which("bash"), str(SCRIPT)], env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.count("\n") == 1 and "no Java runtime" in r.stdout
