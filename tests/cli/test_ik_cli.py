import numpy as np
import pytest

from prehension.kinematics.fk import hand_center_pose
from prehension.kinematics.model import build_model


def test_ik_json_reaches_target_and_reports_dofs(run_cli):
    result = run_cli("ik", "--side", "right", "--position", "0.45", "-0.2", "1.1", "--rpy", "-90", "0", "0", "--json")
    assert result.returncode == 0, result.stderr
    data = result.json()
    assert data["success"] and data["reason"] == "converged"
    assert len(data["dofs_deg"]) == 11
    # check the answer with our own FK of the printed DOF values
    model = build_model()
    q = model.posture_from(data["dofs_deg"])
    T = hand_center_pose(model, q, "right")
    np.testing.assert_allclose(T[:3, 3], [0.45, -0.2, 1.1], atol=1e-3)
    np.testing.assert_allclose(T, np.array(data["hand_center"]["matrix"]), atol=1e-9)


def test_ik_quat_equals_rpy(run_cli):
    a = run_cli("ik", "--position", "0.45", "-0.2", "1.1", "--rpy", "-90", "0", "0", "--json").json()
    s = np.sqrt(0.5)
    b = run_cli("ik", "--position", "0.45", "-0.2", "1.1", "--quat", str(s), str(-s), "0", "0", "--json").json()
    assert a["dofs_deg"] == pytest.approx(b["dofs_deg"], abs=1e-6)


def test_ik_unreachable_exits_1_with_result(run_cli):
    result = run_cli("ik", "--position", "3", "0", "1", "--json")
    assert result.returncode == 1
    assert result.json()["reason"] in ("unreachable", "iteration_limit")


@pytest.mark.parametrize("args, says", [
    (["--position", "1", "2"], "argument --position: expected 3 arguments"),
    (["--position", "a", "0", "0"], "argument --position: not a number: 'a'"),
    (["--side", "up", "--position", "0", "0", "1"], "argument --side: invalid choice: 'up'"),
    (["--position", "0", "0", "1", "--quat", "0", "0", "0", "0"], "quaternion must be finite and non-zero"),
    (["--position", "0", "0", "1", "--orientation-weight", "3"], "--orientation-weight must be between 0 and 1"),
])
def test_ik_bad_input(run_cli, args, says):
    result = run_cli("ik", *args)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr and "error:" in result.stderr
    assert says in result.stderr.strip().splitlines()[-1], result.stderr
