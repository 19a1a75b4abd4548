"""The YASim reader is safe and says where a file is wrong: DTDs, entities and external
references are refused; malformed XML, bad numbers, unknown elements and missing attributes
are InputErrors naming file, line, element and attribute (docs/yasim.md, section 2).
Every XML text here is written for these tests."""

import pathlib
import re
import warnings

import pytest

import flightjax as fj
import flightjax.yasim as fy
from flightjax.yasim import _xml
from tests.yasim_helpers import SYNTHETIC, load_text

LBS2KG = fy._schema.LBS2KG


def _error(text, source="bad.xml"):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fy.YasimWarning)
        with pytest.raises(fj.InputError) as e:
            fy.parse_text(text, source)
    return str(e.value)


def _line_of(text, needle):
    return text[:text.index(needle)].count("\n") + 1


def _edit(old, new, text=SYNTHETIC):
    assert old in text
    return text.replace(old, new, 1)


BOMB = """<?xml version="1.0"?>
<!DOCTYPE airplane [
  <!ENTITY a "aaaaaaaaaa">
  <!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;">
  <!ENTITY c "&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;">
]>
<airplane mass="&c;"/>
"""


def test_entity_expansion_is_refused():
    msg = _error(BOMB)
    assert msg.startswith("bad.xml, line 2") and "document type declaration" in msg


def test_external_entities_and_dtds_are_refused(tmp_path):
    secret = tmp_path / "secret.txt"
    secret.write_text("42")
    for text in (
        f'<?xml version="1.0"?>\n<!DOCTYPE airplane [<!ENTITY x SYSTEM "file://{secret}">]>'
        '\n<airplane mass="&x;"/>',
        '<?xml version="1.0"?>\n<!DOCTYPE airplane SYSTEM "http://example.invalid/a.dtd">'
        '\n<airplane mass="1"/>',
        '<!DOCTYPE airplane PUBLIC "-//X//Y" "y.dtd"><airplane mass="1"/>',
    ):
        msg = _error(text)
        assert "not allowed" in msg and "bad.xml, line" in msg


def test_entity_reference_without_a_declaration_is_malformed():
    msg = _error('<airplane mass="&x;"/>')
    assert "line 1" in msg and "not well-formed" in msg


def test_malformed_xml_names_the_line():
    broken = '<tank x="-1.2" y="1.4" <'
    text = _edit('<tank x="-1.2" y="1.4"', broken)
    msg = _error(text)
    assert re.match(r"bad\.xml, line \d+, column \d+: not well-formed XML", msg)
    assert f"line {_line_of(text, broken)}," in msg


def test_a_bad_number_names_file_line_element_and_attribute():
    text = _edit('<fuselage ax="1.8"', '<fuselage ax="junk"')
    msg = _error(text, "c172.xml")
    line = _line_of(text, '<fuselage ax="junk"')
    assert msg.startswith(f"c172.xml, line {line}, <fuselage> ax: must be a number")
    assert "'junk'" in msg and "atof would read 0.0" in msg


@pytest.mark.parametrize("value", ["1.5m", "12deg", "nan", "inf", "1e40", "", "1,5"])
def test_numbers_yasim_would_misread_are_errors(value):
    msg = _error(_edit('width="1.25"', f'width="{value}"'))
    assert "<fuselage> width" in msg


@pytest.mark.parametrize(("value", "lb"), [("5e1", 50.0), (" 25 ", 25.0), ("+.5", 0.5),
                                           ("0x10", 16.0), ("-60.", -60.0)])
def test_well_formed_numbers_read_as_yasim_reads_them(value, lb):
    model = load_text(_edit('mass="-60"', f'mass="{value}"'))
    assert float(model.numbers.ballast["mass"][0]) == pytest.approx(lb * LBS2KG, rel=1e-15)


