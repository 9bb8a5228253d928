"""Every public function and class has a docstring; every function parameter is documented.

Modelled on python-control's ``test_docstrings.py``: the names are those of ``nicert.__all__``
(and the public methods those classes define) and the parameters are looked up in the
numpydoc ``Parameters`` section (a line such as ``k_h : float`` or ``num, den : array_like``).
"""

from __future__ import annotations

import inspect
import re
from collections.abc import Callable
from typing import Any

import pytest

import nicert

#: Public functions whose docstrings (in modules owned by others) do not document every
#: parameter yet, with the parameters that are missing. Listed to their owners; remove an
#: entry once fixed (``xfail(strict=False)``: a fix shows up as XPASS, not as a failure).
KNOWN_UNDOCUMENTED: dict[str, tuple[str, ...]] = {}

_SECTION = re.compile(r"^(?P<title>[A-Z][A-Za-z ]+)\n-{3,}\s*$", re.MULTILINE)


def _public(kind: Callable[[Any], bool]) -> list[str]:
    return sorted(n for n in nicert.__all__ if kind(getattr(nicert, n)))


FUNCTIONS = _public(inspect.isfunction)
CLASSES = _public(inspect.isclass)


def _methods() -> dict[str, Callable[..., Any]]:
    """Public methods (plain, class and static) defined by the public classes themselves."""
    out: dict[str, Callable[..., Any]] = {}
    for cname in CLASSES:
        for mname, raw in vars(getattr(nicert, cname)).items():
            func = raw.__func__ if isinstance(raw, classmethod | staticmethod) else raw
            if not mname.startswith("_") and inspect.isfunction(func):
                out[f"{cname}.{mname}"] = func
    return out


METHODS = _methods()


def documented_parameters(doc: str) -> set[str]:
    """Names listed in the numpydoc ``Parameters`` section of ``doc``.

    Parameters
    ----------
    doc : str
        A docstring (already dedented with :func:`inspect.cleandoc`).

    Returns
    -------
    set of str
        Every name of a parameter line; ``"a, b : type"`` gives ``{"a", "b"}`` and
        ``"*args"`` gives ``{"args"}``.
    """
    sections = list(_SECTION.finditer(doc))
    for i, sec in enumerate(sections):
        if sec.group("title").strip() not in ("Parameters", "Other Parameters"):
            continue
        end = sections[i + 1].start() if i + 1 < len(sections) else len(doc)
        body = doc[sec.end():end]
        names: set[str] = set()
        for line in body.splitlines():
            if not line.strip() or line.startswith((" ", "\t")):
                continue  # blank or description line
            head = line.split(" : ")[0] if " : " in line else line
            for part in head.split(","):
                names.add(part.strip().lstrip("*"))
        return names
    return set()


def _missing(func: Callable[..., Any]) -> list[str]:
    doc = inspect.cleandoc(func.__doc__ or "")
    params = [p for p in inspect.signature(func).parameters if p not in ("self", "cls")]
    have = documented_parameters(doc)
    return [p for p in params if p not in have]


def test_parser_reads_numpydoc() -> None:
    doc = inspect.cleandoc(
        """Summary.

        Parameters
        ----------
        a, b : float
            Two numbers.
        *args : int
        flag
            A flag.

        Returns
        -------
        out : float
        """
    )
    assert documented_parameters(doc) == {"a", "b", "args", "flag"}
    assert documented_parameters("No sections here.") == set()


def test_public_names_found() -> None:
    # the split below must not silently test nothing
    assert "certify" in FUNCTIONS
    assert "NICertificate" in CLASSES
    assert "Plant.from_tf" in METHODS


@pytest.mark.parametrize("name", FUNCTIONS + CLASSES)
def test_has_docstring(name: str) -> None:
    obj = getattr(nicert, name)
    doc = inspect.getdoc(obj)
    assert doc and doc.strip(), f"nicert.{name} has no docstring"


def _param_cases(names: list[str]) -> list[Any]:
    cases = []
    for name in names:
        marks = []
        if name in KNOWN_UNDOCUMENTED:
            marks.append(pytest.mark.xfail(
                strict=False,
                reason=f"undocumented: {', '.join(KNOWN_UNDOCUMENTED[name])} (reported)"))
        cases.append(pytest.param(name, marks=marks, id=name))
    return cases


@pytest.mark.parametrize("name", _param_cases(FUNCTIONS))
def test_parameters_documented(name: str) -> None:
    func = getattr(nicert, name)
    missing = _missing(func)
    assert not missing, f"nicert.{name}: parameters not in 'Parameters': {missing}"


@pytest.mark.parametrize("name", sorted(METHODS))
def test_method_has_docstring(name: str) -> None:
    assert inspect.getdoc(METHODS[name]), f"nicert.{name} has no docstring"


@pytest.mark.parametrize("name", _param_cases(sorted(METHODS)))
def test_method_parameters_documented(name: str) -> None:
    missing = _missing(METHODS[name])
    assert not missing, f"nicert.{name}: parameters not in 'Parameters': {missing}"


def test_known_undocumented_are_public() -> None:
    # a stale entry (renamed or removed method) would hide nothing and should go
    stale = sorted(set(KNOWN_UNDOCUMENTED) - set(METHODS) - set(FUNCTIONS))
    assert not stale, f"KNOWN_UNDOCUMENTED lists names that are not public: {stale}"
