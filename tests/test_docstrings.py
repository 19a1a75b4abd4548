"""Every public function and class has a docstring; those that take or hold arrays say
their shapes or units.

Public means: exported from ``flightjax`` (``dir(flightjax)`` without leading underscore)
and the ``__all__`` of the public submodules ``flightjax.rotations``, ``flightjax.manoeuvres``
and ``flightjax.jsbsim``, plus the public methods and properties of every public class.
The shapes-and-units check is a light heuristic: the docstring contains a parenthesis and
one of the unit or shape words below (``(3,)``, ``()``, ``shape``, ``m``, ``s``, ``rad``,
``N``, ``kg``, ``m/s``, ...).
"""

import inspect
import re

import pytest

import flightjax as fj

SUBMODULES = ("rotations", "manoeuvres", "jsbsim")
UNIT_OR_SHAPE = re.compile(
    r"\b(shape|scalar|rad|kg|m|s|N|W|Pa|K|deg|J|Hz)\b"  # units, 'shape', 'scalar'
    r"|\(\s*\)|\(\d|\([nNp*]|m/s|m\^2"  # (), (3,), (n, ...), (N, 3), (*batch, ...), (p,)
)

# Public names that neither take nor hold arrays (files, text, names, exceptions and
# warnings, manoeuvres built from scalar times), or that only forward to a function that
# documents the same arguments: docstring required, the shapes-and-units check not.
NO_ARRAYS = {
    "flightjax": {
        "ConfigError", "DataRepairWarning", "IdentifiabilityWarning", "InputError",
        "TrimError", "SimulationError",  # exceptions and warnings
        "load_aircraft", "parse_aircraft", "save_aircraft", "format_aircraft",  # config text
        "load_flight", "load_flights", "read_csv", "read_npz", "write_csv", "write_npz",
        "coefficient_names",  # names of coefficients
        "make_problem",  # the arguments of flightjax.fit, documented there
    },
    "flightjax.manoeuvres": {"Manoeuvre", "Pulse", "Ramp", "pulse", "step", "ramp", "doublet",
                             "input_3211", "throttle_step", "stall_entry"},
    "flightjax.jsbsim": {"JSBSimTrimError"},
    "flightjax.rotations": set(),
}


def public_objects():
    """(module name, name, object) of every public function and class."""
    found = []
    for name in sorted(n for n in dir(fj) if not n.startswith("_")):
        found.append(("flightjax", name, getattr(fj, name)))
    for sub in SUBMODULES:
        mod = getattr(fj, sub)
        found += [(f"flightjax.{sub}", name, getattr(mod, name)) for name in mod.__all__]
    return [(m, n, o) for m, n, o in found
            if not inspect.ismodule(o) and (inspect.isclass(o) or callable(o))]


OBJECTS = public_objects()


def own_doc(name, obj) -> str:
    """The object's docstring, '' if missing or generated (NamedTuple/dataclass signature)."""
    doc = (obj.__doc__ or "").strip()
    return "" if doc.startswith(f"{name}(") else doc


@pytest.mark.parametrize(("module", "name", "obj"), OBJECTS,
                         ids=[f"{m}.{n}" for m, n, _ in OBJECTS])
def test_public_object_has_docstring_with_shapes_or_units(module, name, obj):
    doc = own_doc(name, obj)
    assert doc, f"{module}.{name} has no docstring"
    if name not in NO_ARRAYS[module]:
        assert "(" in doc and UNIT_OR_SHAPE.search(doc), (
            f"{module}.{name}: the docstring names no shapes or units")
    if inspect.isclass(obj) and not issubclass(obj, BaseException):
        for attr, member in vars(obj).items():
            if attr.startswith("_"):
                continue
            fn = member.fget if isinstance(member, property) else getattr(
                member, "__func__", member)
            if inspect.isfunction(fn):
                assert (fn.__doc__ or "").strip(), f"{module}.{name}.{attr} has no docstring"


def test_no_array_list_names_only_public_objects():
    public = {(m, n) for m, n, _ in OBJECTS}
    stale = [(m, n) for m, names in NO_ARRAYS.items() for n in names if (m, n) not in public]
    assert not stale, f"NO_ARRAYS lists names that are not public (any more): {stale}"
