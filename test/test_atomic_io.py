"""Atomic writes: whole content, no temporary file left, the permissions a plain open() gives."""
from __future__ import annotations

import os

from gpnet_ros.core.atomic_io import atomic_write_text


def test_atomic_write_replaces_whole_file_with_plain_permissions(tmp_path):
    plain = tmp_path / "plain.txt"
    plain.write_text("x")
    target = atomic_write_text(tmp_path / "sub" / "a.json", "first")
    atomic_write_text(target, "second")
    assert target.read_text() == "second"
    assert os.listdir(target.parent) == ["a.json"]
    assert target.stat().st_mode & 0o777 == plain.stat().st_mode & 0o777
