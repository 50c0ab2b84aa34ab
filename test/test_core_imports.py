"""The core library imports without ROS or LCM (design rule): checked in a fresh interpreter."""

import subprocess
import sys

CORE = [
    "dmp_recognition",
    "dmp_recognition.dmp",
    "dmp_recognition.recognition",
    "dmp_recognition.recognition.modes",
    "dmp_recognition.datasets",
    "dmp_recognition.datasets.reaching",
    "dmp_recognition.datasets.lasa",
    "dmp_recognition.evaluation.metrics",
    "dmp_recognition.evaluation.reproduction",
    "dmp_recognition.evaluation.comparison",
    "dmp_recognition.preprocessing",
    "dmp_recognition.baselines",
    "dmp_recognition.robot",
]


def test_core_imports_no_rospy_and_no_lcm():
    code = (
        "import sys\n"
        + "".join(f"import {m}\n" for m in CORE)
        + "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('rospy', 'lcm', 'genpy', 'roslib'))\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "", f"core modules pulled in {out.stdout.strip()}"
