"""The library's calls take what the CLI and the REST API take: a preset id for ``load_model`` and
``basis="paper"`` for ``command`` (issue 24, "Library")."""

from __future__ import annotations

import numpy as np
import pytest

from grasp_explorer import ModelError, command, decompose, load_model
from grasp_explorer.engine.linalg import EPS
from grasp_explorer.engine.paper_basis import from_paper, paper_basis_usable
from grasp_explorer.presets import preset_ids, preset_path

PRESETS = preset_ids()


@pytest.mark.parametrize("preset", PRESETS)
def test_load_model_takes_a_preset_id(preset):
    by_id, by_path = load_model(preset), load_model(preset_path(preset))
    assert by_id.dims == by_path.dims
    for name in ("G", "J", "K"):
        assert np.array_equal(getattr(by_id, name), getattr(by_path, name)), name


def test_a_bare_name_that_is_no_preset_lists_the_presets():
    with pytest.raises(ModelError) as err:
        load_model("bicchi_7_2_two_joint_hand_typo")
    text = str(err.value)
    assert "no preset" in text and "bicchi_7_2_two_joint_hand" in text


def test_a_file_of_that_name_is_read_before_a_preset(tmp_path, monkeypatch):
    """A file in the working folder wins over a preset of the same name (the path is what was named)."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / PRESETS[0]).write_text("{not json", encoding="utf-8")
    with pytest.raises(ModelError, match="not valid JSON"):
        load_model(PRESETS[0])
    with pytest.raises(ModelError, match="cannot read model file"):
        load_model(f"{PRESETS[0]}.json")  # a path with a suffix is never taken for an id


PRINTED = [p for p in PRESETS if paper_basis_usable(decompose(load_model(p)), "E")]


@pytest.mark.parametrize("preset", PRINTED)
def test_command_in_the_papers_basis_is_the_command_of_its_engine_coordinates(preset):
    s = load_model(preset)
    dec = decompose(s)
    with_p = paper_basis_usable(dec, "P")
    rng = np.random.default_rng(len(preset))
    for _ in range(3):
        y_paper = rng.normal(size=dec.E.shape[1])
        z_paper = rng.normal(size=dec.P.shape[1]) if with_p else None
        in_paper = command(s, dec, y_paper, z_paper, basis="paper")
        direct = command(s, dec, from_paper(dec, "E", y_paper),
                         None if z_paper is None else from_paper(dec, "P", z_paper))
        # The same arithmetic on the same numbers: equal up to the rounding of the conversion.
        scale = max(float(np.abs(direct.t).max()), float(np.abs(direct.dq).max(initial=0.0)), 1.0)
        tol = 1e3 * EPS * scale
        assert np.abs(in_paper.t - direct.t).max() <= tol
        assert np.abs(in_paper.dq - direct.dq).max(initial=0.0) <= tol
        back = np.asarray(in_paper.in_paper_basis.y)
        assert np.abs(back - y_paper).max() <= 1e3 * EPS * np.linalg.cond(dec.paper_basis.E.from_paper) \
            * np.abs(y_paper).max()


def test_command_in_the_papers_basis_without_one_names_basis():
    s = load_model("two_arm_hug")
    dec = decompose(s)
    with pytest.raises(ModelError) as err:
        command(s, dec, np.zeros(dec.E.shape[1]), basis="paper")
    assert err.value.errors[0]["loc"] == ("basis",)


def test_an_unknown_basis_is_refused_by_name():
    s = load_model("bicchi_7_1_simple_gripper")
    dec = decompose(s)
    with pytest.raises(ModelError) as err:
        command(s, dec, [0.0], basis="printed")
    assert err.value.errors[0]["loc"] == ("basis",) and "'printed'" in str(err.value)
