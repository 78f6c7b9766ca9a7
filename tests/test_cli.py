"""The command line, run as a user runs it (a subprocess of the installed console script)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from grasp_explorer.engine import decompose, load_model
from grasp_explorer.presets import DEFAULT_MODEL, preset_ids, preset_path
from support import run_cli as run

pytestmark = pytest.mark.slow  # the command in a subprocess, a Python start-up each


DECOMPOSITION_KEYS = {"dims", "layout", "G", "J", "K", "GKR", "A", "E", "P", "t_p", "properties", "warnings"}
#: The presets that print their basis (``paper_basis``): their Decomposition JSON has that key too.
PAPER_BASIS_PRESETS = {"bicchi_7_1_simple_gripper", "bicchi_7_2_two_joint_hand", "bicchi_7_3_three_joint_limb",
                       "bicchi_7_4_limb_and_chest"} | {f"prattichizzo_1996_case_{k}" for k in (1, 2, 3, 4)}




def test_default_run_prints_the_analysis_of_the_default_model():
    out = run()
    assert out.returncode == 0, out.stderr
    assert load_model(preset_path(DEFAULT_MODEL)).name in out.stdout
    assert "dims: t=12 q=3 h=6 e=3 p=3" in out.stdout


def test_analyze_report_names_every_entry():
    out = run("analyze", "models/bicchi_7_1_simple_gripper.json")
    assert out.returncode == 0, out.stderr
    text = out.stdout
    for needle in ("dims: t=12 q=1 h=6 e=1 p=5", "defective", "Load share t_p", "Active internal forces E",
                   "Preload internal forces P", "c1          fy", "c3          mn", "Warnings: none"):
        assert needle in text, needle


def test_analyze_json_is_the_decomposition_json():
    out = run("analyze", "bicchi_7_2_two_joint_hand", "--json")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert set(data) == DECOMPOSITION_KEYS | {"paper_basis"}
    assert set(data["dims"]) == {"t", "q", "h", "e", "p"}
    assert set(data["properties"]) == {"defective", "indeterminate", "redundant", "graspable", "hyperstatic"}
    ref = decompose(load_model(preset_path("bicchi_7_2_two_joint_hand")))
    # Another process: E's entries that are 0 in theory are rounding (~1e-17), so compare to 1e-9 of the
    # scale (E: unit columns; t_p: the largest load share), not relative to each entry.
    np.testing.assert_allclose(np.array(data["E"]), ref.E, rtol=0, atol=1e-9)  # columns are basis vectors
    assert len(data["E"]) == 12 and len(data["E"][0]) == 2
    np.testing.assert_allclose(data["t_p"], ref.t_p, rtol=0, atol=1e-9 * np.abs(ref.t_p).max())
    assert data["layout"][0] == {"contact": "c1", "component": "fx", "kind": "force"}
    extras = json.loads(run("analyze", "bicchi_7_2_two_joint_hand", "--json", "--extras").stdout)["extras"]
    assert extras["rank_G"] == 6 and len(extras["E_anchors"]) == 2


@pytest.mark.parametrize("pid", preset_ids())
def test_every_preset_json_is_finite(pid):
    data = decompose(load_model(preset_path(pid))).to_dict(extras=True)
    text = json.dumps(data, allow_nan=False)  # raises on NaN or infinity
    paper = {"paper_basis"} if pid in PAPER_BASIS_PRESETS else set()
    assert set(json.loads(text)) == DECOMPOSITION_KEYS | {"extras"} | paper


def test_command_subcommand():
    out = run("command", "bicchi_7_1_simple_gripper", "--y", "0.02", "--json")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert {"t", "dq", "du", "tau", "dq_actual", "dt", "y"} <= set(data)
    # y = 0.02 along the unit E column puts c1.fy = 0.02 sqrt(2/3); §7.1 needs Δq = -0.020015 rad
    # for c1.fy = 0.02 (the paper's y = 0.01), and Δq is linear in y.
    assert data["dq"][0] == pytest.approx(-0.020015 * math.sqrt(2 / 3), rel=1e-4)
    fwd = json.loads(run("command", "bicchi_7_1_simple_gripper", "--dq", str(data["dq"][0]), "--json").stdout)
    np.testing.assert_allclose(fwd["t"], data["t"], atol=1e-9)
    assert "Object displacement" in run("command", "bicchi_7_1_simple_gripper", "--y", "0.02").stdout


def test_models_subcommand_lists_presets():
    out = run("models")
    assert out.returncode == 0, out.stderr
    for pid in preset_ids():
        assert pid in out.stdout


def test_errors_name_the_field_and_exit_2(tmp_path):
    bad = tmp_path / "bad.json"
    m = json.loads(preset_path("bicchi_7_1_simple_gripper").read_text())
    m["contacts"][1]["link"] = "pam"
    bad.write_text(json.dumps(m))
    out = run("analyze", str(bad))
    assert out.returncode == 2
    assert "contacts[1].link: unknown link 'pam'" in out.stderr
    out = run("analyze", "no_such_preset")
    assert out.returncode == 2 and "no preset" in out.stderr
    out = run("command", "bicchi_7_1_simple_gripper", "--y", "1,2")
    assert out.returncode == 2 and "y: must have 1 entries" in out.stderr


def test_serve_help_lists_the_access_and_limit_flags():
    out = run("serve", "--help")
    assert out.returncode == 0, out.stderr
    for flag in ("--token", "--allow-host", "--allow-origin", "--header-timeout", "--body-timeout",
                 "--keep-alive-timeout", "--max-header-bytes", "--max-connections", "--deadline", "--max-heavy",
                 "--workers", "--max-response-bytes", "GRASP_EXPLORER_TOKEN"):
        assert flag in out.stdout, flag
    assert "{api:" not in out.stdout  # the API's defaults are filled in


def test_serve_refuses_a_bad_token_or_limit_before_starting():
    out = run("serve", "--token", "short")
    assert out.returncode == 2 and "--token" in out.stderr
    out = run("serve", "--body-timeout", "-1")
    assert out.returncode == 2 and "positive" in out.stderr


def test_robot_subcommand_prints_a_shipped_robot_and_names_what_is_wrong(tmp_path):
    """``grasp-explorer robot`` as a user runs it (more in tests/test_robot_intake.py, in process)."""
    out = run("robot", "robots/allegro_hand_description/urdf/allegro_right_hand.urdf")
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("allegro_hand_right: 21 links, 20 joints (16 moving, 16 actuated), root palm_link")
    assert "          link_3.0_tip  <- joint_3.0_tip (fixed)" in out.stdout  # five levels under the palm
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'/><joint name='j' type='fixed'><parent link='a'/>"
                   "<child link='b'/></joint></robot>")
    out = run("robot", str(bad))
    assert out.returncode == 2 and "joint 'j': unknown child link 'b'" in out.stderr and out.stdout == ""
