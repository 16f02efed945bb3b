"""Files the package reads, writes and ships: capped reads of regular files (and of CSV tables of numbers),
output checks made before any work, atomic writes of one file or of a set of files, and the folders shipped beside
the code."""

from __future__ import annotations

import csv
import io
import os
import shutil
import stat
import tempfile
from importlib import resources
from pathlib import Path

from mmbc_casadi.errors import ValidationError

CHECKOUT_ROOT = Path(__file__).resolve().parent.parent
"""The folder above the package: a source checkout's top level (``generated/``, ``codegen/``)."""


def shipped(package: str, checkout_folder: str) -> Path:
    """Folder of data shipped as ``mmbc_casadi.<package>``: installed, or the checkout's top-level folder.

    An installed package maps ``generated/`` to ``mmbc_casadi._generated`` and ``codegen/`` to
    ``mmbc_casadi._csrc``; running from a source checkout without installing finds them beside the package.
    """
    try:
        return Path(str(resources.files(f"mmbc_casadi.{package}")))
    except ModuleNotFoundError:
        return CHECKOUT_ROOT / checkout_folder


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename: readers see the old file or the new one."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


MAX_INPUT_BYTES = 1 << 20
"""The largest scenario, sweep or parameter file read (bytes): 1 MiB, far above any real one."""


