"""YASim's control mapping as data and as a function, the solver's configuration settings,
and FlightGear's property signs against flightjax's channels (docs/yasim.md, section 10)."""

import jax
import numpy as np
import pytest

import flightjax.yasim as fy
from tests.yasim_helpers import AIRCRAFT, SYNTHETIC, load, load_text, needs_corpus

THROTTLE_TEST = """<airplane mass="1000">
  <approach speed="50"/><cruise speed="90"/>
  <wing x="0" y="0.5" z="0" chord="1.5" length="5"><stall aoa="15"/>
    <flap0 start="0" end="0.4" lift="1.5" drag="1.5"/>
    <control-input axis="/a/flap" control="FLAP0"/>
    <control-input axis="/a/flap2" control="FLAP0" src0="0" src1="2" dst0="0" dst1="1"/>
  </wing>
  <wing length="3" append="1" taper="0.5">
    <flap0 start="0" end="1" lift="1.3" drag="1.2"/>
    <control-input axis="/a/outer" control="FLAP0"/>
  </wing>
  <hstab x="-4" y="0" z="0" chord="1" length="1.5">
    <control-input axis="/a/inc" control="INCIDENCE"/>
  </hstab>
  <vstab x="-4" y="0" z="0" chord="1" length="1"/>
  <fuselage ax="1" ay="0" az="0" bx="-4" by="0" bz="0" width="1"/>
  <thruster x="0" y="0" z="0" vx="1" vy="0" vz="0" thrust="100">
    <control-input axis="/t/one" control="THROTTLE" square="1"/>
    <control-input axis="/t/two" control="THROTTLE" invert="1" src0="0" src1="1" dst0="0"
                   dst1="0.5"/>
    <control-input axis="/t/never" control="THROTTLE" src0="0" src1="1" dst0="0.3" dst1="1"/>
  </thruster>
  <approach speed="50">
    <control-setting axis="/controls/flight/elevator-trim" value="0.7"/>
    <control-setting axis="/t/one" value="0.8"/>
  </approach>
  <cruise speed="90"><control-setting axis="/t/one" value="1"/></cruise>
</airplane>
"""


def _output(st, kind, control, index=0):
    """Outputs of `control` on an object; wing-like objects are indexed by their position
    in ``structure.wings``, the others within their kind (thrusters: all three kinds)."""
    if kind in ("wing", "hstab", "vstab", "mstab"):
        index = [i for i, w in enumerate(st.wings) if w.kind == kind][index]
    return st.controls.outputs_of(kind, index, control)


def test_mapping_square_invert_range_and_unset_properties():
    """A thruster mapped three times: throttle = 0.8^2 - 0.3 * 0.5 + 0 (the never-set
    mapping contributes 0, not its dst0)."""
    model = load_text(THROTTLE_TEST)
    st = model.structure
    (thr,) = _output(st, "thruster", "THROTTLE")
    left, right = fy.evaluate(st.controls, model.numbers.mappings, {"/t/one": 0.8,
                                                                     "/t/two": 0.3})
    assert left[thr] == pytest.approx(0.8 ** 2 - 0.15, rel=1e-15)
    assert right[thr] == left[thr]
    # src clamping (YASim clamps the input to src0..src1) and the object's clamp
    left, _ = fy.evaluate(st.controls, model.numbers.mappings, {"/t/one": -3.0})
    assert left[thr] == 0.0  # THROTTLE's default range 0..1: -3 reads as 0
    left, _ = fy.evaluate(st.controls, model.numbers.mappings, {"/t/one": 1, "/t/two": -1})
    assert left[thr] == 1.0
    raw, _ = fy.evaluate(st.controls, model.numbers.mappings, {"/a/flap": 1, "/a/flap2": 2},
                         clamp=False)
    wing_flap = _output(st, "wing", "FLAP0")
    assert raw[wing_flap[0]] == 2.0  # two mappings of one output add up
    clamped, _ = fy.evaluate(st.controls, model.numbers.mappings, {"/a/flap": 1,
                                                                    "/a/flap2": 2})
    assert clamped[wing_flap[0]] == 1.0


def test_the_last_output_of_a_wing_wins_on_every_section():
    model = load_text(THROTTLE_TEST)
    st = model.structure
    outs = _output(st, "wing", "FLAP0")
    assert len(outs) == 2  # one per section: (wing, 0, FLAP0), (wing, 1, FLAP0)
    wing = [i for i in model.surfaces().info if i.kind == "wing" and i.flap0]
    assert {i.section for i in wing} == {0, 1}
    assert {i.flap_output for i in wing} == {outs[-1]}


def test_split_gives_the_right_half_the_opposite_value():
    model = load_text(SYNTHETIC)
    st = model.structure
    (ail,) = _output(st, "wing", "FLAP1")
    left, right = fy.evaluate(st.controls, model.numbers.mappings,
                              {"/controls/flight/aileron": 0.4})
    assert (left[ail], right[ail]) == pytest.approx((0.4, -0.4), rel=1e-15)
    (rud,) = _output(st, "vstab", "FLAP0")
    left, _ = fy.evaluate(st.controls, model.numbers.mappings, {"/controls/flight/rudder": 0.5})
    assert left[rud] == -0.5  # invert
    # batched values: (n_outputs, *S)
    left, right = fy.evaluate(st.controls, model.numbers.mappings,
                              {"/controls/flight/aileron": np.array([0.1, 0.2, 0.3])})
    assert left.shape == (len(st.controls.outputs), 3)
    np.testing.assert_allclose(right[ail], [-0.1, -0.2, -0.3])


