"""The YASim importer against FlightGear 2020.3.16's `yasim` tool on the 18 corpus aircraft:
every `-m` point mass, and the `-test` geometry and mass numbers (docs/yasim.md, section 11).

The tool prints float32 results; the importer computes in float64, so a printed number may
differ by one unit in its last digit where the value is a half-way tie.
"""

import math
import subprocess
import time

import numpy as np
import pytest

import flightjax as fj
import flightjax.yasim as fy
from tests.yasim_helpers import (
    AIRCRAFT,
    CORPUS,
    NAMES,
    SYNTHETIC,
    configuration_of,
    load,
    load_text,
    m_rows,
    needs_corpus,
    report_numbers,
    stored,
    yasim_tool,
)

DEG = fy._schema.DEG2RAD
TRIG = [n for n in NAMES if not n.startswith("Spitfire")]  # the Spitfire has no -m table


def _path(name):
    return CORPUS / "aircraft" / f"{name}.xml"


@needs_corpus
def test_the_corpus_is_complete():
    assert len(AIRCRAFT) == 18


@needs_corpus
@pytest.mark.parametrize("name", NAMES)
def test_parse_is_fast_and_only_warns_yasim_warnings(name):
    t = time.perf_counter()
    model = load(_path(name))
    assert time.perf_counter() - t < 1.0
    assert model.warnings and all(isinstance(w, str) for w in model.warnings)
    assert any("<gear>" in w and "not model" in w for w in model.warnings)


def _check_rows(rows, total, mm):
    pos, mass = np.asarray(mm.positions), np.asarray(mm.masses)
    assert rows.shape == (len(mass), 4)
    # positions within 1 mm; masses within 0.1 % (or the print unit for tiny masses)
    np.testing.assert_array_less(np.abs(rows[:, :3] - pos), 1e-3)
    dm = np.abs(rows[:, 3] - mass)
    assert np.all((dm <= 1e-3 * np.abs(rows[:, 3])) | (dm <= 5.0001e-4)), dm.max()
    assert abs(total - float(mm.total)) <= 1e-5 * abs(total) + 0.01
    return np.abs(rows[:, :3] - pos).max(), dm.max()


@needs_corpus
@pytest.mark.parametrize("name", TRIG)
def test_m_table_matches_the_tool(name):
    model = load(_path(name))
    mm = model.mass("approach")
    rows, total = m_rows(stored(name, "m"))
    _check_rows(rows, total, mm)
    # the text: the same layout, numbers within one print unit (half-way ties)
    ours, ref = fy.m_table(mm), stored(name, "m")
    assert not ours.endswith("\n") and not ref.endswith("\n")
    a, b = ours.splitlines(), ref.splitlines()
    assert a[0] == b[0] == "id\tposx\tposy\tposz\tmass" and len(a) == len(b)
    assert a[-1].startswith("Total mass: ") and b[-1].startswith("Total mass: ")
    for x, y in zip(a[1:-1], b[1:-1], strict=True):
        fx, fy_ = x.split("\t"), y.split("\t")
        assert fx[0] == fy_[0] and all(len(v.split(".")[1]) == 3 for v in fx[1:])
        assert max(abs(float(u) - float(v)) for u, v in zip(fx[1:], fy_[1:],
                                                            strict=True)) <= 1.0001e-3


def _printed(printed: str, value: float, extra: float = 0.0):
    """`value` prints as `printed` (within half a unit of its last digit, plus `extra`)."""
    dec = len(printed.split(".")[1]) if "." in printed else 0
    assert abs(value - float(printed)) <= 0.5 * 10.0 ** -dec + extra + 1e-9, (printed, value)


