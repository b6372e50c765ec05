"""Lemma B on the continuum (setagg_env.envs.braking, docs/safety.md §3): the interval
arithmetic encloses exact results, the cell enclosures contain the env's RK4 at every sampled
point, the certificate holds for both configs, and fails where the lemma is false."""

from __future__ import annotations

import dataclasses
import math
from fractions import Fraction

import numpy as np
import pytest

from setagg_env.envs import braking as br
from setagg_env.envs import safety
from setagg_env.model import dynamics as dy


def _v(sp: np.ndarray, ph: np.ndarray) -> np.ndarray:
    return np.stack([sp * np.cos(ph), sp * np.sin(ph)], -1)


def test_interval_arithmetic_encloses_exact_results() -> None:
    rng = np.random.default_rng(0)
    a = rng.uniform(-3, 3, 200) * 10.0 ** rng.integers(-8, 3, 200)
    b = rng.uniform(0.1, 3, 200) * rng.choice([-1, 1], 200)
    A, B = br.Iv(a), br.Iv(b)
    for op, iv in [
        (lambda x, y: x + y, A + B),
        (lambda x, y: x - y, A - B),
        (lambda x, y: x * y, A * B),
        (lambda x, y: x / y, A / B),
        (lambda x, y: x * x, A.sqr()),
        (lambda x, y: x * 0.3, A * 0.3),
    ]:
        for i in range(len(a)):
            exact = op(Fraction(a[i]), Fraction(b[i]))
            assert Fraction(iv.lo[i]) <= exact <= Fraction(iv.hi[i])
    r = br.Iv(np.abs(a)).sqrt()
    for i in range(len(a)):
        assert Fraction(r.lo[i]) ** 2 <= Fraction(abs(a[i])) <= Fraction(r.hi[i]) ** 2
    lo = rng.uniform(-10, 10, 500)
    hi = lo + rng.uniform(0, 0.9, 500)
    X = br.Iv(lo, hi)
    for fn, iv in [(math.sin, X.sin()), (math.cos, X.cos())]:
        for i in range(len(lo)):
            for p in np.linspace(lo[i], hi[i], 50):
                assert iv.lo[i] <= fn(p) <= iv.hi[i]
    peak = br.Iv(np.array([np.pi / 2 - 1e-3]), np.array([np.pi / 2 + 1e-3])).sin()
    assert peak.hi[0] == 1.0 and peak.lo[0] < np.sin(np.pi / 2 - 1e-3)
    with pytest.raises(ValueError, match="containing 0"):
        br.Iv(np.array([-1.0]), np.array([1.0])).inv()


@pytest.mark.parametrize("name", ["defaults", "training"])
def test_point_cells_reproduce_the_filters_rk4(name: str) -> None:
    """A cell of one point: its enclosure is the env's RK4 (``braking_lemma_slack``, the
    filter's own numpy path) to round-off."""
    cfg = br.CONFIGS[name]
    f = safety.make_safety_filter(True, model=dy.TwoLinkArm(), R=2.0, r=0.2, **cfg)
    spec = br.spec_of(f)
    rng = np.random.default_rng(1)
    qy, sp, ph = rng.uniform(0, np.pi, 500), rng.uniform(1e-3, 2.0, 500), rng.uniform(0, 7, 500)
    v = _v(sp, ph)
    pts = br.point_slack(spec, qy, v)
    ref = f.braking_lemma_slack(np.stack([np.zeros(500), qy], -1)[None], v[None])[0]
    combined = np.minimum(
        np.minimum(spec.rho(sp) * np.minimum(pts["reach"], pts["end"]), pts["speed"]),
        pts["delta"],
    )
    np.testing.assert_allclose(combined, ref, rtol=0, atol=1e-12)
    enc = br.enclose(spec, br.Iv(qy), br.Iv(sp), br.Iv(ph))
    for k in br.KEYS:
        assert (enc[k] <= pts[k] + 1e-9).all(), k
        if k != "clip":  # the clip's bound is Cauchy–Schwarz: not tight at a point
            assert (enc[k] >= pts[k] - 1e-9).all(), k


@pytest.mark.parametrize("name", ["defaults", "training"])
def test_enclosures_contain_sampled_points(name: str) -> None:
    spec = br.make_spec(**br.CONFIGS[name])
    rng = np.random.default_rng(2)
    N, M = 400, 25
    lo = np.stack([rng.uniform(0, np.pi, N), rng.uniform(0, 2, N), rng.uniform(0, 6.3, N)], 1)
    hi = lo + rng.uniform(0, 0.25, (N, 3)) * np.array([1.0, 1.0, 2.0])
    hi[:, 1] = np.minimum(hi[:, 1], spec.v_max)
    lo[:, 1] = np.minimum(lo[:, 1], hi[:, 1])
    lo[:20, 1] = 0.0  # cells at rest
    b = br.bounds(spec, np.stack([lo, hi], -1))
    t = rng.uniform(0, 1, (N, M, 3))
    t[:, 0], t[:, 1] = 0.0, 1.0  # the corners
    p = (lo[:, None] + t * (hi - lo)[:, None]).reshape(-1, 3)
    p[:, 1] = np.maximum(p[:, 1], 1e-9)
    pts = br.point_slack(spec, p[:, 0], _v(p[:, 1], p[:, 2]))
    for k in br.KEYS:
        assert (pts[k].reshape(N, M).min(1) >= b[k] - 1e-9).all(), k


