"""FlightData, its CSV / NPZ files, resampling and data sets."""

import io
import math
import re
import warnings

import jax
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import flightjax as fj
from flightjax import rotations as rot
from flightjax._io.dataset import FlightDataSet
from flightjax._io.flight_data import FlightData
from flightjax._io.flight_files import (
    DataRepairWarning,
    csv_columns,
    csv_string,
    load_flights,
    read_csv,
    read_npz,
    write_csv,
    write_npz,
)

from .helpers import principal_body

N = 6


def full_flight(n=N, n_props=2, seed=0, t0=0.0, dt=0.01):
    """A flight with every channel, random values in range."""
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n, 4))
    return FlightData(
        t=t0 + dt * np.arange(n), p_w=rng.normal(size=(n, 3)) * 100,
        v_w=rng.normal(size=(n, 3)) * 30, q_wb=q / np.linalg.norm(q, axis=1, keepdims=True),
        omega_b=rng.normal(size=(n, 3)), prop_omega=rng.uniform(0, 300, (n, n_props)),
        throttle=rng.uniform(0, 1, n), elevator=rng.uniform(-1, 1, n),
        aileron=rng.uniform(-1, 1, n), rudder=rng.uniform(-1, 1, n), flaps=rng.uniform(0, 1, n),
        accel_b=rng.normal(size=(n, 3)), airspeed=rng.uniform(20, 60, n),
        alpha=rng.normal(size=n) * 0.1, beta=rng.normal(size=n) * 0.1,
        metadata={"aircraft": "c172p", "true_cz": 1.25, "n_runs": 3, "synthetic": True,
                  "note": 'quotes " and, commas\nand a newline'},
    )


def assert_same(a: FlightData, b: FlightData):
    assert a.channels == b.channels and dict(a.metadata) == dict(b.metadata)
    for k, v in a.arrays().items():
        w = getattr(b, k)
        assert v.dtype == w.dtype == np.float64 and v.shape == w.shape, k
        # bitwise, so -0.0 and every last digit count
        np.testing.assert_array_equal(v.view(np.int64), w.view(np.int64), err_msg=k)


# --- round trips --------------------------------------------------------------------


def test_csv_round_trip_is_bit_exact(tmp_path):
    data = full_flight()
    path = tmp_path / "f.csv"
    write_csv(data, path)
    text = path.read_text()
    assert text.startswith('# format: "flightjax-flight-data/1"\n# aircraft: "c172p"\n')
    assert "t [s],p_n [m],p_e [m],p_d [m],v_n [m/s]" in text
    assert "prop_omega_0 [rad/s],prop_omega_1 [rad/s],throttle [-]" in text
    assert_same(data, read_csv(path))


def test_npz_round_trip_is_bit_exact(tmp_path):
    data = full_flight()
    write_npz(data, tmp_path / "f.npz")
    assert_same(data, read_npz(tmp_path / "f.npz"))
    with np.load(tmp_path / "f.npz", allow_pickle=False) as z:  # no object arrays inside
        assert all(z[k].dtype.kind in "fU" for k in z.files)


def test_csv_columns_cover_the_schema():
    cols = csv_columns(1)
    assert cols[0] == "t [s]" and "q_w [-]" in cols and "a_z [m/s^2]" in cols
    assert "prop_omega_0 [rad/s]" in cols and cols[-1] == "beta [rad]"
    assert len(cols) == 1 + 3 * 4 + 4 + 1 + 5 + 3  # t, 4 vectors, q, prop, 5 controls, air


def test_missing_channels_are_reported_and_defaulted():
    data = read_csv(io.StringIO("t [s],v_n [m/s],v_e [m/s],v_d [m/s],throttle [-]\n"
                                "0,50,0,0,0.5\n0.1,50,0,1,0.6\n0.2,51,0,1,0.7\n"))
    assert data.channels == ("v_w", "throttle") and data.n_samples == 3
    c = data.controls(elevator=0.1)
    np.testing.assert_array_equal(c.throttle, [0.5, 0.6])
    assert float(c.elevator) == pytest.approx(0.1) and float(c.rudder) == 0.0
    with pytest.raises(fj.InputError, match=r"initial_state: needs channel\(s\) p_w, q_wb, "
                                            r"omega_b, which this flight lacks \(present: v_w"):
        data.initial_state()
    with pytest.raises(fj.InputError, match="unknown default"):
        data.controls(flap=1.0)


