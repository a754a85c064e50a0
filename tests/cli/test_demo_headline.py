"""scripts/demo.py: the headline of an evaluation (the figures of metrics.json, a model that matched nothing) and a
failing step."""
import sys

import numpy as np
import pytest

from centerloc3d.metrics.report import evaluate, write_report


def _metrics(tmp_path, detections):
    truth = {"cls": [0], "boxes3d": [[0.0, 30.0, 0.75, 4.4, 1.8, 1.5, 0.0]], "boxes2d": [[900.0, 500.0, 120.0, 90.0]]}
    result = evaluate([detections], [truth], {"s": (60.0, 20.0)}, ["s"])  # the region (D_ry, D_rx), m
    out = tmp_path / str(len(detections["cls"]))
    write_report(result, out)  # as `centerloc3d eval` writes it (no match: P_loc null)
    return out / "metrics.json"


def test_the_headline_prints_the_localisation_of_a_match_and_says_when_nothing_matched(tmp_path, script, capsys):
    demo = script("demo")
    exact = {"cls": [0], "scores": [0.9], "boxes3d": [[0.0, 30.0, 0.75, 4.4, 1.8, 1.5, 0.0]],
             "boxes2d": [[900.0, 500.0, 120.0, 90.0]]}
    m = demo.headline("exact", _metrics(tmp_path, exact))
    out = capsys.readouterr().out
    assert m["P_loc"] == 1.0 and "P_loc     1.0000  (E_loc 0.000 m)" in out
    nothing = {"cls": np.zeros(0), "scores": np.zeros(0), "boxes3d": np.zeros((0, 7)), "boxes2d": np.zeros((0, 4))}
    m = demo.headline("nothing", _metrics(tmp_path, nothing))
    out = capsys.readouterr().out
    assert m["P_loc"] is None and "P_loc, P_dim: no detection matched a vehicle" in out and "AP3D@0.5  0.000" in out


def test_a_failing_step_stops_the_demo_naming_the_command_and_its_status(script, capsys):
    demo = script("demo")
    demo.sh(sys.executable, "-c", "pass")  # a step that succeeds returns
    with pytest.raises(SystemExit) as stop:
        demo.sh(sys.executable, "-c", "import sys; sys.exit(3)")
    assert "exit status 3" in str(stop.value) and "sys.exit(3)" in str(stop.value)
    assert "$ " in capsys.readouterr().out  # each step's command is printed before it runs


def test_the_eval_headline_gives_the_localisation_or_says_nothing_matched(tmp_path):
    from centerloc3d.engine.evaluate import headline

    truth = {"cls": [0], "boxes3d": [[0.0, 30.0, 0.75, 4.4, 1.8, 1.5, 0.0]], "boxes2d": [[900.0, 500.0, 120.0, 90.0]]}
    exact = {"cls": [0], "scores": [0.9], "boxes3d": truth["boxes3d"], "boxes2d": truth["boxes2d"]}
    nothing = {"cls": np.zeros(0), "scores": np.zeros(0), "boxes3d": np.zeros((0, 7)), "boxes2d": np.zeros((0, 4))}
    line = headline(evaluate([exact], [truth], {"s": (60.0, 20.0)}, ["s"]))
    assert "P_loc 1.0000, P_dim 1.0000, E_loc 0.000 m" in line
    line = headline(evaluate([nothing], [truth], {"s": (60.0, 20.0)}, ["s"]))
    no_fps = line.rsplit(",", 1)[0]  # (evaluate() alone times nothing)
    assert "no detection matched a vehicle" in no_fps and "nan" not in no_fps.lower()
