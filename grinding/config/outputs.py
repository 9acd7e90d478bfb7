"""Outputs that are records: every file whole or absent, every output folder held by one run.

**Atomic files.** Every file the project writes goes through :func:`AtomicPath`
(or :func:`WriteText`, :func:`WriteBytes`): it is written under a temporary
name in its own folder (``.NAME.tmp-PID-N.SUFFIX``, hidden, the suffix kept for
writers that choose a format by it), flushed to disk, then renamed onto its
name with ``os.replace``, which POSIX makes atomic. A process that dies at any
moment, SIGKILL included, leaves under the file's name either the previous
file, the new one or none, never a part; an exception while writing (a
second Ctrl-C) removes the temporary, and only a killed process leaves one,
which the folder's next ``--overwrite`` removes (:data:`TEMPORARIES`).

**One run per folder.** :class:`RunFolder` holds an output folder for one
run: it creates the folder, takes an exclusive ``flock`` on its
``.grinding.lock`` (released by the kernel when the process ends, however it
ends), and refuses, with one line (:class:`OutputFolderError`, a
``ScenarioError``: exit 2 in the console scripts), a folder that cannot be
made or written, one that another process holds, and one that already holds
what this tool writes (:class:`Outputs`) unless told to remove those files
first (``--overwrite``: only those files, nothing else in the folder) or to
keep them (a sweep's ``--resume``).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import itertools
import os
import shutil
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

from grinding.config.scenario import ScenarioError

# A writer's temporaries (AtomicPath's files, TemporaryFolder's folders).
TEMPORARIES = ".*.tmp-*"
# The lock file of a held folder (it stays; the lock is the flock on it).
LOCK_FILE = ".grinding.lock"

_COUNTER = itertools.count()


class OutputFolderError(ScenarioError):
    """An output folder that cannot be used: one line naming the option and the folder."""


@contextlib.contextmanager
def AtomicPath(path: str | os.PathLike) -> Iterator[Path]:
    """A temporary path beside ``path`` to write to; renamed onto ``path`` when the block ends.

    The temporary is in the same folder (so the rename is atomic), hidden,
    with ``path``'s suffix. If the block raises (any exception, a
    KeyboardInterrupt too) the temporary is removed and ``path`` is left as
    it was.

    Example::

        with AtomicPath(folder / "log.npz") as tmp:
            np.savez_compressed(tmp, **log)
    """
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.tmp-{os.getpid()}-{next(_COUNTER)}{path.suffix}")
    try:
        yield tmp
        _Flush(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def WriteText(path: str | os.PathLike, text: str) -> None:
    """Writes ``text`` (UTF-8) to ``path`` atomically (:func:`AtomicPath`)."""
    with AtomicPath(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def WriteBytes(path: str | os.PathLike, data: bytes) -> None:
    """Writes ``data`` to ``path`` atomically (:func:`AtomicPath`)."""
    with AtomicPath(path) as tmp:
        tmp.write_bytes(data)


@contextlib.contextmanager
def TemporaryFolder(folder: str | os.PathLike, prefix: str = "outputs") -> Iterator[Path]:
    """A hidden temporary folder inside ``folder`` (``.PREFIX.tmp-...``), removed after the block.

    For a writer that writes several files by name (the figures): write them
    there, then :func:`MoveInto` the folder, each file renamed atomically.
    """
    folder = Path(folder)
    path = folder / f".{prefix}.tmp-{os.getpid()}-{next(_COUNTER)}"
    path.mkdir()
    try:
        yield path
    finally:
        shutil.rmtree(path, ignore_errors=True)


def MoveInto(source: Path, folder: Path) -> list[Path]:
    """Renames every file of ``source`` into ``folder`` (each atomically); returns the new paths."""
    moved = []
    for item in sorted(Path(source).iterdir()):
        if item.is_file():
            _Flush(item)
            target = Path(folder) / item.name
            os.replace(item, target)
            moved.append(target)
    return moved


def _Flush(path: Path) -> None:
    """Makes a written file's data durable before it is renamed onto its name."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@dataclass(frozen=True)
