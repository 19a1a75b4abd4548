import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

import flightjax as fj

# ICAO standard atmosphere, tabulated against geopotential altitude (m):
# (T K, p Pa, rho kg/m^3)
GEOPOTENTIAL_TABLE = {
    0.0: (288.15, 101325.0, 1.2250),
    1000.0: (281.65, 89874.6, 1.11164),
    5000.0: (255.65, 54019.9, 0.736116),
    11000.0: (216.65, 22632.1, 0.363918),
    20000.0: (216.65, 5474.89, 0.0880349),
}
# U.S. Standard Atmosphere 1976, tabulated against geometric altitude (m).
GEOMETRIC_TABLE = {
    0.0: (288.150, 101325.0, 1.2250),
    1000.0: (281.651, 89876.0, 1.1117),
    5000.0: (255.676, 54048.0, 0.73643),
    11000.0: (216.774, 22700.0, 0.36480),
    20000.0: (216.650, 5529.3, 0.088910),
}


@pytest.mark.parametrize("geopotential,table", [(True, GEOPOTENTIAL_TABLE),
                                                (False, GEOMETRIC_TABLE)])
def test_tabulated_values(geopotential, table):
    for h, (T, p, rho) in table.items():
        a = fj.isa(h, geopotential=geopotential)
        assert float(a.temperature) == pytest.approx(T, rel=1e-3)
        assert float(a.pressure) == pytest.approx(p, rel=1e-3)
        assert float(a.density) == pytest.approx(rho, rel=1e-3)
    # And the tighter figure of docs/model.md (5.3) at 11 km geopotential.
    a = fj.isa(11000.0, geopotential=True)
    assert float(a.pressure) == pytest.approx(22632.06, rel=1e-5)


def test_continuity_at_layer_boundaries_and_finite_gradients():
    for hb in [11000.0, 20000.0, 32000.0, 47000.0]:
        lo = fj.isa(hb - 1e-6, geopotential=True)
        hi = fj.isa(hb + 1e-6, geopotential=True)
        assert float(lo.pressure) == pytest.approx(float(hi.pressure), rel=1e-9)
        assert float(lo.temperature) == pytest.approx(float(hi.temperature), rel=1e-9)
        g = jax.grad(lambda h: fj.isa(h).density)(hb)
        assert np.isfinite(g)
    hs = jnp.linspace(-500.0, 30000.0, 1001)
    g = jax.vmap(jax.grad(lambda h: fj.isa(h).density))(hs)
    assert np.all(np.isfinite(g)) and np.all(g < 0)


def test_grads_and_shapes():
    check_grads(lambda h: fj.isa(h).density, (3000.0,), order=2, modes=("fwd", "rev"))
    check_grads(lambda h: fj.isa(h).pressure, (15000.0,), order=2, modes=("fwd", "rev"))
    out = fj.isa(jnp.zeros((2, 3)))
    assert out.density.shape == (2, 3)
    # Default dtype follows the x64 flag (tests run in float64).
    assert out.density.dtype == jnp.float64
    assert float(fj.isa(0.0).speed_of_sound) == pytest.approx(340.294, rel=1e-5)