def test_symmetry_and_period_of_the_slacks() -> None:
    """The cover of q_y ∈ [0, π] suffices: the slacks are even under (q, v) → (−q, −v) and
    2π-periodic in q_y."""
    spec = br.make_spec(**br.CONFIGS["defaults"])
    rng = np.random.default_rng(3)
    qy, v = rng.uniform(-np.pi, np.pi, 300), _v(rng.uniform(0, 2, 300), rng.uniform(0, 7, 300))
    a = br.point_slack(spec, qy, v)
    for other in (br.point_slack(spec, -qy, -v), br.point_slack(spec, qy + 2 * np.pi, v)):
        for k in br.KEYS:
            np.testing.assert_allclose(other[k], a[k], rtol=0, atol=1e-9)


def test_ideal_braking_is_the_docs_formula() -> None:
    """With θ2 = 0 (M constant, no Coriolis) the backup is ideal straight-line braking: the
    slack of (ii) is docs/safety.md §3's formula, and the enclosure's deviation vanishes."""
    spec = br.make_spec(**br.CONFIGS["defaults"])
    ideal = dataclasses.replace(spec, theta=(spec.theta[0], 0.0, spec.theta[2]))
    sp = np.linspace(1e-3, 2.0, 400)
    ph = np.linspace(0, 2 * np.pi, 400)
    pts = br.point_slack(ideal, np.linspace(0, 3, 400), _v(sp, ph))
    np.testing.assert_allclose(pts["end"] * spec.rho(sp), br.ideal_slack(spec, sp), atol=1e-12)
    assert (br.ideal_slack(spec, sp) > 0).all()
    enc = br.enclose(ideal, br.Iv(np.zeros(1)), br.Iv(np.array([2.0])), br.Iv(np.array([1.0])))
    assert abs(enc["end"][0] * spec.rho(2.0) - br.ideal_slack(spec, 2.0)) < 1e-12


@pytest.mark.parametrize("name", ["defaults", "training"])
def test_lemma_b_is_certified_on_the_continuum(name: str) -> None:
    """The proof: every cell of a cover of q_y ∈ [0, π] × ‖v‖ ∈ [0, v_max] × every direction
    has all slacks ≥ 0, and ≥ the margins of ``TARGETS`` (docs/safety.md §3)."""
    spec = br.make_spec(**br.CONFIGS[name])
    cert = br.certify(spec)
    assert cert.proven and len(cert.failed) == 0
    assert all(m >= 0 for m in cert.margins.values())
    cert = br.certify(spec, target=br.TARGETS[name])
    assert cert.proven, cert.failed[:3]
    for k, m in br.TARGETS[name].items():
        assert cert.margins[k] >= m
    # the cover's measure: [0, π⁺] × [0, v_max] × [0, 2π⁺] (cells disjoint up to faces)
    assert cert.cells > 0 and cert.evaluated >= cert.cells


def test_cover_is_the_whole_domain() -> None:
    spec = br.make_spec(**br.CONFIGS["training"])
    c = br.initial_cells(spec, (4, 5, 6))
    w = np.prod(c[:, :, 1] - c[:, :, 0], axis=1).sum()
    assert c[:, 0, 0].min() == 0 and c[:, 0, 1].max() > np.pi
    assert c[:, 1, 0].min() == 0 and c[:, 1, 1].max() == spec.v_max
    assert c[:, 2, 0].min() == 0 and c[:, 2, 1].max() > 2 * np.pi
    assert w == pytest.approx(np.pi * spec.v_max * 2 * np.pi, rel=1e-12)
    assert spec.A_brake * spec.dt in c[:, 1, 0]  # the backup's switch speed is a node


@pytest.mark.parametrize(
    ("config", "point"),
    [
        (br.COUNTEREXAMPLE["config"], br.COUNTEREXAMPLE["point"]),
        ({"tau_max": 20.0, "dt": 0.2, "substeps": 5, "R": 4.0}, (0.785, 2.0, np.pi)),
    ],
    ids=["brake_fraction=accel_fraction", "dt=0.2"],
)
def test_certificate_fails_where_the_lemma_is_false(config: dict, point: tuple) -> None:
    """Not vacuous: where Lemma B is false (a point where the env's RK4 of the backup breaks
    (ii)), the certificate is not proven, and the counterexample is in a cell left unproven."""
    spec = br.make_spec(**config)
    qy, sp, ph = point
    v = _v(np.array([sp]), np.array([ph]))
    assert br.point_slack(spec, [qy], v)["end"][0] < 0
    f = safety.make_safety_filter(
        {k: config[k] for k in config if k == "brake_fraction"} or True,
        model=dy.TwoLinkArm(), tau_max=config["tau_max"], dt=config["dt"],
        substeps=config["substeps"], R=config.get("R", 2.0), r=0.2,
    )  # fmt: skip
    assert f.braking_lemma_slack(np.array([[[0.0, qy]]]), v[None])[0, 0] < 0
    cert = br.certify(spec, max_rounds=5)
    assert not cert.proven and len(cert.failed) > 0
    lo, hi = cert.failed[..., 0], cert.failed[..., 1]
    inside = ((lo <= [qy, sp, ph]) & ([qy, sp, ph] <= hi)).all(1)
    assert inside.any()
