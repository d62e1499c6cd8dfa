from __future__ import annotations

import pytest

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_json_output_has_curves_and_ratios(run_cli):
    result = run_cli("profile", "--n", "1", "2", "--samples", "201", "--json")
    assert result.returncode == 0, result.stderr
    doc = result.json()
    assert [c["label"] for c in doc["curves"]] == ["linear", "poly n=1", "poly n=2", "minjerk"]
    assert len(doc["time_s"]) == 201 and doc["time_s"][0] == 0.0 and doc["time_s"][-1] == 1.0
    ratios = {c["label"]: c["peak_to_mean"] for c in doc["curves"]}
    assert ratios["linear"] == 1.0
    assert ratios["poly n=1"] == pytest.approx(1.5)
    assert ratios["minjerk"] == pytest.approx(1.875)
    for curve in doc["curves"]:
        assert len(curve["position_deg"]) == len(curve["velocity_deg_s"]) == 201
        assert curve["position_deg"][0] == 0.0 and curve["position_deg"][-1] == pytest.approx(90.0)
        assert curve["peak_to_mean_sampled"] == pytest.approx(curve["peak_to_mean"], rel=2e-3)
        # The sampled velocity's peak is the closed-form peak × mean velocity (90 deg/s).
        assert max(curve["velocity_deg_s"]) == pytest.approx(90.0 * curve["peak_to_mean"], rel=2e-3)


def test_profile_selection_and_units(run_cli):
    result = run_cli("profile", "--profile", "poly", "--n", "3", "--duration", "2", "--angle", "45",
                     "--samples", "5", "--json")
    assert result.returncode == 0, result.stderr
    doc = result.json()
    (curve,) = doc["curves"]
    assert curve["label"] == "poly n=3"
    assert doc["time_s"] == [0.0, 0.5, 1.0, 1.5, 2.0]
    # s(0.5) = 3/64 - 2/512 for n = 3
    assert curve["position_deg"][2] == pytest.approx(45.0 * (3 / 64 - 2 / 512))


def test_text_table(run_cli):
    result = run_cli("profile", "--n", "2")
    assert result.returncode == 0, result.stderr
    assert "poly n=2" in result.stdout and "2.2308" in result.stdout and "1.8750" in result.stdout


def test_plot_written_as_png(run_cli, tmp_path):
    out = tmp_path / "fig12.png"
    result = run_cli("profile", "--n", "1", "2", "3", "--plot", str(out), "--json")
    assert result.returncode == 0, result.stderr
    data = out.read_bytes()
    assert data.startswith(PNG_MAGIC)
    assert data[12:16] == b"IHDR"
    width, height = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    assert width > 300 and height > 300
    assert result.json()["plot"] == str(out)


@pytest.mark.parametrize("args, says", [
    (("--n", "0"), "--n must be integers >= 1, got 0"),
    (("--samples", "2"), "--samples must be at least 3, got 2"),
    (("--plot", "/nonexistent-dir/x.png"), "cannot write /nonexistent-dir/x.png"),
])
def test_bad_input_is_one_line_error(run_cli, args, says):
    result = run_cli("profile", *args)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("prehension profile: error:") and says in lines[0]


def test_argparse_rejects_non_integer_n(run_cli):
    result = run_cli("profile", "--n", "1.5")
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "argument --n: invalid int value: '1.5'" in result.stderr
