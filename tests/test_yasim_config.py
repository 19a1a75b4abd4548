"""A YASim aircraft saved as a flightjax config (TOML) loads back to the same aircraft, leaf
for leaf (docs/config-reference.md); the config's YASim sections reject bad input by name."""

import warnings

import jax
import numpy as np
import pytest

import flightjax as fj
import flightjax.yasim as fy
from flightjax._io.config import ConfigError, format_aircraft, load_aircraft, parse_aircraft

from .yasim_helpers import AIRCRAFT, CORPUS, needs_corpus, stored

#: one of each kind in the default run: jets and spoilers (Citation), turbines, thrusters
#: and feathering governors (dhc6), a manual-pitch motor glider with a take-off cap and
#: negative spoiler lift (ask21mi); every other aircraft in the slow set
DEFAULT = ("Citation-Bravo__fdm-y", "dhc6__dhc6", "flightgear-ask21__ask21mi")


def _loaded(name):
    sol = fy.Solution.from_test_output(stored(name, "test"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fy.YasimWarning)
        return fy.load(CORPUS / "aircraft" / f"{name}.xml", solution=sol)


def _same(a, b):
    assert jax.tree.structure(a) == jax.tree.structure(b)  # names, counts, static flags
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        assert np.shape(x) == np.shape(y)
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def _round_trip(name, tmp_path):
    ya = _loaded(name)
    path = tmp_path / f"{name}.toml"
    fj.save_aircraft(ya, path, name=name)
    cfg = load_aircraft(path)
    _same(cfg.aircraft, ya.aircraft)
    # the file's cruise point becomes the config's design point (the CLI's default trim)
    assert cfg.name == name
    assert cfg.cruise_speed == float(np.asarray(ya.model.numbers.cruise["speed"]))
    assert cfg.cruise_altitude == float(np.asarray(ya.model.numbers.cruise["alt"]))
    assert format_aircraft(cfg) == path.read_text()  # save(load(save(a))) == save(a)
    return ya, cfg


@needs_corpus
@pytest.mark.parametrize("name", DEFAULT)
def test_a_saved_yasim_aircraft_loads_back_the_same(name, tmp_path):
    ya, cfg = _round_trip(name, tmp_path)
    a = cfg.aircraft
    assert a.control_map is not None and a.inertia_offset_b is not None
    assert a.surfaces.extended
    if name.startswith("Citation"):
        assert a.n_jets == 2 and a.n_propellers == 0
    else:
        assert type(a.engines) is type(ya.aircraft.engines)
        assert a.propellers.law == "yasim" and a.n_thrusters > 0


@pytest.mark.slow
@needs_corpus
@pytest.mark.parametrize("name", [p.stem for p in AIRCRAFT if p.stem not in DEFAULT])
def test_every_corpus_aircraft_saves_and_loads_back(name, tmp_path):
    _round_trip(name, tmp_path)


@needs_corpus
def test_a_saved_yasim_aircraft_flies_like_the_file(tmp_path):
    """Same pytree, so the same compiled derivative: the TOML aircraft's state derivative
    is the .xml one's (one program, traced once)."""
    ya, cfg = _round_trip("dhc6__dhc6", tmp_path)
    st = fj.State(p_w=np.array([0.0, 0.0, -1000.0]), v_w=np.array([60.0, 0.0, 2.0]),
                  q_wb=np.array([1.0, 0.0, 0.0, 0.0]), omega_b=np.array([0.01, 0.02, 0.0]),
                  prop_omega=np.full(2, 150.0), prop_pitch=np.zeros(2))
    c = fj.Controls(throttle=0.7, prop_speed_target=150.0, flaps=0.3, elevator=-0.1)

    traces = []

    @jax.jit
    def deriv(ac):
        traces.append(1)
        return fj.state_derivative(ac, ac.mass_properties(), st, c, np.zeros(3))

    d_xml, d_toml = deriv(ya.aircraft), deriv(cfg.aircraft)
    assert len(traces) == 1  # the same static structure, dtypes and shapes
    for x, y in zip(jax.tree.leaves(d_xml), jax.tree.leaves(d_toml), strict=True):
        assert np.all(np.isfinite(np.asarray(x)))
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


# ------------------------------------------------------------------ the sections' checks

BASE = """
[aircraft]
name = "t"
[[mass]]
name = "a"
mass = 500.0
position = [1.0, 0.0, 0.0]
[[mass]]
name = "b"
mass = 500.0
position = [-1.0, 0.5, 0.2]
[[mass]]
name = "c"
mass = 100.0
position = [0.0, -3.0, 0.0]
[[surface]]
name = "wing"
position = [0.0, 0.0, 0.0]
c0 = 1.0
cz = 10.0
flap_lift = 0.5
induced = 0.8
flap_output = [0, 1]
[[propeller]]
name = "p"
position = [2.0, 0.0, 0.0]
radius = 0.8
inertia = 2.0
J0 = 1.0
F0 = 0.5
law = "yasim"
gear_ratio = 0.5
[propeller.yasim_turbine]
power = 500000.0
omega_rated = 200.0
flat_rating = 400000.0
altitude_rated = 0.0
[[jet]]
name = "j"
position = [0.0, 0.0, 0.0]
thrust = 1000.0
[[thruster]]
name = "r"
position = [0.0, 0.0, 0.0]
thrust = 10.0
[control_map]
outputs = 2
[[control_map.mapping]]
channel = "flaps"
output = 0
[[control_map.mapping]]
value = 0.5
output = 1
[[control_map.propulsion]]
kind = "propellers"
control = "throttle"
outputs = [1]
"""


def _problems(old, new):
    assert old in BASE
    with pytest.raises(ConfigError) as e:
        parse_aircraft(BASE.replace(old, new, 1))
    return "\n".join(e.value.problems)


def test_the_yasim_sections_build_an_aircraft():
    a = parse_aircraft(BASE).aircraft
    assert isinstance(a.engines, fj.YasimTurbineEngine) and a.n_jets == a.n_thrusters == 1
    assert a.propellers.law == "yasim" and a.propellers.n == 4  # YASim's exponent default
    assert float(a.surfaces.flap_lift[0]) == 0.5 and a.surfaces.extended
    cm = a.control_map
    assert cm.channel == (("flaps", -1), ("", -1)) and cm.n_outputs == 2
    assert cm.surface_parts["flap"] == ((0, 1),) and cm.surface_parts["slat"] == ((-1, 0),)
    assert cm.thruster_parts == {("propellers", "throttle"): ((1,), 0.0, 1.0)}
    np.testing.assert_allclose(np.asarray(cm.incidence_range), np.deg2rad([[-20.0, 20.0]]))
    # the turbine's rating altitude gives its density (YASim's atmosphere at 0 m)
    assert float(a.engines.density_rated[0]) == pytest.approx(1.225, rel=1e-3)
    _same(parse_aircraft(format_aircraft(a)).aircraft, a)


@pytest.mark.parametrize("old, new, message", [
    ("[propeller.yasim_turbine]", "[propeller.engine]\npower_sl = 1.0\n"
     "[propeller.yasim_turbine]", r"propeller\[0\]: give exactly one of"),
    ("altitude_rated = 0.0", "altitude_rated = 0.0\ndensity_rated = 1.2",
     "yasim_turbine.density_rated: give exactly one of altitude_rated and density_rated"),
    ("flap_output = [0, 1]", "flap_output = [2, 1]", r"surface\[0\].flap_output: 2 is not an "
     r"output \(-1 .. 1\)"),
    ("flap_output = [0, 1]", "flap_output = [0, 2]", r"surface\[0\].flap_output: .*side 0 or 1"),
    ("flap_output = [0, 1]", "flap_output = [0.5, 1]", r"surface\[0\].flap_output: expected"),
    ("outputs = [1]", "outputs = [1, 0]", r"control_map.propulsion\[0\].outputs: one output "
     r"per element of propellers \(1\), got 2"),
    ('control = "throttle"', 'control = "throtle"', r"control_map.propulsion\[0\].control: "
     "expected one of throttle"),
    ('channel = "flaps"', 'channel = "flap"', r"control_map.mapping\[0\].channel: expected one of"),
    ("value = 0.5\noutput = 1", "value = 0.5\nsrc1 = 0.0\noutput = 1",
     r"control_map.mapping\[1\].src1: must differ from src0"),
    ("value = 0.5\noutput = 1", "value = 0.5\noutput = 7",
     r"control_map.mapping\[1\].output: 7 is not an output"),
    ('law = "yasim"', 'law = "jsbsim"', r"propeller\[0\].law: expected one of note, yasim"),
    ("induced = 0.8", "induced = nan", r"surface\[0\].induced: must be finite"),
    ("flap_lift = 0.5", "flap_drag = -1.0", r"surface\[0\].flap_drag: must be >= 0, got -1.0"),
    ("[[jet]]\nname = \"j\"", "[[jet]]\nname = \"r\"", ""),  # jets and thrusters: own names
    ("thrust = 1000.0", "thrust = 1000.0\nn1_max = 50.0", r"jet\[0\] \(j\).n1_max: must exceed"),
    ("gear_ratio = 0.5", "gear_ratio = 0.5\nC_max = 1.2\nmanual_pitch = 0.5",
     r"propeller\[0\].manual_pitch\[0\]: must be 0 or 1|manual_pitch: must be 0 or 1"),
    ('name = "t"', 'name = "t"\ninertia_offset = [[1.0, 2.0, 0.0], [0.0, 1.0, 0.0], '
     '[0.0, 0.0, 1.0]]', "aircraft.inertia_offset: must be symmetric"),
])
def test_the_yasim_sections_name_the_bad_field(old, new, message):
    if not message:  # a valid change
        parse_aircraft(BASE.replace(old, new, 1))
        return
    import re

    problems = _problems(old, new)
    assert re.search(message, problems), problems


def test_routes_need_a_control_map_and_a_note_propeller_has_no_cap():
    no_map = BASE[:BASE.index("[control_map]")]
    with pytest.raises(ConfigError, match=r"surface\[0\].flap_output: needs a \[control_map\]"):
        parse_aircraft(no_map)
    capped = BASE.replace('law = "yasim"', 'law = "note"\nC_max = 1.2')
    with pytest.raises(ConfigError, match="C_max: a take-off thrust cap is part of YASim's law"):
        parse_aircraft(capped)
    mixed = BASE.replace("[[jet]]", """[[propeller]]
name = "q"
position = [2.0, 1.0, 0.0]
radius = 0.8
inertia = 2.0
J0 = 1.0
F0 = 0.5
[propeller.engine]
power_sl = 1e5
[[jet]]""")
    with pytest.raises(ConfigError, match="all propellers of an aircraft use one kind of "
                                          "engine; got engine, yasim_turbine"):
        parse_aircraft(mixed)