def test_simulate_from_data_lines_up_with_samples():
    n = 5
    data = FlightData(t=0.01 * np.arange(n), p_w=np.zeros((n, 3)),
                      v_w=np.tile([10.0, 0, 0], (n, 1)), q_wb=np.tile([1.0, 0, 0, 0], (n, 1)),
                      omega_b=np.zeros((n, 3)), elevator=np.linspace(0, 0.4, n))
    s0, c = data.initial_state(), data.controls()
    assert c.elevator.shape == (n - 1,)
    traj = fj.simulate(principal_body(), s0, 0.01, n - 1, controls=c)
    assert traj.p_w.shape == (n, 3)
    np.testing.assert_allclose(traj.p_w[:, 0], 10.0 * data.t, rtol=1e-12, atol=1e-12)


def test_flight_data_is_a_pytree_with_static_channels():
    data = full_flight()
    leaves = jax.tree.leaves(data)
    assert len(leaves) == 1 + len(data.channels)
    out = jax.jit(lambda d: d.initial_state().v_w + len(d.channels))(data)
    np.testing.assert_allclose(out, data.v_w[0] + 14)
    sparse = data.replace(accel_b=None, alpha=None)
    assert jax.tree.structure(sparse) != jax.tree.structure(data)
    assert "accel_b" not in sparse.channels


def test_derived_air_data_and_angles():
    pitch, yaw = 0.1, 0.3
    q = np.asarray(rot.quat_from_euler(0.0, pitch, yaw))
    alpha = 0.05  # flight path pitch - alpha, no sideslip
    v_w = 50 * np.array([np.cos(pitch - alpha) * np.cos(yaw), np.cos(pitch - alpha)
                         * np.sin(yaw), -np.sin(pitch - alpha)])
    data = FlightData(t=[0.0], p_w=[[0, 0, -20.0]], v_w=[v_w], q_wb=[q],
                      metadata={"origin_altitude_m": 1000.0})
    speed, a, b = data.air_data()
    np.testing.assert_allclose([speed[0], a[0], b[0]], [50, alpha, 0], atol=1e-12)
    np.testing.assert_allclose(data.euler()[0], [0, pitch, yaw], atol=1e-12)
    np.testing.assert_allclose(data.altitude(), [1020.0])


# --- validation -----------------------------------------------------------------------


@pytest.mark.parametrize("changes, message", [
    (dict(p_w=np.zeros((N - 1, 3))), r"p_w: expected shape \(6, 3\) with n = len\(t\) = 6, "
                                     r"got \(5, 3\)"),
    (dict(t=np.array([0, 1, 2, 2, 3, 4.0])), r"t\[3\]: must be strictly increasing, got 2.0 "
                                             r"after 2.0"),
    (dict(throttle=np.full(N, 1.5)), r"throttle\[0\]: must be in \[0.0, 1.0\], got 1.5"),
    (dict(q_wb=np.tile([1.0, 0, 0, 0.1], (N, 1))), r"q_wb\[0\]: must be a unit quaternion"),
    (dict(omega_b=np.full((N, 3), np.inf)), r"omega_b\[0, 0\]: must be finite, got inf"),
    (dict(prop_omega=np.zeros(N)), r"prop_omega: expected shape \(n, n_propellers\)"),
    (dict(metadata={"bad key": 1}), r"metadata: keys must match"),
    (dict(metadata={"x": [1, 2]}), r"metadata\['x'\]: must be a str, int, float or bool"),
    (dict(metadata={"x": math.nan}), r"metadata\['x'\]: must be finite"),
])
def test_construction_errors_name_the_field(changes, message):
    with pytest.raises(fj.InputError, match=message):
        full_flight().replace(**changes)


