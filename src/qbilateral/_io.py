"""Atomic file output, the one writer every command uses: a reader (or a crash) sees the old
content or the new, never a part, and nothing already written is lost on an error.

Rules (docs/safety.md, "Files"):

- only regular files are written, and only into directories that exist: a target that is a
  device node, a FIFO, a directory or a dangling link is refused, and no missing parent is
  created (except inside a staged output directory, which is ours);
- a new file gets the usual permissions, ``0666`` minus the umask (not ``mkstemp``'s 0600);
- an output *set* (export, simulate, reproduce, report) is written into a staging directory
  beside its target and moved into place only when every file of it was written
  (:func:`staged_output_dir`): an error or Ctrl-C leaves the previous set as it was;
- every output location is checked before the work starts (:func:`check_output_file`,
  :func:`check_output_dir`), so an unwritable ``--out`` costs nothing.

Problems raise :class:`~qbilateral._errors.ParameterError` naming the option and the path
(the CLI prints one line and exits with status 2).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import stat
import tempfile
from pathlib import Path

from ._errors import ParameterError

__all__ = [
    "write_atomic",
    "save_figure",
    "check_output_file",
    "check_output_dir",
    "staged_output_dir",
    "read_input_file",
    "MAX_INPUT_BYTES",
]

#: Largest input file read by default [bytes] (Q files, scenarios, design documents).
MAX_INPUT_BYTES = 1 << 20


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _check_path_text(what: str, path) -> Path:
    text = os.fspath(path)
    if isinstance(text, bytes) or "\x00" in text or text == "":
        raise ParameterError(what, text, "a path without NUL characters")
    return Path(text)


def check_output_file(path, what: str = "output file", *, probe: bool = False) -> Path:
    """Check that ``path`` can be written as a regular file: its directory exists and is
    writable, and the path is absent or a regular file.  Returns it as a :class:`Path`.

    ``probe=True`` also creates and removes a hidden file beside it: the directory takes new
    files even where access(2) says yes but the file system says no (root in ``/proc``, a
    read-only mount).  Use it when the file is written only after long work.

    Examples
    --------
    >>> check_output_file("/dev/null", "stats-json")
    Traceback (most recent call last):
    ...
    qbilateral._errors.ParameterError: stats-json must be a regular file or a new file name (not a character device), got '/dev/null'
    """
    p = _check_path_text(what, path)
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise ParameterError(what, str(p), f"a file in an existing directory ({parent} does not exist)")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ParameterError(what, str(p), f"a file in a writable directory ({parent} is not writable)")
    try:
        st = os.lstat(p)
    except FileNotFoundError:
        return _probe(p, parent, what) if probe else p
    except OSError as exc:
        raise ParameterError(what, str(p), f"a writable path ({exc.strerror})") from None
    if stat.S_ISLNK(st.st_mode):
        try:
            st = os.stat(p)
        except OSError:
            raise ParameterError(what, str(p), "a regular file or a new file name (not a dangling link)") from None
    if not stat.S_ISREG(st.st_mode):
        kind = _kind(st.st_mode)
        raise ParameterError(what, str(p), f"a regular file or a new file name (not a {kind})")
    return _probe(p, parent, what) if probe else p


def _probe(p: Path, parent: Path, what: str) -> Path:
    try:
        fd, tmp = tempfile.mkstemp(dir=parent, prefix=f".{p.name}.probe.")
    except OSError as exc:
        raise ParameterError(what, str(p), f"a file in a writable directory ({exc.strerror})") from None
    os.close(fd)
    os.unlink(tmp)
    return p


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISDIR, "directory"), (stat.S_ISCHR, "character device"), (stat.S_ISBLK, "block device"),
                       (stat.S_ISFIFO, "FIFO"), (stat.S_ISSOCK, "socket")):  # fmt: skip
        if test(mode):
            return name
    return "special file"


def check_output_dir(path, what: str = "out") -> Path:
    """Check that ``path`` can receive an output set: it is an existing directory (every
    entry of which is then replaced file by file) or a new name in an existing writable
    directory.  Returns it as a :class:`Path`."""
    p = _check_path_text(what, path)
    if p.exists() and not p.is_dir():
        raise ParameterError(what, str(p), "a directory or a new directory name (it is a file)")
    parent = p.resolve().parent if p.exists() else (p.parent if str(p.parent) else Path("."))
    if not parent.is_dir():
        raise ParameterError(what, str(p), f"a directory in an existing directory ({parent} does not exist)")
    target = p if p.exists() else parent
    if not os.access(target, os.W_OK | os.X_OK) or not os.access(parent, os.W_OK | os.X_OK):
        raise ParameterError(what, str(p), f"a writable directory ({target} is not writable)")
    return p


def write_atomic(path, data: str | bytes, *, make_parents: bool = False, what: str = "output file") -> None:
    """Write ``data`` (text as UTF-8, no newline translation, or bytes) to ``path``: a temp
    file in the same directory, then a rename; the temp file is removed on failure.

    ``make_parents=True`` creates missing parent directories (for files inside a staged
    output directory only); otherwise the directory must exist (:func:`check_output_file`).
    """
    path = Path(path)
    if make_parents:
        path.parent.mkdir(parents=True, exist_ok=True)
    check_output_file(path, what)
    raw = data.encode("utf-8") if isinstance(data, str) else data
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, "wb") as f:
            f.write(raw)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


#: vertices per piece when Agg draws a long trace (matplotlib's ``agg.path.chunksize``)
FIGURE_PATH_CHUNK = 2000


def save_figure(fig, path, dpi: int = 110, *, make_parents: bool = True) -> None:
    """Save a matplotlib figure as PNG atomically (permissions as :func:`write_atomic`)."""
    path = Path(path)
    if make_parents:
        path.parent.mkdir(parents=True, exist_ok=True)
    check_output_file(path, "figure")
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".png")
    try:
        os.fchmod(fd, 0o666 & ~_umask())
        os.close(fd)
        import matplotlib

        # Agg rasterizes a long trace in pieces of this many vertices: the dense traces of a
        # long run (20 000 points of chattering torque) otherwise take ~30 MB of rasterizer
        # cells per figure, which set a long simulation's peak memory (matplotlib's own
        # remedy for large paths; the pieces join on shared vertices)
        with matplotlib.rc_context({"agg.path.chunksize": FIGURE_PATH_CHUNK}):
            fig.savefig(tmp, dpi=dpi)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


#: The staging directories of the output sets being written now (staged_output_dir): a
#: process ended at once by the work budget's hard deadline (_budget) removes them first,
#: since it runs no finally block.
_LIVE_STAGES: set = set()


def remove_live_stages() -> None:
    """Remove every staging directory still open (before an immediate ``os._exit``)."""
    for stage in list(_LIVE_STAGES):
        shutil.rmtree(stage, ignore_errors=True)
        _LIVE_STAGES.discard(stage)


@contextlib.contextmanager
def staged_output_dir(path, what: str = "out"):
    """Context manager for an all-or-nothing output set in directory ``path``.

    Yields a staging directory (a hidden sibling of ``path``) to write every file into,
    with any subdirectories.  On a normal exit the set is moved into place: by one rename
    when ``path`` does not exist yet, else file by file with ``os.replace`` after every
    target was checked to be a regular file or absent (other files already in ``path`` are
    kept).  On an exception (Ctrl-C included) the staging directory is removed and ``path``
    is left exactly as it was.

    Examples
    --------
    >>> import tempfile, os
    >>> root = tempfile.mkdtemp()
    >>> with staged_output_dir(os.path.join(root, "set")) as d:
    ...     write_atomic(d / "a.txt", "1\\n")
    >>> sorted(os.listdir(os.path.join(root, "set")))
    ['a.txt']
    """
    target = check_output_dir(path, what)
    parent = target.resolve().parent
    try:  # the real test of the location (os.access says yes to root everywhere, /proc included)
        stage = Path(tempfile.mkdtemp(dir=parent, prefix=f".{target.name}.staging."))
    except OSError as exc:
        raise ParameterError(what, str(target), f"a directory that can be written ({exc.strerror})") from None
    _LIVE_STAGES.add(stage)
    try:
        os.chmod(stage, 0o777 & ~_umask())
        yield stage
        if not target.exists():
            os.rename(stage, target)
            return
        files = [p for p in sorted(stage.rglob("*")) if not p.is_dir()]
        for f in files:  # check every target before moving anything
            rel = f.relative_to(stage)
            dst = target / rel
            for anc in reversed(rel.parents[:-1]):  # intermediate directories must be directories
                if (target / anc).exists() and not (target / anc).is_dir():
                    raise ParameterError(what, str(target / anc), "a directory (a file of the output set goes inside it)")
            if dst.is_symlink() or (dst.exists() and not dst.is_file()):
                raise ParameterError(what, str(dst), "a regular file or absent (it would be replaced by an output file)")
        for f in files:
            dst = target / f.relative_to(stage)
            dst.parent.mkdir(parents=True, exist_ok=True)
            os.replace(f, dst)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
        _LIVE_STAGES.discard(stage)


def read_input_file(path, what: str, max_bytes: int = MAX_INPUT_BYTES) -> str:
    """The text of a user's input file, read safely: ``path`` must be a regular file (a FIFO,
    a device such as ``/dev/zero`` or a directory is refused before it is opened, so reading
    never blocks or runs forever) of at most ``max_bytes`` bytes, in UTF-8.

    Examples
    --------
    >>> read_input_file("/dev/zero", "q-file")
    Traceback (most recent call last):
    ...
    qbilateral._errors.ParameterError: q-file must be a regular file (not a character device), got '/dev/zero'
    """
    p = _check_path_text(what, path)
    try:
        st = os.stat(p)
    except OSError as exc:
        raise ParameterError(what, str(p), f"a readable file ({exc.strerror})") from None
    if not stat.S_ISREG(st.st_mode):
        raise ParameterError(what, str(p), f"a regular file (not a {_kind(st.st_mode)})")
    if st.st_size > max_bytes:
        raise ParameterError(what, str(p), f"a file of at most {max_bytes} bytes (it has {st.st_size})")
    try:
        with open(p, "rb") as f:
            if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):  # replaced between stat and open
                raise ParameterError(what, str(p), "a regular file")
            raw = f.read(max_bytes + 1)
    except OSError as exc:
        raise ParameterError(what, str(p), f"a readable file ({exc.strerror})") from None
    if len(raw) > max_bytes:
        raise ParameterError(what, str(p), f"a file of at most {max_bytes} bytes")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ParameterError(what, str(p), f"UTF-8 text (byte {exc.start} is not)") from None
