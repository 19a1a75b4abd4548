"""Mass properties of a rigid body made of point masses (docs/model.md, equations 2.1-2.2)."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

from .._validation import as_array, require_positive

__all__ = ["MassProperties", "mass_properties"]


class MassProperties(eqx.Module):
    """Mass properties about the centre of gravity, in body axes (FRD).
    (docs/model.md, equations 2.1-2.2).

    - `mass`: total mass ``M``, kg, shape ``()``.
    - `cg_b`: CG position relative to the reference point, m, ``(3,)``.
    - `inertia_b`: inertia tensor about the CG, kg m^2, ``(3, 3)``, symmetric.
    - `inertia_inv_b`: its inverse, 1/(kg m^2), ``(3, 3)`` (inf/NaN if the tensor is
      singular, e.g. all masses on one line; :class:`flightjax.Aircraft` rejects those).
    """

    mass: jnp.ndarray
    cg_b: jnp.ndarray
    inertia_b: jnp.ndarray
    inertia_inv_b: jnp.ndarray


def _mass_properties(masses, positions_b, inertia_offset_b=None) -> MassProperties:
    M = jnp.sum(masses)
    cg_b = masses @ positions_b / M
    r = positions_b - cg_b
    r2 = jnp.sum(r * r, axis=-1)
    eye = jnp.eye(3, dtype=r.dtype)
    per_mass = r2[:, None, None] * eye - r[:, :, None] * r[:, None, :]
    inertia = jnp.einsum("i,ijk->jk", masses, per_mass)
    if inertia_offset_b is not None:  # (2.2a): a tensor beyond the point masses'
        inertia = inertia + inertia_offset_b
    inertia = 0.5 * (inertia + inertia.T)
    return MassProperties(M, cg_b, inertia, jnp.linalg.inv(inertia))


def mass_properties(masses, positions_b) -> MassProperties:
    """Total mass, CG and inertia tensor about the CG of point masses.

    ``I = sum_i m_i (|r_i|^2 1 - r_i r_i^T)`` with ``r_i = p_i - c`` (docs/model.md,
    equation 2.2).

    **Arguments:**

    - `masses`: ``(N,)`` kg, each > 0.
    - `positions_b`: ``(N, 3)`` m, body axes (FRD), from the aircraft's reference point.

    **Returns:** :class:`MassProperties`. Differentiable in both arguments. Concrete inputs
    are validated (positive masses, finite positions, matching shapes) and raise
    :class:`flightjax.InputError` naming the field.
    """
    masses = as_array("masses", masses, (None,))
    positions_b = as_array("positions_b", positions_b, (masses.shape[0], 3))
    require_positive("masses", masses)
    return _mass_properties(masses, positions_b)