def test_configuration_values_insert_the_tail_incidence_and_append_the_elevator():
    model = load_text(THROTTLE_TEST)
    ctl = model.structure.controls
    assert ctl.tail_incidence_property == "/a/inc"
    approach = fy.configuration_values(ctl, model.numbers, "approach", elevator=-0.25,
                                       tail_incidence=0.03)
    # the INCIDENCE input comes before the approach settings in the file: it is first;
    # the solved elevator comes last and overrides the file's elevator-trim setting
    assert list(approach) == ["/a/inc", "/t/one", "/controls/flight/elevator-trim"]
    assert approach["/a/inc"] == 0.03 and approach["/controls/flight/elevator-trim"] == -0.25
    assert approach["/t/one"] == 0.8
    cruise = fy.configuration_values(ctl, model.numbers, "cruise", tail_incidence=0.01)
    assert cruise == {"/a/inc": 0.01, "/t/one": 1.0}
    # the INCIDENCE output reaches the hstab's surfaces
    tail = [i for i in model.surfaces().info if i.kind == "hstab"]
    (inc,) = _output(model.structure, "hstab", "INCIDENCE")
    assert {i.incidence_output for i in tail} == {inc}
    left, _ = fy.evaluate(ctl, model.numbers.mappings, cruise)
    assert left[inc] == pytest.approx(0.01)


def test_channels_and_canonical_properties():
    assert fy.canonical_property("/controls/engines/engine[0]/throttle") == \
        fy.canonical_property("controls/engines/engine/throttle")
    ch = fy.channel_of("/controls/engines/engine[1]/propeller-pitch")
    assert (ch.name, ch.sign, ch.engine) == ("pitch_command", 1.0, 1)
    assert fy.channel_of("/controls/engines/engine/throttle").engine == 0
    assert fy.channel_of("/controls/flight/elevator").sign == -1.0
    assert fy.channel_of("/controls/flight/elevator-trim").name == "elevator_trim"
    for prop in ("/controls/gear/gear-down", "/sim/ai/recoil", "/controls/flight/flaps_in"):
        assert fy.channel_of(prop) is None
    # the filtered inputs the PA-24 and PA-28 map carry the pilot's channels
    assert (fy.channel_of("/controls/flight/elevator_in").name,
            fy.channel_of("/controls/flight/elevator_in").sign) == ("elevator", -1.0)
    assert fy.channel_of("/controls/engines/engine[0]/magnetos").name == "magnetos"
    model = load_text(SYNTHETIC)
    ctl = model.structure.controls
    held = fy.configuration_values(ctl, model.numbers, "approach")
    values = fy.inputs_from_channels(ctl, {"elevator": 0.2, "throttle": np.array([0.7, 0.4]),
                                           "aileron": 0.1}, held)
    assert values["/controls/flight/elevator"] == pytest.approx(-0.2)
    assert values["/controls/flight/aileron"] == pytest.approx(0.1)
    assert values["/controls/engines/engine[0]/throttle"] == pytest.approx(0.7)
    assert values["/controls/engines/engine[1]/throttle"] == pytest.approx(0.4)
    assert values["/controls/flight/flaps"] == 1.0  # not given: the approach setting


def test_evaluate_is_differentiable():
    model = load_text(SYNTHETIC)
    ctl = model.structure.controls
    (ail,) = _output(model.structure, "wing", "FLAP1")

    def f(x, mappings):
        left, right = fy.evaluate(ctl, mappings, {"/controls/flight/aileron": x})
        return left[ail] - right[ail]

    g = jax.jit(jax.grad(f, argnums=(0, 1)))(0.3, model.numbers.mappings)
    assert float(g[0]) == pytest.approx(2.0)
    assert all(np.all(np.isfinite(np.asarray(v))) for v in g[1].values())


def _moment_of_flap_lift(model, prop, value):
    """Moment about the CG (FRD) of the flap lift increments a property value causes."""
    s = model.surfaces()
    cg = np.asarray(model.mass().cg) * [1, -1, -1]
    left, right = fy.evaluate(model.structure.controls, model.numbers.mappings, {prop: value})
    moment = np.zeros(3)
    for i, info in enumerate(s.info):
        if info.flap_output < 0 or s.stall_alpha[i, 0] == 0:  # no stall: no flap lift
            continue
        delta = (right if info.side == "right" else left)[info.flap_output]
        force = delta * s.flap_lift[i] * s.c0[i] * s.pdrag[i] * s.axes_b[i][:, 2]
        moment += np.cross(s.position_b[i] - cg, force)
    return moment


@needs_corpus
def test_flightgear_signs_against_flightjax_channels():
    """On every corpus aircraft, +1 of each flightjax channel (through the property's sign)
    gives a nose-up (elevator), right-roll (aileron) or right-yaw (rudder) moment from the
    flap lift increments: FlightGear's /controls/flight/elevator is positive nose down."""
    axis = {"elevator": 1, "aileron": 0, "rudder": 2}
    covered = {k: 0 for k in ("elevator", "elevator_trim", "aileron", "aileron_trim",
                              "rudder", "rudder_trim")}
    for path in AIRCRAFT:
        model = load(path)
        for prop in model.structure.controls.properties:
            ch = fy.channel_of(prop)
            if ch is None or ch.name not in covered:
                continue
            moment = _moment_of_flap_lift(model, prop, ch.sign * 1.0)
            component = moment[axis[ch.name.split("_")[0]]]
            assert component > 0.05 * np.abs(moment).max(), (path.stem, prop, moment)
            covered[ch.name] += 1
    # every aircraft (pa24 and pa28 through their filtered elevator_in and aileron_in)
    assert covered == {"elevator": 18, "elevator_trim": 18, "aileron": 18, "aileron_trim": 15,
                       "rudder": 18, "rudder_trim": 18}
