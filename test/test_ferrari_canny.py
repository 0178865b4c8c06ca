"""Tests for gpnet_ros.data.ferrari_canny.

The reference values come from a closed form derived by hand (see
``test_closed_form_antipodal``) and from an independent brute-force facet
enumeration that does not use qhull (``_brute_force_score``).
"""

from itertools import combinations

import numpy as np
import pytest

from gpnet_ros.data.ferrari_canny import (
    NOT_FORCE_CLOSURE,
    ferrari_canny,
    ferrari_canny_batch,
    grasp_wrenches,
    tangent_basis,
)


def _brute_force_score(wrenches, tol=1e-9):
    """Inscribed-ball radius of conv(wrenches) about 0 by enumerating facets.

    Every facet of a full-dimensional polytope in R^6 lies on a hyperplane
    through 6 affinely independent input points with all points on one side.
    So: for every 6-subset, take the hyperplane ``a.x + b = 0`` through it
    (null vector of ``[P | 1]``), keep it if it is well defined and supporting,
    orient it so the points satisfy ``a.x + b <= 0``; the origin is strictly
    inside iff ``b < 0`` for all of them, and the radius is ``min(-b / |a|)``.
    No supporting hyperplane (points span < 6 dims) gives -1.
    """
    W = np.asarray(wrenches, float)
    subsets = np.array(list(combinations(range(len(W)), 6)))
    P = W[subsets]  # (S,6,6)
    A = np.concatenate([P, np.ones(P.shape[:2] + (1,))], axis=2)  # (S,6,7)
    _, sv, vt = np.linalg.svd(A)
    well_defined = sv[:, -1] > 1e-9 * sv[:, 0]  # rank 6: unique null direction
    h = vt[:, -1, :]  # (S,7)
    a, b = h[:, :6], h[:, 6]
    norm = np.linalg.norm(a, axis=1)
    well_defined &= norm > 1e-12
    a, b, norm = a[well_defined], b[well_defined], norm[well_defined]
    a, b = a / norm[:, None], b / norm
    side = W @ a.T + b  # (K, S)
    below = (side <= tol).all(axis=0)
    above = (side >= -tol).all(axis=0)
    supporting = below | above
    if not supporting.any():
        return NOT_FORCE_CLOSURE
    sign = np.where(below, 1.0, -1.0)[supporting]
    b = b[supporting] * sign  # oriented: points on the <= 0 side
    dist = -b.max()
    return dist if dist > tol else NOT_FORCE_CLOSURE


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


