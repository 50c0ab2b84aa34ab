"""Command-line tools: --help, clear one-line errors (no traceback), and a small end-to-end train run."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def run(*args, **kw):
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, cwd=ROOT, timeout=300, **kw)


@pytest.mark.parametrize("script", ["train", "evaluate", "reproduce", "generate_reaching"])
def test_help(script):
    out = run(str(ROOT / "scripts" / script), "--help")
    assert out.returncode == 0 and "usage" in out.stdout


def test_corrupt_model_is_a_one_line_error(tmp_path):
    (tmp_path / "model").mkdir()
    (tmp_path / "model" / "metadata.json").write_text("garbage")
    out = run(
        str(ROOT / "scripts" / "evaluate"),
        "--model",
        str(tmp_path / "model"),
        "--generate",
        "--out",
        str(tmp_path / "out"),
    )
    assert out.returncode == 2
    assert "error:" in out.stderr and "not valid JSON" in out.stderr and "Traceback" not in out.stderr


@pytest.mark.training
def test_generate_then_train_then_evaluate(tmp_path):
    data, model, rep = tmp_path / "data", tmp_path / "model", tmp_path / "report"
    assert run(str(ROOT / "scripts" / "generate_reaching"), "--out", str(data), "--repetitions", "5").returncode == 0
    # the whole model folder (regression, both fine-tuned variants, selection), with few fine-tuning epochs
    out = run(
        str(ROOT / "scripts" / "train"),
        *("--data", str(data), "--out", str(model), "--max-epochs", "200"),
        *("--rollout-epochs", "3", "--multistep-epochs", "3", "--quiet"),
    )
    assert out.returncode == 0, out.stderr
    assert (model / "metadata.json").exists() and (model / "weights.pt").exists()
    assert (model / "deployment.json").exists()
    out = run(
        str(ROOT / "scripts" / "evaluate"), "--model", str(model), "--data", str(data), "--out", str(rep), "--quiet"
    )
    assert out.returncode == 0, out.stderr
    assert (rep / "report.md").exists() and (rep / "figure6_sweep.png").exists()
    assert "accuracy" in out.stdout
