"""report.md says for each problem which refinement stage was accepted and why a later one
was not, and lists the starts refined when there were several."""

from experiments.reproduce import refinement_lines


def test_the_accepted_stage_and_the_reason_of_the_later_one():
    refined = {"stage": "retimed", "T": 5.2, "reason": "x", "stages": {
        "rpa": {"reason": ""}, "retimed": {"reason": ""},
        "collocation": {"reason": "collocation did not converge: IPOPT: Infeasible"}}}
    text = refinement_lines(refined)[0]
    assert text == ("Refinement: the re-timed motion accepted (T = 5.2000 s). The collocation "
                    "not accepted: collocation did not converge: IPOPT: Infeasible.")
    assert refinement_lines({"stage": "rpa", "T": 7.0, "stages": {},
                             "reason": "not refined: infeasible"})[0].endswith(
        "not refined: infeasible.")


def test_several_starts_are_listed_with_why_the_others_lost():
    starts = [
        {"start": "search best", "accepted": False, "T_rpa": 7.2, "T_retimed": 6.7,
         "T_collocation": 5.19, "reason": "J 5.1900 not below the accepted 5.1300"},
        {"start": "archive 1", "accepted": True, "T_rpa": 7.4, "T_retimed": 6.9,
         "T_collocation": 5.13, "reason": ""},
    ]
    lines = refinement_lines({"stage": "collocation", "T": 5.13, "stages": {}, "starts": starts})
    assert "| search best | 7.2000 | 6.7000 | 5.1900 | no: J 5.1900 not below the accepted " \
           "5.1300 |" in lines
    assert "| archive 1 | 7.4000 | 6.9000 | 5.1300 | yes |" in lines


def test_max_seconds_is_off_by_default_and_reaches_the_refinement(monkeypatch, capsys):
    import types

    import optimisers
    from experiments import cli, solution_io

    parse = cli.build_parser().parse_args
    assert parse(["solve", "p1"]).max_seconds is None
    assert parse(["reproduce"]).max_seconds is None
    assert parse(["solve", "p1", "--max-seconds", "30"]).max_seconds == 30.0
    assert parse(["reproduce", "--max-seconds", "2.5"]).max_seconds == 2.5
    seen = {}

    def fake_refine(evaluator, result, **kw):
        seen.update(kw)
        kw["report"]("start 1/1 (search best): re-timed T = 3.2 s (4 s)")
        return "refined"

    monkeypatch.setattr(optimisers, "refine", fake_refine)
    monkeypatch.setattr(solution_io, "refinement_record", lambda refined: {"r": refined})
    result = types.SimpleNamespace(feasible=True)
    out = cli._refinement(None, result, True, True, max_seconds=12.0, progress=True)
    assert out == {"r": "refined"} and seen["max_seconds"] == 12.0
    assert capsys.readouterr().err == "refine: start 1/1 (search best): re-timed T = 3.2 s (4 s)\n"
    cli._refinement(None, result, True, True)
    assert seen["max_seconds"] is None and seen["report"] is not None


def test_the_benchmark_summary_gives_the_spread_over_seeds_and_the_target():
    from experiments.bench_refine import summary

    lines = [{"problem": "p2", "seed": s, "T": T, "search_s": 10.0, "refine_s": r}
             for s, T, r in ((0, 5.130, 50.0), (1, 5.150, 70.0), (2, 5.139, 90.0))]
    row = summary(lines).splitlines()[2]
    # spread (5.150 - 5.130) / 5.130 = 0.39 % > 0.3 %; the worst seed misses 5.14; median 80 s
    assert row == "| p2 | 0, 1, 2 | 5.1300 | 5.1500 | 0.39 | no | 5.14 | no | 80 |"
    from experiments.bench_report import header

    head = header("python -m experiments.bench_refine --problems p2")
    assert "`python -m experiments.bench_refine --problems p2`" in head
    assert "- commit: " in head and "cores" in head and "- date: " in head
