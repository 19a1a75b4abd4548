"""Fit flightjax's propeller model to the C_T / C_P tables that ship with JSBSim.

Run: ``python benchmarks/propeller_fit.py`` (writes ``docs/propeller-fit.md``; about a
minute on two cores). Options: ``--steps N`` (Adam steps), ``--out PATH``.

The tables give ``C_T = T / (rho n^2 D^4)`` and ``C_P = P / (rho n^3 D^5)`` against
``J_std = V / (n D)`` (n in rev/s). The model is dimensionally homogeneous, so it is
evaluated at ``D = 1 m``, ``n = 1 rev/s`` (``omega = 2 pi``), ``rho = 1``, ``V = J_std``: then
its thrust is ``C_T`` and ``2 pi`` times its torque is ``C_P``, and its ``J0`` and ``F0`` come
out as ``J0 / D`` and ``F0 / D^2``.

Fit: ``J0``, ``F0`` and ``eta_c`` (log, log and logit parameters), characteristic radius
fixed at ``r = 0.75 D / 2``; a second fit also frees ``r`` (log). Loss: mean squared
relative error of C_T and C_P over the operating range. Adam, all propellers at once in
one compiled, vmapped loop.

Operating range: ``J_zero`` is where the table's C_T first crosses zero (linear
interpolation); the range is ``0.1 J_zero <= J_std <= 0.9 J_zero`` (cut to where both tables
have data), sampled at 41 points by linear interpolation of the tables (what JSBSim does
between rows), keeping points with C_T > 0 and C_P > 0. Tables of C_T against J and blade
pitch (variable pitch) are treated column by column, each pitch a propeller; a column
whose C_T never crosses zero inside the table, or starts <= 0, is skipped and listed.
"""

from __future__ import annotations

import argparse
import datetime
import math
import os
import sys
import time
import xml.etree.ElementTree as ET

import jax

jax.config.update("jax_enable_x64", True)

import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import optax  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from flightjax._physics.propeller import Propeller, propeller_forces  # noqa: E402

N_GRID = 41
K_FIXED = 0.75  # r / R


def jsbsim_engine_dir():
    import jsbsim

    return os.path.join(os.path.dirname(jsbsim.__file__), "engine")


def parse_table(elem):
    """``(J, pitches or None, values)`` of a JSBSim 1-D or 2-D ``<table>``."""
    rows = [[float(x) for x in line.split()] for line in
            elem.find("tableData").text.strip().splitlines() if line.split()]
    if all(len(r) == 2 for r in rows):
        a = np.array(rows)
        return a[:, 0], None, a[:, 1:]
    head, body = rows[0], rows[1:]
    if not all(len(r) == len(head) + 1 for r in body):
        raise ValueError("ragged 2-D table")
    a = np.array(body)
    return a[:, 0], np.array(head), a[:, 1:]


def source_of(text):
    """What the file's comments say the data come from (first match wins)."""
    t = text.lower()
    for key, label in [("derived from apc website", "APC website"), ("apc per3", "APC PER3"),
                       ("naca report", "NACA Report 378"), ("javaprop", "JavaProp"),
                       ("aero-matic", "Aero-Matic"), ("aeromatic", "Aero-Matic")]:
        if key in t:
            return label
    return "not stated"


def load_cases(engine_dir):
    """One case per fixed-pitch table or per pitch column; and the skipped ones."""
    cases, skipped = [], []
    for fname in sorted(os.listdir(engine_dir)):
        if not fname.endswith(".xml"):
            continue
        path = os.path.join(engine_dir, fname)
        root = ET.parse(path).getroot()
        if root.tag != "propeller":
            continue
        tables = {t.get("name"): t for t in root.iter("table")}
        if "C_THRUST" not in tables or "C_POWER" not in tables:
            skipped.append((fname, "-", "no C_THRUST/C_POWER tables"))
            continue
        JT, pT, CT = parse_table(tables["C_THRUST"])
        JP, pP, CP = parse_table(tables["C_POWER"])
        if (pT is None) != (pP is None):
            skipped.append((fname, "-", "one table is 1-D, the other 2-D"))
            continue
        with open(path) as fh:
            src = source_of(fh.read())
        if pT is None:
            columns = [(None, 0, 0)]
        else:  # pitch columns present in both tables
            columns = [(float(x), j, int(np.nonzero(pP == x)[0][0])) for j, x in enumerate(pT)
                       if x in pP]
            skipped += [(fname, f"{x:g} deg", "pitch missing from C_POWER") for x in pT
                        if x not in pP]
        for pitch, jt, jp in columns:
            label = "fixed" if pitch is None else f"{pitch:g} deg"
            case = make_case(JT, CT[:, jt], JP, CP[:, jp])
            if isinstance(case, str):
                skipped.append((fname, label, case))
            else:
                cases.append(dict(file=fname, pitch=label, source=src, **case))
    return cases, skipped