def _check_report(model, report, configuration):
    mm = model.mass(configuration)
    s = model.summary(configuration)
    cg = np.array([float(v) for v in report["cg"]])
    assert np.abs(cg - np.asarray(mm.cg)).max() <= 5e-3
    inertia = report["inertia"]
    assert np.abs(np.asarray(mm.inertia) - inertia).max() <= 5e-3 * np.abs(inertia).max()
    # geometry: as printed
    for printed, value in zip(report["mac"], (s.wing.mac_x, s.wing.mac_y, s.wing.mac_length),
                              strict=True):
        assert f"{float(value):.{len(printed.split('.')[1])}f}" == printed
    assert f"{float(s.wing.span):.2f}" == report["span"]
    assert f"{float(s.wing.area):.2f}" == report["area"]
    assert f"{float(s.tail.span):.3f}" == report["tail_span"]
    assert f"{float(s.tail.area):.3f}" == report["tail_area"]
    _printed(report["sweep"][0], float(s.wing.sweep_min) / DEG)
    _printed(report["sweep"][1], float(s.wing.sweep_max) / DEG)
    _printed(report["soft"][0], float(s.soft_limit_front))
    _printed(report["soft"][1], float(s.soft_limit_aft))
    _printed(report["hard"][0], float(s.hard_limit_front))
    _printed(report["hard"][1], float(s.hard_limit_aft))
    _printed(report["load_empty"][0], float(s.wing_load_empty))
    _printed(report["load_empty"][1], float(s.empty_mass))
    # CG-dependent lines: the printed CG's rounding (0.5 mm) may carry into them
    _printed(report["wing_lever"], float(s.wing_lever), 5e-4)
    _printed(report["tail_lever"], float(s.tail_lever), 5e-4)
    _printed(report["cg_rel_mac"], float(s.cg_rel_mac), 0.05 / float(s.wing.mac_length))
    assert len(report["sections"]) == len(s.wing.base)
    for sec, base, chord, inc in zip(report["sections"], np.asarray(s.wing.base),
                                     np.asarray(s.wing.root_chord), np.asarray(s.wing.incidence),
                                     strict=True):
        for printed, value in zip(sec, (*base, chord, inc / DEG), strict=True):
            _printed(printed, float(value))
    return np.abs(cg - np.asarray(mm.cg)).max(), (np.abs(np.asarray(mm.inertia) - inertia).max()
                                                  / np.abs(inertia).max())


@needs_corpus
@pytest.mark.parametrize("name", NAMES)
def test_test_report_matches_the_tool(name):
    report = report_numbers(stored(name, "test"))
    configuration = configuration_of(report)
    assert configuration == ("cruise" if name.startswith("Spitfire") else "approach")
    _check_report(load(_path(name)), report, configuration)


@needs_corpus
def test_the_true_inertia_would_fail_where_yasims_quirk_matters():
    """J3Cub: YASim's tensor (static masses about their own centre) matches to 0.014 %; the
    true tensor of the same masses is 0.96 % off, beyond the 0.5 % tolerance."""
    name = "J3Cub__Cub_FDM"
    report = report_numbers(stored(name, "test"))
    mm = load(_path(name)).mass()
    ref = report["inertia"]
    err = np.abs(np.asarray(mm.inertia) - ref).max() / np.abs(ref).max()
    err_true = np.abs(np.asarray(mm.inertia_true) - ref).max() / np.abs(ref).max()
    assert err < 3e-4 and err_true > 5e-3


SWEEP = sorted((CORPUS / "out" / "version-sweep").glob("*.xml"))


@needs_corpus
@pytest.mark.parametrize("path", SWEEP, ids=lambda p: p.stem)
def test_version_sweep_matches_the_tool(path):
    """The same aircraft under every version string (ORIGINAL, 32, 2017.2, 2018.1, CURRENT,
    none): the fuselage mass law and the stall tables change with the version."""
    report = report_numbers(path.with_suffix(".test.txt").read_text())
    model = load(path)
    version = path.stem.split(".", 1)[1]
    expect = {"NONE": 0, "YASIM_VERSION_ORIGINAL": 0, "YASIM_VERSION_32": 1, "2017.2": 2,
              "2018.1": 3, "YASIM_VERSION_CURRENT": 3}[version]
    assert model.structure.version == expect
    _check_report(model, report, configuration_of(report))


