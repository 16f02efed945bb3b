"""A C compiler for the cold tests: the real one, with the generated kernels already built.

    python kernelcc.py --library L --sha S --cc CC [--log DIR] [--barrier N] -- ARGS...

runs ``CC ARGS...`` with each ``.c`` file among ARGS whose bytes hash (SHA-256) to S replaced by
the shared library L: the session's kernel library, built from that C (about 200,000 lines,
seconds to compile; ``tests/conftest.py``'s ``kernel_cc``, see ``helpers/cold.py``).  A ``-c`` of
that C (one part of it, ``-DMMBC_PART=p``, as the loader compiles it) writes a stand-in object that
the link replaces by L in turn.  A program
(the closed-loop example) is compiled and linked for real against L (with L's folder as its
run path); a shared library made of that C alone (the loader's build) is L, copied to the
output.  Around it everything is done for real: the other C files, the link, the loader's cache
(its temporary folder, check, checksum and rename).  L is used only where it is what the call
would have built: ARGS ask for ``-O0`` and an object or a linked output (no ``-S``, ``-E``); otherwise
ARGS go to CC unchanged.

``--log DIR``: each call that used L is recorded there as one file, so a test can count the
builds.  ``--barrier N``: after recording, wait until N calls are recorded (at most 120 s, then
exit 3): the concurrency test's two processes are then certainly building at once.

Run by a bare interpreter (no import of the package): it stands in for ``cc``.
"""

from __future__ import annotations

import hashlib
import os
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

BARRIER_TIMEOUT_S = 120.0
SOURCES = (".c", ".o", ".so", ".a")


MARK = b"kernelcc object of "


def _kernels(path: str, sha: str) -> bool:
    """``path`` is the kernels' C, or a stand-in object made from it (:func:`main`'s ``-c``)."""
    p = Path(path)
    if not p.is_file():
        return False
    data = p.read_bytes()
    return data.startswith(MARK) if path.endswith(".o") else hashlib.sha256(data).hexdigest() == sha


def _rewrite(args: list[str], library: str, sha: str) -> tuple[list[str] | None, bool]:
    """(the compiler's arguments, whether L stands in for the C); ``None`` arguments: copy L to the output."""
    opt = [a for a in args if a.startswith("-O")]
    if opt[-1:] != ["-O0"] or {"-S", "-E"} & set(args):
        return args, False
    out, used = [], False
    for a in args:
        if a.endswith((".c", ".o")) and _kernels(a, sha):
            if not used:
                out.append(library)
            used = True
        else:
            out.append(a)
    if not used:
        return args, False
    inputs = [a for i, a in enumerate(out) if a.endswith(SOURCES) and (i == 0 or out[i - 1] != "-o")]
    if "-shared" in out and inputs == [library]:
        return None, True
    return [*out, f"-Wl,-rpath,{Path(library).parent}"], True


def main(argv: list[str]) -> int:
    stop = argv.index("--")
    opts, args = argv[:stop], argv[stop + 1:]
    conf = dict(zip(opts[::2], opts[1::2]))
    output = args[args.index("-o") + 1] if "-o" in args else None
    if "-c" in args and "-O0" in args and output and any(a.endswith(".c") and _kernels(a, conf["--sha"]) for a in args):
        Path(output).write_bytes(MARK + conf["--library"].encode() + b"\n")  # a part of that C: linked as L below
        return 0
    args, used = _rewrite(args, conf["--library"], conf["--sha"])
    if used and "--log" in conf:
        log = Path(conf["--log"])
        log.mkdir(parents=True, exist_ok=True)
        done = args if args is not None else ["cp", conf["--library"], str(output)]
        (log / f"{os.getpid()}-{time.time_ns()}").write_text(shlex.join(done) + "\n")
        need = int(conf.get("--barrier", "0"))
        deadline = time.monotonic() + BARRIER_TIMEOUT_S
        while len(list(log.iterdir())) < need:
            if time.monotonic() > deadline:
                print(f"kernelcc: {need} builds at once were expected, {len(list(log.iterdir()))} came",
                      file=sys.stderr)
                return 3
            time.sleep(0.02)
    if args is None:  # the library of that C alone: the session's
        shutil.copyfile(conf["--library"], output)
        return 0
    return subprocess.run([*shlex.split(conf["--cc"]), *args]).returncode


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
