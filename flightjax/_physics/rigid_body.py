"""Rotational dynamics of a rigid body with spinning rotors (docs/model.md, section 2).

Kernel layout (:mod:`.layout`): vectors ``(3, *L)``, tensors ``(3, 3, *L)``; ``L = ()``
for one aircraft.
"""

from __future__ import annotations

import jax.numpy as jnp

from .linalg import cross, matvec

__all__ = ["angular_acceleration", "angular_momentum_w", "kinetic_energy"]


def angular_acceleration(inertia, omega_b, torque_b, h_b=None, inertia_inv=None):
    """Euler's equation with rotor momentum: ``dω/dt = I⁻¹ (τ − ω × (I ω + h))``
    (docs/model.md, equation 2.4).

    The design note prints ``I⁻¹(τ + ω × Iω)``; that sign is wrong (it conserves energy
    and ``|L|`` in body axes, but not the world-frame angular momentum).

    **Arguments:**

    - `inertia`: ``(3, 3, *L)`` kg m^2, about the CG, body axes.
    - `omega_b`: ``(3, *L)`` rad/s, body angular velocity.
    - `torque_b`: ``(3, *L)`` N m, external torque about the CG, body axes.
    - `h_b`: ``(3, *L)`` kg m^2/s, angular momentum of rotors relative to the body
      (default 0).
    - `inertia_inv`: ``(3, 3, *L)`` precomputed inverse of `inertia` (default: solve; one
      aircraft only).

    **Returns:** ``(3, *L)`` rad/s^2, body axes.
    """
    L_b = matvec(inertia, omega_b)
    if h_b is not None:
        L_b = tuple(L_b[i] + h_b[i] for i in range(3))
    wxL = cross(omega_b, L_b)
    rhs = jnp.stack([torque_b[i] - wxL[i] for i in range(3)])
    if inertia_inv is None:
        return jnp.linalg.solve(inertia, rhs)
    return jnp.stack(matvec(inertia_inv, rhs))


def angular_momentum_w(R_wb, inertia, omega_b, h_b=None):
    """World-frame angular momentum about the CG, ``R (I ω + h)``; ``(3, *L)`` kg m^2/s
    (docs/model.md, equation 2.5).

    Constant when no external torque acts: the invariant that catches the note's sign error.
    """
    L_b = matvec(inertia, omega_b)
    if h_b is not None:
        L_b = tuple(L_b[i] + h_b[i] for i in range(3))
    return jnp.stack(matvec(R_wb, L_b))


def kinetic_energy(mass, v_w, inertia, omega_b):
    """Translational plus rotational kinetic energy of the airframe, J, shape ``L``.
    (docs/model.md, equation 2.5)

    **Arguments:** `mass` ``L`` kg; `v_w` ``(3, *L)`` m/s, CG velocity; `inertia`
    ``(3, 3, *L)`` kg m^2 about the CG, body axes; `omega_b` ``(3, *L)`` rad/s.
    """
    Iw = matvec(inertia, omega_b)
    v2 = v_w[0] * v_w[0] + v_w[1] * v_w[1] + v_w[2] * v_w[2]
    return 0.5 * mass * v2 + 0.5 * (omega_b[0] * Iw[0] + omega_b[1] * Iw[1]
                                    + omega_b[2] * Iw[2])
