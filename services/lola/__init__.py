"""Argus Lola: the stream runtime verification language (see LANGUAGE.md).

Front door, one function per stopping point of the pipeline (services/lola/pipeline.py):
`parse` (syntax tree), `check` (typed HIR: names, types, overloads), `plan` (well-formed,
memory and cost bounds, evaluation schedule), `compile_spec` (generated monitor code).
Every function raises only `LolaError` for bad input; `str(err)` is the rendered report.
"""

from __future__ import annotations

import sys
import types

TYPE_CHECKING = False  # (typing itself is a few ms of a cached native replay's start)
if TYPE_CHECKING:  # the stages import on first use: `import services.lola` stays light
    from .analysis.types import Typed
    from .ast import Spec
    from .diagnostics import Diagnostic, LolaError, LolaRuntimeError, Span, render
    from .plan import Plan

# names this package hands out from its submodules, imported on first use: diagnostics and
# plan cost dataclasses (inspect, ast, dis) -- most of a cached `argus replay --native` start,
# which needs neither
_LAZY = {"Diagnostic": "diagnostics", "LolaError": "diagnostics",
         "LolaRuntimeError": "diagnostics", "Span": "diagnostics", "render": "diagnostics",
         "Plan": "plan", "InputError": "runtime"}


class _FrontDoor(types.ModuleType):
    """This package: `services.lola.plan` stays the function below when the submodule of the
    same name is first imported (the import system then sets the package's attribute to the
    submodule; it used to be imported before `def plan`, which is what kept the function)."""

    def __setattr__(self, name: str, value) -> None:
        if name == "plan" and isinstance(value, types.ModuleType):
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _FrontDoor

MAX_SOURCE = 1_000_000


def _guard(fn, source: str, filename: str):
    """Run a compiler stage; anything but LolaError is a compiler bug, reported as one."""
    from .diagnostics import Diagnostic, LolaError, Span

    if not isinstance(source, str):
        raise LolaError([Diagnostic("spec source must be text", Span.none())], "", filename)
    if len(source) > MAX_SOURCE:
        raise LolaError([Diagnostic(f"spec is larger than {MAX_SOURCE} characters",
                                    Span.none())], "", filename)
    try:
        return fn()
    except LolaError:
        raise
    except RecursionError:
        raise LolaError([Diagnostic("spec nested too deeply to compile", Span.none())],
                        source, filename) from None
    except Exception as err:  # a bug in the compiler: still a LolaError, clearly labelled
        raise LolaError([Diagnostic(f"internal compiler error: {type(err).__name__}: {err}",
                                    Span.none())], source, filename) from err


def _name(filename: str, name: str | None) -> str | None:
    if name:
        return name
    if filename and not filename.startswith("<"):
        from pathlib import Path  # here: a cached native replay's start imports no pathlib

        return Path(filename).stem
    return None


def parse(source: str, filename: str = "<spec>") -> Spec:
    from .pipeline import to_ast
    return _guard(lambda: to_ast(source, filename), source, filename)


def check(source: str, filename: str = "<spec>", name: str | None = None) -> Typed:
    from .pipeline import to_ast, to_typed
    return _guard(lambda: to_typed(to_ast(source, filename), _name(filename, name)), source,
                  filename)


def plan(source: str, filename: str = "<spec>", name: str | None = None) -> Plan:
    from .pipeline import to_ast, to_plan
    return _guard(lambda: to_plan(to_ast(source, filename), _name(filename, name)), source,
                  filename)


def compile_spec(source: str, filename: str = "<spec>", name: str | None = None):
    """Check, plan and generate code; returns a `CompiledSpec` (see LANGUAGE.md Python API)."""
    from .pipeline import to_ast, to_plan
    from .runtime import CompiledSpec

    def run():
        p = to_plan(to_ast(source, filename), _name(filename, name))
        return CompiledSpec(p)

    spec = _guard(run, source, filename)
    if name is None and _name(filename, None) is None:
        spec.name = "spec"
    return spec


def __getattr__(name: str):
    """The names of `_LAZY`, imported on first use (the front door stays light)."""
    if name in _LAZY:
        from importlib import import_module

        return getattr(import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(name)


__all__ = [
    "Diagnostic",
    "InputError",
    "LolaError",
    "LolaRuntimeError",
    "Span",
    "check",
    "compile_spec",
    "parse",
    "plan",
    "render",
]