class Outputs:
    """What a tool writes into its folder, to recognise and remove: name patterns (globs).

    Attributes:
        files: Patterns of its files (``fig*.png``).
        folders: (pattern, contents) of its sub-folders: ``contents`` the
            Outputs inside (the folder is removed once they are, if then
            empty), or None for a folder wholly the tool's own (a spool).
    """

    files: tuple[str, ...] = ()
    folders: tuple[tuple[str, Outputs | None], ...] = ()

    def Found(self, folder: Path) -> list[Path]:
        """What of these outputs ``folder`` holds now (its direct entries), sorted."""
        folder = Path(folder)
        if not folder.is_dir():
            return []
        found = []
        for item in sorted(folder.iterdir()):
            if item.name == LOCK_FILE:
                continue
            if item.is_dir() and not item.is_symlink():
                if item.match(TEMPORARIES) or any(
                        item.match(pattern) for pattern, _ in self.folders):
                    found.append(item)
            elif item.match(TEMPORARIES) or any(item.match(p) for p in self.files):
                found.append(item)
        return found

    def Remove(self, folder: Path) -> None:
        """Removes these outputs from ``folder``, nothing else (sub-folders by their contents)."""
        for item in self.Found(folder):
            if item.is_dir():
                contents = next((c for p, c in self.folders if item.match(p)), None)
                if contents is None or item.match(TEMPORARIES):
                    shutil.rmtree(item)
                else:
                    contents.Remove(item)
                    (item / LOCK_FILE).unlink(missing_ok=True)
                    with contextlib.suppress(OSError):
                        item.rmdir()  # kept if something of the user's is in it
            else:
                item.unlink()


def Describe(paths: list[Path], limit: int = 4) -> str:
    """A short list of names for a message: ``a, b, c and 5 more``."""
    names = [p.name + ("/" if p.is_dir() else "") for p in paths]
    if len(names) <= limit:
        return ", ".join(names)
    return ", ".join(names[:limit]) + f" and {len(names) - limit} more"


# The folders this process holds, by resolved path.
_HELD: dict[str, RunFolder] = {}


class RunFolder:
    """An output folder held by this process for one run; a context manager that releases it.

    Args:
        path: The folder (created with its parents if missing).
        outputs: What the tool writes there.
        existing: What to do with outputs already there: "refuse" (an
            OutputFolderError naming ``--overwrite``), "remove" (remove them,
            and only them, first) or "keep" (a resumed study).
        option: The option that named the folder, for messages.
        fresh: Make a new folder: ``path``, or with ``-2``, ``-3``, ... if
            the name is taken (a script's default folder, named by the time:
            two scripts started in one second get one each).

    Attributes:
        path: The folder.
        made: Whether this hold made it.

    Raises:
        OutputFolderError: The folder cannot be made or written, another
            process holds it, or it holds earlier outputs and ``existing``
            is "refuse". Nothing is written or removed then.
    """

    def __init__(self, path: str | os.PathLike, outputs: Outputs, *, existing: str = "refuse",
                 option: str = "--out", fresh: bool = False):
        if existing not in ("refuse", "remove", "keep"):
            raise ValueError(f"existing: {existing!r}")
        self.path = Path(path)
        self.outputs = outputs
        where = f"{option} {self.path}"
        if self.path.exists() and not self.path.is_dir() and not fresh:
            raise OutputFolderError(f"{where}: exists and is not a folder")
        try:
            if fresh:
                self.path = _MakeFresh(self.path)
                self.made = True
            else:
                self.made = not self.path.exists()
                self.path.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise OutputFolderError(f"{where}: cannot create the folder: "
                                    f"{e.strerror or e}") from None
        key = str(self.path.resolve())
        if key in _HELD:
            raise OutputFolderError(f"{where}: this process already writes into it")
        try:
            self._fd = os.open(self.path / LOCK_FILE, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC,
                               0o644)
        except OSError as e:
            raise OutputFolderError(f"{where}: cannot write into the folder: "
                                    f"{e.strerror or e}") from None
        try:
            _Lock(self._fd)
        except OSError as e:
            holder = _ReadHolder(self._fd)
            os.close(self._fd)
            if e.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise OutputFolderError(
                    f"{where}: another run is writing into it ({holder or 'a process'}); wait "
                    "for it to end, or choose another folder") from None
            raise OutputFolderError(f"{where}: cannot lock the folder: "
                                    f"{e.strerror or e}") from None
        try:
            found = outputs.Found(self.path)
            if found and existing == "refuse":
                raise OutputFolderError(
                    f"{where}: holds an earlier run's files ({Describe(found)}); pass "
                    "--overwrite to replace them, or choose another folder")
            if found and existing == "remove":
                outputs.Remove(self.path)
            os.ftruncate(self._fd, 0)
            os.pwrite(self._fd, f"pid {os.getpid()}: {_Command()}\n".encode(), 0)
        except OutputFolderError:
            os.close(self._fd)
            raise
        except OSError as e:
            os.close(self._fd)
            raise OutputFolderError(f"{where}: cannot write into the folder: "
                                    f"{e.strerror or e}") from None
        self._key = key
        _HELD[key] = self

    @staticmethod
    def Held(path: str | os.PathLike) -> RunFolder | None:
        """The RunFolder this process holds at ``path``, or None."""
        return _HELD.get(str(Path(path).resolve()))

    def Release(self, discard: bool = False) -> None:
        """Releases the folder (the lock file stays; its lock goes).

        With ``discard`` (a run refused after its folder was held, nothing
        written) a folder this hold made is removed again if it is empty.
        """
        if _HELD.get(self._key) is self:
            del _HELD[self._key]
            if discard and self.made and all(p.name == LOCK_FILE for p in self.path.iterdir()):
                with contextlib.suppress(OSError):
                    (self.path / LOCK_FILE).unlink()
                    self.path.rmdir()
            os.close(self._fd)  # closing the only descriptor releases the flock

    def __enter__(self) -> RunFolder:
        return self

    def __exit__(self, *exc) -> None:
        self.Release()