def corrupt(text, line_no, old, new):
    lines = text.splitlines()
    assert old in lines[line_no], (old, lines[line_no])
    lines[line_no] = lines[line_no].replace(old, new, 1)
    return "\n".join(lines) + "\n"


def small_csv():
    return csv_string(full_flight(n=4, n_props=1).replace(metadata={"aircraft": "c172p"}))


# line 0: format, 1: aircraft, 2: header, 3..6: rows
@pytest.mark.parametrize("line, old, new, message", [
    (2, "p_n [m]", "p_n [ft]", r"column 'p_n \[ft\]': unit must be \[m\], got \[ft\] "
                               r"\(units are not converted"),
    (2, "p [rad/s]", "p [deg/s]", r"column 'p \[deg/s\]': unit must be \[rad/s\]"),
    (2, "beta [rad]", "bogus [m]", r"column 'bogus \[m\]': unknown column; known: t \[s\]"),
    (2, "t [s]", "t", r"header column 1 't': must be 'name \[unit\]'"),
    (2, "p_e [m]", "p_n [m]", r"column 'p_n \[m\]': appears more than once"),
    (2, "t [s]", "time [s]", r"column 'time \[s\]': unknown column"),
    (2, "prop_omega_0", "prop_omega_1", r"prop_omega is partly recorded: column\(s\) "
                                        r"'prop_omega_0 \[rad/s\]' missing"),
    (0, "flightjax-flight-data/1", "flightjax-flight-data/2", r"format: expected"),
    (1, "# aircraft:", "# just a comment", r"line 2: a comment must be metadata '# key: "),
    (1, "# aircraft", "# format", r"line 2: metadata key 'format' appears twice"),
    (4, ",", ",abc,", r"line 5: expected 26 values, got 27"),
    (4, ",", ",abc", r"line 5, column 'p_n \[m\]': not a number: 'abc"),
    (5, "0.02,", "0.001,", r"line 6, column 't \[s\]': must be strictly increasing, got 0.001 "
                           r"after 0.01 \(time is never repaired\)"),
])
def test_csv_errors_name_column_and_line(line, old, new, message):
    with pytest.raises(fj.InputError, match=message):
        read_csv(io.StringIO(corrupt(small_csv(), line, old, new)))


def test_csv_value_errors_name_column_and_line():
    text = small_csv()
    header = text.splitlines()[2].split(",")
    rows = [r.split(",") for r in text.splitlines()[3:]]

    def with_cell(col, value):
        k = header.index(col)
        r = [list(x) for x in rows]
        r[1][k] = value
        return "\n".join(text.splitlines()[:3] + [",".join(x) for x in r]) + "\n"

    with pytest.raises(fj.InputError, match=r"line 5, column 'throttle \[-\]': must be in "
                                            r"\[0.0, 1.0\], got 1.5"):
        read_csv(io.StringIO(with_cell("throttle [-]", "1.5")))
    with pytest.raises(fj.InputError, match=r"line 5, column 'q_w \[-\] .. q_z \[-\]': must be "
                                            r"a unit quaternion, got norm"):
        read_csv(io.StringIO(with_cell("q_w [-]", "3.0")))
    with pytest.raises(fj.InputError, match=r"line 5, column 'airspeed \[m/s\]': must be in "
                                            r"\[0.0, inf\], got -1.0"):
        read_csv(io.StringIO(with_cell("airspeed [m/s]", "-1")))
    with pytest.raises(fj.InputError, match=r"line 5, column 'p_e \[m\]': must be finite, "
                                            r"got -inf"):
        read_csv(io.StringIO(with_cell("p_e [m]", "-inf")))