RPM = sorted((CORPUS / "out" / "rpm-variants").glob("*.xml"))


@needs_corpus
@pytest.mark.parametrize("path", RPM, ids=lambda p: p.stem)
def test_rpm_variants_give_the_approach_state(path):
    """The Spitfire's solve fails (so the tool prints no -m table and its report is in the
    cruise state); its copy with other propeller rpm limits converges and reports the
    approach state of the same masses."""
    report = report_numbers(path.with_suffix(".test.txt").read_text())
    assert report["failure"] is None
    variant = load(path)
    _check_report(variant, report, "approach")
    original = load(_path(path.stem.split(".")[0]))
    np.testing.assert_array_equal(np.asarray(variant.mass().masses),
                                  np.asarray(original.mass().masses))


@needs_corpus
@pytest.mark.parametrize("path", RPM, ids=lambda p: p.stem)
def test_rpm_variant_m_rows_with_the_live_tool(path, tmp_path):
    tool = yasim_tool()
    if tool is None:
        pytest.skip("the yasim tool is not installed (get-yasim.sh; FLIGHTJAX_YASIM_TOOL)")
    out = subprocess.run([tool, str(path), "-m"], capture_output=True, text=True, timeout=60,
                         cwd=tmp_path).stdout
    rows, total = m_rows(out)
    assert len(rows) > 50
    _check_rows(rows, total, load(path).mass())


@needs_corpus
def test_spitfire_cruise_and_approach_states_differ_only_in_fuel_and_payload():
    model = load(_path("Spitfire__spitfireIIa"))
    a, c = model.mass("approach"), model.mass("cruise")
    moving = [i for i, k in enumerate(a.kinds) if k in ("tank", "weight")]
    fixed = [i for i, k in enumerate(a.kinds) if k not in ("tank", "weight")]
    np.testing.assert_array_equal(np.asarray(a.masses)[fixed], np.asarray(c.masses)[fixed])
    assert not np.allclose(np.asarray(a.masses)[moving], np.asarray(c.masses)[moving])


# --------------------------------------------------------------------------- structure


@needs_corpus
def test_f4u_chained_sections_and_a_segment_beyond_the_tip():
    model = load(_path("F4U__f4u-yasim"))
    s = model.summary()
    # the file says incidence 2, 3, 4; YASim chains previous incidence + twist
    np.testing.assert_allclose(np.asarray(s.wing.incidence) / DEG, [2.0, 2.0, 3.0], atol=1e-6)
    assert any("chained section" in w for w in model.warnings)
    # the mstab's flap0 ends at 1.1: one pair of surfaces sits at frac 1.05, beyond the tip
    mstab = [i for i, w in enumerate(model.structure.wings) if w.kind == "mstab"][0]
    sec = model.structure.sections[model.structure.wings[mstab].sections[0]]
    last = sec.intervals[-1]
    assert fy._model.BOUNDS[last.end] == "flap0.end" and last.segments == 1
    S = model.numbers.sections
    assert float(S["flap0.end"][model.structure.wings[mstab].sections[0]]) == 1.1


@needs_corpus
def test_pa28_twist_gives_eight_segments_per_interval():
    model = load(_path("pa28-161__pa28-161"))
    wing = model.structure.wings[model.structure.wing_of("wing")]
    sec = model.structure.sections[wing.sections[0]]
    assert [it.segments for it in sec.intervals] == [8, 8]
    assert sum(1 for i in model.surfaces().info if i.kind == "wing") == 32


