"""Bounded input reads, atomic output and JSON helpers: the rules of what the toolbox writes.

Inputs
    :func:`read_bytes_file` / :func:`read_text_file` / :func:`read_json_file` read regular
    files only (never a FIFO, a device or a folder), up to the ``input_bytes`` limit of
    :mod:`dmeda_ctrl.limits`; :func:`loads_json` turns malformed or too deeply nested JSON
    into a one-line "not valid JSON" error.

Output files
    Every file is written to a temporary sibling ``.NAME.dmeda-tmp-PID-XXXX.SUFFIX`` and
    renamed into place (:func:`atomic_path`), so nothing is left half-written.  An output file
    may replace an existing regular file, but never a folder, a special file or one of the
    command's own inputs (:func:`check_output_file`).  :class:`OutputFiles` groups the output
    files of one command into a transaction: they are checked (and a temporary created for
    each) before any work, every write to them is staged, and they are renamed into place
    together at the end — a command that fails writes none of them.

Output folders
    :func:`output_directory` applies one rule (:func:`check_output_directory`): a missing or
    empty folder is written; a folder holding :data:`OUTPUT_MARKER` (earlier dmeda output,
    with the list of the files dmeda wrote) may be replaced with ``force`` only; anything
    else — a folder with files dmeda did not write, the current folder or one of its parents,
    the home folder, ``/``, an existing file, a symbolic link — is refused, even with
    ``force``.  The folder is built in a temporary sibling and renamed as a whole.

Leftovers of killed runs
    Temporaries carry the PID of the process that made them.  Before a process first writes
    in a folder, :func:`clean_stale_temporaries` removes there the ``.NAME.dmeda-tmp-PID-*``
    entries of processes that no longer run and puts back (or removes) their
    ``.NAME.dmeda-old-PID`` backups (once per process and folder: listing the folder at every
    write would cost more than writing a small file); :func:`clean_stale_fmu_folders` does
    the same for the ``dmeda_fmu_PID_*`` FMU extraction folders in the temporary directory.

JSON
    :func:`to_jsonable` / :func:`dumps_json` write strict JSON.  Convention for non-finite
    floats (JSON has none): ``+inf`` and ``-inf`` become the strings ``"inf"`` and
    ``"-inf"`` (an infinite gain margin stays distinguishable from an undefined one), NaN
    (undefined, not computed) becomes ``null``.  :func:`versions` is the block of package
    versions every JSON report carries, with :data:`JSON_SCHEMA`.

Error messages name the user's path, never a temporary one.
"""

from .files import (
    OutputFiles,
    atomic_path,
    atomic_write_bytes,
    atomic_write_text,
    check_output_file,
    is_staged,
    open_temporary,
    open_temporary_fd,
    write_all,
)
from .folders import OUTPUT_MARKER, atomic_directory, check_output_directory, output_directory
from .inputs import loads_json, read_bytes_file, read_json_file, read_text_file, read_toml_file
from .jsonio import JSON_SCHEMA, dumps_json, to_jsonable, versions
from .temporaries import FMU_TEMP_PREFIX, clean_stale_fmu_folders, clean_stale_temporaries, fmu_temp_prefix

__all__ = [
    "read_bytes_file",
    "read_text_file",
    "read_json_file",
    "read_toml_file",
    "loads_json",
    "atomic_write_text",
    "atomic_write_bytes",
    "atomic_path",
    "open_temporary",
    "open_temporary_fd",
    "is_staged",
    "write_all",
    "atomic_directory",
    "OUTPUT_MARKER",
    "check_output_directory",
    "output_directory",
    "check_output_file",
    "OutputFiles",
    "clean_stale_temporaries",
    "clean_stale_fmu_folders",
    "FMU_TEMP_PREFIX",
    "fmu_temp_prefix",
    "JSON_SCHEMA",
    "versions",
    "to_jsonable",
    "dumps_json",
]
