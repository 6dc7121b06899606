"""Temporaries of output writes: their names, the cleaning of those left by killed runs, error texts.

A temporary carries the PID of the process that made it: ``.NAME.dmeda-tmp-PID-XXXX[.SUFFIX]``
(a file or folder being written; NAME cut to its first 120 characters, so that a target
named up to the file system's limit stays writable), ``.NAME.dmeda-old-PID`` (the previous ``NAME`` while it is
being replaced), ``dmeda_fmu_PID_*`` (an FMU extraction folder in the temporary directory).
Entries of the current user whose process no longer runs are cleaned by a process's first
write beside them (a process tidies a folder once, not at each of its writes: listing the
folder every time costs more than the write of a small file), or by the next ``dmeda`` run,
for the FMU folders.  Errors while writing name the user's path, never the temporary.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import shutil
import stat
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path

from ..errors import OutputPathError, OutputWriteError

__all__ = ["FMU_TEMP_PREFIX", "fmu_temp_prefix", "clean_stale_temporaries", "clean_stale_fmu_folders"]

#: Prefix of FMU temporary folders (extraction, SSP, build): ``dmeda_fmu_<pid>_...``.
FMU_TEMP_PREFIX = "dmeda_fmu_"

_PathLike = str | os.PathLike[str]


#: Folders this process has tidied before writing there (:func:`_prepare_beside`), and the most
#: it remembers (then it forgets them all: a folder is listed again, no harm).
_TIDIED: set[str] = set()
_TIDIED_MAX = 4096

_STALE = re.compile(r"^\.(?P<name>.+)\.dmeda-(?:(?P<tmp>tmp)-(?P<tpid>\d+)-.*|old-(?P<opid>\d+))$")
_FMU_STALE = re.compile(rf"^{FMU_TEMP_PREFIX}(?P<pid>\d+)_")


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError):
        return True  # exists (another user's) or cannot be asked: leave it alone
    return True


def _mine(info: os.stat_result) -> bool:
    getuid = getattr(os, "getuid", None)
    return getuid is None or info.st_uid == getuid()


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        with contextlib.suppress(OSError):
            path.unlink()


def clean_stale_temporaries(folder: _PathLike) -> list[Path]:
    """Remove what killed dmeda runs left in *folder*; return the entries handled.

    ``.NAME.dmeda-tmp-PID-*`` (a half-written file or folder) is removed;
    ``.NAME.dmeda-old-PID`` (the previous version of ``NAME``, kept while it was being
    replaced) is renamed back to ``NAME`` if ``NAME`` is missing, else removed.  Only entries
    of the current user whose process ``PID`` no longer runs are touched; everything else,
    including any file whose name does not follow the pattern, is left alone.

    Parameters
    ----------
    folder : path-like
        Folder to tidy (nothing happens if it cannot be listed).

    Returns
    -------
    list of Path
        The stale entries removed or put back.
    """
    base = Path(folder)
    handled: list[Path] = []
    try:
        entries = list(os.scandir(base))
    except OSError:
        return handled
    for entry in entries:
        m = _STALE.match(entry.name)
        if m is None:
            continue
        pid = int(m["tpid"] or m["opid"])
        try:
            info = entry.stat(follow_symlinks=False)
        except OSError:
            continue
        if _pid_alive(pid) or not _mine(info):
            continue
        path = base / entry.name
        original = base / m["name"]
        if m["tmp"] is None and not os.path.lexists(original):
            with contextlib.suppress(OSError):
                os.replace(path, original)
                handled.append(path)
            continue
        _remove(path)
        handled.append(path)
    return handled


def fmu_temp_prefix(tag: str = "") -> str:
    """The ``tempfile`` prefix of an FMU temporary folder of this process:
    ``dmeda_fmu_<pid>_<tag>``.

    :func:`clean_stale_fmu_folders` removes such folders only once their process has ended,
    so every FMU temporary folder must be named by this prefix (a name it could read as
    another, dead, process's would be removed while still in use).

    Parameters
    ----------
    tag : str
        What the folder is for (``"ssp_"``, ``"build_"``; empty for an extraction).

    Returns
    -------
    str
        A prefix that names the process, so that only the folders of ended processes are
        cleaned up later.
    """
    return f"{FMU_TEMP_PREFIX}{os.getpid()}_{tag}"


def clean_stale_fmu_folders(folder: _PathLike | None = None) -> list[Path]:
    """Remove ``dmeda_fmu_PID_*`` extraction folders of dead processes from the temporary directory.

    Parameters
    ----------
    folder : path-like, optional
        Where the FMU extraction folders are (default :func:`tempfile.gettempdir`).

    Returns
    -------
    list of Path
        The folders removed.
    """
    base = Path(folder if folder is not None else tempfile.gettempdir())
    removed: list[Path] = []
    try:
        entries = list(os.scandir(base))
    except OSError:
        return removed
    for entry in entries:
        m = _FMU_STALE.match(entry.name)
        if m is None:
            continue
        try:
            info = entry.stat(follow_symlinks=False)
        except OSError:
            continue
        if not stat.S_ISDIR(info.st_mode) or not _mine(info) or _pid_alive(int(m["pid"])):
            continue
        shutil.rmtree(base / entry.name, ignore_errors=True)
        removed.append(base / entry.name)
    return removed


#: Characters of the target's name kept in a temporary's name: with the ``.dmeda-tmp-PID-XXXX``
#: around it, a target named up to the file system's 255 stays writable.
_TEMP_NAME_KEPT = 120


def _temp_prefix(name: str) -> str:
    """The start of a temporary's name for a target named *name*."""
    return f".{name[:_TEMP_NAME_KEPT]}.dmeda-tmp-{os.getpid()}-"


def _old_name(target: Path) -> Path:
    return target.with_name(f".{target.name}.dmeda-old-{os.getpid()}")


_PATH_ERRNOS = frozenset(
    {errno.EACCES, errno.EPERM, errno.EROFS, errno.ENOENT, errno.ENOTDIR, errno.EISDIR, errno.EEXIST}
    | {errno.ENAMETOOLONG, errno.ELOOP, errno.EINVAL, errno.EXDEV}
)


def _write_error(exc: OSError, target: Path) -> Exception:
    """An error about writing *target* that names it (and not the temporary)."""
    reason = exc.strerror or type(exc).__name__
    message = f"cannot write {os.fspath(target)!r}: {reason}"
    if exc.errno in _PATH_ERRNOS:
        return OutputPathError(message)
    return OutputWriteError(message, exc.errno)


def _names_temp(exc: BaseException, temps: Iterable[Path]) -> bool:
    if not isinstance(exc, OSError):
        return False
    names = [os.fspath(t) for t in temps]
    for filename in (exc.filename, exc.filename2):
        if filename is not None and any(os.fspath(filename).startswith(n) for n in names):
            return True
    return False


@contextlib.contextmanager
def _errors_name_target(tmp: Path, target: Path) -> Iterator[None]:
    """An OSError about the temporary *tmp* raised in the block names *target* instead."""
    try:
        yield
    except OSError as exc:
        if _names_temp(exc, [tmp]):
            raise _write_error(exc, target) from exc
        raise


def _make_parents(folder: _PathLike) -> list[Path]:
    """Create *folder* and its missing ancestors; return those created, deepest first."""
    if os.path.isdir(folder or "."):  # the usual case: one stat, not one per ancestor and a failing mkdir
        return []
    folder = Path(folder)
    missing = [p for p in [folder, *folder.parents] if not os.path.lexists(p)]
    folder.mkdir(parents=True, exist_ok=True)
    return missing


def _remove_created(folders: Iterable[Path]) -> None:
    """Remove folders made by :func:`_make_parents` (deepest first) while they are empty."""
    for folder in folders:
        try:
            folder.rmdir()
        except OSError:
            return


def _prepare_beside(target: Path, created: list[Path] | None) -> tuple[str, str]:
    """Make *target*'s folder (those made appended to *created*); clean what killed runs left
    there, the first time this process writes in that folder (what runs killed since leave,
    the next process cleans).  The folder's name (``""``: the current one) and *target*'s.

    Names, not paths: a :class:`~pathlib.Path`'s parts are Python code each, and this runs at
    every write (a CSV written while stepping pays it in the stepping's time)."""
    folder, name = os.path.split(os.fspath(target))
    try:
        made = _make_parents(folder)
        if created is not None:
            created.extend(made)
        key = folder if os.path.isabs(folder) else os.path.join(os.getcwd(), folder)
        if made or key not in _TIDIED:  # a relative name is another folder after a chdir
            clean_stale_temporaries(folder or ".")
            if len(_TIDIED) >= _TIDIED_MAX:
                _TIDIED.clear()
            _TIDIED.add(key)
    except OSError as exc:
        raise _write_error(exc, target) from exc
    return folder, name


def _temp_suffix(name: str, suffix: str | None) -> str:
    """*suffix*, else the name's (:attr:`pathlib.PurePath.suffix`'s rule), else ``.tmp``."""
    if suffix:
        return suffix
    dot = name.rfind(".")
    return name[dot:] if 0 < dot < len(name) - 1 else ".tmp"


def _new_temp_file(target: Path, suffix: str | None, created: list[Path] | None = None) -> Path:
    """A new empty temporary beside *target*; folders made for it are appended to *created*."""
    folder, name = _prepare_beside(target, created)
    try:
        fd, tmp = tempfile.mkstemp(
            prefix=_temp_prefix(name), suffix=_temp_suffix(name, suffix), dir=folder or "."
        )
    except OSError as exc:
        raise _write_error(exc, target) from exc
    os.close(fd)
    return Path(tmp)


def _new_temp_name(target: Path, suffix: str | None, created: list[Path] | None = None) -> Path:
    """A free name for a temporary beside *target*, not created (:func:`_new_temp_file` without the file).

    Whoever creates it must do so exclusively (``O_CREAT | O_EXCL``): the name is random, so
    only another process's file of the same name, unlikely, makes that fail.
    """
    folder, name = _prepare_beside(target, created)
    return Path(
        os.path.join(folder, f"{_temp_prefix(name)}{os.urandom(6).hex()}{_temp_suffix(name, suffix)}")
    )


def _replace(tmp: Path, target: Path, chmod: bool = True) -> None:
    """Rename *tmp* onto *target*; *chmod*: first give it a new file's mode (mkstemp made it 0600)."""
    try:
        if chmod:
            os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, target)
    except OSError as exc:
        raise _write_error(exc, target) from exc
