"""Safe reading of FMU archives: checks first, then an all-or-nothing extraction.

:func:`open_fmu` refuses a missing file, a corrupt archive, an archive member that would
escape the extraction folder (absolute paths, ``..``, drive letters), an FMU without a
binary for this platform and one lacking required variables, each with a one-line
:class:`~dmeda_ctrl.errors.FMUInputError`. The archive is extracted into a temporary
folder which is renamed into place only when complete; :meth:`FMUHandle.close` (or leaving
the ``with`` block) removes it.

Before anything is extracted or decompressed the archive's declared sizes are checked
against the named limits ``fmu_bytes`` (total uncompressed content) and ``fmu_ratio``
(uncompressed / compressed size of one member larger than :data:`RATIO_MIN_BYTES`), so a
zip bomb is refused without being inflated; Python's ``zipfile`` never inflates a member
beyond its declared size, and the CRC of every member is checked while it is read. Any
archive decoding error (bad zip structure, CRC mismatch, ``zlib.error``, an unsupported
compression method, an encrypted member, a truncated stream) is answered as a bad FMU.

Extraction folders are named ``dmeda_fmu_<pid>_*`` in the temp folder (:data:`TEMP_PREFIX`),
so a folder left by a killed process can be recognised by its process id.
"""

from __future__ import annotations

import contextlib
import lzma
import os
import shutil
import tempfile
import zipfile
import zlib
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any

from dmeda_ctrl.errors import FMUInputError, LimitError
from dmeda_ctrl.io import FMU_TEMP_PREFIX, fmu_temp_prefix
from dmeda_ctrl.limits import check_limit

__all__ = [
    "FMUHandle",
    "open_fmu",
    "inspect_fmu",
    "check_members",
    "check_archive_sizes",
    "require_variables",
    "TEMP_PREFIX",
    "RATIO_MIN_BYTES",
]

#: Prefix of extraction folders in the temp folder: ``dmeda_fmu_<pid>_``.
TEMP_PREFIX = FMU_TEMP_PREFIX
#: Members smaller than this are not subject to the compression-ratio limit (a small,
#: highly compressible XML file is no bomb; its size counts towards ``fmu_bytes``).
RATIO_MIN_BYTES = 1 << 20
#: Errors the zip reader raises on a damaged archive (besides its own BadZipFile).
_DECODE_ERRORS: tuple[type[BaseException], ...] = (
    zipfile.BadZipFile,
    zipfile.LargeZipFile,
    zlib.error,
    lzma.LZMAError,
    EOFError,
    NotImplementedError,
    RuntimeError,
    OSError,
    UnicodeDecodeError,
    ValueError,
)

_INTERFACES = ("auto", "ME", "CS")


def _one(text: Any) -> str:
    return " ".join(str(text).split())


def check_members(names: Iterable[str], source: str = "FMU") -> None:
    """Raise :class:`FMUInputError` if any archive member name could escape the folder.

    Parameters
    ----------
    names : iterable of str
        Member names of the archive.
    source : str
        Name of the archive, for messages.
    """
    for name in names:
        norm = name.replace("\\", "/")
        parts = PurePosixPath(norm).parts
        if norm.startswith("/") or (len(norm) > 1 and norm[1] == ":") or ".." in parts or "\x00" in norm:
            raise FMUInputError(
                f"{source}: unsafe archive member {name!r} (absolute path or '..' "
                f"would escape the extraction folder)"
            )


def check_archive_sizes(zf: zipfile.ZipFile, source: str = "FMU") -> int:
    """Check the declared member sizes against the ``fmu_bytes`` and ``fmu_ratio`` limits.

    Parameters
    ----------
    zf : zipfile.ZipFile
        The open archive (nothing is decompressed).
    source : str
        Name of the archive, for messages.

    Returns
    -------
    int
        Total uncompressed size [bytes].
    """
    infos = zf.infolist()
    total = sum(max(int(i.file_size), 0) for i in infos)
    check_limit("fmu_bytes", total, f"{source}: extracting {len(infos)} archive members")
    for info in infos:
        if info.file_size >= RATIO_MIN_BYTES:
            ratio = info.file_size / max(int(info.compress_size), 1)
            check_limit("fmu_ratio", ratio, f"{source}: member {info.filename!r} (compression ratio)")
    return total


def _read_zip(path: Path) -> zipfile.ZipFile:
    if not path.exists():
        raise FMUInputError(f"FMU file not found: {path}")
    if not path.is_file():
        raise FMUInputError(f"FMU path is not a regular file: {path}")
    try:
        zf = zipfile.ZipFile(path)
    except _DECODE_ERRORS as exc:
        raise FMUInputError(f"{path.name}: not a valid FMU archive ({_one(exc)})") from None
    return zf


