"""Optional plots (needs matplotlib: ``pip install flightjax[plot]``)."""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from .. import _validation as val
from .._analysis.sweep import Polar

__all__ = ["plot_polars"]


def _matplotlib_figure():
    try:
        from matplotlib.figure import Figure
    except ImportError as e:
        raise ImportError(
            "flightjax.plot_polars needs matplotlib; install it with "
            "`pip install 'flightjax[plot]'`"
        ) from e
    return Figure


def plot_polars(
    polars: Polar | Sequence[Polar],
    path: str | os.PathLike,
    *,
    labels: Sequence[str] | None = None,
    title: str | None = None,
) -> str:
    """Draw CL, CD and Cm against alpha, and the drag polar CL(CD), to an image file.

    **Arguments:**

    - `polars`: a `Polar` (any batch shape: every curve of its batch is drawn, as a
      family) or a sequence of them. A polar with a sideslip grid contributes one curve
      per sideslip angle.
    - `path`: output file; the format follows the suffix (``.png``, ``.pdf``, ``.svg``).
    - `labels`: one legend label per curve (after flattening), or None for no legend.
    - `title`: figure title.

    **Returns:** `path` as a string. Uses matplotlib's object API (no pyplot, no global
    state, no display needed).
    """
    Figure = _matplotlib_figure()
    polars = [polars] if isinstance(polars, Polar) else list(polars)
    curves = []  # (alpha_deg, CL, CD, Cm) per curve
    for p in polars:
        a = np.rad2deg(np.asarray(p.alpha))
        cl, cd, cm = (np.asarray(x).reshape(-1, a.size) for x in (p.CL, p.CD, p.Cm))
        curves += [(a, cl[i], cd[i], cm[i]) for i in range(cl.shape[0])]
    if labels is not None and len(labels) != len(curves):
        raise val.InputError(f"labels: expected {len(curves)} labels, got {len(labels)}")
    fig = Figure(figsize=(10, 7), layout="constrained")
    axes = fig.subplots(2, 2)
    many = len(curves) > 12
    style = {"lw": 0.6, "alpha": 0.5} if many else {"lw": 1.2}
    for k, (a, cl, cd, cm) in enumerate(curves):
        label = None if labels is None else labels[k]
        axes[0, 0].plot(a, cl, label=label, **style)
        axes[0, 1].plot(a, cd, **style)
        axes[1, 0].plot(a, cm, **style)
        axes[1, 1].plot(cd, cl, **style)
    names = [("alpha (deg)", "CL"), ("alpha (deg)", "CD"), ("alpha (deg)", "Cm"), ("CD", "CL")]
    for ax, (xl, yl) in zip(axes.flat, names, strict=True):
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
        ax.grid(True, alpha=0.3)
    if labels is not None:
        axes[0, 0].legend(fontsize="small")
    if title:
        fig.suptitle(title)
    fig.savefig(os.fspath(path))
    return os.fspath(path)
