"""The README's code blocks run as written.

Every fenced block is collected: ``python`` blocks are executed in a fresh interpreter (in an empty folder, so
that they cannot depend on the checkout's working directory), ``bash`` / ``sh`` blocks run in bash with
``set -euo pipefail`` from the repository root. A block preceded by ``<!-- readme: skip (reason) -->`` is
skipped with that reason (hardware, or slow); ``text`` blocks are printouts and diagrams. Links to files of the
repository must point at files that exist.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
SKIP = re.compile(r"<!--\s*readme:\s*skip\s*\((?P<reason>[^)]*)\)\s*-->")
FENCE = re.compile(r"^```(?P<lang>[\w+-]*)\s*$")
RUN_LANGS = {"python", "bash", "sh"}
LANGS = RUN_LANGS | {"text"}


def readme_blocks(text: str) -> list[dict]:
    """Fenced blocks of ``text``: language, first line number, code, skip reason (None = run)."""
    blocks, lines, i = [], text.splitlines(), 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        start, lang = i, m.group("lang")
        j = i + 1
        while j < len(lines) and lines[j].strip() != "```":
            j += 1
        if j == len(lines):
            raise ValueError(f"README.md:{start + 1}: code block never closed")
        prev = next((ln for ln in reversed(lines[:start]) if ln.strip()), "")
        skip = SKIP.search(prev)
        blocks.append(
            {
                "lang": lang,
                "line": start + 1,
                "code": "\n".join(lines[start + 1 : j]) + "\n",
                "skip": skip.group("reason") if skip else None,
            }
        )
        i = j + 1
    return blocks


BLOCKS = readme_blocks(README.read_text(encoding="utf-8"))


def test_every_block_names_a_language_and_the_runnable_ones_exist():
    assert all(b["lang"] in LANGS for b in BLOCKS), [(b["line"], b["lang"]) for b in BLOCKS if b["lang"] not in LANGS]
    assert sum(b["lang"] == "python" for b in BLOCKS) >= 1
    assert sum(b["lang"] in RUN_LANGS and b["skip"] is None for b in BLOCKS) >= 3


def test_the_parser_finds_blocks_and_skip_markers():
    text = "a\n\n<!-- readme: skip (needs a VZ4000) -->\n```bash\nfoo\n```\n\n```python\nprint(1)\n```\n"
    got = readme_blocks(text)
    assert [(b["lang"], b["line"], b["skip"]) for b in got] == [("bash", 4, "needs a VZ4000"), ("python", 8, None)]
    assert got[1]["code"] == "print(1)\n"
    with pytest.raises(ValueError, match="never closed"):
        readme_blocks("```bash\nfoo\n")


def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "src"), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    env.pop("ROS_MASTER_URI", None)
    return env


RUNNABLE = [b for b in BLOCKS if b["lang"] in RUN_LANGS]


@pytest.mark.parametrize("block", RUNNABLE, ids=[f"{b['lang']}-line{b['line']}" for b in RUNNABLE])
def test_readme_block_runs(block, tmp_path):
    if block["skip"]:
        pytest.skip(block["skip"])
    if block["lang"] == "python":
        cmd, cwd = [sys.executable, "-c", block["code"]], tmp_path
    else:
        cmd, cwd = ["bash", "-c", "set -euo pipefail\n" + block["code"]], ROOT
    out = subprocess.run(cmd, cwd=cwd, env=_env(), capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, f"README.md:{block['line']} failed:\n{out.stdout[-2000:]}\n{out.stderr[-3000:]}"
    assert "Traceback" not in out.stderr
    if block["lang"] == "python":
        assert out.stdout.strip(), "a python block of the README prints what it shows"


def test_links_to_repository_files_exist():
    text = README.read_text(encoding="utf-8")
    targets = [t.split("#", 1)[0] for t in re.findall(r"\]\(([^)\s]+)\)", text)]
    local = [t for t in targets if t and "://" not in t]
    assert not [t for t in targets if t.startswith(("http://", "https://"))], "the README links outside the repository"
    missing = [t for t in local if not (ROOT / t).exists()]
    assert not missing, missing
    assert not re.search(r"(?<![\w.])/(work|home|tmp)/", text), "absolute machine paths in the README"


def test_reference_pages_link_to_files_that_exist():
    pages = sorted((ROOT / "docs" / "reference").glob("*.md"))
    assert pages
    missing = []
    for page in pages:
        text = page.read_text(encoding="utf-8")
        assert "://" not in "".join(re.findall(r"\]\(([^)\s]+)\)", text)), f"{page.name} links outside the repository"
        for target in re.findall(r"\]\(([^)\s]+)\)", text):
            path = (page.parent / target.split("#", 1)[0]).resolve()
            if not path.exists():
                missing.append(f"{page.name}: {target}")
    assert not missing, missing
