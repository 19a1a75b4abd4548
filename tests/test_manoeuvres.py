"""Manoeuvre schedules (no JSBSim needed) and the damped-oscillation fit."""

import math

import numpy as np
import pytest

import flightjax as fj
from flightjax import manoeuvres as mn
from flightjax._analysis.oscillation import fit_damped_oscillation, phugoid_fit
from flightjax._io.flight_data import FlightData

DT = 0.1


def test_doublet_and_3211_schedules():
    s = mn.doublet("elevator", 0.2, 0.5, 1.0).schedule(DT, 20)["elevator"]
    np.testing.assert_array_equal(s[:5], 0)
    np.testing.assert_array_equal(s[5:10], 0.2)
    np.testing.assert_array_equal(s[10:15], -0.2)
    np.testing.assert_array_equal(s[15:], 0)
    s = mn.input_3211("rudder", 0.1, 0.0, 0.3).schedule(DT, 25)["rudder"]
    want = np.repeat([0.1, -0.1, 0.1, -0.1, 0.0], [9, 6, 3, 3, 4])
    np.testing.assert_allclose(s, want)


def test_composition_adds_and_apply_clips_to_ranges():
    m = (mn.throttle_step(-0.5, 0.2) + mn.pulse("aileron", 0.3, 0.0, 0.5)
         + mn.pulse("aileron", 0.9, 0.1, 0.1) + mn.ramp("flaps", 1.0, 0.0, 10.0))
    u = m.apply({"throttle": 0.7, "aileron": 0.1}, DT, 8)
    np.testing.assert_allclose(u["throttle"], [0.7, 0.7, 0.2, 0.2, 0.2, 0.2, 0.2, 0.2])
    np.testing.assert_allclose(u["aileron"], [0.4, 1.0, 0.4, 0.4, 0.4, 0.1, 0.1, 0.1])
    np.testing.assert_allclose(u["flaps"], DT * np.arange(8))
    np.testing.assert_array_equal(u["rudder"], 0)
    c = m.controls({"throttle": 0.7}, DT, 8)
    assert isinstance(c, fj.Controls) and c.throttle.shape == (8,)


def test_stall_entry_and_json_round_trip():
    m = mn.stall_entry(rate=0.1, start=1.0, stall_alpha_rad=0.3)
    assert m.stop_alpha_rad == 0.3
    u = m.apply({"throttle": 0.7, "elevator": -0.2}, 1.0, 30)
    np.testing.assert_allclose(u["elevator"][:4], [-0.2, -0.2, -0.1, 0.0])
    assert u["elevator"][-1] == 1.0 and u["throttle"][0] == 0.7 and u["throttle"][1] == 0.0
    again = mn.Manoeuvre.from_json(m.to_json())
    assert again == m
    both = m + mn.Manoeuvre(stop_alpha_rad=0.2)
    assert both.stop_alpha_rad == 0.2 and both.inputs == m.inputs


@pytest.mark.parametrize("make, message", [
    (lambda: mn.doublet("elevatr", 0.1, 0, 1), r"channel: must be one of throttle, elevator"),
    (lambda: mn.doublet("elevator", 0.1, 0, 0), r"duration: must be > 0, got 0"),
    (lambda: mn.pulse("rudder", math.nan, 0, 1), r"amplitude: must be finite, got nan"),
    (lambda: mn.input_3211("aileron", 0.1, 0, -1), r"unit_duration: must be > 0"),
    (lambda: mn.Manoeuvre(("not an input",)), r"inputs: must be Pulse or Ramp objects"),
    (lambda: mn.Manoeuvre.from_json('{"inputs": [{"kind": "exec"}]}'), r"not a manoeuvre"),
    (lambda: mn.doublet("elevator", 1, 0, 1).schedule(0.0, 3), r"dt: must be > 0"),
    (lambda: mn.doublet("elevator", 1, 0, 1).apply({"elev": 0}, 0.1, 3), r"trim: unknown"),
])
def test_manoeuvre_errors(make, message):
    with pytest.raises(fj.InputError, match=message):
        make()


def test_fit_recovers_a_damped_sinusoid():
    t = np.linspace(0, 150, 9001)
    sigma, omega = 0.03, 2 * math.pi / 31.0
    y = 55 + 0.01 * t + 2.0 * np.exp(-sigma * t) * np.cos(omega * t + 0.7)
    y = y + 1e-3 * np.random.default_rng(0).standard_normal(t.size)
    fit = fit_damped_oscillation(t, y)
    assert fit["period_s"] == pytest.approx(31.0, rel=1e-3)
    assert fit["sigma_1_s"] == pytest.approx(sigma, rel=1e-2)
    assert fit["damping_ratio"] == pytest.approx(sigma / math.hypot(sigma, omega), rel=1e-2)
    assert fit["amplitude"] == pytest.approx(2.0, rel=1e-2)
    with pytest.raises(fj.InputError, match=r"only \d zero crossing"):
        fit_damped_oscillation(t[:1000], y[:1000])


def test_phugoid_fit_reads_flight_data_channels():
    t = np.linspace(0, 120, 2401)
    v = 50 + np.exp(-0.02 * t) * np.sin(2 * math.pi * t / 25)
    data = FlightData(t=t, airspeed=v)
    fit = phugoid_fit(data, t_start=5.0)
    assert fit["channel"] == "airspeed" and fit["period_s"] == pytest.approx(25, rel=1e-3)
    with pytest.raises(fj.InputError, match=r"channel: must be 'airspeed', 'pitch'"):
        phugoid_fit(data, "speed")
