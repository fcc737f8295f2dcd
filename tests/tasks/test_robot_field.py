"""A problem file's ``robot`` naming a folder ("" and "." among them) is the problem file's
mistake: the message names that file and the field, not a robot file."""

from __future__ import annotations

import pytest

from wmm_gym.fields import FileFormatError
from wmm_gym.tasks import load_problem
from wmm_gym.tasks.loader import PROBLEMS_DIR


@pytest.mark.parametrize("value", ['""', '"."', '"sub"'])
def test_a_robot_field_naming_a_folder_is_the_problem_files_error(tmp_path, value):
    (tmp_path / "sub").mkdir()
    text = (PROBLEMS_DIR / "p2.toml").read_text()
    lines = [f"robot = {value}" if ln.startswith("robot = ") else ln for ln in text.splitlines()]
    path = tmp_path / "p.toml"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(FileFormatError) as exc:
        load_problem(path)
    msg = str(exc.value)
    assert msg.startswith(f"{path}: field 'robot' is ") and "is a folder" in msg, msg