def _corrupt(path: Path, exc: BaseException) -> FMUInputError:
    """The archive's damage in words (no ``zipfile.BadZipFile``/``zlib.error`` class names)."""
    text = _one(exc)
    if isinstance(exc, zipfile.BadZipFile) and text.startswith("Bad CRC-32 for file "):
        what = f"CRC mismatch in member {text.removeprefix('Bad CRC-32 for file ')}"
    elif isinstance(exc, (zipfile.BadZipFile, zlib.error, lzma.LZMAError)):
        what = f"damaged data: {text}"
    else:
        what = f"{type(exc).__qualname__}: {text}"
    return FMUInputError(f"{path.name}: corrupt FMU archive ({what})")


@dataclass
class FMUHandle:
    """An extracted, checked FMU.

    Attributes
    ----------
    path : Path
        The archive.
    directory : Path
        Extraction folder (removed by :meth:`close`).
    model_description : fmpy.model_description.ModelDescription
    interface : str
        ``"ME"`` or ``"CS"``: the interface that will be used.
    fmi_version : str
    variables : dict
        Variable name -> fmpy ScalarVariable.
    """

    path: Path
    directory: Path
    model_description: Any
    interface: str
    fmi_version: str
    variables: dict[str, Any] = field(repr=False)
    _root: Path | None = field(default=None, repr=False)

    @property
    def model_identifier(self) -> str:
        """Model identifier of the selected interface."""
        md = self.model_description
        block = md.modelExchange if self.interface == "ME" else md.coSimulation
        return block.modelIdentifier

    def vr(self, name: str) -> int:
        """Value reference of variable *name* (FMUInputError if absent).

        Parameters
        ----------
        name : str
            Variable name.

        Returns
        -------
        int
            The number the FMU uses for the variable.
        """
        try:
            return self.variables[name].valueReference
        except KeyError:
            raise FMUInputError(f"{self.path.name}: no variable named {name!r}") from None

    def close(self) -> None:
        """Delete the extraction folder (idempotent)."""
        if self._root is not None:
            shutil.rmtree(self._root, ignore_errors=True)
            self._root = None

    def __enter__(self) -> FMUHandle:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:  # best effort: never leave extraction folders behind
        with contextlib.suppress(Exception):  # interpreter shutdown
            self.close()


def _select_interface(md: Any, interface: str, name: str) -> str:
    if interface not in _INTERFACES:
        raise FMUInputError(f"interface must be one of {', '.join(_INTERFACES)}, got {interface!r}")
    have = [k for k, block in (("ME", md.modelExchange), ("CS", md.coSimulation)) if block is not None]
    if not have:
        if getattr(md, "scheduledExecution", None) is not None:
            raise FMUInputError(
                f"{name}: Scheduled Execution is not supported (the FMU declares neither "
                "Model Exchange nor Co-Simulation)"
            )
        raise FMUInputError(f"{name}: the FMU declares neither Model Exchange nor Co-Simulation")
    if interface == "auto":
        return "CS" if "CS" in have else "ME"
    if interface not in have:
        raise FMUInputError(f"{name}: the FMU has no {interface} interface (it has {', '.join(have)})")
    return interface


def _binary_member(md: Any, iface: str) -> str:
    import fmpy

    block = md.modelExchange if iface == "ME" else md.coSimulation
    folder = fmpy.platform_tuple if md.fmiVersion.startswith("3") else fmpy.platform
    return f"binaries/{folder}/{block.modelIdentifier}{fmpy.sharedLibraryExtension}"


def _model_description(zf: zipfile.ZipFile, path: Path) -> Any:
    from fmpy import read_model_description

    name = path.name
    if "modelDescription.xml" not in zf.namelist():
        raise FMUInputError(f"{name}: modelDescription.xml is missing from the archive")
    try:
        return read_model_description(os.fspath(path), validate=False)
    except Exception as exc:  # noqa: BLE001 - fmpy raises bare Exceptions and lxml errors
        raise FMUInputError(f"{name}: modelDescription.xml cannot be read ({_one(exc)})") from None


def require_variables(handle: FMUHandle, names: Iterable[str]) -> None:
    """Raise :class:`FMUInputError` naming every variable of *names* the FMU lacks.

    Parameters
    ----------
    handle : FMUHandle
        The opened FMU.
    names : iterable of str
        Variable names the caller needs.
    """
    missing = [n for n in names if n not in handle.variables]
    if missing:
        raise FMUInputError(f"{handle.path.name}: missing expected variable(s) {', '.join(missing)}")


