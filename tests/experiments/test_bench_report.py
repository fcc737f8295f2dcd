"""docs/benchmarks.md sections: one per script, replaced by its next run, the others kept."""

from __future__ import annotations

import os

import pytest

from experiments import bench_report


def test_sections_replace_and_keep(tmp_path):
    path = tmp_path / "benchmarks.md"
    bench_report.write_section("bench_a", "A", "| x |\n|---|\n| 1 |", path, command="cmd a")
    bench_report.write_section("bench_b", "B", "| y |\n|---|\n| 2 |", path, command="cmd b")
    bench_report.write_section("bench_a", "A", "| x |\n|---|\n| 3 |", path, command="cmd a2")
    text = path.read_text()
    assert text.count("<!-- bench:bench_a -->") == 1 and text.count("<!-- bench:bench_b -->") == 1
    assert "| 3 |" in text and "| 1 |" not in text and "| 2 |" in text
    assert "`cmd a2`" in text and "`cmd a`" not in text
    for field in ("- command:", "- date:", "- commit:", "- machine:"):
        assert text.count(field) == 2
    assert f"{os.cpu_count()} cores" in text


def test_a_planted_link_is_replaced_not_written_through(tmp_path):
    outside = tmp_path / "outside.md"
    outside.write_text("keep")
    path = tmp_path / "docs" / "benchmarks.md"
    path.parent.mkdir()
    path.symlink_to(outside)
    bench_report.write_section("bench_a", "A", "body", path)
    assert outside.read_text() == "keep" and not path.is_symlink()


def test_bad_key_refused(tmp_path):
    with pytest.raises(ValueError, match="section key"):
        bench_report.write_section("../x", "A", "body", tmp_path / "b.md")


def test_bench_refine_refuses_a_bad_section_name_before_running(capsys):
    from experiments import bench_refine

    with pytest.raises(SystemExit) as e:
        bench_refine.main(["--problems", "p1", "--section", "../x", "--markdown", "out.md"])
    assert e.value.code == 2
    assert "section name" in capsys.readouterr().err
