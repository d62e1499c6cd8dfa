import pytest


def test_model_json(run_cli):
    result = run_cli("model", "--height", "1.6", "--json")
    assert result.returncode == 0, result.stderr
    data = result.json()
    assert data["height"] == 1.6
    assert len(data["dofs"]) == 68
    names = [d["name"] for d in data["dofs"]]
    assert names[:2] == ["r_clav_abduct", "r_clav_rotate"]
    assert {"name", "parent", "rest_position"} <= set(data["joints"][0])
    assert any(s["name"] == "r_index_tip" for s in data["sensors"])
    assert any(v["name"] == "head" and v["shape"] == "sphere" for v in data["volumes"])


def test_model_text_summary(run_cli):
    result = run_cli("model")
    assert result.returncode == 0
    assert "68 DOFs" in result.stdout


@pytest.mark.parametrize("args, says", [
    (["--height", "-1"], "argument --height: must be > 0"),
    (["--height", "abc"], "argument --height: not a number: 'abc'"),
    (["--height", "nan"], "argument --height: must be finite"),
    (["--height", "7"], "height must be between 0.5 and 2.5 m, got 7.0"),
    (["--hand-length", "0.001"], "hand length must be between 4 % and 20 % of the height"),
])
def test_model_bad_input_is_one_line_error(run_cli, args, says):
    result = run_cli("model", *args)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    last = result.stderr.strip().splitlines()[-1]
    assert "error:" in last and says in last, result.stderr


def test_export_urdf(run_cli, tmp_path):
    out = tmp_path / "left.urdf"
    result = run_cli("export", "urdf", "--side", "left", "-o", out)
    assert result.returncode == 0, result.stderr
    text = out.read_text()
    assert "<robot" in text and 'name="l_hand_center"' in text and "\"r_" not in text


def test_export_urdf_bad_side(run_cli, tmp_path):
    result = run_cli("export", "urdf", "--side", "middle", "-o", tmp_path / "x.urdf")
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "argument --side: invalid choice: 'middle'" in result.stderr
    assert not (tmp_path / "x.urdf").exists()


def test_export_urdf_unwritable(run_cli, tmp_path):
    result = run_cli("export", "urdf", "-o", tmp_path / "no" / "such" / "dir.urdf")
    assert result.returncode == 2 and "cannot write" in result.stderr
