"""``wmm-rpa robot``: the printed model, the drawing, the URDF written, and its mistakes."""

from __future__ import annotations

import numpy as np
import pytest

from experiments import cli
from tests.model.urdf_samples import TABLE, urdf_text, write
from wmm_gym.model import load_robot


def run(capsys, *argv):
    code = cli.main(["robot", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_prints_the_shipped_urdf_robot(capsys):
    code, out, _ = run(capsys, "mm7")
    assert code == 0
    robot = load_robot("mm7")
    assert "arm: 8 joints" in out
    assert "1. lift_joint (prismatic, moves lift_link): axis [0., 0., 1.]" in out
    assert "bounds [0, 0.4] m, force 2000 N, speed 0.15 m/s" in out
    assert "2. panda_joint1 (revolute" in out and "bounds [-166, 166] deg" in out
    assert f"total mass {robot.total_mass:.4g} kg" in out and "91.49" in out
    assert "stability: ZMP within the polygon" in out


def test_a_urdf_file_needs_its_parts_and_prints_with_them(tmp_path, capsys):
    path = write(tmp_path, urdf_text())
    code, _, err = run(capsys, str(path))
    assert code == 2 and "needs --base, --wheels, --end-effector" in err
    code, out, _ = run(capsys, str(path), "--base", "base_link", "--wheels", *TABLE["wheels"],
                       "--end-effector", "tool")
    assert code == 0 and "2. slide (prismatic" in out


def test_draws_a_configuration(tmp_path, capsys):
    png = tmp_path / "mm7.png"
    code, out, _ = run(capsys, "mm7", "--config", "1,1,30,0.2,0,-45,0,-135,0,90,45",
                       "--out", str(png))
    assert code == 0 and png.stat().st_size > 10_000 and f"drawing: {png}" in out
    code, _, err = run(capsys, "mm7", "--config", "1,1,30", "--out", str(png))
    assert code == 2 and "expected 11 numbers" in err and "lift_joint (m)" in err
    code, _, err = run(capsys, "mm7", "--config", "1,1,30,0.9,0,-45,0,-135,0,90,45",
                       "--out", str(png))
    assert code == 2 and "lift_joint = 0.9 is outside its bounds" in err


def test_writes_a_shipped_robot_as_urdf_that_loads_back(tmp_path, capsys):
    out = tmp_path / "w" / "wmm3.urdf"
    code, text, _ = run(capsys, "wmm3", "--urdf", str(out))
    assert code == 0 and out.is_file() and out.with_suffix(".toml").is_file()
    back, robot = load_robot(out.with_suffix(".toml")), load_robot("wmm3")
    assert back.total_mass == robot.total_mass
    np.testing.assert_allclose([lk.origin_p for lk in back.links],
                               [lk.origin_p for lk in robot.links], atol=1e-15)
    import pinocchio as pin

    model = pin.buildModelFromUrdf(str(out))  # another URDF reader takes it too
    assert sum(i.mass for i in model.inertias) == pytest.approx(robot.total_mass, rel=1e-12)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["nope"], "unknown robot 'nope'"),
        (["mm7", "--config", "1,1,0,0,0,0,0,-90,0,90,0"], "give --out FILE too"),
    ],
)
def test_mistakes_exit_2_with_one_line(capsys, argv, message):
    code, _, err = run(capsys, *argv)
    assert code == 2 and message in err and err.count("\n") == 1


def test_a_hostile_urdf_exits_2_with_one_line(tmp_path, capsys):
    bomb = tmp_path / "bomb.urdf"
    bomb.write_text('<?xml version="1.0"?>\n<!DOCTYPE robot [<!ENTITY a "aaaa">'
                    '<!ENTITY b "&a;&a;&a;&a;">]>\n<robot name="&b;"/>')
    code, _, err = run(capsys, str(bomb), "--base", "b", "--wheels", "r", "l",
                       "--end-effector", "e")
    assert code == 2 and "bomb.urdf: declares the entity 'a'" in err and err.count("\n") == 1
