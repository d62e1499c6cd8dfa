import pytest


def test_grasp_json(run_cli):
    result = run_cli("grasp", "--shape", "sphere", "--radius", "0.02", "--json")
    assert result.returncode == 0, result.stderr
    data = result.json()
    assert data["decision"]["strategy"] == "tripod"
    assert data["holds"] and data["quality"]["force_closure"]
    assert data["max_penetration_m"] <= 0.0005
    assert data["hands"][0]["contacts"] and len(data["dofs_deg"]) == 68


def test_grasp_strategy_override_text(run_cli):
    result = run_cli("grasp", "--shape", "cylinder", "--radius", "0.012", "--height", "0.15", "--strategy", "pinch")
    assert result.returncode == 0, result.stderr
    assert "pinch" in result.stdout and "holds" in result.stdout


@pytest.mark.parametrize("args, says", [
    (["--shape", "sphere"], "--shape sphere needs --radius"),
    (["--shape", "sphere", "--radius", "0.02", "--strategy", "claw"], "argument --strategy: invalid choice: 'claw'"),
    (["--shape", "sphere", "--radius", "0.02", "--mu", "-1"], "argument --mu: must be > 0"),
])
def test_grasp_bad_input(run_cli, args, says):
    """Refused with a message naming the field and what is wrong with it (argparse's
    exit 2 alone would also come from an option that no longer exists)."""
    result = run_cli("grasp", *args)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert says in result.stderr.strip().splitlines()[-1], result.stderr
