"""experiments.policy_io.check_archive: only regular zip files within the bound are opened."""

from __future__ import annotations

import os
import signal
import zipfile

import pytest

from experiments.errors import UserError
from experiments.policy_io import check_archive


def test_a_fifo_in_place_of_the_weights_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "policy.pt"
    os.mkfifo(fifo)

    def blocked(*_):
        raise AssertionError("blocked opening a FIFO")

    old = signal.signal(signal.SIGALRM, blocked)
    signal.alarm(10)
    try:
        with pytest.raises(UserError, match="policy weights .*FIFO, not a regular file"):
            check_archive(fifo, what="policy weights")
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def test_an_archive_is_measured_before_it_is_inflated(tmp_path):
    path = tmp_path / "model.zip"
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("data", b"\0" * 5000)
    check_archive(path, limit=6000)  # 5000 bytes inflated: within the bound
    with pytest.raises(UserError, match="inflate to 5000 bytes; expected at most 4000"):
        check_archive(path, limit=4000)
    with pytest.raises(UserError, match=r"bytes; expected at most 10$"):
        check_archive(path, limit=10)  # the file itself, before its directory is read
    (tmp_path / "folder.zip").mkdir()
    with pytest.raises(UserError, match="is a directory"):
        check_archive(tmp_path / "folder.zip")
