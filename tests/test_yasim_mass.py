"""YASim's mass model and flightjax's equivalent point masses (docs/yasim.md, section 8)."""

import numpy as np
import pytest

import flightjax as fj
import flightjax.yasim as fy
from tests.yasim_helpers import AIRCRAFT, SYNTHETIC, load, load_text, needs_corpus

LBS2KG = fy._schema.LBS2KG
C = np.array([1.0, -1.0, -1.0])


def _J(r):
    return (r @ r) * np.eye(3) - np.outer(r, r)


def _check_equivalent(mm, which="yasim"):
    masses, pos = mm.point_masses(which)
    masses, pos = np.asarray(masses), np.asarray(pos)
    assert masses.shape == (6,) and np.all(masses > 0)
    mp = fj.mass_properties(masses, pos)
    tensor = np.asarray(mm.inertia if which == "yasim" else mm.inertia_true)
    M = float(mm.total)
    assert abs(float(mp.mass) - M) <= 1e-12 * M
    np.testing.assert_allclose(np.asarray(mp.cg_b), np.asarray(mm.cg) * C, rtol=0,
                               atol=1e-12 * (1 + np.abs(np.asarray(mm.cg)).max()))
    np.testing.assert_allclose(np.asarray(mp.inertia_b), tensor * np.outer(C, C), rtol=0,
                               atol=1e-10 * np.abs(tensor).max())
    fj.Aircraft.from_masses(masses, pos)  # flightjax accepts them (positive, non-singular)


#: (aircraft, configuration, tensor) whose tensor no positive masses can have: negative
#: ballast breaks the triangle inequality of the principal moments (tr(I)/2 - I, the
#: second-moment matrix of positive masses, would need a negative eigenvalue).
NOT_REPRESENTABLE = {
    ("Aerostar-700__aerostar-yasim", "approach", "yasim"),
    ("Aerostar-700__aerostar-yasim", "cruise", "yasim"),
    ("Aerostar-700__aerostar-yasim", "empty", "yasim"),
    ("Aerostar-700__aerostar-yasim", "empty", "true"),
    ("J3Cub__Cub_FDM", "empty", "yasim"), ("J3Cub__Cub_FDM", "empty", "true"),
    *(("mosquito__mosquito-yasim", c, t) for c in ("approach", "cruise", "empty")
      for t in ("yasim", "true")),
}


@needs_corpus
@pytest.mark.parametrize("path", AIRCRAFT, ids=lambda p: p.stem)
def test_equivalent_point_masses_reproduce_mass_cg_and_inertia(path):
    model = load(path)
    for configuration in ("approach", "cruise", "empty"):
        mm = model.mass(configuration)
        for which in ("yasim", "true"):
            tensor = np.asarray(mm.inertia if which == "yasim" else mm.inertia_true)
            second = np.trace(tensor) / 2 * np.eye(3) - tensor
            representable = np.linalg.eigvalsh(second)[0] > 0
            assert representable == ((path.stem, configuration, which)
                                     not in NOT_REPRESENTABLE)
            if representable:
                _check_equivalent(mm, which)
                continue
            with pytest.raises(fj.InputError, match="no positive point masses"):
                mm.point_masses(which)
            # the nearest representable tensor: mass and CG exact, the tensor within 1.5 %
            masses, pos = mm.point_masses(which, floor=1e-3)
            mp = fj.mass_properties(np.asarray(masses), np.asarray(pos))
            assert float(mp.mass) == pytest.approx(float(mm.total), rel=1e-12)
            np.testing.assert_allclose(np.asarray(mp.cg_b), np.asarray(mm.cg) * C, atol=1e-12)
            err = np.abs(np.asarray(mp.inertia_b) - tensor * np.outer(C, C)).max()
            assert err <= 0.015 * np.abs(tensor).max()


def test_yasim_inertia_is_the_true_one_without_the_static_parallel_axis_term():
    mm = load_text(SYNTHETIC).mass("cruise")
    m, p = np.asarray(mm.masses), np.asarray(mm.positions)
    st = np.array(mm.static)
    cg = np.asarray(mm.cg)
    cs = m[st] @ p[st] / m[st].sum()
    np.testing.assert_allclose(np.asarray(mm.inertia_true) - np.asarray(mm.inertia),
                               m[st].sum() * _J(cs - cg), rtol=1e-10, atol=1e-9)
    assert np.abs(cs - cg).max() > 1e-2  # the fuel and payload move the CG: it matters