def test_nan_rows_are_an_error_or_a_reported_repair():
    lines = small_csv().splitlines()
    for i in (4, 6):
        cells = lines[i].split(",")
        cells[3] = "nan" if i == 4 else ""
        lines[i] = ",".join(cells)
    text = "\n".join(lines) + "\n"
    with pytest.raises(fj.InputError, match=r"line 5, column 'p_d \[m\]': NaN \(or empty\); 2 "
                                            r"row\(s\) contain NaN; pass repair=True"):
        read_csv(io.StringIO(text))
    with pytest.warns(DataRepairWarning, match=r"dropped 2 row\(s\) containing NaN \(line 5, 7\)"):
        data = read_csv(io.StringIO(text), repair=True)
    assert data.n_samples == 2


def test_repair_never_fixes_time_order():
    text = corrupt(small_csv(), 5, "0.02,", "0.0,")
    with pytest.raises(fj.InputError, match="strictly increasing"):
        read_csv(io.StringIO(text), repair=True)


@pytest.mark.parametrize("text, message", [
    ("", r"no header line"),
    ("# a: 1\n", r"no header line"),
    ("t [s]\n", r"no data rows after the header"),
    ("p_n [m],p_e [m],p_d [m]\n1,2,3\n", r"the time column 't \[s\]' is required"),
    ("t [s],p_n [m],p_e [m]\n0,1,2\n", r"p_w is partly recorded: column\(s\) 'p_d \[m\]'"),
    ("t [s]\n0\n# late: 1\n", r"line 3: comment lines must come before the header"),
    ("# x: NaN\nt [s]\n0\n", r"metadata\['x'\]: must be finite"),
])
def test_csv_structure_errors(text, message):
    with pytest.raises(fj.InputError, match=message):
        read_csv(io.StringIO(text))


