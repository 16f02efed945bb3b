"""The public API's numpydoc docstrings against the signatures (after python-control's docstring test).

Each object listed must have a docstring whose "Parameters" section names every parameter of
its signature (``self``/``cls`` aside; ``*args`` and ``**kwargs`` written with or without their
stars) and nothing the signature does not have, and a "Returns" (or "Yields") section when it
returns something: an annotation other than ``None``, or, without one, a ``return`` with a
value in its body.  A class documents its constructor's parameters in the class docstring; a
dataclass may list its fields under "Attributes" instead.  The public methods of each listed
class are checked too.
"""

from __future__ import annotations

import ast
import dataclasses
import importlib
import inspect
import textwrap

import pytest

CLASSES = ["mmbc_casadi.model.Model", "mmbc_casadi.loop.closed_loop.Result", "mmbc_casadi.loop.closed_loop.Run",
           "mmbc_casadi.sim.plant.Plant", "mmbc_casadi.estimators.Estimator", "mmbc_casadi.estimators.Sample",
           "mmbc_casadi.estimators.Setup", "mmbc_casadi.estimators.delta_mmae.DeltaMMAE",
           "mmbc_casadi.estimators.delta_mmae.BankPosterior", "mmbc_casadi.estimators.centroid.CentroidMMAE",
           "mmbc_casadi.config.scenario.Scenario", "mmbc_casadi.loop.controller.Controller",
           "mmbc_casadi.sim.trajectory.Trajectory", "mmbc_casadi.config.settings.ControlSettings",
           "mmbc_casadi.loop.replay.Log", "mmbc_casadi.loop.replay.Estimates"]
FUNCTIONS = ["mmbc_casadi.load_model", "mmbc_casadi.simulate", "mmbc_casadi.estimators.register",
             "mmbc_casadi.estimators.lookup", "mmbc_casadi.config.scenario.parse_scenario",
             "mmbc_casadi.loop.replay.estimate_log", "mmbc_casadi.loop.export_c.config_header",
             "mmbc_casadi.loop.export_c.export_files", "mmbc_casadi.estimators.base.estimator_options",
             "mmbc_casadi.estimators.base.fused_family"]



def resolve(path: str) -> object:
    """The object named by a dotted ``path``: the longest importable module prefix, then attributes."""
    parts = path.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for name in parts[i:]:
            obj = getattr(obj, name)
        return obj
    raise ImportError(path)


def public_methods(cls: type) -> list[str]:
    """Names of the functions defined in ``cls`` itself that do not start with an underscore (no properties)."""
    return sorted(name for name, member in vars(cls).items()
                  if not name.startswith("_") and inspect.isfunction(getattr(member, "__func__", member)))


def api() -> list[str]:
    names = list(FUNCTIONS)
    for path in CLASSES:
        names += [path, *(f"{path}.{m}" for m in public_methods(resolve(path)))]
    return names


def sections(doc: str) -> dict[str, list[str]]:
    """numpydoc sections of a cleaned docstring: ``{title: lines}``, a title being a line underlined by dashes."""
    lines = doc.splitlines()
    out: dict[str, list[str]] = {}
    current: list[str] | None = None
    i = 0
    while i < len(lines):
        underline = lines[i + 1].strip() if i + 1 < len(lines) else ""
        if lines[i].strip() and len(underline) >= 3 and set(underline) == {"-"}:
            current = out.setdefault(lines[i].strip(), [])
            i += 2
            continue
        if current is not None:
            current.append(lines[i])
        i += 1
    return out


def documented_names(lines: list[str]) -> list[str]:
    """Names in a Parameters-like section: unindented ``name : type`` or ``name1, name2 : type`` lines."""
    names = []
    for line in lines:
        if line.strip() and not line[0].isspace():
            head = line.split(" : ", 1)[0].rstrip(":").strip()
            names += [n.strip() for n in head.split(",")]
    return names


def signature_names(obj: object) -> list[str]:
    """Parameters of ``obj``'s signature, ``self``/``cls`` aside, ``*args``/``**kwargs`` with their stars."""
    params = list(inspect.signature(obj).parameters.values())
    if not inspect.isclass(obj) and params and params[0].name in ("self", "cls"):
        params = params[1:]
    stars = {inspect.Parameter.VAR_POSITIONAL: "*", inspect.Parameter.VAR_KEYWORD: "**"}
    return [stars.get(p.kind, "") + p.name for p in params]