def test_configurations_fuel_payload_and_the_empty_mass():
    model = load_text(SYNTHETIC)
    st = model.structure
    empty_kg = 2200 * LBS2KG
    fuel = {"approach": 0.3, "cruise": 0.6, "empty": 0.0}
    weights = {"approach": [180 * LBS2KG, 0.0], "cruise": [150 * LBS2KG, 40.0],
               "empty": [0.0, 0.0]}
    capacity = np.array([250 * LBS2KG, 110.0])
    for cfg in ("approach", "cruise", "empty"):
        mm = model.mass(cfg)
        kinds = np.array(mm.kinds)
        m = np.asarray(mm.masses)
        np.testing.assert_allclose(m[kinds == "tank"], capacity * fuel[cfg], rtol=1e-15)
        np.testing.assert_allclose(m[kinds == "weight"], weights[cfg], rtol=1e-15)
        # surfaces + ballast + engines = the empty mass
        fixed = np.isin(kinds, ["surface", "ballast", "thruster"])
        assert m[fixed].sum() == pytest.approx(empty_kg, rel=1e-13)
        assert float(mm.total) == pytest.approx(empty_kg + (capacity * fuel[cfg]).sum()
                                                + sum(weights[cfg]), rel=1e-13)
    # the ballast is kept as given (negative), the thruster row of <thruster> is 0 kg
    mm = model.mass()
    m = np.asarray(mm.masses)
    assert m[0] == pytest.approx(-60 * LBS2KG, rel=1e-15) and m[3] == 25.0
    assert [o for o, k in zip(mm.owners, mm.kinds, strict=True) if k == "thruster"] == [
        "propeller[0]", "thruster[0]"]
    assert m[np.array(mm.kinds) == "thruster"][1] == 0.0
    assert st.mass_rows[:4] == (("ballast", 0), ("weight", 0), ("weight", 1), ("ballast", 1))


def test_repeated_solve_weight_keeps_the_last():
    text = SYNTHETIC.replace('<solve-weight idx="0" weight="150"/>',
                             '<solve-weight idx="0" weight="150"/>'
                             '<solve-weight idx="0" weight="77"/>')
    mm = load_text(text).mass("cruise")
    w = np.asarray(mm.masses)[np.array(mm.kinds) == "weight"]
    assert w[0] == pytest.approx(77 * LBS2KG, rel=1e-15)


def test_heavy_negative_ballast():
    """Ballast heavier (negatively) than the engines makes every surface heavier; the
    equivalent masses stay positive and exact."""
    text = SYNTHETIC.replace('mass="-60"', 'mass="-900"')
    model = load_text(text)
    mm = model.mass()
    m = np.asarray(mm.masses)
    surf = np.array(mm.kinds) == "surface"
    base = np.asarray(load_text(SYNTHETIC).mass().masses)[surf]
    assert np.all(m[surf] > base)
    _check_equivalent(mm)


def test_surfaces_lighter_than_the_ballast_go_negative_and_infeasible_tensors_are_refused():
    text = SYNTHETIC.replace('mass="-60"', 'mass="4000"')  # ballast heavier than the aircraft
    mm = load_text(text).mass()
    m = np.asarray(mm.masses)
    assert np.all(m[np.array(mm.kinds) == "surface"] < 0)
    with pytest.raises(fj.InputError, match="total mass must be > 0|no positive point masses"):
        fy.equivalent_point_masses(mm.total, mm.cg, np.diag([1.0, 1.0, 5.0]))
    with pytest.raises(fj.InputError, match="total mass must be > 0"):
        fy.equivalent_point_masses(-1.0, np.zeros(3), np.eye(3))


def test_mass_rescaling_uses_w_to_the_1_5():
    model = load_text(SYNTHETIC)
    seg = fy._geometry.aero_segments(model.structure, model.numbers)
    mm = model.mass()
    w = np.asarray(seg.weight)
    m = np.asarray(mm.masses)[np.array(mm.kinds) == "surface"]
    np.testing.assert_allclose(m / m.sum(), w ** 1.5 / (w ** 1.5).sum(), rtol=1e-12)