def test_csv_file_errors_name_the_file(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_bytes(b"t [s]\n\xff\xfe\n")
    with pytest.raises(fj.InputError, match=re.escape(str(path)) + r": not UTF-8 text"):
        read_csv(path)
    path.write_text("t [s],x [m]\n0,1\n")
    with pytest.raises(fj.InputError, match=re.escape(str(path)) + r": column 'x \[m\]'"):
        read_csv(path)


def test_npz_errors(tmp_path):
    good = full_flight()
    path = tmp_path / "f.npz"
    path.write_bytes(b"not a zip file")
    with pytest.raises(fj.InputError, match=r"f.npz: not a readable .npz file"):
        read_npz(path)
    np.savez(path, t=good.t, bogus=good.t)
    with pytest.raises(fj.InputError, match=r"unknown array\(s\) \['bogus'\]"):
        read_npz(path)
    np.savez(path, t=good.t, p_w=np.array([{"a": 1}] * N, dtype=object))
    with pytest.raises(fj.InputError, match=r"not a readable .npz file.*pickle"):
        read_npz(path)
    np.savez(path, t=good.t, p_w=good.p_w[:3])
    with pytest.raises(fj.InputError, match=r"p_w: expected a leading time axis of length 6"):
        read_npz(path)
    np.savez(path, t=good.t, alpha=np.where(np.arange(N) == 2, np.nan, good.alpha))
    with pytest.raises(fj.InputError, match=r"alpha\[2\]: NaN; 1 sample\(s\)"):
        read_npz(path)
    with pytest.warns(DataRepairWarning, match=r"dropped 1 sample"):
        assert read_npz(path, repair=True).n_samples == N - 1
    np.savez(path, t=good.t[::-1])
    with pytest.raises(fj.InputError, match=r"f.npz: t\[1\]: must be strictly increasing"):
        read_npz(path)


# --- resampling -----------------------------------------------------------------------


def test_resample_is_exact_for_linear_signals_and_on_the_same_grid():
    t = np.sort(np.random.default_rng(1).uniform(0, 2, 30))
    data = FlightData(t=t, p_w=np.stack([1 + 2 * t, -t, 3 * t], 1), airspeed=40 + t)
    out = data.resample(0.05, t_start=t[0], t_end=t[-1])
    np.testing.assert_allclose(out.t[1] - out.t[0], 0.05)
    np.testing.assert_allclose(out.p_w, np.stack([1 + 2 * out.t, -out.t, 3 * out.t], 1),
                               rtol=0, atol=1e-12)
    np.testing.assert_allclose(out.airspeed, 40 + out.t, atol=1e-12)
    uniform = full_flight(n=20)
    assert_same(uniform.resample(0.01), uniform.replace(t=0.01 * np.arange(20)))


def test_resample_sine_error_is_within_the_interpolation_bound():
    t = np.linspace(0, 10, 201)  # h = 0.05
    data = FlightData(t=t, alpha=np.sin(t))
    out = data.resample(0.013)
    assert np.max(np.abs(out.alpha - np.sin(out.t))) <= 0.05**2 / 8 * 1.0 + 1e-15


def test_slerp_is_exact_for_a_constant_rate_rotation_and_unit_norm():
    axis = np.array([1.0, 2.0, -2.0]) / 3.0
    rate = 1.3  # rad/s
    t = np.linspace(0, 4, 9)  # 0.65 rad between samples

    def q(tt):
        return np.stack([np.cos(rate * tt / 2), *(np.sin(rate * tt / 2)[None] * axis[:, None])], 1)

    data = FlightData(t=t, q_wb=q(t) * np.where(np.arange(9) % 2, -1, 1)[:, None])  # sign flips
    out = data.resample(0.07)
    np.testing.assert_allclose(np.abs(np.sum(out.q_wb * q(out.t), 1)), 1.0, atol=1e-14)
    np.testing.assert_allclose(np.linalg.norm(out.q_wb, axis=1), 1.0, atol=1e-15)


def test_controls_are_held_or_interpolated():
    t = np.array([0.0, 0.1, 0.2, 0.3])
    data = FlightData(t=t, elevator=np.array([0.0, 0.5, 0.5, -0.5]))
    held = data.resample(0.05).elevator
    np.testing.assert_array_equal(held, [0, 0, 0.5, 0.5, 0.5, 0.5, -0.5])
    lin = data.resample(0.05, controls="linear").elevator
    np.testing.assert_allclose(lin, [0, 0.25, 0.5, 0.5, 0.5, 0.0, -0.5], atol=1e-15)


def test_resample_errors():
    data = full_flight()
    with pytest.raises(fj.InputError, match=r"dt: must be a finite number > 0, got 0"):
        data.resample(0)
    with pytest.raises(fj.InputError, match=r"must lie within the recorded span"):
        data.resample(0.01, t_end=1.0)
    with pytest.raises(fj.InputError, match=r"controls: must be 'hold' or 'linear'"):
        data.resample(0.01, controls="cubic")


# --- several flights ------------------------------------------------------------------


def test_data_set_stacks_resampled_flights(tmp_path):
    flights = [full_flight(n=n, seed=n, t0=t0, dt=0.01)
               for n, t0 in ((40, 0.0), (31, 5.0), (50, 1.0))]
    write_csv(flights[0], tmp_path / "a.csv")
    write_npz(flights[1], tmp_path / "b.npz")
    write_csv(flights[2], tmp_path / "c.csv")
    ds = load_flights([tmp_path / "a.csv", tmp_path / "b.npz", tmp_path / "c.csv"], dt=0.02)
    assert len(ds) == 3 and ds.n_samples == 16 and ds.flights.p_w.shape == (3, 16, 3)
    assert ds.names[1].endswith("b.npz") and ds[1].metadata["aircraft"] == "c172p"
    np.testing.assert_allclose(ds[1].t[:2], [5.0, 5.02])
    assert ds.initial_states().q_wb.shape == (3, 4)
    c = ds.controls()
    assert c.throttle.shape == (3, 15)
    assert jax.tree.structure(jax.vmap(lambda f: f)(ds.flights)) == jax.tree.structure(ds.flights)


def test_data_set_channel_checks():
    a, b = full_flight(), full_flight().replace(accel_b=None)
    with pytest.raises(fj.InputError, match=r"flights\[0\] \(flight_0\): records accel_b which "
                                            r"another flight lacks; pass channels='common'"):
        FlightDataSet.stack([a, b])
    ds = FlightDataSet.stack([a, b], channels="common")
    assert "accel_b" not in ds.channels
    with pytest.raises(fj.InputError, match=r"has 6 samples, fewer than n_samples = 7"):
        FlightDataSet.stack([a, a], n_samples=7)
    with pytest.raises(fj.InputError, match=r"paths: must be a sequence of paths"):
        load_flights("a.csv")


# --- property-based -------------------------------------------------------------------

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@st.composite
def flights(draw):
    n = draw(st.integers(1, 6))
    steps = draw(st.lists(st.floats(1e-6, 1e3), min_size=n, max_size=n))
    t = draw(st.floats(-1e6, 1e6)) + np.cumsum(steps)
    if len(np.unique(t)) < n or np.any(np.diff(t) <= 0):
        t = np.arange(n, dtype=float)
    fields = {"t": t}

    def vec(k):
        return np.array(draw(st.lists(finite, min_size=n * k, max_size=n * k))).reshape(n, k)

    for name in ("p_w", "v_w", "omega_b", "accel_b"):
        if draw(st.booleans()):
            fields[name] = vec(3)
    if draw(st.booleans()):
        q = np.array(draw(st.lists(st.floats(-1, 1), min_size=4 * n, max_size=4 * n)))
        q = q.reshape(n, 4) + np.array([2.0, 0, 0, 0])
        fields["q_wb"] = q / np.linalg.norm(q, axis=1, keepdims=True)
    if draw(st.booleans()):
        fields["prop_omega"] = vec(draw(st.integers(1, 3)))
    for name, (lo, hi) in {"throttle": (0, 1), "elevator": (-1, 1), "aileron": (-1, 1),
                           "rudder": (-1, 1), "flaps": (0, 1), "airspeed": (0, 1e3),
                           "alpha": (-4, 4), "beta": (-2, 2)}.items():
        if draw(st.booleans()):
            fields[name] = np.array(draw(st.lists(st.floats(lo, hi), min_size=n, max_size=n)))
    keys = st.from_regex(r"[A-Za-z_][A-Za-z0-9_.\-]{0,8}", fullmatch=True).filter(
        lambda k: k != "format")
    fields["metadata"] = draw(st.dictionaries(keys, st.one_of(st.text(), finite, st.booleans(),
                                                              st.integers()), max_size=4))
    return FlightData(**fields)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(flights())
def test_random_flights_round_trip(data):
    assert_same(data, read_csv(io.StringIO(csv_string(data))))
    buf = io.BytesIO()
    write_npz(data, buf)
    buf.seek(0)
    assert_same(data, read_npz(buf))


EDIT_CHARS = st.sampled_from(list(",#[]:.-+e0123456789nNaIf x\"\n\t\x00é"))


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(flights(), st.lists(st.tuples(st.sampled_from(["insert", "delete", "replace", "dup",
                                                      "drop"]), st.integers(0, 10**6),
                                     EDIT_CHARS), min_size=1, max_size=4))
def test_random_corruptions_give_input_errors_only(data, edits):
    text = csv_string(data)
    for op, pos, ch in edits:
        lines = text.splitlines(keepends=True)
        i, j = pos % max(len(text), 1), pos % len(lines)
        if op == "insert":
            text = text[:i] + ch + text[i:]
        elif op == "delete":
            text = text[:i] + text[i + 1:]
        elif op == "replace":
            text = text[:i] + ch + text[i + 1:]
        elif op == "dup":
            text = "".join(lines[:j + 1] + lines[j:])
        else:
            text = "".join(lines[:j] + lines[j + 1:])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DataRepairWarning)
        try:
            out = read_csv(io.StringIO(text), repair=bool(pos % 2))
        except fj.InputError:
            return
    assert isinstance(out, FlightData)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 10**6), st.integers(0, 255))
def test_random_npz_byte_flips_give_input_errors_only(pos, byte):
    buf = io.BytesIO()
    write_npz(full_flight(n=3, n_props=1), buf)
    raw = bytearray(buf.getvalue())
    raw[pos % len(raw)] = byte
    try:
        read_npz(io.BytesIO(bytes(raw)))
    except fj.InputError:
        pass
