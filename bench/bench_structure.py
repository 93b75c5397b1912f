"""Structure counts of ``georeg/`` (issue 10's targets): functions longer than 120 lines and
functions with more than 8 parameters outside an options struct.

    python bench/bench_structure.py [--limit-lines 120] [--limit-params 8] [--list]

Exempt, as the issue says: click commands (a parameter per option; decorated with
``@click.command`` / ``@<group>.command`` or ``@handle_errors``) and compiled kernels
(decorated with ``@jit``/``@njit``/``@kernel``, or in a ``_kernels.py`` module). Parameters
count every named argument (positional, keyword-only; ``self``/``cls`` excluded, ``*args`` and
``**kwargs`` count one each). Lines run from the ``def`` to the function's last line,
docstring included. Prints the counts and, with ``--list``, each offender.
"""

from __future__ import annotations

import argparse
import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _decorator_names(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> list[str]:
    names: list[str] = []
    for d in fn.decorator_list:
        node = d.func if isinstance(d, ast.Call) else d
        names.append(ast.unparse(node))
    return names


def _exempt(fn: ast.FunctionDef | ast.AsyncFunctionDef, path: Path) -> bool:
    if path.name == "_kernels.py":
        return True
    for name in _decorator_names(fn):
        last = name.rsplit(".", 1)[-1]
        if last in ("command", "group", "handle_errors", "jit", "njit", "kernel", "vectorize"):
            return True
    return False


def _n_params(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    a = fn.args
    named = [*a.posonlyargs, *a.args, *a.kwonlyargs]
    n = len([p for p in named if p.arg not in ("self", "cls")])
    return n + (a.vararg is not None) + (a.kwarg is not None)


def scan(
    root: Path, limit_lines: int, limit_params: int
) -> tuple[int, list[tuple[str, int]], list[tuple[str, int]]]:
    """(functions scanned, [(name, lines)] too long, [(name, params)] too many)."""
    long: list[tuple[str, int]] = []
    wide: list[tuple[str, int]] = []
    total = 0
    for path in sorted(root.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                continue
            total += 1
            if _exempt(node, path):
                continue
            where = f"{path.relative_to(root.parent)}:{node.lineno} {node.name}"
            lines = (node.end_lineno or node.lineno) - node.lineno + 1
            if lines > limit_lines:
                long.append((where, lines))
            n = _n_params(node)
            if n > limit_params:
                wide.append((where, n))
    return total, long, wide


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--limit-lines", type=int, default=120)
    ap.add_argument("--limit-params", type=int, default=8)
    ap.add_argument("--list", action="store_true", help="name every offender")
    args = ap.parse_args(argv)
    total, long, wide = scan(ROOT / "georeg", args.limit_lines, args.limit_params)
    print(f"functions in georeg/: {total}")
    print(f"longer than {args.limit_lines} lines: {len(long)}")
    print(f"more than {args.limit_params} parameters: {len(wide)}")
    if args.list:
        for name, n in sorted(long, key=lambda t: -t[1]):
            print(f"  long  {n:4d}  {name}")
        for name, n in sorted(wide, key=lambda t: -t[1]):
            print(f"  wide  {n:4d}  {name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
