"""The block kernel of the full law (gather, branch-free vectorised law, scatter) against
the scalar per-interface kernel, on a state that exercises every branch of the law."""

from __future__ import annotations

import numpy as np
import pytest

from hpcfdem.bench.reference_kernels import interface_forces_slots
from hpcfdem.fdem.cohesive_law import law_constants
from hpcfdem.fdem.kernels_slots import LAW_BLOCK, interface_forces_blocks
from hpcfdem.fdem.scene import Cohesive, Scene
from hpcfdem.fdem.solver import prepare_mesh
from hpcfdem.fdem.state import build_state
from hpcfdem.meshing.cohesive import split_for_cohesion


@pytest.fixture(scope="module", params=["study", "mohr_coulomb"])
def loaded(repo_root, request):
    # friction on damaged faces on (the study's law has none by default): every branch
    scene = Scene(cohesive=Cohesive(law=request.param, friction=0.3))
    tm = prepare_mesh(scene, repo_root / "data" / "bench" / "sphere_320.msh")
    s = build_state(split_for_cohesion(tm), scene.material, scene.cohesive, scene.platens)
    rng = np.random.default_rng(11)
    c = scene.cohesive
    delta0 = c.sigma_n / float(np.median(s.stiff))  # the opening at initiation [m]
    delta_f = 2.0 * c.gc / c.sigma_n  # the opening at failure, mode I [m]
    edge = float(np.sqrt(np.median(s.area)))
    # per tet: openings below initiation (the fast path), in softening, beyond failure,
    # and beyond the face size (failed pairs that left their partner)
    k = np.arange(s.n_nodes) % s.n_tets
    amp = np.select([k % 10 == 0, k % 5 == 0, k % 4 == 0],
                    [2.0 * edge, 3.0 * delta_f, 400.0 * delta0], 0.3 * delta0)
    s.x += amp[:, None] * rng.standard_normal(s.x.shape)
    u = rng.random(s.dmg.shape)
    s.dmg[:] = np.where(u < 0.2, rng.random(s.dmg.shape), 0.0)
    s.dmg[u > 0.97] = 1.0
    s.slip[..., :2] = delta0 * rng.standard_normal(s.slip[..., :2].shape)
    s.slip[..., 2] = np.where(rng.random(s.dmg.shape) < 0.5, 1.0, 0.0)  # left their partner
    return scene, s


def _run(kernel, scene, s, ids):
    c = scene.cohesive
    dmg, slip, f = s.dmg.copy(), s.slip.copy(), np.zeros_like(s.x)
    frow = np.full(s.n_interfaces, -1, np.int32)  # every slot plain
    out = kernel(s.x, s.iface, ids, s.area, s.stiff, s.frame_w, law_constants(c), dmg, slip,
                 frow, np.zeros((1, 3, 4)), np.zeros((1, 6), bool), f, 1.0)
    return out, dmg, slip, f


@pytest.mark.parametrize("subset", ["all", "odd"])
def test_blocks_equal_the_scalar_kernel_to_round_off(loaded, subset):
    scene, s = loaded
    ids = np.arange(s.n_interfaces)
    if subset == "odd":  # a sparse list, not a multiple of the block
        ids = ids[1::2]
    assert ids.size > LAW_BLOCK
    (e0, fr0, fc0, n0), d0, s0, f0 = _run(interface_forces_slots, scene, s, ids)
    (e1, fr1, fc1, n1), d1, s1, f1 = _run(interface_forces_blocks, scene, s, ids)
    # the state exercises every branch: growth, new failures, fast path, friction
    assert fr0 > 0 and n0 > 0 and fc0 > 0
    assert np.sum(d0 > s.dmg) > 10
    opening2 = np.sum((s.x[s.iface[:, 3:]] - s.x[s.iface[:, :3]]) ** 2, axis=2)
    assert np.sum((d0[ids] >= 1.0) & (opening2[ids] > 2.0 * s.area[ids, None])) > 10  # left
    np.testing.assert_allclose(f1, f0, rtol=0, atol=1e-11 * np.abs(f0).max())
    np.testing.assert_allclose(d1, d0, rtol=0, atol=1e-13)
    np.testing.assert_allclose(s1, s0, rtol=0, atol=1e-12 * np.abs(s0).max())
    assert n1 == n0
    for a, b in ((e1, e0), (fr1, fr0), (fc1, fc0)):
        assert abs(a - b) <= 1e-11 * abs(b)


def test_a_column_gives_the_same_bits_in_any_block_position(loaded):
    """The law is compiled without fastmath: an interface computed in a vector lane or in
    the scalar tail gives the same doubles (what keeps 1 rank and 2 ranks bit-identical)."""
    scene, s = loaded
    ids = np.arange(s.n_interfaces)
    _, d_all, s_all, _ = _run(interface_forces_blocks, scene, s, ids)
    for shift in (1, 3, LAW_BLOCK - 1):
        part = ids[shift:]
        _, d_p, s_p, _ = _run(interface_forces_blocks, scene, s, part)
        np.testing.assert_array_equal(d_p[part], d_all[part])
        np.testing.assert_array_equal(s_p[part], s_all[part])
