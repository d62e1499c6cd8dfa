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


@pytest.mark.parametrize("args", [["--height", "-1"], ["--height", "abc"], ["--height", "nan"], ["--height", "7"],
                                  ["--hand-length", "0.001"]])
def test_model_bad_input_is_one_line_error(run_cli, args):
    result = run_cli("model", *args)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert "error:" in result.stderr.strip().splitlines()[-1]


def test_export_urdf(run_cli, tmp_path):
    out = tmp_path / "left.urdf"
    result = run_cli("export", "urdf", "--side", "left", "-o", out)
    assert result.returncode == 0, result.stderr
    text = out.read_text()
    assert "<robot" in text and 'name="l_hand_center"' in text and "\"r_" not in text


def test_export_urdf_bad_side(run_cli, tmp_path):
    result = run_cli("export", "urdf", "--side", "middle", "-o", tmp_path / "x.urdf")
    assert result.returncode == 2 and "Traceback" not in result.stderr


def test_export_urdf_unwritable(run_cli, tmp_path):
    result = run_cli("export", "urdf", "-o", tmp_path / "no" / "such" / "dir.urdf")
    assert result.returncode == 2 and "cannot write" in result.stderr
