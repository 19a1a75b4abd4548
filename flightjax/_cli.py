"""The ``flightjax`` command line: simulate, trim, polar, info.

Every command takes an aircraft config (TOML, see ``docs/config-reference.md``); errors in
the config are printed with their paths and the command exits with status 2.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

import numpy as np

__all__ = ["main"]


def _progress(done: int, total: int, start: float, label: str) -> None:
    if not sys.stderr.isatty() and done not in (total,) and done % max(total // 10, 1):
        return
    width = 30
    frac = done / total
    bar = "#" * int(width * frac) + "-" * (width - int(width * frac))
    rate = done / max(time.perf_counter() - start, 1e-9)
    end = "\n" if done == total or not sys.stderr.isatty() else "\r"
    print(f"{label} [{bar}] {100 * frac:5.1f}% ({rate:,.0f} steps/s)", end=end,
          file=sys.stderr, flush=True)


def _yasim_solution(args):
    """The solver's results for a YASim file: --solution TEXT or --solution-from FILE (what
    ``yasim FILE -test`` printed)."""
    from . import yasim
    from ._validation import InputError

    text, path = getattr(args, "solution", None), getattr(args, "solution_from", None)
    if text and path:
        raise InputError("--solution and --solution-from: give one")
    if path:
        try:
            with open(path, encoding="utf-8") as fh:
                return yasim.Solution.from_test_output(fh.read())
        except OSError as e:
            raise InputError(f"--solution-from: cannot read {path!r}: {e.strerror}") from None
    if text:
        return yasim.Solution.parse(text)
    return None  # flightjax's solver finds it


def _rpm_reading(args) -> str:
    return getattr(args, "rpm_reading", None) or "engine"


def _load(path: str, x64: bool, args=None):
    """A config: TOML, or a YASim ``.xml`` file (with the solution in `args`)."""
    import jax

    if x64:
        jax.config.update("jax_enable_x64", True)
    if str(path).lower().endswith(".xml"):
        from . import yasim

        ya = yasim.load(path, solution=_yasim_solution(args), rpm_reading=_rpm_reading(args))
        return ya.as_config(name=os.path.basename(path)[:-4])
    from ._io.config import load_aircraft

    return load_aircraft(path)


def _trim(cfg, airspeed, altitude, climb_deg):
    from ._analysis.trim import trim
    from ._validation import InputError

    if airspeed is None:
        raise InputError("--airspeed: the config has no cruise_speed; give --airspeed")
    ac = cfg.aircraft
    climb = None if ac.n_propellers == 0 else math.radians(climb_deg)
    return trim(ac, airspeed, altitude, climb, stall_alpha=cfg.stall_alpha)


def _print_trim(r, out=None) -> None:
    from ._physics.rotations import quat_to_euler

    out = sys.stdout if out is None else out
    e = np.degrees(np.asarray(quat_to_euler(r.state.q_wb)))
    c = r.controls
    rows = [("angle of attack", f"{math.degrees(float(r.alpha)):.3f} deg"),
            ("sideslip", f"{math.degrees(float(r.beta)):.3f} deg"),
            ("flight-path angle", f"{math.degrees(float(r.climb_angle)):.3f} deg"),
            ("pitch, roll", f"{e[1]:.3f} deg, {e[0]:.3f} deg"),
            ("throttle", f"{float(c.throttle):.4f}"),
            ("elevator, aileron, rudder",
             f"{float(c.elevator):+.4f}, {float(c.aileron):+.4f}, {float(c.rudder):+.4f}")]
    for i, w in enumerate(np.asarray(r.state.prop_omega)):
        rows.append((f"propeller {i} speed", f"{w:.2f} rad/s ({w * 30 / math.pi:.0f} rpm)"))
    rows.append(("max |residual|", f"{np.max(np.abs(np.asarray(r.residuals))):.2e}"))
    for k, v in rows:
        print(f"  {k:28s} {v}", file=out)


def cmd_trim(args) -> int:
    cfg = _load(args.config, args.x64, args)
    airspeed = args.airspeed or cfg.cruise_speed
    altitude = cfg.cruise_altitude if args.altitude is None else args.altitude
    r = _trim(cfg, airspeed, altitude, args.climb)
    print(f"{cfg.name}: trimmed at {airspeed:g} m/s, {altitude:g} m")
    _print_trim(r)
    if args.modes:
        from ._analysis.linearize import linearize, modes

        for name, m in modes(linearize(cfg.aircraft, r.state, r.controls)).items():
            per = f"period {m.period:.2f} s" if math.isfinite(m.period) else (
                f"time constant {m.time_constant:.2f} s")
            print(f"  mode {name:18s} {per}, damping {m.damping:.3f}")
    return 0


def cmd_simulate(args) -> int:
    import jax.numpy as jnp

    from ._io.flight_data import FlightData
    from ._io.flight_files import write_csv
    from ._physics.controls import Controls
    from ._rollout.simulate import simulate

    cfg = _load(args.config, args.x64, args)
    airspeed = args.airspeed or cfg.cruise_speed
    altitude = cfg.cruise_altitude if args.altitude is None else args.altitude
    r = _trim(cfg, airspeed, altitude, args.climb)
    print(f"{cfg.name}: trimmed at {airspeed:g} m/s, {altitude:g} m", file=sys.stderr)
    _print_trim(r, out=sys.stderr)
    n_total = int(round(args.seconds / args.dt))
    chunk = max(min(n_total, int(round(args.seconds_per_call / args.dt))), 1)
    c = r.controls
    fields = {k: getattr(c, k) for k in c.__dataclass_fields__}
    if args.elevator_step:
        fields["elevator"] = fields["elevator"] + args.elevator_step
    controls = Controls(**fields)
    state, states, start, done = r.state, [], time.perf_counter(), 0
    while done < n_total:
        n = min(chunk, n_total - done)  # the same chunk length compiles once
        traj = simulate(cfg.aircraft, state, args.dt, chunk, controls=controls)
        states.append(jax_tree_slice(traj, 0 if done == 0 else 1, n + 1))
        state = jax_tree_index(traj, n)
        done += n
        _progress(done, n_total, start, "simulate")
    traj = {k: np.concatenate([np.asarray(getattr(s, k)) for s in states])
            for k in ("p_w", "v_w", "q_wb", "omega_b", "prop_omega")}
    t = np.arange(traj["p_w"].shape[0]) * args.dt
    ones = np.ones_like(t)
    data = FlightData(
        t=t, p_w=traj["p_w"], v_w=traj["v_w"], q_wb=traj["q_wb"], omega_b=traj["omega_b"],
        prop_omega=traj["prop_omega"] if traj["prop_omega"].shape[1] else None,
        **{k: ones * float(jnp.clip(getattr(controls, k), lo, 1.0))
           for k, lo in (("throttle", 0.0), ("elevator", -1.0), ("aileron", -1.0),
                         ("rudder", -1.0), ("flaps", 0.0))},
        metadata={"aircraft": cfg.name, "source": "flightjax simulate",
                  "config": os.path.basename(args.config)})
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    write_csv(data, args.out)
    print(f"wrote {args.out} ({len(t)} samples, dt = {args.dt:g} s)", file=sys.stderr)
    if not args.no_plot:
        png = os.path.splitext(args.out)[0] + ".png"
        _plot_trajectory(data, png, cfg.name)
        print(f"wrote {png}", file=sys.stderr)
    return 0


def jax_tree_slice(tree, a, b):
    import jax

    return jax.tree.map(lambda x: x[a:b], tree)


def jax_tree_index(tree, k):
    import jax

    return jax.tree.map(lambda x: x[k], tree)


def _plot_trajectory(data, path, title) -> None:
    try:
        from matplotlib.figure import Figure
    except ImportError as e:
        raise ImportError("plots need matplotlib: pip install 'flightjax[plot]'") from e
    airspeed, alpha, _ = data.air_data()
    euler = np.degrees(np.asarray(data.euler()))
    fig = Figure(figsize=(9, 7), layout="constrained")
    axes = fig.subplots(2, 2)
    t = np.asarray(data.t)
    axes[0, 0].plot(t, -np.asarray(data.p_w)[:, 2])
    axes[0, 0].set(xlabel="t [s]", ylabel="altitude [m]")
    axes[0, 1].plot(t, np.asarray(airspeed))
    axes[0, 1].set(xlabel="t [s]", ylabel="airspeed [m/s]")
    axes[1, 0].plot(t, np.degrees(np.asarray(alpha)), label="alpha")
    axes[1, 0].plot(t, euler[:, 1], label="pitch")
    axes[1, 0].set(xlabel="t [s]", ylabel="[deg]")
    axes[1, 0].legend()
    axes[1, 1].plot(t, euler[:, 0], label="roll")
    axes[1, 1].plot(t, euler[:, 2], label="yaw")
    axes[1, 1].set(xlabel="t [s]", ylabel="[deg]")
    axes[1, 1].legend()
    fig.suptitle(title)
    fig.savefig(path, dpi=100)


def cmd_polar(args) -> int:
    import jax.numpy as jnp

    from ._analysis.sweep import polar, polar_summary, polar_table

    cfg = _load(args.config, args.x64, args)
    ac = cfg.aircraft
    if ac.surfaces is None:
        print(f"{args.config}: the aircraft has no surfaces", file=sys.stderr)
        return 2
    alpha = jnp.radians(jnp.arange(args.alpha_min, args.alpha_max + 1e-9, args.alpha_step))
    inputs = jnp.array([args.elevator, 0.0, 0.0, args.flaps])
    p = polar(ac.surfaces, alpha, cg_b=ac.mass_properties().cg_b,
              ref_area=ac.reference_area, ref_chord=ac.reference_chord,
              ref_span=ac.reference_span, control_inputs=inputs)
    print(f"# {cfg.name}: whole-aircraft coefficients about the CG, "
          f"S = {float(ac.reference_area):g} m^2, c = {float(ac.reference_chord):g} m")
    print(polar_table(p))
    s = polar_summary(p)
    print(f"# CL_max {float(s.CL_max):.4f} at {math.degrees(float(s.alpha_CL_max)):.2f} deg, "
          f"CL_alpha {float(s.CL_alpha):.3f} /rad, CD_min {float(s.CD_min):.4f}")
    if args.plot:
        from ._io.plotting import plot_polars

        plot_polars([p], args.plot, labels=[cfg.name], title=f"{cfg.name} polar")
        print(f"# wrote {args.plot}", file=sys.stderr)
    return 0


def cmd_yasim(args) -> int:
    import jax

    from . import yasim
    from .yasim import _tables

    # the tables in float64: they match the tool's (float32) print to its last digit; a
    # float32 run differs at 90 deg, where the sign of the tiny chordwise flow (cos of the
    # float32 angle) decides several terms of the surface law
    jax.config.update("jax_enable_x64", True)
    if args.mode == "m":
        model = yasim.parse(args.config)
        print(yasim.m_table(yasim.mass_model(model.structure, model.numbers, "approach")))
        return 0
    ya = yasim.load(args.config, solution=_yasim_solution(args),
                    rpm_reading=_rpm_reading(args))
    if args.mode == "g":
        alt = 5000.0 if args.altitude is None else args.altitude
        sys.stdout.write(_tables.format_g_table(_tables.g_table(
            ya, alt, args.speed, args.configuration)))
    elif args.mode == "d":
        alt = 2000.0 if args.altitude is None else args.altitude
        sys.stdout.write(_tables.format_d_table(_tables.d_table(ya, alt, args.configuration)))
    else:
        print(_tables.format_test_report(ya))
    return 0


def cmd_info(args) -> int:
    import jax

    from ._physics.propeller import efficiency_constants

    cfg = _load(args.config, args.x64, args)
    ac = cfg.aircraft
    mp = ac.mass_properties()
    print(f"{cfg.name}  ({args.config})")
    print(f"  mass            {float(mp.mass):.3f} kg")
    print(f"  CG (body)       {np.array2string(np.asarray(mp.cg_b), precision=4)} m")
    I = np.asarray(mp.inertia_b)
    print(f"  inertia (CG)    Ixx {I[0, 0]:.4g}  Iyy {I[1, 1]:.4g}  Izz {I[2, 2]:.4g}  "
          f"Ixz {I[0, 2]:.4g} kg m^2")
    print(f"  reference       S {float(ac.reference_area):g} m^2, "
          f"b {float(ac.reference_span):g} m, c {float(ac.reference_chord):g} m")
    print(f"  cruise          {cfg.cruise_speed:g} m/s at {cfg.cruise_altitude:g} m")
    print(f"  surfaces ({ac.n_surfaces}):")
    print(f"    {'name':18s} {'position_b [m]':>26s} {'c0':>8s} {'cz':>8s} {'cz0':>7s} "
          f"{'stall [deg]':>12s} {'gain [deg] e/a/r/f':>22s}")
    for k in range(ac.n_surfaces):
        s = jax.tree.map(lambda x, k=k: np.asarray(x[k]), ac.surfaces)
        print(f"    {ac.surface_names[k]:18s} {np.array2string(s.position_b, precision=3):>26s}"
              f" {float(s.c0):8.4f} {float(s.cz):8.2f} {float(s.cz0):7.3f} "
              f"{np.degrees(s.stall_alpha[0]):12.1f} "
              f"{np.array2string(np.degrees(s.control_gain), precision=1):>22s}")
    for k in range(ac.n_propellers):
        p = jax.tree.map(lambda x, k=k: np.asarray(x[k]), ac.propellers)
        lam_c, _ = efficiency_constants(ac.propellers.n)
        lam_s = 1 - 0.25 * float(p.radius) / float(p.J0)
        print(f"  propeller {ac.propeller_names[k]}: J0 {float(p.J0):.4f} m, F0 "
              f"{float(p.F0):.5f} m^2, eta_c {float(p.eta_c):.3f}, r {float(p.radius):.3f} m,"
              f" lambda_s {lam_s:.3f} (< lambda_c {lam_c:.3f}), exponent {ac.propellers.n},"
              f" governor gain {float(p.governor_gain):g}/s")
    return 0


def _fit_plot(data, before, after, path, title) -> None:
    from matplotlib.figure import Figure

    from ._io.flight_data import FlightData
    from ._rollout.simulate import simulate

    fig = Figure(figsize=(10, 7), layout="constrained")
    axes = fig.subplots(2, 2).ravel()
    t = np.asarray(data.t)
    dt = float(np.mean(np.diff(t)))
    n = len(t) - 1
    curves = {"measured": data}
    for label, ac in (("before", before), ("after", after)):
        traj = simulate(ac, data.initial_state(prop_omega=None if ac.n_propellers else ()),
                        dt, n, controls=data.controls())
        curves[label] = FlightData(t=t, p_w=np.asarray(traj.p_w), v_w=np.asarray(traj.v_w),
                                   q_wb=np.asarray(traj.q_wb),
                                   omega_b=np.asarray(traj.omega_b))
    for label, d in curves.items():
        airspeed, alpha, _ = d.air_data()
        e = np.degrees(np.asarray(d.euler()))
        style = {"measured": "k-", "before": "C3--", "after": "C0-"}[label]
        axes[0].plot(t, -np.asarray(d.p_w)[:, 2], style, label=label)
        axes[1].plot(t, np.asarray(airspeed), style, label=label)
        axes[2].plot(t, e[:, 1], style, label=label)
        axes[3].plot(t, e[:, 0], style, label=label)
    for ax, lab in zip(axes, ("altitude [m]", "airspeed [m/s]", "pitch [deg]",
                              "roll [deg]"), strict=True):
        ax.set(xlabel="t [s]", ylabel=lab)
        ax.legend()
    fig.suptitle(title)
    fig.savefig(path, dpi=100)


def _fit_checkpoint(args):
    """``(checkpointer, resume state)`` for --checkpoint / --resume (flightjax.checkpoint).

    The checkpoint is tied to the problem: a SHA-256 of the config file, the data files
    and the fit options (not --steps: a resumed fit may run longer)."""
    import jax
    import jax.numpy as jnp

    from ._identification.checkpoint import FitCheckpointer, fingerprint
    from ._validation import InputError

    if not args.checkpoint:
        if args.resume:
            raise InputError("--resume: needs --checkpoint PATH (where the fit was saved)")
        return None, None
    files = []
    for p in [args.config, *args.data]:
        try:
            with open(p, "rb") as f:
                files.append(f.read())
        except OSError as e:
            raise InputError(f"{p}: cannot read: {e.strerror}") from None
    if args.x64:  # before the dtype enters the fingerprint
        jax.config.update("jax_enable_x64", True)
    problem = fingerprint(*files, {"fit": args.fit, "method": args.method,
                                   "optimizer": args.optimizer, "dt": args.dt,
                                   "segment": args.segment, "tol": args.tol,
                                   "unidentifiable": args.unidentifiable,
                                   "dtype": str(jnp.result_type(float))})
    checkpointer = FitCheckpointer(args.checkpoint, problem, args.checkpoint_every)
    if not args.resume:
        return checkpointer, None
    if not os.path.exists(args.checkpoint):
        print(f"fit: no checkpoint at {args.checkpoint}: starting from the beginning",
              file=sys.stderr)
        return checkpointer, None
    state = checkpointer.load()
    print(f"fit: resuming from {args.checkpoint} at iteration {state['iteration']}",
          file=sys.stderr)
    return checkpointer, state


def _validation_table(paths, flights, before, after, horizons, dt) -> str:
    """The held-out prediction errors of `before` and `after` on `flights` (read from
    `paths`), per flight and horizon, as a text table (flightjax.prediction_error)."""
    from ._identification.prediction import CHANNELS, prediction_error
    from ._validation import InputError

    keys = ("airspeed", "altitude", "pitch", "roll")
    head = (f"{'held-out flight':28s} {'horizon':>8s}  "
            + "  ".join(f"{f'{k} [{CHANNELS[k][1]}]':>19s}" for k in keys))
    lines = ["held-out prediction error (RMS, open loop from the measured state with the "
             "recorded controls; before -> after the fit):", head, "-" * len(head)]
    rows = [(os.path.basename(p), [f]) for p, f in zip(paths, flights, strict=True)]
    if len(flights) > 1:
        rows.append((f"all {len(flights)} flights", flights))
    for name, fl in rows:
        for h in horizons:
            try:
                e0 = prediction_error(before, fl, horizon=h, dt=dt)
                e1 = prediction_error(after, fl, horizon=h, dt=dt)
            except InputError as e:  # a flight shorter than the horizon
                lines.append(f"{name:28s} {h:7g}s  ({e})")
                continue
            cells = "  ".join(f"{getattr(e0, k):8.3g} -> {getattr(e1, k):7.3g}" for k in keys)
            lines.append(f"{name:28s} {h:7g}s  {cells}")
    return "\n".join(lines)


def cmd_fit(args) -> int:
    import warnings

    from ._identification.fit import DEFAULT_STEPS, IdentifiabilityWarning, fit
    from ._io.config import save_aircraft
    from ._io.flight_files import load_flight

    checkpoint, resume = _fit_checkpoint(args)
    cfg = _load(args.config, args.x64, args)
    flights = [load_flight(p) for p in args.data]
    held_out = [load_flight(p) for p in args.validate or ()]  # read before a long fit
    if any(not (h > 0 and math.isfinite(h)) for h in args.horizon):
        from ._validation import InputError

        raise InputError(f"--horizon: must be seconds > 0, got {args.horizon}")
    weights = {}
    for e in args.weight:
        k, eq, v = e.partition("=")
        try:
            if not eq:
                raise ValueError(e)
            weights[k] = float(v)
        except ValueError:
            from ._validation import InputError

            raise InputError(f"--weight: expected CHANNEL=SIGMA, got {e!r}") from None
    start = time.perf_counter()
    total = args.steps or DEFAULT_STEPS[args.optimizer]

    def progress(i, loss, gnorm):
        end = "\n" if not sys.stderr.isatty() else "\r"
        print(f"fit [{i:4d}/{total}] loss {loss:.6g}  |grad| {gnorm:.3g}  "
              f"({time.perf_counter() - start:.0f} s)", end=end, file=sys.stderr, flush=True)

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", IdentifiabilityWarning)
        result = fit(cfg.aircraft, flights, args.fit, method=args.method, steps=args.steps,
                     optimizer=args.optimizer, dt=args.dt, segment_seconds=args.segment,
                     tol=args.tol, callback=progress, checkpoint=checkpoint, resume=resume,
                     unidentifiable=args.unidentifiable, weights=weights,
                     steady_start=args.steady_start)
    print(file=sys.stderr)
    truth = flights[0].metadata.get("true_values") if flights[0].metadata else None
    print(result.table(dict(truth) if isinstance(truth, dict) else None))
    print(f"status: {result.status} ({result.message}); loss {result.loss_history[0]:.6g} "
          f"-> {result.loss_history[-1]:.6g}")
    from ._rollout.health import describe_status  # --- health per flight ---
    from ._rollout.simulate import flight_status

    health, _ = describe_status(flight_status(result.aircraft, flights, dt=args.dt),
                                label="flight")
    print("\n".join(f"health: {line}" for line in health) if health else
          f"health: all {len(flights)} flight(s) stay finite and inside the valid envelope "
          "when flown with the fitted aircraft")
    for w in caught:
        print(f"warning: {w.message}")
    if args.validate:
        print(_validation_table(args.validate, held_out, cfg.aircraft, result.aircraft,
                                args.horizon, args.dt))
    if args.out:
        save_aircraft(result.aircraft, args.out, name=cfg.name + "-fitted",
                      cruise_speed=cfg.cruise_speed, cruise_altitude=cfg.cruise_altitude)
        print(f"wrote {args.out}")
    if args.plot:
        _fit_plot(flights[0], cfg.aircraft, result.aircraft, args.plot,
                  f"{cfg.name}: measured vs simulated before and after the fit")
        print(f"wrote {args.plot}")
    return 0 if result.status != "diverged" else 1


def cmd_config_reference(args) -> int:
    from ._io.config_schema import reference_markdown

    print(reference_markdown())
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="flightjax", description="Differentiable flight dynamics (the YASim model) in JAX.")
    parser.add_argument("--x64", action="store_true", help="compute in float64 "
                        "(default float32)")
    # persistent compilation cache (flightjax.cache): a second run does not recompile
    parser.add_argument("--cache-dir", default=None,
                        help="compiled-program cache (default ~/.cache/flightjax/jax, or "
                             "$FLIGHTJAX_CACHE_DIR)")
    parser.add_argument("--no-cache", action="store_true",
                        help="do not use the compilation cache (also FLIGHTJAX_NO_CACHE=1)")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("config-reference",
                       help="print every config key with its unit and default (Markdown)")
    p.set_defaults(func=cmd_config_reference)

    def flight_args(p):
        p.add_argument("config", help="aircraft config: TOML, or a YASim .xml file "
                            "(solved, or --solution)")
        p.add_argument("--airspeed", type=float, default=None,
                       help="true airspeed, m/s (default: the config's cruise speed)")
        p.add_argument("--altitude", type=float, default=None,
                       help="altitude, m (default: the config's cruise altitude)")
        p.add_argument("--climb", type=float, default=0.0,
                       help="flight-path angle, deg (ignored for gliders, which glide)")

    p = sub.add_parser("simulate", help="trim, fly and write the trajectory (CSV + PNG)")
    flight_args(p)
    p.add_argument("--seconds", type=float, default=60.0, help="flight time, s")
    p.add_argument("--dt", type=float, default=0.01, help="RK4 step, s")
    p.add_argument("--elevator-step", type=float, default=0.0,
                   help="add this elevator input (-1..1) to the trim for the whole flight")
    p.add_argument("--seconds-per-call", "--chunk", dest="seconds_per_call", type=float,
                   default=10.0, help="simulated seconds per compiled call (progress is "
                   "reported after each; --chunk is its old name)")
    p.add_argument("--out", default="out/trajectory.csv", help="CSV file to write")
    p.add_argument("--no-plot", action="store_true", help="do not write the PNG plot")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("trim", help="trim and print the steady flight condition")
    flight_args(p)
    p.add_argument("--modes", action="store_true", help="also print the linearised modes")
    p.set_defaults(func=cmd_trim)

    p = sub.add_parser("polar", help="table of CL, CD, Cm against angle of attack")
    p.add_argument("config", help="aircraft config: TOML, or a YASim .xml file "
                            "(solved, or --solution)")
    p.add_argument("--alpha-min", type=float, default=-10.0, help="deg")
    p.add_argument("--alpha-max", type=float, default=30.0, help="deg")
    p.add_argument("--alpha-step", type=float, default=1.0, help="deg")
    p.add_argument("--elevator", type=float, default=0.0, help="elevator input, -1..1")
    p.add_argument("--flaps", type=float, default=0.0, help="flap input, 0..1")
    p.add_argument("--plot", default=None, help="write the curves to this PNG file")
    p.set_defaults(func=cmd_polar)

    p = sub.add_parser("fit", help="fit coefficients to recorded flights (CSV or NPZ)")
    p.add_argument("config", help="aircraft config (TOML, or a YASim .xml file, solved or "
                   "--solution): the starting point")
    p.add_argument("data", nargs="+", help="flight data files (flightjax CSV or NPZ)")
    p.add_argument("--fit", action="append", required=True, metavar="PATTERN",
                   help="coefficients to fit, e.g. 'wing*.c0' or 'prop.J0' (repeatable; "
                   "`*` matches any text; one shared scale factor per pattern)")
    p.add_argument("--method", choices=("output_error", "equation_error"),
                   default="output_error", help="estimator (default output_error)")
    p.add_argument("--optimizer", choices=("lm", "adam"), default="lm",
                   help="Levenberg-Marquardt (default) or Adam (optax, learning rate 0.01)")
    p.add_argument("--steps", type=int, default=None,
                   help="iterations (default 40 for lm, 2000 for adam)")
    p.add_argument("--dt", type=float, default=None,
                   help="simulation step, s (data are resampled; default: the data's step)")
    p.add_argument("--tol", type=float, default=None,
                   help="relative tolerance of the convergence test (default 1e-10 in "
                   "float64, 1e-5 in float32; 0: run all --steps)")
    p.add_argument("--segment", type=float, default=2.0,
                   help="multiple-shooting segment length, s (output error)")
    p.add_argument("--weight", action="append", default=[], metavar="CHANNEL=SIGMA",
                   help="a residual weight: the channel's noise level (p_w, v_w, q_wb, "
                   "omega_b, prop_omega, accel_b, omega_dot_b; repeatable)")
    p.add_argument("--steady-start", action="store_true",
                   help="the flights start in steady flight (trimmed): weigh the model's "
                   "accelerations at each first sample too, at the weights accel_b and "
                   "omega_dot_b")
    p.add_argument("--validate", nargs="+", default=None, metavar="FILE",
                   help="held-out flight files: print the RMS error of open-loop predictions "
                   "of them (airspeed, altitude, pitch, roll) before and after the fit")
    p.add_argument("--horizon", nargs="+", type=float, default=[5.0, 20.0], metavar="S",
                   help="prediction horizons of --validate, s (default 5 20: each flight "
                   "cut into windows of that length, each predicted from its measured start)")
    p.add_argument("--unidentifiable", choices=("fix", "fix-if-free", "report"),
                   default="fix",
                   help="a parameter the data cannot determine: hold it at the config's "
                   "value and fit the rest again (fix, default), the same but undo a hold "
                   "that raises the loss (fix-if-free), or only report it")
    p.add_argument("--out", default=None, help="write the fitted aircraft to this TOML file")
    p.add_argument("--plot", default=None,
                   help="PNG of measured vs simulated trajectories before and after")
    p.add_argument("--checkpoint", default=None, metavar="PATH",
                   help="write the fit's state to this .npz file (atomically) every "
                   "--checkpoint-every iterations")
    p.add_argument("--checkpoint-every", type=int, default=10, metavar="N",
                   help="iterations between checkpoints (default 10)")
    p.add_argument("--resume", action="store_true",
                   help="continue from --checkpoint if it exists (same config, data and "
                   "options; the result is the uninterrupted run's, bit for bit)")
    p.set_defaults(func=cmd_fit)

    p = sub.add_parser("info", help="mass, CG, inertia, surfaces and propeller calibration")
    p.add_argument("config", help="aircraft config: TOML, or a YASim .xml file "
                            "(solved, or --solution)")
    p.set_defaults(func=cmd_info)

    p = sub.add_parser(
        "yasim", prefix_chars="-",
        help="print what FlightGear's `yasim` tool prints (-test, -g, -d, -m), computed by "
             "flightjax, in the tool's layout")
    p.add_argument("config", help="YASim aircraft file (.xml)")
    mode = p.add_mutually_exclusive_group()
    for flag, what in (("-test", "the solution report (the default)"),
                       ("-g", "lift and drag from -15 to 90 deg"),
                       ("-d", "drag from 15 to 150 kt at the cruise AoA"),
                       ("-m", "the point masses")):
        mode.add_argument(flag, dest="mode", action="store_const", const=flag[1:], help=what)
    p.add_argument("-a", dest="altitude", type=float, default=None, metavar="METERS",
                   help="altitude, m (default 5000 for -g, 2000 for -d)")
    p.add_argument("-s", dest="speed", type=float, default=100.0, metavar="KNOTS",
                   help="airspeed for -g, kt (default 100)")
    cfg = p.add_mutually_exclusive_group()
    cfg.add_argument("-approach", dest="configuration", action="store_const",
                     const="approach", help="the approach configuration's controls")
    cfg.add_argument("-cruise", dest="configuration", action="store_const", const="cruise",
                     help="the cruise configuration's controls")
    p.set_defaults(func=cmd_yasim, mode="test", configuration=None)
    for name, sp in sub.choices.items():
        if name != "config-reference":
            sp.add_argument("--solution", default=None, metavar="KEY=VALUE,...",
                            help="a YASim file's solver results: drag (Drag Coefficient / "
                                 "1000), lift, aoa, tail (deg), elevator")
            sp.add_argument("--solution-from", default=None, metavar="FILE",
                            help="a YASim file's solver results from what `yasim FILE -test` "
                                 "printed")
            sp.add_argument("--rpm-reading", default="engine", choices=("engine", "propeller"),
                            help="a YASim file: how the solver reads a governed propeller's "
                                 "min/max-rpm: engine rpm (YASim 2020.3's, the default) or "
                                 "propeller rpm (its in-flight governor's)")
    return parser


def main(argv=None) -> int:
    from ._validation import InputError

    args = build_parser().parse_args(argv)
    # a program (not a library import): one CPU device per core, or FLIGHTJAX_CPU_DEVICES,
    # unless the user chose the devices already (docs/performance.md)
    from ._rollout.devices import configure_cpu_devices

    try:
        configure_cpu_devices()
    except InputError as e:
        print(f"flightjax: {e}", file=sys.stderr)
        return 2
    if not args.no_cache:
        from ._io.cache import enable_compilation_cache

        enable_compilation_cache(args.cache_dir)
    import warnings

    def show(message, category, filename, lineno, file=None, line=None):
        # a program's warnings: one line naming the command, not the library's source line
        print(f"flightjax {args.command}: {category.__name__}: {message}", file=sys.stderr)

    try:
        with warnings.catch_warnings():
            warnings.showwarning = show
            return args.func(args)
    except OSError as e:  # a missing or unreadable file: a message, not a traceback
        print(f"flightjax {args.command}: {e}", file=sys.stderr)
        return 2
    except InputError as e:  # config problems, failed trims: a message, not a traceback
        print(f"flightjax {args.command}: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
