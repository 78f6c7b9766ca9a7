"""One tolerance for inside and outside a friction cone (issue 13), numbers shown as 0 below the rank
tolerance, slider ranges at round numbers, the playback controls of the Animator, the automatic
magnification (no browser: the browser tests are in test_gui_animation.py)."""

from __future__ import annotations

import contextlib
import threading
import time

import numpy as np
import pytest

from grasp_explorer.engine import decompose, load_model
from grasp_explorer.engine.contacts import CONE_RTOL, cone_tolerance, cone_violation, inside_cone, zero_small
from grasp_explorer.engine.optimize import contact_operators, friction_margins, optimize
from grasp_explorer.frontend.inputs import round_up
from grasp_explorer.frontend.session import Session
from grasp_explorer.presets import preset_ids, preset_path
from support import wait_for


def test_cone_tolerance_scales_with_the_forces():
    assert cone_tolerance(1.0) == CONE_RTOL and cone_tolerance(1e3) == pytest.approx(1e3 * CONE_RTOL)
    # A force on the cone's surface up to rounding is inside, whatever the unit of force.
    for scale in (1e-6, 1.0, 1e6):
        fn, mu = 1.0 * scale, 0.5
        assert inside_cone(fn, mu * fn * (1 + 4e-15), 0.0, mu, None, scale)
        assert not inside_cone(fn, mu * fn * 1.01, 0.0, mu, None, scale)
        assert not inside_cone(-fn, 0.0, 0.0, mu, None, scale)  # pulling
    assert cone_violation(1.0, 0.0, 0.3, 0.5, 0.2) == pytest.approx(0.1)  # torsion beyond mu_t f_n


def test_a_margin_of_minus_2e15_is_inside_with_margin_0():
    s = load_model(preset_path("bicchi_7_1_simple_gripper"))
    ops = contact_operators(s)
    i = 1
    n, u = ops.normals[i], ops.tangents[i, 0]
    mu = ops.mu[i]
    f = n + mu * (1 + 1e-14) * u  # just outside the surface by rounding
    t, *_ = np.linalg.lstsq(ops.force[i], f, rcond=None)
    m = friction_margins(ops, t)[i]
    assert m["inside"] and m["margin"] == 0.0


def test_zero_small():
    assert zero_small(-1.97e-16, 1.0) == 0.0 and zero_small(1e-6, 1.0) == 1e-6
    assert zero_small(1e-12, 1e-3) == 0.0 and zero_small(1e-12, 1e-6) == 1e-12


@pytest.mark.parametrize("pid", preset_ids())
def test_table_cones_and_optimiser_agree_on_a_feasible_optimum(pid):
    s = load_model(preset_path(pid))
    dec = decompose(s)
    if dec.E.shape[1] == 0:
        pytest.skip("no active internal force")
    for objective in ("torque", "min_squeeze", "max_margin"):
        for cone in ("pyramid", "exact"):
            r = optimize(s, dec, objective=objective, cone=cone)
            rows = Session.from_preset(pid).contact_rows(r.t)  # the table and the cones' colours
            if r.feasible:
                assert all(row.inside for row in rows), (objective, cone, [(x.name, x.margin) for x in rows])
                assert all(c["inside"] for c in r.contacts)
                assert all(row.margin >= 0 for row in rows)


@pytest.mark.parametrize("x, want", [(4.99005, 5.0), (1.0, 1.0), (1.2, 2.0), (2.1, 2.5), (0.0312, 0.05),
                                     (7.2, 10.0), (123.0, 200.0), (0.0, 1.0)])
def test_round_up(x, want):
    assert round_up(x) == want


@pytest.mark.parametrize("pid", preset_ids())
def test_slider_ranges_end_at_round_numbers(pid):
    s = Session.from_preset(pid)
    t_p = float(np.abs(s.decomposition.t_p).max(initial=0.0))
    span = round_up(max(5.0 * t_p, 1.0))
    mantissa = span / 10 ** np.floor(np.log10(span))
    assert any(np.isclose(mantissa, m) for m in (1.0, 2.0, 2.5, 5.0)), span
    assert span >= 5.0 * t_p


def _animator():
    from grasp_explorer.frontend.animation import Animator

    closed = threading.Event()
    errors = []
    a = Animator("test", threading.RLock(), contextlib.nullcontext, closed.is_set, errors.append)
    return a, closed, errors


def test_animator_loops_until_stopped_and_ends_on_its_last_frame():
    a, closed, errors = _animator()
    phases = []
    a.start(0.2, phases.append, loop=True)
    # It goes round more than once: the phase falls back to the start, and it keeps playing.
    assert wait_for(lambda: sum(b < c for c, b in zip(phases, phases[1:])) >= 2, 10), phases
    assert a.busy, "a looping animation keeps playing"
    a.stop()
    a.thread.join(2)
    assert not a.busy and phases[-1] == 1.0 and not errors


def test_animator_pause_resume_and_speed():
    a, closed, errors = _animator()
    phases = []
    a.start(1.0, phases.append)
    assert wait_for(lambda: phases and phases[-1] > 0.1, 10), phases
    a.pause()
    time.sleep(0.1)
    held = len(phases), phases[-1]
    time.sleep(0.4)
    assert a.busy and a.paused and len(phases) == held[0], "a paused animation draws no frame"
    a.resume()
    a.speed = 4.0
    a.thread.join(2)
    assert not a.busy and phases[-1] == 1.0
    # Some phase at speed 1, the rest at speed 4: the 0.4 s pause did not count.
    assert not errors


def test_a_looping_animation_stops_when_its_tab_closes():
    a, closed, errors = _animator()
    phases = []
    a.start(0.1, phases.append, loop=True)
    assert wait_for(lambda: any(b < c for c, b in zip(phases, phases[1:])), 10), phases  # it has looped
    closed.set()
    a.thread.join(2)
    assert not a.busy


def test_automatic_magnification_is_a_tenth_of_the_scene_at_most():
    from grasp_explorer.frontend.geometry import shape_mesh
    from grasp_explorer.frontend.motion import AUTO_FRACTION, DEFORMATION_FRACTION, auto_gain, displacements

    for pid in preset_ids():
        s = Session.from_preset(pid)
        if s.dims["e"] == 0:
            continue
        s.y = np.full(s.dims["e"], 0.5)
        r = s.response()
        geo = s.system.geometry
        mesh = shape_mesh(s.model.get("object"), geo.contact_positions)
        pts = np.vstack([mesh.vertices, geo.contact_positions, geo.joint_origins.reshape(-1, 3)])
        extent = float(np.linalg.norm(pts.max(0) - pts.min(0)))
        d = displacements(s.model, geo, s.spatial(r.du), r.dq_actual, mesh.vertices)
        g = auto_gain(extent, [d])
        largest, deform = g * d.largest / extent, g * d.deformation.max() / extent
        assert largest <= AUTO_FRACTION * (1 + 1e-9) and deform <= DEFORMATION_FRACTION * (1 + 1e-9)
        assert np.isclose(largest, AUTO_FRACTION) or np.isclose(deform, DEFORMATION_FRACTION), pid
