"""fj.prediction_error: open-loop predictions of recorded flights, pooled RMS per channel."""

import pathlib

import equinox as eqx
import jax
import numpy as np
import pytest

import flightjax as fj
from flightjax import manoeuvres as mn

ROOT = pathlib.Path(__file__).resolve().parents[1]
DT = 0.02


@pytest.fixture(scope="module")
def twin():
    ac = fj.load_aircraft(ROOT / "configs" / "c172.toml").aircraft
    r = fj.trim(ac, 52.0, 900.0)
    m = mn.doublet("elevator", 0.1, 0.5, 1.0) + mn.doublet("aileron", 0.1, 2.0, 1.0)
    clean = fj.synthetic_flight(ac, r.state, r.controls, m, 4.0, DT, noise={})
    return ac, clean


def _by_hand(ac, flight, horizon):
    """The same errors from one fj.simulate per window, in a Python loop."""
    n_win = int(round(horizon / DT))
    sq = {k: [] for k in ("airspeed", "altitude", "pitch", "roll", "heading", "p", "q", "r")}
    for k0 in range(0, flight.n_samples - n_win, n_win):
        w = flight[k0:k0 + n_win + 1]
        tr = fj.simulate(ac, w.initial_state(), DT, n_win, controls=w.controls())
        e_s = np.degrees(np.asarray(jax.vmap(fj.rotations.quat_to_euler)(tr.q_wb)))[1:]
        e_m = np.degrees(np.asarray(w.euler()))[1:]
        wrap = lambda d: (d + 180) % 360 - 180  # noqa: E731
        sq["airspeed"].append(np.linalg.norm(tr.v_w, axis=1)[1:]
                              - np.linalg.norm(w.v_w, axis=1)[1:])
        sq["altitude"].append(np.asarray(w.p_w)[1:, 2] - np.asarray(tr.p_w)[1:, 2])
        for j, k in enumerate(("roll", "pitch", "heading")):
            sq[k].append(wrap(e_s[:, j] - e_m[:, j]))
        for j, k in enumerate(("p", "q", "r")):
            sq[k].append(np.degrees(np.asarray(tr.omega_b)[1:, j] - np.asarray(w.omega_b)[1:, j]))
    return {k: np.sqrt(np.mean(np.concatenate(v) ** 2)) for k, v in sq.items()}


def test_the_truth_predicts_its_own_clean_flight(twin):
    ac, clean = twin
    e = fj.prediction_error(ac, clean, horizon=2.0)
    assert e.n_predictions == 2 and e.horizon == pytest.approx(2.0) and e.n_diverged == 0
    # the recording is the same rollout (float64): rounding only
    assert max(e.as_dict().values()) < 1e-8, e


def test_windows_match_one_simulation_per_window(twin):
    ac, clean = twin
    wrong = eqx.tree_at(lambda a: a.surfaces.c0, ac, ac.surfaces.c0 * 1.2)
    for horizon in (1.0, None):
        e = fj.prediction_error(wrong, clean, horizon=horizon)
        ref = _by_hand(wrong, clean, horizon or 4.0)
        for k, v in ref.items():
            assert getattr(e, k) == pytest.approx(v, rel=1e-9, abs=1e-12), (horizon, k)
        assert getattr(e, "altitude") > 0.1  # a wrong drag shows
    # pooled over flights: the RMS of the concatenated errors of each (two windows of
    # 50 steps in each half: the mean of the halves' mean squares)
    half = [clean[:101], clean[100:]]
    both = fj.prediction_error(wrong, half, horizon=1.0)
    one = [_by_hand(wrong, f, 1.0) for f in half]
    assert both.n_predictions == 4
    for k in one[0]:
        assert getattr(both, k) == pytest.approx(np.sqrt(np.mean([o[k]**2 for o in one])),
                                                 rel=1e-9, abs=1e-12), k
    assert "altitude" in str(both) and "4 prediction(s) of 1 s" in str(both)


@pytest.mark.slow  # the suite's time (another compile of the windows)
def test_error_grows_with_the_horizon(twin):
    ac, clean = twin
    wrong = eqx.tree_at(lambda a: a.surfaces.c0, ac, ac.surfaces.c0 * 1.2)
    short, long = (fj.prediction_error(wrong, clean, horizon=h) for h in (0.5, 4.0))
    assert long.altitude > 3 * short.altitude and long.airspeed > 3 * short.airspeed


def test_a_prediction_that_stops_being_finite_is_inf_not_nan(twin):
    ac, clean = twin
    broken = eqx.tree_at(lambda a: a.surfaces.c0, ac, ac.surfaces.c0 * np.nan)
    e = fj.prediction_error(broken, clean, horizon=2.0)
    assert e.n_diverged == 2 and all(v == np.inf for v in e.as_dict().values())
    assert "2 diverged" in str(e)


def test_bad_input_is_a_clear_error(twin):
    ac, clean = twin
    with pytest.raises(fj.InputError, match="horizon: must be a number of seconds > 0"):
        fj.prediction_error(ac, clean, horizon=-1.0)
    with pytest.raises(fj.InputError, match="data: expected a FlightData"):
        fj.prediction_error(ac, "flight.csv")
    with pytest.raises(fj.InputError, match=r"data\[0\]: .* shorter than one prediction"):
        fj.prediction_error(ac, clean, horizon=10.0)
    with pytest.raises(fj.InputError, match="dt: must be"):
        fj.prediction_error(ac, clean, dt=0.0)