def _extract(zf: zipfile.ZipFile, workdir: str | os.PathLike[str] | None) -> tuple[Path, Path]:
    """Extract all members (CRCs checked while reading) into a fresh folder; all or nothing."""
    root = Path(tempfile.mkdtemp(prefix=fmu_temp_prefix(), dir=workdir))
    try:
        partial = root / "partial"
        zf.extractall(partial)
        final = root / "fmu"
        os.replace(partial, final)
    except BaseException:
        shutil.rmtree(root, ignore_errors=True)
        raise
    return root, final


def open_fmu(
    path: str | os.PathLike[str],
    interface: str = "auto",
    required: Iterable[str] = (),
    workdir: str | os.PathLike[str] | None = None,
) -> FMUHandle:
    """Check and extract an FMU.

    Parameters
    ----------
    path : path
        The ``.fmu`` archive.
    interface : {"auto", "ME", "CS"}
        Interface to use; ``auto`` prefers Co-Simulation when both exist.
    required : iterable of str
        Variable names the caller needs; missing ones raise :class:`FMUInputError`.
    workdir : path, optional
        Parent folder of the extraction (default: the system temp folder).

    Returns
    -------
    FMUHandle
        Use as a context manager (``with open_fmu(p) as h: ...``) to remove the folder.
    """
    path = Path(path)
    with _read_zip(path) as zf:
        try:
            names = zf.namelist()
            check_members(names, path.name)
            check_archive_sizes(zf, path.name)
            md = _model_description(zf, path)
            iface = _select_interface(md, interface, path.name)
            binary = _binary_member(md, iface)
            if binary not in names:
                raise FMUInputError(f"{path.name}: no binary for this platform ({binary} not in the archive)")
            variables = {v.name: v for v in md.modelVariables}
            missing = [n for n in required if n not in variables]
            if missing:
                raise FMUInputError(f"{path.name}: missing expected variable(s) {', '.join(missing)}")
            root, final = _extract(zf, workdir)
        except (FMUInputError, LimitError):
            raise
        except _DECODE_ERRORS as exc:
            raise _corrupt(path, exc) from None
    return FMUHandle(
        path=path,
        directory=final,
        model_description=md,
        interface=iface,
        fmi_version=md.fmiVersion,
        variables=variables,
        _root=root,
    )


def inspect_fmu(path: str | os.PathLike[str], validate: bool = True) -> dict[str, Any]:
    """Summary of an FMU without extracting it: version, interfaces, variables, problems.

    The archive's sizes are checked against the FMU limits and, with *validate*, every
    member's CRC is verified and ``fmpy.validation.validate_fmu`` is run.

    Parameters
    ----------
    path : path
        The ``.fmu`` archive.
    validate : bool
        Check CRCs and run FMPy's validation.

    Returns
    -------
    dict
        ``fmi_version``, ``interfaces``, ``platforms``, ``runs_here``, ``variables`` by
        causality, ``n_states``, ``problems`` and ``valid``.

    Raises
    ------
    FMUInputError
        For a missing, corrupt or unsafe archive.
    """
    import fmpy

    path = Path(path)
    with _read_zip(path) as zf:
        try:
            names = zf.namelist()
            check_members(names, path.name)
            check_archive_sizes(zf, path.name)
            md = _model_description(zf, path)
            if validate:
                bad = zf.testzip()
                if bad is not None:
                    raise FMUInputError(f"{path.name}: corrupt FMU archive (CRC mismatch in member {bad!r})")
        except (FMUInputError, LimitError):
            raise
        except _DECODE_ERRORS as exc:
            raise _corrupt(path, exc) from None
    interfaces = [
        k
        for k, b in (("ModelExchange", md.modelExchange), ("CoSimulation", md.coSimulation))
        if b is not None
    ]
    platforms = sorted({n.split("/")[1] for n in names if n.startswith("binaries/") and n.count("/") >= 2})
    groups: dict[str, list[str]] = {}
    for v in md.modelVariables:
        groups.setdefault(v.causality or "local", []).append(v.name)
    problems: list[str] = []
    if validate:
        from fmpy.validation import validate_fmu

        problems = list(validate_fmu(os.fspath(path)))
    here = fmpy.platform_tuple if md.fmiVersion.startswith("3") else fmpy.platform
    return {
        "path": str(path),
        "fmi_version": md.fmiVersion,
        "model_name": md.modelName,
        "interfaces": interfaces,
        "platforms": platforms,
        "runs_here": here in platforms,
        "variables": groups,
        "n_variables": len(md.modelVariables),
        "n_states": len(md.derivatives),
        "problems": problems,
        "valid": not problems,
    }