def make_case(JT, CT, JP, CP):
    if CT[0] <= 0:
        return "C_T <= 0 at the first J"
    cross = np.nonzero(CT <= 0)[0]
    if len(cross) == 0:
        return "C_T never reaches 0 in the table"
    i = cross[0]
    J_zero = JT[i - 1] + (JT[i] - JT[i - 1]) * CT[i - 1] / (CT[i - 1] - CT[i])
    lo = max(0.1 * J_zero, JT[0], JP[0])
    hi = min(0.9 * J_zero, JP[-1])
    if hi <= lo:
        return "no operating range inside the tables"
    J = np.linspace(lo, hi, N_GRID)
    ct, cp = np.interp(J, JT, CT), np.interp(J, JP, CP)
    mask = (ct > 0) & (cp > 0)
    if mask.sum() < 5:
        return "fewer than 5 points with C_T, C_P > 0"
    eta = np.where(mask, J * ct / np.where(mask, cp, 1.0), 0.0)
    return dict(J=J, ct=ct, cp=cp, mask=mask.astype(float), J_zero=J_zero,
                eta_data=float(eta.max()))


def model(theta, J, n=8):
    """Model C_T and C_P at advance ratios J (D = 1, n = 1 rev/s, rho = 1), exponent n."""
    J0, F0 = jnp.exp(theta[0]), jnp.exp(theta[1])
    eta_c, r = jax.nn.sigmoid(theta[2]), 0.5 * jnp.exp(theta[3])
    template = Propeller(J0=0.1, F0=0.1, radius=0.375, inertia=1.0, n=n)
    p = eqx.tree_at(lambda p: (p.J0, p.F0, p.eta_c, p.radius), template, (J0, F0, eta_c, r))
    T, Q = jax.vmap(propeller_forces, in_axes=(None, 0, None, None))(p, J, 2 * math.pi, 1.0)
    return T, 2 * math.pi * Q


def errors(theta, c, n=8):
    T, P = model(theta, c["J"], n)
    return (T - c["ct"]) / c["ct"], (P - c["cp"]) / c["cp"]


def loss(theta, c, n=8):
    eT, eP = errors(theta, c, n)
    w = c["mask"] / c["mask"].sum()
    return jnp.sum(w * (eT**2 + eP**2))


def initial_theta(c, k, n):
    """J0 from the zero-thrust point; F0 and eta_c by least squares given J0."""
    th = np.array([math.log(c["J_zero"] / (2 * math.pi)), 0.0, 5.0, math.log(k)])
    T1, P1 = (np.asarray(x) for x in model(jnp.asarray(th), jnp.asarray(c["J"]), n))
    m = c["mask"] > 0
    a = T1[m] / c["ct"][m]
    th[1] = math.log(np.sum(a) / np.sum(a * a))  # relative least squares for F0
    P1 = P1 * math.exp(th[1])
    b = P1[m] / c["cp"][m] * jax.nn.sigmoid(5.0)  # P ∝ 1 / eta_c
    u = np.sum(b) / np.sum(b * b)  # 1 / eta_c
    eta = min(max(1.0 / u, 0.05), 0.99)
    th[2] = math.log(eta / (1 - eta))
    return th