def read_input(path: str | Path, limit: int = MAX_INPUT_BYTES) -> bytes:
    """The bytes of an input file: a regular file of at most ``limit`` bytes.

    Opened without blocking and checked after opening, so a FIFO, a device (``/dev/zero``) or a
    folder is refused at once rather than read until memory runs out or a writer appears.

    Parameters
    ----------
    path : str or Path
        The file.
    limit : int
        The most bytes accepted.

    Returns
    -------
    bytes
        The file's content.

    Raises
    ------
    ValidationError
        Naming the path: it cannot be opened, is not a regular file, or is larger than ``limit``.
    """
    p = Path(path)
    try:
        fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError as exc:
        raise ValidationError(str(p), f"cannot read: {exc.strerror}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise ValidationError(str(p), f"not a regular file (a {_kind(st.st_mode)}); give a file")
        if st.st_size > limit:
            raise ValidationError(str(p), f"{st.st_size} bytes is larger than the {limit} bytes allowed")
        with os.fdopen(fd, "rb", closefd=False) as fh:
            data = fh.read(limit + 1)
    except OSError as exc:
        raise ValidationError(str(p), f"cannot read: {exc.strerror}") from None
    finally:
        os.close(fd)
    if len(data) > limit:
        raise ValidationError(str(p), f"larger than the {limit} bytes allowed")
    return data


def read_csv_numbers(path: str | Path) -> tuple[list[str], list[list[float]]]:
    """A CSV file of numbers with a header row: its column names and rows (:func:`read_input`'s checks first).

    Parameters
    ----------
    path : str or Path
        The file.

    Returns
    -------
    header : list of str
        The column names, stripped.
    rows : list of list of float
        Every row after the header, each as long as the header; every value a finite float.

    Raises
    ------
    ValidationError
        An unreadable or non-UTF-8 file, no header, a row of another length, a value that is not a finite
        number: naming the file, the row (1-based, the header is row 1) and the column.
    """
    p = Path(path)
    try:
        text = read_input(p).decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValidationError(str(p), f"not UTF-8 text (byte {exc.start})") from None
    lines = list(csv.reader(io.StringIO(text)))
    if not lines:
        raise ValidationError(str(p), "empty: expected a header row")
    header = [h.strip() for h in lines[0]]
    rows = []
    for r, line in enumerate(lines[1:], start=2):
        if len(line) != len(header):
            raise ValidationError(f"{p}: row {r}", f"has {len(line)} values, the header {len(header)}")
        row = []
        for c, cell in enumerate(line):
            try:
                value = float(cell)
            except ValueError:
                raise ValidationError(f"{p}: row {r}, column {header[c]}", f"not a number: {cell!r}") from None
            if value - value != 0.0:
                raise ValidationError(f"{p}: row {r}, column {header[c]}", "not finite")
            row.append(value)
        rows.append(row)
    return header, rows


def _kind(mode: int) -> str:
    """A file type's name for messages."""
    for test, name in ((stat.S_ISDIR, "folder"), (stat.S_ISLNK, "symlink"), (stat.S_ISFIFO, "FIFO"),
                       (stat.S_ISCHR, "character device"),
                       (stat.S_ISBLK, "block device"), (stat.S_ISSOCK, "socket")):
        if test(mode):
            return name
    return "special file"


def _existing_ancestor(path: Path, field: str) -> Path:
    """The nearest existing folder at or above ``path``; an existing non-folder on the way is an error."""
    p = path.absolute()
    for candidate in (p, *p.parents):
        try:
            st = candidate.stat()
        except (FileNotFoundError, NotADirectoryError):  # not there, or under a file: look further up
            continue
        except OSError as exc:
            raise ValidationError(field, f"{path}: cannot be used ({exc.strerror})") from None
        if stat.S_ISDIR(st.st_mode):
            return candidate
        where = "is" if candidate == p else f"is under {candidate}, which is"
        kind = "file" if stat.S_ISREG(st.st_mode) else _kind(st.st_mode)
        raise ValidationError(field, f"{path} {where} a {kind},"
                              " not a folder")
    raise ValidationError(field, f"{path}: no existing folder above it")


def _probe_writable(folder: Path, field: str, path: Path) -> None:
    try:
        with tempfile.TemporaryFile(dir=folder, prefix=".mmbc-probe-"):
            pass
    except OSError as exc:
        raise ValidationError(field, f"{path}: cannot write in {folder} ({exc.strerror})") from None


def check_output_folder(path: str | Path, field: str = "--out") -> Path:
    """Check, before any work, that ``path`` is or can become a writable folder.

    Parameters
    ----------
    path : str or Path
        The output folder (it need not exist).
    field : str
        The option named in the message.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ValidationError
        ``path`` is a file, a device (``/dev/null``), under a file, or in a folder that cannot be written.
    """
    path = Path(path)
    _probe_writable(_existing_ancestor(path, field), field, path)
    return path


def check_output_file(path: str | Path, field: str) -> Path:
    """Check, before any work, that the file ``path`` can be written (replaced if it exists).

    Parameters
    ----------
    path : str or Path
        The output file.
    field : str
        The option named in the message.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ValidationError
        ``path`` is a folder, a device, a FIFO or a symlink (whatever it points to: the write would replace the
        link), or its folder is a file or cannot be written.
    """
    path = Path(path)
    try:
        st = path.lstat()
    except (FileNotFoundError, NotADirectoryError):  # a missing file; under a file is found below
        st = None
    except OSError as exc:
        raise ValidationError(field, f"{path}: cannot be used ({exc.strerror})") from None
    if st is not None and not stat.S_ISREG(st.st_mode):
        raise ValidationError(field, f"{path} is a {_kind(st.st_mode)}, not a file")
    _probe_writable(_existing_ancestor(path.parent, field), field, path)
    return path


def check_replaceable_folder(out: str | Path, names: tuple[str, ...], replace: bool, field: str,
                             option: str) -> Path:
    """Refuse, before any work, a folder ``out`` that cannot take a set of files, or would lose other files.

    Parameters
    ----------
    out : str or Path
        The folder (it need not exist).
    names : tuple of str
        The files the tool writes there: a folder holding only these, as regular files, may be replaced.
    replace : bool
        Allow replacing such a folder.
    field : str
        What the message names (``--out``, ``out``).
    option : str
        What allows replacing, for the message (``--force``, ``replace=True``).

    Returns
    -------
    Path
        ``out``.

    Raises
    ------
    ValidationError
        ``out`` is a symlink, a file, a device, under a file or unwritable (:func:`check_output_folder`); or it
        is not empty and ``replace`` is False; or, with ``replace``, it holds anything but ``names``.
    """
    out = Path(out)
    if out.is_symlink():
        raise ValidationError(field, f"{out} is a symlink, not a folder; give the folder itself")
    check_output_folder(out, field)
    if not out.is_dir():
        return out
    entries = sorted(p for p in out.iterdir() if PARTIAL not in p.name)
    if not entries:
        return out
    listed = ", ".join(p.name for p in entries[:3]) + (", ..." if len(entries) > 3 else "")
    if not replace:
        raise ValidationError(field, f"{out} is not empty ({listed}); give {option} to replace a previous run's "
                              "results, or choose another folder")
    foreign = [p.name for p in entries if p.name not in names or p.is_symlink() or not p.is_file()]
    if foreign:
        raise ValidationError(field, f"{out} holds what a run does not write ({', '.join(foreign[:3])}); {option} "
                              "replaces only a previous run's folder: choose another folder")
    return out


PARTIAL = ".partial-"
"""Infix of the temporary folder a run's files are written into (``.<name>.partial-<pid>-...``)."""


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_dead_writers(parent: Path, prefix: str) -> None:
    """Remove the folders ``parent/<prefix><pid>-...`` whose writer, process ``pid``, is gone (SIGKILL, power loss).

    Parameters
    ----------
    parent : Path
        Where the temporary folders are.
    prefix : str
        Their names' start, before the writer's process id.
    """
    for p in parent.glob(f"{prefix}*"):
        pid = p.name[len(prefix):].split("-", 1)[0]
        if pid.isdigit() and not _pid_alive(int(pid)):
            shutil.rmtree(p, ignore_errors=True)


def remove_stale_partials(parent: Path, name: str) -> None:
    """Remove the temporary folders of ``parent/name`` left by writers that died (:func:`remove_dead_writers`)."""
    remove_dead_writers(parent, f".{name}{PARTIAL}")


def write_folder_atomic(out: str | Path, files: dict[str, bytes], replace: bool = False) -> list[Path]:
    """Write ``files`` as one set: into a temporary folder beside ``out``, renamed to ``out`` at the end.

    Readers see no folder, the old set or the new set, never a mix; a writer killed half-way
    leaves only its temporary folder, removed by the next write beside it.

    Parameters
    ----------
    out : str or Path
        The folder to create.
    files : dict of str to bytes
        File name -> content.
    replace : bool
        Replace an existing ``out`` as a whole (else it must be missing or empty).

    Returns
    -------
    list of Path
        The files written, under ``out``.

    Raises
    ------
    FileExistsError
        ``out`` exists, is not empty and ``replace`` is False.
    """
    out = Path(out)
    parent, name = out.absolute().parent, out.name
    parent.mkdir(parents=True, exist_ok=True)
    remove_stale_partials(parent, name)
    tmp = Path(tempfile.mkdtemp(dir=parent, prefix=f".{name}{PARTIAL}{os.getpid()}-"))
    old = None
    try:
        for file_name, data in files.items():
            (tmp / file_name).write_bytes(data)
            os.chmod(tmp / file_name, 0o644)
        os.chmod(tmp, 0o755)
        if out.is_dir() and any(out.iterdir()):
            if not replace:
                raise FileExistsError(f"{out} is not empty")
            old = parent / f".{name}{PARTIAL}{os.getpid()}-old"
            os.rename(out, old)
        elif out.is_dir():
            out.rmdir()
        os.rename(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        if old is not None and not out.exists():
            os.rename(old, out)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    return [out / f for f in files]
