"""The session's rooms used on their own, over a decomposition and no session: y and z in a basis
(``grasp_explorer.frontend.coordinates``) and the closed loop's summary and step response
(``grasp_explorer.frontend.dynamics_summary``).  The session's methods over them: test_session.py,
test_paper_basis.py."""

from __future__ import annotations

import numpy as np
import pytest

from grasp_explorer.engine import command, decompose, load_model
from grasp_explorer.frontend import coordinates
from grasp_explorer.frontend.dynamics_summary import dynamics_summary, transient_run
from grasp_explorer.frontend.inputs import InputError
from grasp_explorer.presets import read_preset

HAND = "bicchi_7_2_two_joint_hand"  # prints the paper's E


def _decomposed(pid: str):
    return decompose(load_model(read_preset(pid)))


def test_coordinates_in_the_paper_s_basis_give_the_same_force():
    """E y = E_paper y_paper (Bicchi 1993 §7.2's printed basis), both ways."""
    dec = _decomposed(HAND)
    assert coordinates.paper_basis_usable_for(dec, "y")
    y_paper = np.array([-0.3, 0.0])
    y = coordinates.to_engine(dec, "y", "paper", y_paper)
    E_paper = np.array(read_preset(HAND)["paper_basis"]["E"], float).T
    np.testing.assert_allclose(dec.E @ y, E_paper @ y_paper, atol=1e-12)
    np.testing.assert_allclose(coordinates.from_engine(dec, "y", "paper", y), y_paper, atol=1e-12)
    assert coordinates.to_engine(dec, "y", "engine", [1.0, 2.0]).tolist() == [1.0, 2.0]


@pytest.mark.parametrize("args, line", [
    (("x", "engine", [0.0]), "kind: must be 'y' or 'z'"),
    (("y", "printed", [0.0, 0.0]), "basis: must be 'engine' or 'paper'"),
    (("y", "engine", [0.0]), "needs 2 finite numbers"),
    (("y", "engine", [np.inf, 0.0]), "needs 2 finite numbers"),
    (("y", "engine", "ab"), "not a list of numbers"),
])
def test_coordinates_that_cannot_be_given_say_why(args, line):
    with pytest.raises(InputError, match=line):
        coordinates.to_engine(_decomposed(HAND), *args)


def test_no_decomposition_has_no_coordinates():
    with pytest.raises(InputError, match="not decomposed yet — add a contact"):
        coordinates.from_engine(None, "z", "engine", [], missing="add a contact")


def test_a_transient_run_settles_on_the_quasi_static_command():
    """From the picture at y = 0 to command(y, z, w + Δw) (Bicchi eq. 26, 31; Prattichizzo & Bicchi 1996)."""
    dec = _decomposed("bicchi_7_3_three_joint_limb")
    summary = dynamics_summary(dec.system)
    rng = np.random.default_rng(3)
    y, z = rng.normal(size=dec.dims["e"]), rng.normal(size=dec.dims["p"])
    w, dw = dec.system.wrench, 0.1 * rng.normal(size=dec.system.G.shape[0])
    run = transient_run(dec, summary, y, z, w, samples=40, wrench_step=dw)
    expect = command(dec.system, dec, y, z, w + dw).t
    scale = max(np.abs(expect).max(), 1.0)
    np.testing.assert_allclose(run.quasi_static_t, expect, atol=1e-9 * scale)
    np.testing.assert_allclose(run.transient.final["t"], expect, atol=1e-8 * scale)
    np.testing.assert_allclose(run.transient.t[0], command(dec.system, dec, np.zeros_like(y), z, w).t,
                               atol=1e-9 * scale)
    np.testing.assert_array_equal(run.dq_ref, command(dec.system, dec, y, z, w).dq)
    assert run.normal_forces.shape == (40, len(read_preset("bicchi_7_3_three_joint_limb")["contacts"]))
