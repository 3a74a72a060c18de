"""Where a command's results go: written whole or not at all, never over other results by accident.

`results_dir` gives a run a temporary sibling of its output directory to write into and, when the body
completes, renames it into place; an interrupted or failed run leaves nothing (and whatever was there before
stays as it was). A directory that already holds files is refused unless ``overwrite``, which replaces it whole
(nothing stale is left beside new results). A lock beside the directory refuses a second writer at once.
"""

from __future__ import annotations

import contextlib
import os
import shutil
from collections.abc import Iterator
from pathlib import Path

from upright.errors import UprightError


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


@contextlib.contextmanager
def lock_file(path: Path, what: Path) -> Iterator[None]:
    """Hold ``path`` (created exclusively, holding this pid) for the body; one left by a dead process is
    taken over. ``what`` is the directory it guards, for the message."""
    for _ in range(2):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            try:
                pid = int(path.read_text().strip() or 0)
            except (OSError, ValueError):
                pid = 0
            if pid and _pid_alive(pid):
                raise UprightError(f"{what}: another upright process (pid {pid}) is writing it") from None
            path.unlink(missing_ok=True)
            continue
        except OSError as exc:
            raise UprightError(f"{what}: cannot write in {path.parent} ({exc.strerror})") from None
        with os.fdopen(fd, "w") as f:
            f.write(str(os.getpid()))
        break
    else:
        raise UprightError(f"{what}: cannot take the lock {path}")
    try:
        yield
    finally:
        path.unlink(missing_ok=True)


def check_output_path(out: Path, flag: str = "--out") -> Path:
    """``out`` as a usable directory path, or a one-line error naming what is wrong with it."""
    if str(out).strip() == "" or out == Path(""):
        raise UprightError(f"{flag}: give a directory (an empty path would write into the current one)")
    if out.exists() and not out.is_dir():
        raise UprightError(f"{flag} {out}: exists and is not a directory")
    for parent in out.parents:
        if parent.exists():
            if not parent.is_dir():
                raise UprightError(f"{flag} {out}: {parent} is a file, not a directory")
            if not os.access(parent, os.W_OK | os.X_OK):
                raise UprightError(f"{flag} {out}: {parent} is not writable")
            break
    return out


@contextlib.contextmanager
def results_dir(out: Path, *, overwrite: bool = False, flag: str = "--out") -> Iterator[Path]:
    """A temporary directory to write ``out``'s results into; renamed to ``out`` when the body completes."""
    check_output_path(out, flag)
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise UprightError(f"{flag} {out}: holds earlier results; --overwrite replaces them, or give another {flag}")
    parent = out.absolute().parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UprightError(f"{flag} {out}: cannot create {parent} ({exc.strerror})") from None
    with lock_file(parent / f".{out.name}.lock", Path(f"{flag} {out}")):
        tmp = parent / f".{out.name}.tmp-{os.getpid()}"
        shutil.rmtree(tmp, ignore_errors=True)
        try:
            tmp.mkdir()
        except OSError as exc:
            raise UprightError(f"{flag} {out}: cannot write in {parent} ({exc.strerror})") from None
        try:
            yield tmp
            old = parent / f".{out.name}.old-{os.getpid()}"
            if out.exists():
                os.replace(out, old)
            os.replace(tmp, out)
            shutil.rmtree(old, ignore_errors=True)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)


def write_file(path: Path, text: str, flag: str = "-o") -> None:
    """Write a text file, or say in one line why it cannot be (a parent that is a file, a missing
    permission); through a temporary file renamed into place."""
    for parent in path.absolute().parents:
        if parent.exists():
            if not parent.is_dir():
                raise UprightError(f"{flag} {path}: {parent} is a file, not a directory")
            break
    if path.is_dir():
        raise UprightError(f"{flag} {path}: is a directory")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
        tmp.write_text(text)
        os.replace(tmp, path)
    except OSError as exc:
        raise UprightError(f"cannot write {path}: {exc.strerror}") from None
