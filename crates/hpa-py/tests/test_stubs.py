"""The type stubs (_hpa.pyi) list the same parameters, in the same order and of the same kind,
as the compiled module: an editor's completion and a type checker see every keyword."""

import ast
import inspect
import pathlib

import pytest

import hpa._hpa as compiled

# The source tree's stubs (the wheel under test is built from them, and carries a copy).
STUBS = pathlib.Path(__file__).resolve().parents[1] / "python" / "hpa" / "_hpa.pyi"

KINDS = {
    "posonlyargs": inspect.Parameter.POSITIONAL_ONLY,
    "args": inspect.Parameter.POSITIONAL_OR_KEYWORD,
    "kwonlyargs": inspect.Parameter.KEYWORD_ONLY,
}


def stub_parameters(node):
    """(name, kind) of a stub's `def`, without `self`."""
    out = []
    for field, kind in KINDS.items():
        out += [(a.arg, kind) for a in getattr(node.args, field)]
    if node.args.vararg:
        out.insert(len(node.args.posonlyargs) + len(node.args.args),
                   (node.args.vararg.arg, inspect.Parameter.VAR_POSITIONAL))
    if node.args.kwarg:
        out.append((node.args.kwarg.arg, inspect.Parameter.VAR_KEYWORD))
    return [(n, k) for n, k in out if n != "self"]


def runtime_parameters(obj):
    """(name, kind) of the compiled callable, without `self`; `self, /` counts as positional."""
    params = inspect.signature(obj).parameters.values()
    return [(p.name, p.kind if p.kind != inspect.Parameter.POSITIONAL_ONLY else
             inspect.Parameter.POSITIONAL_OR_KEYWORD) for p in params if p.name != "self"]


def stubbed_callables():
    """(qualified name, stub def node, compiled object) for every function and method stubbed."""
    tree = ast.parse(STUBS.read_text())
    out = []
    for node in tree.body:
        if isinstance(node, ast.FunctionDef):
            out.append((node.name, node, getattr(compiled, node.name)))
        elif isinstance(node, ast.ClassDef) and hasattr(compiled, node.name):
            cls = getattr(compiled, node.name)
            for item in node.body:
                if not isinstance(item, ast.FunctionDef):
                    continue
                decorators = {getattr(d, "id", None) for d in item.decorator_list}
                if "property" in decorators:
                    assert isinstance(inspect.getattr_static(cls, item.name), property) or hasattr(cls, item.name)
                    continue
                target = cls if item.name == "__init__" else getattr(cls, item.name)
                out.append((f"{node.name}.{item.name}", item, target))
    return out


CALLABLES = stubbed_callables()


def test_every_public_callable_is_stubbed():
    stubbed = {name.split(".")[0] for name, _, _ in CALLABLES}
    public = {n for n in dir(compiled) if not n.startswith("_") and callable(getattr(compiled, n))}
    assert public <= stubbed, f"not in _hpa.pyi: {sorted(public - stubbed)}"


@pytest.mark.parametrize("name,node,obj", CALLABLES, ids=[c[0] for c in CALLABLES])
def test_stub_matches_compiled_signature(name, node, obj):
    stub = [(n, inspect.Parameter.POSITIONAL_OR_KEYWORD if k == inspect.Parameter.POSITIONAL_ONLY else k)
            for n, k in stub_parameters(node)]
    runtime = runtime_parameters(obj)
    missing = [n for n, _ in runtime if n not in dict(stub)]
    extra = [n for n, _ in stub if n not in dict(runtime)]
    assert (missing, extra) == ([], []), f"{name}: not stubbed {missing}, stubbed but absent {extra}"
    assert stub == runtime, f"{name}: order or kind differs"