@pytest.mark.parametrize("gamma,L", [(0.5, 8), (0.3, 4), (1.0, 8), (2.0, 6), (0.1, 5)])
def test_closed_form_antipodal(gamma, L):
    r"""Contacts ``c1 = (-r,0,0)``, ``c2 = (r,0,0)``, com 0, outward normals
    ``-x`` / ``+x`` (inward ``m1 = +x``, ``m2 = -x``), soft finger, ``c r = 1``.

    Derivation. Write ``a_j = gamma cos(2 pi j/L)``, ``b_j = gamma sin(2 pi j/L)``
    in the tangent basis ``(t1, t2)`` of each contact (which basis does not
    matter: it only rotates the polygons below). Wrenches ``[f; tau]`` with
    ``tau = c rho x f``:

    * contact 1: ``f = (1, a, b)``,  ``tau = (0, b, -a)``;
    * contact 2: ``f = (-1, a', b')``, ``tau = (0, -b', a')``;
    * torsion: ``(0,0,0, 1,0,0)`` and ``(0,0,0, -1,0,0)``.

    In the orthonormal coordinates ``fx, tx, p = (fy - tz)/sqrt2,
    s = (fz + ty)/sqrt2, q = (fy + tz)/sqrt2, t = (fz - ty)/sqrt2`` contact 1
    gives ``(1, 0, P_j, 0)`` and contact 2 ``(-1, 0, 0, Q_j)`` where ``P_j`` and
    ``Q_j`` are regular L-gons of circumradius ``R = sqrt2 gamma`` in the
    ``(p, s)`` and ``(q, t)`` planes, and torsion gives ``+-e_tx``.

    The inscribed radius is ``min_{|u|=1} h(u)`` with the support function
    ``h(u) = max_w u.w``. Split ``u = (alpha, beta, x, y)`` (``x`` in the
    (p,s) plane, ``y`` in the (q,t) plane):
    ``h = max(alpha + R h_P(x), -alpha + R h_Q(y), |beta|)`` where the unit
    L-gon's support is at least ``k |x|``, ``k = cos(pi/L)``, with equality
    towards an edge midpoint; so minimise
    ``max(alpha + m X, -alpha + m Y, |beta|)``, ``m = R k``, ``X, Y >= 0``.
    For the first two terms on the sphere ``alpha^2 + X^2 + Y^2 = S`` the
    minimum is where they are equal, ``alpha = m (Y - X)/2``, value
    ``m (X + Y)/2``; with ``s = X + Y``, ``d = Y - X`` the constraint is
    ``s^2 = 2S - d^2 (1 + m^2/2)`` so ``s`` is smallest at ``|d| = s``
    (``X = 0``): ``s = 2 sqrt(S) / sqrt(4 + m^2)``, value
    ``v sqrt(S)``, ``v = m / sqrt(4 + m^2)``. Balancing with ``|beta|``:
    ``v^2 (1 - beta^2) = beta^2`` gives ``v / sqrt(1 + v^2)``, i.e.

        score = m / sqrt(4 + 2 m^2) = gamma k / sqrt(2 (1 + gamma^2 k^2)).

    (gamma -> inf gives 1/sqrt2, the inradius of the diamond conv(+-e_fx,
    +-e_tx), as it must.) Also checked against the brute-force enumeration.
    """
    r = 0.037
    contacts = np.array([[-r, 0.0, 0.0], [r, 0.0, 0.0]])
    normals = np.array([[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    k = np.cos(np.pi / L)
    expected = gamma * k / np.sqrt(2.0 * (1.0 + gamma**2 * k**2))
    got = ferrari_canny(contacts, normals, np.zeros(3), gamma, num_facets=L)
    assert got == pytest.approx(expected, abs=1e-9)
    # explicit c with c r = 1 gives the same
    got_c = ferrari_canny(contacts, normals, np.zeros(3), gamma, num_facets=L, torque_scale=1.0 / r)
    assert got_c == pytest.approx(expected, abs=1e-9)
    if L <= 6:  # keep the 6-subset enumeration small
        w = grasp_wrenches(contacts[:1], contacts[1:], normals[:1], normals[1:], np.zeros(3), gamma, L)[0]
        assert _brute_force_score(w) == pytest.approx(expected, abs=1e-9)


def test_closed_form_l8_brute_force():
    """The paper's L = 8 (18 wrenches, 18564 subsets) against the enumeration."""
    contacts = np.array([[-0.05, 0.0, 0.0], [0.05, 0.0, 0.0]])
    normals = np.array([[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    w = grasp_wrenches(contacts[:1], contacts[1:], normals[:1], normals[1:], np.zeros(3), 0.5, 8)[0]
    assert w.shape == (18, 6)
    assert ferrari_canny(contacts, normals, np.zeros(3), 0.5) == pytest.approx(_brute_force_score(w), abs=1e-9)


def _random_grasps(n, seed, spread):
    """Roughly opposed contacts with normals perturbed by up to ``spread``."""
    rng = np.random.default_rng(seed)
    axis = _unit(rng.normal(size=(n, 3)))
    c1 = -axis * rng.uniform(0.5, 1.5, (n, 1)) + 0.2 * rng.normal(size=(n, 3))
    c2 = axis * rng.uniform(0.5, 1.5, (n, 1)) + 0.2 * rng.normal(size=(n, 3))
    spread = spread * np.linspace(0.0, 1.0, n)[:, None]  # from opposed to far off
    n1 = _unit(-axis + spread * rng.normal(size=(n, 3)))
    n2 = _unit(axis + spread * rng.normal(size=(n, 3)))
    com = 0.1 * rng.normal(size=3)
    return c1, c2, n1, n2, com


@pytest.mark.parametrize("L,soft", [(4, True), (6, True), (5, False)])
def test_matches_brute_force_random(L, soft):
    c1, c2, n1, n2, com = _random_grasps(12, seed=L, spread=1.0)
    gamma = 0.6
    got = ferrari_canny_batch(c1, c2, n1, n2, com, gamma, num_facets=L, soft_finger=soft)
    w = grasp_wrenches(c1, c2, n1, n2, com, gamma, L, soft_finger=soft)
    ref = np.array([_brute_force_score(wi) for wi in w])
    np.testing.assert_allclose(got, ref, atol=1e-9)
    if soft:
        assert (ref > 0).any() and (ref < 0).any()  # both branches exercised
    else:
        # two point contacts cannot resist torque about the line through them
        assert (got == NOT_FORCE_CLOSURE).all()


def test_opposing_contacts_force_closure():
    # sphere of radius 0.05, contacts at the ends of a diameter
    axis = _unit([0.3, -0.5, 0.8])
    contacts = np.stack([-0.05 * axis, 0.05 * axis])
    normals = np.stack([-axis, axis])
    assert ferrari_canny(contacts, normals, np.zeros(3), 0.5) > 0
    # box 0.06 x 0.04 x 0.1: opposite x faces, line of action off the centre
    contacts = np.array([[-0.03, 0.01, 0.02], [0.03, 0.01, 0.02]])
    normals = np.array([[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    assert ferrari_canny(contacts, normals, np.zeros(3), 0.5) > 0


def test_not_opposing_is_minus_one():
    com = np.zeros(3)
    # same normal at both contacts (both push the same way)
    c = np.array([[-0.05, 0.0, 0.0], [0.05, 0.0, 0.0]])
    assert ferrari_canny(c, [[1.0, 0, 0], [1.0, 0, 0]], com, 0.5) == NOT_FORCE_CLOSURE
    # normals 90 deg apart, beyond the 26.6 deg cones
    c = np.array([[0.05, 0.0, 0.0], [0.0, 0.05, 0.0]])
    assert ferrari_canny(c, [[1.0, 0, 0], [0, 1.0, 0]], com, 0.5) == NOT_FORCE_CLOSURE
    # frictionless: wrenches span 2 dims, qhull fails, scored -1
    c = np.array([[-0.05, 0.0, 0.0], [0.05, 0.0, 0.0]])
    assert ferrari_canny(c, [[-1.0, 0, 0], [1.0, 0, 0]], com, 0.0) == NOT_FORCE_CLOSURE


def test_scale_invariance():
    c1, c2, n1, n2, com = _random_grasps(20, seed=3, spread=0.2)
    s = ferrari_canny_batch(0.05 * c1, 0.05 * c2, n1, n2, 0.05 * com, 0.5)
    s10 = ferrari_canny_batch(0.5 * c1, 0.5 * c2, n1, n2, 0.5 * com, 0.5)
    assert (s > 0).sum() >= 10
    np.testing.assert_allclose(s10, s, atol=1e-9)


def test_monotone_in_friction():
    c1, c2, n1, n2, com = _random_grasps(20, seed=4, spread=0.4)
    prev = np.full(20, -np.inf)
    for gamma in (0.1, 0.3, 0.5, 0.8, 1.2):
        s = ferrari_canny_batch(c1, c2, n1, n2, com, gamma)
        assert (s >= prev - 1e-9).all()
        prev = s
    assert (prev > 0).any()


def test_permutation_and_normal_sign_and_batch():
    c1, c2, n1, n2, com = _random_grasps(15, seed=5, spread=0.3)
    s = ferrari_canny_batch(c1, c2, n1, n2, com, 0.5)
    np.testing.assert_allclose(ferrari_canny_batch(c2, c1, n2, n1, com, 0.5), s, atol=1e-9)
    # flipping BOTH normals negates every wrench: same inscribed ball
    np.testing.assert_allclose(ferrari_canny_batch(c1, c2, -n1, -n2, com, 0.5), s, atol=1e-9)
    single = [ferrari_canny(np.stack([c1[i], c2[i]]), np.stack([n1[i], n2[i]]), com, 0.5) for i in range(15)]
    np.testing.assert_allclose(single, s, atol=0)


def test_tangent_basis_orthonormal():
    n = _unit(np.random.default_rng(0).normal(size=(50, 3)))
    n[0] = [1.0, 0, 0]
    t1, t2 = tangent_basis(n)
    for u, v in ((t1, n), (t2, n), (t1, t2)):
        np.testing.assert_allclose(np.einsum("ni,ni->n", u, v), 0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("ni,ni->n", np.cross(t1, t2), n), 1, atol=1e-12)


def test_bad_inputs():
    with pytest.raises(ValueError):
        ferrari_canny(np.zeros((3, 3)), np.zeros((3, 3)), np.zeros(3), 0.5)
    with pytest.raises(ValueError):
        ferrari_canny([[0, 0, 0], [1, 0, 0]], [[1, 0, 0], [0, 0, 0]], np.zeros(3), 0.5)
    with pytest.raises(ValueError):
        ferrari_canny([[0, 0, 0], [1, 0, 0]], [[1, 0, 0], [1, 0, 0]], np.zeros(3), -0.1)
