"""Share-file lookup: source tree, an explicit root, and a clear error otherwise."""

import pytest

from dmp_recognition import paths


def test_source_tree_root_has_the_share_files():
    paths.package_root.cache_clear()
    root = paths.package_root()
    assert (root / "package.xml").is_file()
    assert (paths.config_dir() / "recognizer.yaml").is_file()
    assert paths.share_path("config/vz4000.yaml") == root / "config" / "vz4000.yaml"
    assert paths.share_path("/abs/file").as_posix() == "/abs/file"


def test_explicit_root_must_hold_the_package(tmp_path, monkeypatch):
    monkeypatch.setenv("DMP_RECOGNITION_ROOT", str(tmp_path))
    paths.package_root.cache_clear()
    try:
        with pytest.raises(paths.PackageNotFoundError, match="no package.xml"):
            paths.package_root()
        (tmp_path / "package.xml").write_text("<package/>")
        (tmp_path / "config").mkdir()
        assert paths.package_root() == tmp_path.resolve()
    finally:
        monkeypatch.delenv("DMP_RECOGNITION_ROOT")
        paths.package_root.cache_clear()