@needs_corpus
def test_warnings_name_what_flightjax_does_not_model_or_yasim_does_not_read():
    dc3 = load(_path("Douglas-Dc3__dc-3-yasim"))
    text = "\n".join(dc3.warnings)
    assert "course-stop" in text and "castering" in text and "<hitch>" in text
    ask21 = "\n".join(load(_path("flightgear-ask21__ask21")).warnings)
    assert "skid='true'" in ask21 and "<winch>" in ask21 and "<tow>" in ask21
    a4f = "\n".join(load(_path("a4__a4f")).warnings)
    assert "square='false'" in a4f and "presence flag" in a4f
    f4u = "\n".join(load(_path("F4U__f4u-yasim")).warnings)
    assert "<hook> x1 (line 162)" in f4u and "<cockpit>" in f4u
    assert "<control-output> src0, src1, dst0, dst1 (line 157)" in f4u
    assert "<launchbar>" in "\n".join(load(_path("a4__a4f")).warnings)
    pa28 = "\n".join(load(_path("pa28-161__pa28-161")).warnings)
    assert "/controls/gear/brake-left" in pa28  # not a flightjax channel: held
    assert "/controls/flight/elevator_in" not in pa28  # the pilot's elevator (filtered)


@needs_corpus
@pytest.mark.parametrize("name", NAMES)
def test_surfaces_are_well_formed(name):
    model = load(_path(name))
    s = model.surfaces()
    n = s.n
    R = np.asarray(s.axes_b)
    np.testing.assert_allclose(np.einsum("nji,njk->nik", R, R), np.broadcast_to(np.eye(3),
                                                                                (n, 3, 3)),
                               atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    assert np.all(np.asarray(s.c0) >= 0)
    for field in ("position_b", "c0", "cz", "stall_alpha", "stall_peak", "shear",
                  "moment_arm", "mcrit"):
        assert np.asarray(getattr(s, field)).shape[0] == n
    info = s.info
    version = model.structure.version
    for i, inf in enumerate(info):
        if inf.kind in ("wing", "hstab", "vstab", "mstab"):
            assert inf.lift_ratio_on and inf.drag_factor_on == "c0"
            # a wing's up axis points up (FRD z < 0) unless it is a fin
            if inf.kind != "vstab":
                assert R[i, 2, 2] < -0.3
        elif inf.kind == "fuselage":
            assert not inf.lift_ratio_on
            assert inf.drag_factor_on == ("cx" if version >= 1 else "c0")
        if inf.side == "right":
            j = inf.mirror_of
            np.testing.assert_allclose(np.asarray(s.position_b[i]),
                                       np.asarray(s.position_b[j]) * [1, -1, 1], atol=1e-12)
    # the aero surfaces carry the -m surface rows, in order
    rows = [inf.mass_row for inf in info if inf.mass_row >= 0]
    assert rows == sorted(rows)
    assert [model.structure.mass_rows[r][0] for r in rows] == ["surface"] * len(rows)
    # shear (incidence + twist) of the first wing segment: section incidence + twist * frac
    assert abs(float(s.shear[0])) < 0.2


def test_float32_segment_counts():
    """YASim's segment counts are ceilings of float32 ratios: chord 0.9, length 2.7 gives 4
    segments (3 in float64); a stab chord 0.7 length 2.1 and fuselages likewise."""
    text = SYNTHETIC
    text = text.replace('<mstab x="-6.2" y="0.3" z="0.6" chord="0.5" length="0.4"',
                        '<mstab x="-6.2" y="0.3" z="0.6" chord="0.7" length="2.1"')
    text = text.replace('</airplane>', '<fuselage ax="1" ay="0" az="0" bx="-1.7" by="0" '
                        'bz="0" width="0.9"/><fuselage ax="1" ay="0" az="0" bx="-1.1" by="0"'
                        ' bz="0" width="0.7"/><vstab x="0" y="0" z="0" chord="0.9" '
                        'length="2.7"/></airplane>')
    model = load_text(text)
    st = model.structure
    counts = {w.kind: st.sections[w.sections[0]].intervals[0].segments for w in st.wings}
    assert counts["mstab"] == 3 and math.ceil(2.1 / 0.7) == 4
    vstabs = [w for w in st.wings if w.kind == "vstab"]
    assert st.sections[vstabs[-1].sections[0]].intervals[0].segments == 4
    assert math.ceil(2.7 / 0.9) == 3
    assert [f.segments for f in st.fuselages][-2:] == [4, 3]


def test_synthetic_aircraft_structure():
    model = load_text(SYNTHETIC)
    st = model.structure
    assert st.version == 3 and st.version_name == "2018.1"
    assert [w.owner for w in st.wings] == ["wing", "hstab", "vstab[0]", "mstab[0]"]
    # the ballast and weights in file order, then surfaces, thrusters, tanks
    assert st.mass_rows[:4] == (("ballast", 0), ("weight", 0), ("weight", 1), ("ballast", 1))
    assert st.mass_rows[-4:] == (("thruster", 0), ("thruster", 1), ("tank", 0), ("tank", 1))
    sec0 = st.sections[0]
    kinds = [(it.flap0, it.flap1, it.spoiler) for it in sec0.intervals]
    assert kinds == [(True, False, False), (True, False, True), (False, False, True),
                     (False, True, True), (False, True, False), (False, False, False)]
    assert all(it.segments == 8 for it in sec0.intervals)  # twisted
    s = model.surfaces()
    ctl = st.controls
    wing = [i for i in s.info if i.kind == "wing"]
    flaps = {ctl.outputs[i.flap_output].control for i in wing if i.flap_output >= 0}
    assert flaps == {"FLAP0", "FLAP1"}
    assert all(i.spoiler_output >= 0 for i in wing if i.spoiler)
    gear = [i for i in s.info if i.kind == "gear"]
    assert gear[0].extend_output >= 0 and gear[1].extend_output == -1
    # the thruster points: a propeller pushes at its actionpt, a <thruster> at x, y, z
    tf = fy.thruster_frames(st, model.numbers)
    np.testing.assert_allclose(np.asarray(tf.force_point_b), [[2.1, 0, -0.05],
                                                             [-6.5, 0, -0.2]])
    np.testing.assert_allclose(np.asarray(tf.direction_b), [[1, 0, 0], [-1, 0, 0]])
    np.testing.assert_allclose(np.asarray(tf.mass), [420 * fy._schema.LBS2KG, 0.0])


def test_solution_application():
    model = load_text(SYNTHETIC)
    s = model.surfaces()
    t = fy.apply_solution(s, 2.0, 50.0, 0.01)
    k = np.array(s.kind)
    wingish = np.isin(k, ["wing", "hstab", "vstab", "mstab"])
    np.testing.assert_allclose(np.asarray(t.c0)[wingish],
                               np.asarray(s.c0 * s.pdrag * 2.0)[wingish])
    np.testing.assert_allclose(np.asarray(t.cz)[wingish], 50.0)
    fus = k == "fuselage"  # version 2018.1: the drag factor goes into cx only
    np.testing.assert_allclose(np.asarray(t.cx)[fus], np.asarray(s.cx)[fus] * 2.0)
    np.testing.assert_allclose(np.asarray(t.c0)[fus], np.asarray(s.c0)[fus])
    np.testing.assert_allclose(np.asarray(t.cz0), np.asarray(t.cz * s.camber_lift))
    np.testing.assert_allclose(np.asarray(t.shear - s.shear), np.where(k == "hstab", 0.01, 0))


@needs_corpus
def test_equivalent_masses_make_a_flightjax_aircraft():
    model = load(_path("c310__c310-yasim"))
    mm = model.mass()
    masses, pos = mm.point_masses()
    ac = fj.Aircraft.from_masses(masses, pos)
    mp = ac.mass_properties()
    c = np.array([1.0, -1.0, -1.0])
    np.testing.assert_allclose(float(mp.mass), float(mm.total), rtol=1e-12)
    np.testing.assert_allclose(np.asarray(mp.cg_b), np.asarray(mm.cg) * c, atol=1e-12)
    np.testing.assert_allclose(np.asarray(mp.inertia_b),
                               np.asarray(mm.inertia) * np.outer(c, c), rtol=1e-10,
                               atol=1e-10 * np.abs(np.asarray(mm.inertia)).max())
