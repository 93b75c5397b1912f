"""`georeg resect` end to end on files: summary, JSON result, clear errors, exit status."""

import json

import numpy as np
import pytest
from correspondence_files import write_correspondences

from georeg.cli import main
from georeg.problems import aerial_problem


def _write_problem(tmp_path, prob, sigma=True):
    return write_correspondences(tmp_path, prob, sigma_px=1.0 if sigma else None)


def test_resect_writes_result_json(tmp_path, capsys):
    prob = aerial_problem(40, 0.7, view="oblique", seed=21)
    corr, cam = _write_problem(tmp_path, prob)
    out = tmp_path / "result.json"
    code = main(["resect", str(corr), "--camera", str(cam), "--seed", "1", "--out", str(out)])
    assert code == 0
    text = capsys.readouterr().out
    assert "camera centre" in text and "gross errors" in text
    res = json.loads(out.read_text())
    c = np.array([res["center"][k] for k in "xyz"])
    assert np.linalg.norm(c - prob.pose.center) < 5.0
    true_out = {f"L{i:03d}" for i in np.nonzero(~prob.inlier)[0]}
    assert set(res["outliers"]) == true_out
    assert set(res["std"]) == {"x", "y", "z", "heading", "pitch", "roll"}
    for key in (
        "heading_deg",
        "pitch_deg",
        "roll_deg",
        "omega_deg",
        "phi_deg",
        "kappa_deg",
        "trials",
        "rmse_px",
        "positions_considered",
    ):
        assert key in res
    h, p, r = prob.pose.heading_pitch_roll()
    assert abs((res["heading_deg"] - h + 180) % 360 - 180) < 0.5


@pytest.mark.parametrize(
    "content, needle",
    [
        ("id,X,Y,Z,x,y\nA,1,2,3,4\n", "line 2: expected 6 fields"),
        ("id,X,Y,Z,x,y\nA,1,2,abc,4,5\n", "line 2, field 'Z': not a number"),
        ("id,X,Y\nA,1,2\n", "line 1: header"),
        ("id,X,Y,Z,x,y,sigma_px\nA,1,2,3,4,5,-1\n", "must be > 0"),
        ("id,X,Y,Z,x,y\nA,1,2,3,4,5\nA,2,3,4,5,6\n", "duplicate id"),
    ],
)
def test_bad_correspondence_files_exit_2_with_line_and_field(tmp_path, capsys, content, needle):
    prob = aerial_problem(10, 1.0, seed=0)
    _, cam = _write_problem(tmp_path, prob)
    bad = tmp_path / "bad.csv"
    bad.write_text(content)
    code = main(["resect", str(bad), "--camera", str(cam)])
    assert code == 2
    err = capsys.readouterr().err
    assert needle in err and "bad.csv" in err and "Traceback" not in err


def test_missing_camera_and_no_consensus_exit_2_and_keep_old_output(tmp_path, capsys):
    prob = aerial_problem(30, 0.1, seed=3)  # three good landmarks: no significant consensus
    corr, cam = _write_problem(tmp_path, prob)
    out = tmp_path / "result.json"
    out.write_text("previous result")
    assert main(["resect", str(corr), "--camera", str(tmp_path / "nope.json")]) == 2
    assert "nope.json" in capsys.readouterr().err
    assert main(["resect", str(corr), "--camera", str(cam), "--out", str(out)]) == 2
    assert "no significant consensus" in capsys.readouterr().err
    assert out.read_text() == "previous result"
    assert not list(tmp_path.glob(".result.json.*"))