def fit_all(cases, steps, free_radius, n=8):
    batch = {k: jnp.asarray(np.stack([c[k] for c in cases]))
             for k in ("J", "ct", "cp", "mask")}
    theta0 = jnp.asarray(np.stack([initial_theta(c, K_FIXED, n) for c in cases]))
    grad_mask = jnp.array([1.0, 1.0, 1.0, 1.0 if free_radius else 0.0])
    opt = optax.adam(optax.cosine_decay_schedule(0.05, steps, alpha=0.02))

    @jax.jit
    def run(theta0, batch):
        def total(theta):
            return jnp.sum(jax.vmap(lambda t, c: loss(t, c, n))(theta, batch))

        def step(carry, _):
            theta, state = carry
            g = jax.grad(total)(theta) * grad_mask
            upd, state = opt.update(g, state, theta)
            return (optax.apply_updates(theta, upd), state), None

        (theta, _), _ = jax.lax.scan(step, (theta0, opt.init(theta0)), None, length=steps)
        eT, eP = jax.vmap(lambda t, c: errors(t, c, n))(theta, batch)
        losses = jax.vmap(lambda t, c: loss(t, c, n))
        return theta, eT, eP, losses(theta0, batch), losses(theta, batch)

    return run(theta0, batch)


def summarize(cases, theta, eT, eP):
    rows = []
    for i, c in enumerate(cases):
        m = c["mask"] > 0
        t, p = np.abs(np.asarray(eT[i])[m]), np.abs(np.asarray(eP[i])[m])
        th = np.asarray(theta[i])
        rows.append(dict(J0=math.exp(th[0]), F0=math.exp(th[1]),
                         eta_c=1 / (1 + math.exp(-th[2])), k=math.exp(th[3]),
                         T_rms=float(np.sqrt(np.mean(t**2))), T_max=float(t.max()),
                         P_rms=float(np.sqrt(np.mean(p**2))), P_max=float(p.max())))
    return rows


def pct(x):
    return f"{100 * x:.1f}"