def test_c_number_rules():
    el = _xml.Element("x", {"a": "5e1lb"}, 3, 1, "f.xml")
    assert _xml.c_atof("5e1lb") == 50.0 and _xml.c_atof("junk") == 0.0
    assert _xml.c_atof("  1.5abc") == 1.5 and _xml.c_atol("12.7") == 12 and _xml.c_atol("x") == 0
    with pytest.raises(fj.InputError, match=r"f\.xml, line 3, <x> a: .*atof would read 50\.0"):
        _xml.number(el, "a")


def test_booleans_and_integers():
    el = _xml.Element("e", {"t": "true", "f": "false", "one": "1", "zero": " 0 ", "yes": "yes",
                            "True": "True", "sp": " true", "i": "3", "f2": "2.0",
                            "f25": "2.5"}, 1, 1, "f.xml")
    assert _xml.boolean(el, "t") and not _xml.boolean(el, "f") and _xml.boolean(el, "one")
    assert not _xml.boolean(el, "zero")
    for name in ("yes", "True", "sp"):  # YASim reads these as false
        with pytest.raises(fj.InputError, match="would read it as False"):
            _xml.boolean(el, name)
    assert _xml.integer(el, "i") == 3 and _xml.integer(el, "f2") == 2
    with pytest.raises(fj.InputError, match="atol would read 2"):
        _xml.integer(el, "f25")


def test_unknown_element_is_an_error():
    text = _edit("<tank x=", "<xi:include href=\"other.xml\"/>\n  <tank x=")
    msg = _error(text)
    assert f"line {_line_of(text, '<xi:include')}, <xi:include>: unknown element" in msg
    assert "YASim 2020.3 stops" in msg


def test_missing_attribute_names_it():
    msg = _error(_edit('<thruster x="-6.5" y="0" z="0.2" vx="-1" vy="0" vz="0" thrust="50">',
                       '<thruster x="-6.5" y="0" z="0.2" vx="-1" vy="0" vz="0">'))
    assert re.search(r"line \d+, <thruster>: missing attribute thrust", msg)
    msg = _error(_edit('<ballast x="1.2" y="0" z="-0.2" mass="-60"/>',
                       '<ballast x="1.2" y="0" z="-0.2"/>'))
    assert "<ballast>: missing attribute mass or mass-lbs or mass-kg" in msg
    msg = _error(_edit('<hstab x="-6.0" y="0" z="0.1" chord="1.1"', '<hstab x="-6.0" y="0" '
                       'z="0.1"'))
    assert "<hstab>: missing attribute chord" in msg


def test_unknown_attributes_are_reported_in_one_warning():
    text = _edit('<tank x="-1.2" y="1.4" z="-0.2" capacity="250"/>',
                 '<tank x="-1.2" y="1.4" z="-0.2" capacity="250" colour="red" density="7"/>')
    with pytest.warns(fy.YasimWarning) as record:
        model = fy.parse_text(text, "w.xml")
    unread = [str(w.message) for w in record if "does not read" in str(w.message)]
    assert len(unread) == 1
    assert re.search(r"<tank> colour, density \(line \d+\)", unread[0])
    assert unread[0] in model.warnings


def test_elements_not_modelled_are_named():
    text = _edit("</airplane>", '<cockpit x="0" y="0" z="0"/><hook x="-5" y="0" z="-1"/>'
                 '<launchbar x="1" y="0" z="-1"/><hitch name="aerotow" x="2" y="0" z="0">'
                 '<tow length="40"/><winch/></hitch></airplane>')
    model = load_text(text)
    msg = [w for w in model.warnings if "does not model" in w][0]
    for tag in ("<gear> x3", "<cockpit>", "<hook>", "<launchbar>", "<hitch>", "<tow>",
                "<winch>"):
        assert tag in msg


