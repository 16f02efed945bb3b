"""Split the generated C into parts that compile in parallel, in the same file.

CasADi writes one C file whose cost to compile is a few large functions (the transition, the
covariance update, the fused banks' pieces, the 32 bank updates).  :func:`partition` wraps every
function of that file in ``#if`` guards on the macro ``MMBC_PART`` (functions next to each other in the same parts
under one guard) so that ``cc -c -DMMBC_PART=p``
(p = 1 .. :data:`PARTS`) compiles part p only: each kernel's entry point and the functions it calls
(its closure), the kernels shared out so that the largest part is as small as it can be made
greedily.  A function several parts call is compiled in each of them (it is ``static``); CasADi's
small global helpers (``casadi_sq``, ``casadi_copy``, ...) are defined in part 1 and ``static`` in
the others; the other exported functions (sizes, names, sparsities) are in part 1.  Without
``MMBC_PART`` the file compiles whole, as before: the C example, the bench programs and
``make -C codegen warnings`` see CasADi's code unchanged.  The loader compiles the parts at once
and links their objects (``runtime.compiler``), halving the first-use compile on two cores.
"""

from __future__ import annotations

import re

PARTS = 2
"""Parts of a library's C (the development machine has 2 cores)."""

MARKER = f"#define MMBC_PARTS {PARTS}"
"""The line that tells the compiler a C file is partitioned, and into how many parts."""

_START = re.compile(r"^(?:static int casadi_f(\d+)\(|CASADI_SYMBOL_EXPORT [^(]*?\b(\w+)\()")
_CALL = re.compile(r"\bcasadi_f(\d+)\(")
_HELPER = re.compile(r"^(?:casadi_real|casadi_int|void|int) casadi_\w+\(")

HEADER = f"""
/* Added by python -m mmbc_casadi.codegen: the functions are grouped into {PARTS} parts that compile in parallel
   (cc -c -DMMBC_PART=p, p = 1..{PARTS}, then one link); without MMBC_PART the file compiles whole. */
{MARKER}
#if defined(MMBC_PART) && MMBC_PART > 1
#define MMBC_PART_LOCAL static
#else
#define MMBC_PART_LOCAL
#endif
"""


def _blocks(lines: list[str]) -> list[tuple[int, int, str | None, str | None]]:
    """(first line, last line, casadi_f number or None, exported name or None) of every top-level function."""
    found, i = [], 0
    while i < len(lines):
        m = _START.match(lines[i])
        if m and "{" in lines[i]:
            j = i
            if lines[i].count("{") != lines[i].count("}"):
                j = next(k for k in range(i + 1, len(lines)) if lines[k] == "}")
            found.append((i, j, m.group(1), m.group(2)))
            i = j + 1
        else:
            i += 1
    return found


def _closure(roots: set[str], calls: dict[str, set[str]]) -> set[str]:
    seen, todo = set(), list(roots)
    while todo:
        f = todo.pop()
        if f not in seen:
            seen.add(f)
            todo.extend(calls.get(f, ()))
    return seen


def partition(c_text: str, kernels: list[str], prefix: str, parts: int = PARTS) -> str:
    """``c_text`` (CasADi's C, symbols prefixed with ``prefix``) with its functions guarded into ``parts`` parts.

    ``kernels``: the exported kernels' names without the prefix.  The result compiles whole, and to the same
    code, when ``MMBC_PART`` is not defined.
    """
    lines = c_text.split("\n")
    blocks = _blocks(lines)
    size = {f: sum(len(x) for x in lines[a:b + 1]) for a, b, f, _ in blocks if f}
    calls = {f: set(_CALL.findall("\n".join(lines[a + 1:b + 1]))) - {f} for a, b, f, _ in blocks if f}
    entries = {name: (a, b) for a, b, f, name in blocks if name}
    roots = {k: set(_CALL.findall("\n".join(lines[entries[prefix + k][0]:entries[prefix + k][1] + 1])))
             for k in kernels}
    closure = {k: _closure(r, calls) for k, r in roots.items()}
    members: list[set[str]] = [set() for _ in range(parts)]
    home: dict[str, int] = {}
    for k in sorted(kernels, key=lambda k: (-sum(size[f] for f in closure[k]), k)):
        load = [sum(size[f] for f in m | closure[k]) for m in members]
        best = min(range(parts), key=lambda p: (load[p], p))
        members[best] |= closure[k]
        home[k] = best + 1
    part_of_kernel = {prefix + k: p for k, p in home.items()}
    guards: dict[int, tuple[int, str]] = {}
    for a, b, f, name in blocks:
        # a casadi_f function: the parts that call it; an exported one: its kernel's part, or part 1
        where = [p + 1 for p in range(parts) if f in members[p]] if f is not None else [part_of_kernel.get(name, 1)]
        condition = " || ".join(f"MMBC_PART == {p}" for p in where) if where else "0"
        guards[a] = (b, f"#if !defined(MMBC_PART) || {condition}")
    out, i = [], 0
    endif, open_condition = -1, ""  # the last guard's #endif in out, and its condition
    while i < len(lines):
        if i in guards:
            end, condition = guards[i]
            if condition == open_condition and not any(x.strip() for x in out[endif + 1:]):
                del out[endif]  # the previous function's guard, with blank lines between: one guard for both
            else:
                out.append(condition)
            out += lines[i:end + 1]
            endif, open_condition = len(out), condition
            out.append("#endif")
            i = end + 1
            continue
        out.append(f"MMBC_PART_LOCAL {lines[i]}" if _HELPER.match(lines[i]) else lines[i])
        i += 1
    return "\n".join(out)
