"""The robot presets' numbers, and their lessons saying the same ones.

Each preset's dimensions (d, t, q, h, e, p) are asserted, e and p also against an independent count
(``p = dim(ker G ∩ ker Jᵀ)`` by scipy's null space, ``e = h - p``), and the lesson must state the same
``e = N`` and ``p = N`` (so lesson and engine cannot drift apart).  A lesson still a placeholder
(``LESSON1``...) skips the text check until the lesson is written.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import null_space

from grasp_explorer.engine import decompose, load_model

MODELS = Path(__file__).resolve().parents[1] / "models"

#: (d, t, q, h, e, p) at the preset's configuration.
DIMS = {
    # 4 hard fingertips (t = 12), 16 joints: every internal force is active, none a preload.
    "allegro_fingertip_sphere": (6, 12, 16, 6, 6, 0),
    # 12 hard phalanx contacts and a soft palm contact on the fixed palm (t = 40): far more internal
    # forces (h = 34) than the 16 joints can command, 18 of them preloads.
    "allegro_power_cylinder": (6, 40, 16, 34, 16, 18),
    # chest (2 soft, on the fixed torso), forearms (hard), hands (soft): t = 22, the 16 arm joints.
    "human_hug_box": (6, 22, 16, 16, 13, 3),
}
PLACEHOLDER = re.compile(r"^\s*LESSON\d+\s*$")


def document(preset: str) -> dict:
    return json.loads((MODELS / f"{preset}.json").read_text(encoding="utf-8"))


@pytest.mark.parametrize("preset", sorted(DIMS))
def test_the_preset_has_its_dimensions(preset):
    system = load_model(document(preset))
    dec = decompose(system)
    d, t, q, h, e, p = DIMS[preset]
    assert system.dims == (d, t, q)
    assert (dec.dims["h"], dec.dims["e"], dec.dims["p"]) == (h, e, p)
    assert not [w for w in system.warnings if "limits" in w], system.warnings  # posed within the joint limits


@pytest.mark.parametrize("preset", sorted(DIMS))
def test_e_and_p_by_an_independent_count(preset):
    s = load_model(document(preset))
    G, J = s.G, s.J
    sv = np.linalg.svd(G, compute_uv=False)
    rank = int(np.sum(sv > 1e-9 * sv[0]))
    h = G.shape[1] - rank
    p = null_space(np.vstack([G / np.linalg.norm(G, 2), J.T / np.linalg.norm(J, 2)]), rcond=1e-9).shape[1]
    assert (h, h - p, p) == DIMS[preset][3:]


def stated(lesson: str, name: str) -> set[int]:
    return {int(m) for m in re.findall(rf"(?<![\w.]){name}\s*=\s*(\d+)", lesson)}


@pytest.mark.parametrize("preset", sorted(DIMS))
def test_the_lesson_states_the_presets_e_and_p(preset):
    lesson = document(preset).get("lesson") or ""
    if PLACEHOLDER.match(lesson):
        pytest.skip(f"{preset}: the lesson is still a placeholder ({lesson.strip()})")
    e, p = DIMS[preset][4:]
    assert stated(lesson, "e") == {e}, f"the lesson states e = {sorted(stated(lesson, 'e'))}, the engine e = {e}"
    assert stated(lesson, "p") == {p}, f"the lesson states p = {sorted(stated(lesson, 'p'))}, the engine p = {p}"


def test_the_lesson_check_reads_what_a_lesson_says():
    assert stated("Here e = 6 and p = 0; (h = 6).", "e") == {6} and stated("p=18, so", "p") == {18}
    assert stated("the type = 3 and size = 4", "e") == set()  # 'e' inside a word is no statement
    assert PLACEHOLDER.match("LESSON2") and not PLACEHOLDER.match("LESSON2: e = 1")


def test_the_humans_torso_is_held_and_its_arms_are_the_columns():
    """§7.4 on a real body: the chest contacts sit on the held torso (welded to the pelvis, the root), so
    their rows of J are zero; the 16 columns are the two arms' joints, mirrored left and right."""
    s = load_model(document("human_hug_box"))
    body = s.robot.body
    assert body["middle_thorax"] == body["middle_abdomen"] == body["left_foot"] == "middle_pelvis"
    assert all(n.startswith(("left_", "right_")) for n in s.joint_names)
    assert sorted(n.replace("left_", "") for n in s.joint_names if n.startswith("left_")) == \
        sorted(n.replace("right_", "") for n in s.joint_names if n.startswith("right_"))
    chest = [i for i, e in enumerate(s.layout) if e["contact"].startswith("chest")]
    assert chest and not np.any(s.J[chest])
    arms = [i for i, e in enumerate(s.layout) if not e["contact"].startswith("chest")]
    assert all(np.any(s.J[i]) for i in arms)