@contextlib.contextmanager
def HeldFolder(path: str | os.PathLike | None, outputs: Outputs, *,
               existing: str = "refuse") -> Iterator[Path | None]:
    """The folder held for the block: this process's own hold if it has one, else a new one.

    So a function that writes a run (``RunScenario``) holds its folder when
    called alone, and shares the hold its console script took first. None
    passes through (nothing is written).
    """
    if path is None or RunFolder.Held(path) is not None:
        yield None if path is None else Path(path)
        return
    with RunFolder(path, outputs, existing=existing) as folder:
        yield folder.path


def Holder(path: str | os.PathLike) -> str | None:
    """Who holds the folder (``pid N: command``), or None if nobody does."""
    try:
        fd = os.open(Path(path) / LOCK_FILE, os.O_RDONLY | os.O_CLOEXEC)
    except OSError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except OSError:
            return _ReadHolder(fd) or "a process"
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


def HolderPid(path: str | os.PathLike) -> int | None:
    """The process id of the folder's holder, or None if nobody holds it."""
    holder = Holder(path)
    if holder is None or not holder.startswith("pid "):
        return None
    return int(holder.split()[1].rstrip(":"))


def WaitForRelease(path: str | os.PathLike, timeout_s: float, poll_s: float = 0.2,
                   on_wait: Callable[[], None] | None = None) -> bool:
    """Waits until nobody holds the folder (a dying run finishing its writes); False on timeout.

    ``on_wait`` is called at each poll (a sweep's heartbeat).
    """
    deadline = time.monotonic() + timeout_s
    while Holder(path) is not None:
        if time.monotonic() >= deadline:
            return False
        if on_wait is not None:
            on_wait()
        time.sleep(poll_s)
    return True


def _MakeFresh(path: Path) -> Path:
    """Makes a new folder ``path``, or ``path-2``, ``path-3``, ... if the name is taken."""
    for n in itertools.count(1):
        candidate = path if n == 1 else path.with_name(f"{path.name}-{n}")
        try:
            candidate.mkdir(parents=True)
        except FileExistsError:
            continue
        return candidate
    raise AssertionError("unreachable")


def _Lock(fd: int, tries: int = 4, pause_s: float = 0.05) -> None:
    """An exclusive flock without waiting for a holder; a few tries, since :func:`Holder`
    takes a shared lock for an instant to look."""
    for attempt in range(tries):
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return
        except OSError as e:
            if e.errno not in (errno.EWOULDBLOCK, errno.EAGAIN) or attempt == tries - 1:
                raise
            time.sleep(pause_s)


def _ReadHolder(fd: int) -> str:
    with contextlib.suppress(OSError):
        return os.pread(fd, 4096, 0).decode(errors="replace").strip()
    return ""


def _Command() -> str:
    name = Path(sys.argv[0]).name if sys.argv and sys.argv[0] else "python"
    return " ".join([name, *sys.argv[1:]])[:300]
