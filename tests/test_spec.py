"""docs/model.md is the specification: every citation of it in the code exists there, every
physics function cites it, and nothing in the project points outside the repository."""

import ast
import pathlib
import re

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
MODEL = (ROOT / "docs" / "model.md").read_text()
SOURCES = sorted((ROOT / "flightjax").rglob("*.py"))

# what docs/model.md defines: "## 3." / "### 3.7" headings, "**(3.5)**" equations,
# "**table 3.1**" tables
SECTIONS = set(re.findall(r"^#{2,3} (\d+(?:\.\d+)?)\.? ", MODEL, re.M))
EQUATIONS = set(re.findall(r"\*\*\((\d+\.\d+)\)\*\*", MODEL))
TABLES = set(re.findall(r"\*\*table (\d+\.\d+)\*\*", MODEL))

# a citation: "docs/model.md" then, within the same sentence, "section 3", "sections 3-5",
# "equation 3.5", "equations 4.6-4.10", "table 3.1"
CITATION = re.compile(r"docs/model\.md[^.]*?(?:\.\d[^.]*?)*?(section|equation|table)s?"
                      r"\s+(\d+(?:\.\d+)?)(?:\s*-\s*(\d+(?:\.\d+)?))?", re.S)
REFERENCE = re.compile(r"\b(section|equation|table)s?\s+(\d+(?:\.\d+)?)"
                       r"(?:\s*(?:-|and)\s*(\d+(?:\.\d+)?))?")


def _citations(text):
    """(kind, number) of every docs/model.md reference: in a sentence that names
    docs/model.md, every "section N", "equations N.M-N.K", "table N.M"."""
    out = []
    for m in re.finditer(r"docs/model\.md", text):
        # the rest of the parenthesis or sentence after the file name
        tail = re.split(r"\)|\n\s*\n|\. [A-Z]", text[m.end():m.end() + 200])[0]
        for kind, a, b in REFERENCE.findall(tail):
            out.append((kind, a))
            if b:
                out.append((kind, b))
    return out


def _defined(kind, number):
    if kind == "section":
        return number in SECTIONS
    if kind == "equation":
        return number in EQUATIONS
    return number in TABLES


def test_the_specification_defines_what_it_is_cited_for():
    assert {"1", "2", "3", "3.7", "4", "4.1", "5", "6", "7", "8", "9", "10"} <= SECTIONS
    assert {"1.1", "1.2", "1.3", "2.4", "3.4", "3.5", "4.5", "5.2", "6.2", "8.2"} <= EQUATIONS
    assert "3.1" in TABLES


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_citation_of_docs_model_md_exists(path):
    missing = [(k, n) for k, n in _citations(path.read_text()) if not _defined(k, n)]
    assert not missing, f"{path.name} cites what docs/model.md does not define: {missing}"


def test_citations_are_found():
    """The citation scanner itself: it finds the forms the code uses."""
    text = ("(docs/model.md, equations 4.6-4.10) and (docs/model.md, section 7, applied)"
            " (docs/model.md, table 3.1)")
    assert _citations(text) == [("equation", "4.6"), ("equation", "4.10"),
                                ("section", "7"), ("table", "3.1")]
    assert not _defined("equation", "99.1") and _defined("equation", "3.5")


def _public_functions(path):
    tree = ast.parse(path.read_text())
    for node in tree.body:
        if isinstance(node, ast.FunctionDef | ast.ClassDef) and not node.name.startswith("_"):
            yield node.name, ast.get_docstring(node) or ""


PHYSICS = [p for p in sorted((ROOT / "flightjax" / "_physics").glob("*.py"))
           if p.name not in ("__init__.py",)]


@pytest.mark.parametrize("path", PHYSICS, ids=lambda p: p.name)
def test_each_physics_function_cites_its_section(path):
    """Every public function and class of the physics kernel names, in its own docstring,
    the place in docs/model.md that specifies it; so does every module."""
    module_doc = ast.get_docstring(ast.parse(path.read_text())) or ""
    uncited = [name for name, doc in _public_functions(path) if "docs/model.md" not in doc]
    assert not uncited, f"{path.name}: no docs/model.md citation for {uncited}"
    assert "docs/model.md" in module_doc, f"{path.name}: the module docstring cites nothing"


def test_nothing_points_outside_the_repository():
    """A user's clone has only the repository: no file may refer to ../shared or to a
    specification kept elsewhere."""
    bad = []
    for path in ROOT.rglob("*"):
        if (path.suffix not in (".py", ".md", ".toml", ".ipynb", ".cfg", ".txt")
                or any(part.startswith(".") for part in path.relative_to(ROOT).parts)):
            continue
        text = path.read_text(errors="replace")
        for pattern in ("../shared", "MODEL.md"):
            if pattern in text and path.name != "test_spec.py":
                bad.append((str(path.relative_to(ROOT)), pattern))
    assert not bad, bad