def returns_something(func: object) -> bool:
    """True when ``func`` is annotated to return anything but None, or, unannotated, returns or yields a value."""
    annotation = inspect.signature(func).return_annotation
    if annotation is not inspect.Signature.empty:
        return annotation not in (None, "None")
    tree = ast.parse(textwrap.dedent(inspect.getsource(func))).body[0]
    nested = (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda, ast.ClassDef)

    def walk(node: ast.AST):
        for child in ast.iter_child_nodes(node):
            if not isinstance(child, nested):
                yield child
                yield from walk(child)

    return any(isinstance(n, (ast.Yield, ast.YieldFrom)) or (isinstance(n, ast.Return) and n.value is not None
               and not (isinstance(n.value, ast.Constant) and n.value.value is None)) for n in walk(tree))


def problems(obj: object) -> list[str]:
    """What is wrong with ``obj``'s docstring; empty when nothing is."""
    doc = inspect.getdoc(obj)
    if not doc or (inspect.isclass(obj) and doc == inspect.getdoc(object)):
        return ["no docstring"]
    if inspect.isclass(obj) and dataclasses.is_dataclass(obj) and doc.startswith(f"{obj.__name__}("):
        return ["no docstring (only the dataclass's generated signature)"]
    secs = sections(doc)
    found = []
    wanted = signature_names(obj)
    given = documented_names(secs.get("Parameters", []) + secs.get("Other Parameters", []))
    bare_given = {n.lstrip("*") for n in given}
    also = set(documented_names(secs.get("Attributes", []))) if dataclasses.is_dataclass(obj) else set()
    missing = [n for n in wanted if n.lstrip("*") not in bare_given | also]
    if missing:
        found.append(f"parameters not documented: {', '.join(missing)}")
    extra = [n for n in given if n.lstrip("*") not in {w.lstrip("*") for w in wanted}]
    if extra:
        found.append(f"documented but not in the signature: {', '.join(extra)}")
    if not inspect.isclass(obj) and returns_something(obj) and not ({"Returns", "Yields"} & set(secs)):
        found.append("returns a value but has no Returns section")
    return found


@pytest.mark.parametrize("path", api())
def test_docstring_matches_signature(path):
    assert problems(resolve(path)) == []


# The checker itself, on docstrings made for it.

def _good(a, b=1, *args, c, **kwargs) -> int:
    """Summary.

    Parameters
    ----------
    a, b : int
        Two numbers.
    *args : float
        More.
    c : str
        Keyword only.
    **kwargs
        Passed on.

    Returns
    -------
    int
        The sum.
    """
    return a


def _missing_and_extra(a, b):
    """Summary.

    Parameters
    ----------
    a : int
        Documented.
    z : int
        Not a parameter.
    """
    return a + b


def _no_sections(a):
    """One line about ``a``."""


class _Widget:
    """A widget.

    Parameters
    ----------
    size : float
        How big.
    """

    def __init__(self, size: float) -> None:
        self.size = size

    def grow(self, by):
        """Grow by ``by``; returns nothing.

        Parameters
        ----------
        by : float
            How much.
        """
        def helper():
            return 1  # a nested function's return is not the method's

        self.size += by * helper()


@dataclasses.dataclass
class _Fields:
    """Fields.

    Attributes
    ----------
    x : float
        A field.
    y : float
        Another.
    """

    x: float
    y: float = 0.0


@dataclasses.dataclass
class _Bare:
    x: float


def test_the_checker_accepts_complete_docstrings():
    for obj in (_good, _Widget, _Widget.grow, _Fields):
        assert problems(obj) == [], obj


def test_the_checker_names_what_is_wrong():
    assert problems(_missing_and_extra) == ["parameters not documented: b",
                                            "documented but not in the signature: z",
                                            "returns a value but has no Returns section"]
    assert problems(_no_sections) == ["parameters not documented: a"]
    assert problems(_Bare) == ["no docstring (only the dataclass's generated signature)"]