def write_report(path, cases, skipped, fits, steps, seconds, loss_drop):
    fixed, free, yasim = fits["fixed"], fits["free"], fits["n4"]
    good = [c["eta_data"] <= 1.0 for c in cases]
    today = datetime.date.today().isoformat()
    L = [
        "# Propeller model against JSBSim's propeller tables",
        "",
        f"Produced {today} by `python benchmarks/propeller_fit.py` ({steps} Adam steps per "
        f"fit, three fits per table, {seconds:.0f} s in all on this machine's CPU, float64). "
        "Do not edit by hand; rerun.",
        "",
        "**Data.** The `C_THRUST` / `C_POWER` tables of every `<propeller>` file in the "
        "`engine/` folder of the `jsbsim` wheel, at their baseline (no Mach or RPM "
        "corrections). Few are measurements: *source* is what each file's comments say "
        "(Aero-Matic tables are synthetic, generated from a template; APC describes its "
        "PER3 files as computed by its own performance code; JavaProp is a blade-element "
        "program; the dowty-rotol file cites NACA Report 378 wind-tunnel data; *not "
        "stated* includes the Clark Y tables, which look like NACA report data). Tables whose "
        "peak efficiency J C_T / C_P exceeds 1 are physically inconsistent (flagged **eta>1**, "
        "left out of the medians).",
        "",
        "**Model.** docs/model.md section 4.1 (`flightjax.propeller_forces`), "
        "evaluated at D = 1 m, "
        "1 rev/s, rho = 1, so thrust = C_T and 2 pi torque = C_P; J0 and F0 are J0/D and "
        "F0/D^2. Three fits per table: n = 8 with r = 0.75 R fixed (the main columns: J0, "
        "F0, eta_c and errors); n = 8 with r free; n = 4 (YASim's shipped exponent) with "
        "r = 0.75 R.",
        "",
        "**Range and errors.** 0.1 J_zero <= J <= 0.9 J_zero, J_zero the table's "
        "zero-thrust advance ratio, cut to where both tables have rows; 41 points "
        "interpolated linearly from the table (as JSBSim does), where C_T > 0 and C_P > 0. "
        "Errors are |model - table| / table in %, rms / max over the range. Variable-pitch "
        "tables: each pitch column is fitted as a propeller of its own.",
        "",
        "| file | pitch | source | J_zero | J0/D | F0/D^2 | eta_c | table peak eta | "
        "thrust % rms / max | power % rms / max | r free: r/R | thrust % | power % | "
        "n = 4: thrust % | power % |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c, a, b, y, ok in zip(cases, fixed, free, yasim, good, strict=True):
        flag = "" if ok else " **eta>1**"
        L.append(
            f"| {c['file']} | {c['pitch']} | {c['source']}{flag} | {c['J_zero']:.3f} | "
            f"{a['J0']:.4f} | {a['F0']:.4f} | {a['eta_c']:.3f} | {c['eta_data']:.3f} | "
            f"{pct(a['T_rms'])} / {pct(a['T_max'])} | {pct(a['P_rms'])} / {pct(a['P_max'])} | "
            f"{b['k']:.2f} | {pct(b['T_rms'])} | {pct(b['P_rms'])} | "
            f"{pct(y['T_rms'])} | {pct(y['P_rms'])} |")

    def med(rows, key):
        return pct(float(np.median([r[key] for r, ok in zip(rows, good, strict=True) if ok])))

    n_good = sum(good)
    med_eta_c = float(np.median([r["eta_c"] for r, ok in zip(fixed, good, strict=True) if ok]))
    med_eta_table = float(np.median([c["eta_data"] for c, ok in zip(cases, good, strict=True)
                                     if ok]))
    L += [
        "",
        f"**Medians** over the {n_good} consistent fits (of {len(cases)}), rms thrust / power "
        f"error: n = 8, r = 0.75 R: {med(fixed, 'T_rms')} % / {med(fixed, 'P_rms')} % "
        f"(max: {med(fixed, 'T_max')} % / {med(fixed, 'P_max')} %); n = 8, r free: "
        f"{med(free, 'T_rms')} % / {med(free, 'P_rms')} %; n = 4: {med(yasim, 'T_rms')} % / "
        f"{med(yasim, 'P_rms')} %. Median fitted eta_c (n = 8, r = 0.75 R) {med_eta_c:.3f} "
        f"against the tables' median peak efficiency {med_eta_table:.3f}. Every fit lowered "
        f"its loss (median final / initial loss {loss_drop:.2f}; the start is J0 from J_zero "
        "and least-squares F0, eta_c).",
        "",
    ]
    if skipped:
        L += ["Skipped:", ""] + [f"- {f} ({p}): {why}" for f, p, why in skipped] + [""]
    with open(os.path.join(os.path.dirname(os.path.abspath(__file__)),
                           "propeller_fit_discussion.md")) as fh:
        L += [fh.read().rstrip()]
    with open(path, "w") as fh:
        fh.write("\n".join(L) + "\n")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=600)
    here = os.path.dirname(os.path.abspath(__file__))
    ap.add_argument("--out", default=os.path.join(here, "..", "docs", "propeller-fit.md"))
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    cases, skipped = load_cases(jsbsim_engine_dir())
    fits, drops = {}, []
    for key, free_radius, n in [("fixed", False, 8), ("free", True, 8), ("n4", False, 4)]:
        theta, eT, eP, l0, l1 = fit_all(cases, args.steps, free_radius, n)
        l0, l1 = np.asarray(l0), np.asarray(l1)
        assert np.all(l1 <= l0 * (1 + 1e-9)), f"a fit got worse ({key})"
        drops.append(l1 / l0)
        fits[key] = summarize(cases, theta, eT, eP)
    seconds = time.perf_counter() - t0
    write_report(args.out, cases, skipped, fits, args.steps, seconds,
                 float(np.median(drops[0])))
    for c, a in zip(cases, fits["fixed"], strict=True):
        print(f"{c['file']:28s} {c['pitch']:>8s}  J0/D={a['J0']:.4f} eta_c={a['eta_c']:.3f} "
              f"T {pct(a['T_rms']):>6s}% P {pct(a['P_rms']):>6s}%")
    print(f"{len(cases)} fits, {len(skipped)} skipped, {seconds:.1f} s -> {args.out}")


if __name__ == "__main__":
    main()