def test_elements_out_of_place():
    # YASim applies a <stall> to the current object wherever it is: after a fuselage that
    # is still the last wing-like element, after a gear it is the gear (undefined)
    model = load_text(_edit("<ballast x=\"1.2\"", "<stall aoa=\"10\"/><ballast x=\"1.2\""))
    mstab = model.structure.wings[-1].sections[0]
    assert model.structure.sections[mstab].stall
    msg = _error(_edit("</airplane>", "<stall aoa=\"10\"/></airplane>"))
    assert "<stall>: applies to the last wing" in msg and "the last object is <gear>" in msg
    msg = _error(_edit("<tank x=\"-1.2\" y=\"1.4\"", "<actionpt x=\"0\" y=\"0\" z=\"0\"/>"
                       "<tank x=\"-1.2\" y=\"1.4\""))
    assert "<actionpt>: applies to the last <propeller>, <jet> or <thruster>" in msg
    msg = _error('<airplane mass="1"><control-input axis="/a" control="FLAP0"/></airplane>')
    assert "<control-input>: a control element needs an object" in msg
    msg = _error(_edit('control="SPOILER"', 'control="SPOILERS"'))
    assert "control: unknown control 'SPOILERS'" in msg


def test_whole_file_checks(tmp_path):
    assert "root element" in _error('<PropertyList><airplane mass="1"/></PropertyList>')
    assert "<approach>" in _error(re.sub(r"<approach.*?</approach>", "", SYNTHETIC,
                                         flags=re.S))
    no_tail = re.sub(r"<hstab.*?</hstab>", "", SYNTHETIC, flags=re.S)
    assert "a <wing> and an <hstab> are required" in _error(no_tail)
    assert "zero length" in _error(_edit('bx="-6.3" by="0" bz="0.15"', 'bx="1.8" by="0" bz="0"'))
    assert "idx: must index a <weight>" in _error(_edit('idx="1" weight-kg', 'idx="7" weight-kg'))
    big = tmp_path / "big.xml"
    big.write_bytes(b"<airplane>" + b" " * fy.MAX_FILE_BYTES + b"</airplane>")
    with pytest.raises(fj.InputError, match="limited to"):
        fy.parse(big)
    with pytest.raises(fj.InputError, match="cannot read the file"):
        fy.parse(tmp_path / "missing.xml")


def test_yasim_semantics_kept_and_reported():
    text = _edit('split="true"', 'split="false"')  # a presence flag: still splits
    text = _edit('<approach speed="55"', '<solve-weight idx="0" weight="999"/>\n'
                 '  <approach speed="55"', text)  # before any configuration: ignored
    model = load_text(text)
    assert any("split='false'" in w and "presence flag" in w for w in model.warnings)
    assert any("YASim's solver never uses it" in w for w in model.warnings)
    assert model.structure.controls.mappings[1].split
    weights = fy.mass_model(model.structure, model.numbers, "approach")
    assert 999 * LBS2KG not in [float(m) for m in weights.masses]


def test_str_input_with_a_declared_encoding():
    text = SYNTHETIC.replace('<?xml version="1.0"?>', '<?xml version="1.0" '
                             'encoding="ISO-8859-1"?>\n<!-- Fläche -->')
    model = load_text(text)
    assert model.structure.n_aero > 0
    latin = text.encode("iso-8859-1")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fy.YasimWarning)
        assert fy.parse_text(latin).structure.n_aero == model.structure.n_aero


def test_citations_of_docs_yasim_md_exist():
    root = pathlib.Path(__file__).resolve().parents[1]
    doc = (root / "docs" / "yasim.md").read_text()
    sections = set(re.findall(r"^#{2,3} (\d+(?:\.\d+)?)\.? ", doc, re.M))
    assert {str(i) for i in range(1, 13)} <= sections
    cited = []
    for path in sorted((root / "flightjax" / "yasim").glob("*.py")):
        for m in re.finditer(r"docs/yasim\.md, sections? (\d+(?:\.\d+)?)(?:-(\d+(?:\.\d+)?))?",
                             path.read_text()):
            cited += [(path.name, n) for n in m.groups() if n]
    assert cited and all(n in sections for _, n in cited), [c for c in cited
                                                            if c[1] not in sections]
