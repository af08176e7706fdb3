"""Output files: atomic writes, writable-folder checks, and the provenance every result carries.

- :func:`write_atomic` writes through a temporary file in the target's folder and renames it over the
  target, so a reader never sees half a file; on any failure the temporary file is removed and the target
  is untouched. The file gets the mode a plain ``open(path, "w")`` would give (0666 minus the umask), not
  the 0600 of temporary files.
- :func:`check_writable_folder` checks, before any work, that a folder exists and is writable or can be
  made under a writable one (InputError naming the folder otherwise).
- :func:`provenance` is the block recorded in summary.json, the GA result and the study's results.json.
"""
from __future__ import annotations

import hashlib
import json
import os
import platform
import shlex
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

from mjquad.errors import InputError, MjquadError


class OutputError(MjquadError, OSError):
    """An output could not be written (a full disk, a folder that became read-only, ...)."""


def _umask_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def write_atomic(path: str | Path, writer: Callable[[str], None]) -> Path:
    """Write ``path`` with ``writer(tmp_path)`` through a temporary file in the same folder, atomically.

    Raises OutputError (with the path and the reason) when the write fails; the target is then unchanged.
    """
    path = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp" + path.suffix)
    except OSError as exc:
        raise OutputError(f"cannot write '{path}': {exc.strerror or exc}") from None
    os.close(fd)
    try:
        writer(tmp)
        os.chmod(tmp, _umask_mode())
        os.replace(tmp, path)
    except OSError as exc:
        raise OutputError(f"cannot write '{path}': {exc.strerror or exc}") from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def write_text_atomic(path: str | Path, text: str) -> Path:
    return write_atomic(path, lambda p: Path(p).write_text(text))


def write_json_atomic(path: str | Path, obj, *, allow_nan: bool = True) -> Path:
    """JSON (indent 2, a final newline) written atomically (allow_nan=False: ValueError on NaN/inf)."""
    return write_text_atomic(path, json.dumps(obj, indent=2, allow_nan=allow_nan) + "\n")


def check_writable_folder(folder: str | Path, what: str = "output folder") -> Path:
    """The folder, checked before any work: it exists as a writable folder, or can be made under the nearest
    existing ancestor, which must be a writable folder. InputError otherwise."""
    if str(folder) == "":
        raise InputError(f"the {what} must not be empty")
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise InputError(f"cannot write to {what} '{folder}': it is a file, not a folder")
    probe = folder
    while not probe.exists():
        if probe == probe.parent:
            break
        probe = probe.parent
    if not probe.is_dir():
        raise InputError(f"cannot write to {what} '{folder}': '{probe}' is a file, not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise InputError(f"cannot write to {what} '{folder}': '{probe}' is not writable")
    return folder


def sha256(path: str | Path | None) -> str | None:
    """SHA-256 hex digest of a file (None for None or a missing file)."""
    if path is None or not Path(path).is_file():
        return None
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 16), b""):
            h.update(block)
    return h.hexdigest()


def git_commit(where: Path | None = None) -> str | None:
    """The checkout's commit (with "-dirty" when it has uncommitted changes), or None outside git."""
    where = where or Path(__file__).resolve().parent.parent
    try:
        head = subprocess.run(["git", "-C", str(where), "rev-parse", "HEAD"], capture_output=True, text=True,
                              timeout=5, check=False)
        if head.returncode != 0:
            return None
        dirty = subprocess.run(["git", "-C", str(where), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5, check=False)
        return head.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return None


def command_line(prog: str | None = None, argv: list[str] | None = None) -> str:
    """The command as typed (prog and its arguments, shell-quoted)."""
    args = sys.argv[1:] if argv is None else list(argv)
    return " ".join(shlex.quote(a) for a in [prog or Path(sys.argv[0]).name, *args])


def provenance(*, model: str | Path | None = None, gains: str | Path | None = None, seed: int | None = None,
               command: str | None = None) -> dict:
    """mjquad, MuJoCo and Python versions, the git commit, SHA-256 of the MJCF and the gains file, the seed
    and the command line."""
    import mujoco

    from mjquad import DEFAULT_MODEL, __version__
    model = DEFAULT_MODEL if model is None else Path(model)
    return {"mjquad": __version__, "mujoco": mujoco.__version__, "python": platform.python_version(),
            "git_commit": git_commit(), "model": str(model), "model_sha256": sha256(model),
            "gains": None if gains is None else str(gains), "gains_sha256": sha256(gains), "seed": seed,
            "command": command}
