"""The shape of the package's code: the longest functions and those with the most
parameters (the architecture's limits: under 120 lines without the docstring, at most
8 parameters), from the source alone.

Usage::

    python benchmarks/code_shape.py [--top 10] [PACKAGE_DIR]
"""

from __future__ import annotations

import argparse
import ast
from pathlib import Path


def functions(root: Path) -> list[tuple[int, int, str, int]]:
    """``(lines without the docstring, parameters without self/cls, where, required
    parameters: those without a default)`` of every function under ``root``."""
    rows = []
    for path in sorted(root.rglob("*.py")):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                continue
            body = node.body
            first = body[0]
            has_doc = isinstance(first, ast.Expr) and isinstance(
                getattr(first, "value", None), ast.Constant
            )
            start = body[1].lineno if has_doc and len(body) > 1 else first.lineno
            assert node.end_lineno is not None
            args = node.args
            names = [a.arg for a in (*args.posonlyargs, *args.args, *args.kwonlyargs)]
            bound = 1 if names and names[0] in ("self", "cls") else 0
            params = len(names) - bound
            positional = len(args.posonlyargs) + len(args.args)
            required = (
                positional - len(args.defaults) + sum(d is None for d in args.kw_defaults) - bound
            )
            where = f"{path.relative_to(root.parent)}:{node.lineno} {node.name}"
            rows.append((node.end_lineno - start + 1, params, where, required))
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "root", nargs="?", default=str(Path(__file__).resolve().parents[1] / "filmplan")
    )
    ap.add_argument("--top", type=int, default=10)
    args = ap.parse_args(argv)
    root = Path(args.root)
    rows = functions(root)
    print(f"| longest functions in {root.name}/ | lines | parameters |\n|---|---|---|")
    for lines, params, where, _ in sorted(rows, reverse=True)[: args.top]:
        print(f"| `{where}` | {lines} | {params} |")
    wide = sorted((r for r in rows if r[1] > 8), key=lambda r: -r[1])
    print(
        f"\n{len(wide)} functions take more than 8 parameters (required ones in brackets):",
        ", ".join(f"`{w.split()[-1]}` {p} ({q})" for _, p, w, q in wide),
    )
    need = [r for r in rows if r[3] > 8]
    print(
        f"\n{len(need)} functions require more than 8 parameters (none with a default):",
        ", ".join(f"`{w.split()[-1]}` {q}" for _, _, w, q in need) or "none",
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
