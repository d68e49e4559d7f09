"""Commit every output file of one run together, or none of them.

:class:`OutputSet` is the one place parasat (core, CLI, bench, add-on, headless
scripts) writes files. Each output is first written completely to a temporary file
next to its destination (``.parasat-XXXXXXXX.<ext>``, same directory so the final
rename is atomic); only when all of them are written does :meth:`OutputSet.commit`
rename them over their destinations, with SIGINT and SIGTERM deferred, and undo the
renames already done if a later one fails. So:

* a failure or signal before the commit leaves every existing file byte-identical and
  removes every temporary;
* the commit itself is not interrupted by SIGINT/SIGTERM (they are acted on right
  after it);
* write errors (``ENOSPC``, ``EFBIG``, ``EACCES``, ...) raise
  :class:`~parasat.errors.OutputError` with the operating system's message.

SIGTERM normally kills Python without running any cleanup. While an
:class:`OutputSet` is open on the main thread and SIGTERM has Python's default
handling, SIGTERM raises :class:`Terminated` instead, so the temporaries are removed.

Test hook: the environment variable ``PARASAT_TEST_SIGNAL_AT="SIG:STEP:N"`` (e.g.
``TERM:written:1``) makes the process send itself signal SIG at the N-th occurrence
of STEP (``start``: before a temporary is created; ``written``: after a temporary is
complete; ``commit``: before the renames; ``renamed``: after a rename, signals
deferred; ``leave``: as a :class:`sigterm_raises` block ends, e.g. the whole command's,
after its outputs were committed). It exercises real signal delivery at an exact
point, deterministically. ``"SIG:STEP:N:group"`` sends it to the whole process group
instead, as a terminal's Ctrl-C does (e.g. a batch worker and the client that started it).
"""
from __future__ import annotations

import errno
import os
import signal
import tempfile
import threading

from .errors import OutputError

TEMP_PREFIX = ".parasat-"

_HOOK_COUNTS = {}


class Terminated(BaseException):
    """Raised in place of the default SIGTERM action while outputs are pending.

    Not an :class:`Exception`, like :class:`KeyboardInterrupt`. ``signum`` is the
    signal number (exit status ``128 + signum`` by convention).
    """

    def __init__(self, signum=signal.SIGTERM):
        super().__init__(f"terminated by signal {int(signum)}")
        self.signum = int(signum)


def _raise_terminated(signum, _frame):
    raise Terminated(signum)


class sigterm_raises:
    """Context manager: SIGTERM raises :class:`Terminated` while inside.

    Installed only on the main thread and only if SIGTERM has Python's default
    handling (an embedding application's own C handler, e.g. Blender's, is left
    alone); the previous handler is restored on exit.
    """

    def __enter__(self):
        self._old = None
        if threading.current_thread() is threading.main_thread():
            try:
                old = signal.getsignal(signal.SIGTERM)
                if old == signal.SIG_DFL:
                    signal.signal(signal.SIGTERM, _raise_terminated)
                    self._old = old
            except (ValueError, OSError):  # pragma: no cover - not the main interpreter
                self._old = None
        return self

    def __exit__(self, *exc):
        _test_hook("leave")
        if self._old is not None:
            signal.signal(signal.SIGTERM, self._old)
        return False


def _test_hook(step: str) -> None:
    spec = os.environ.get("PARASAT_TEST_SIGNAL_AT")
    if not spec:
        return
    try:
        sig, at, n, *where = spec.split(":")
        n = int(n)
    except ValueError:
        return
    if at != step:
        return
    _HOOK_COUNTS[step] = _HOOK_COUNTS.get(step, 0) + 1
    if _HOOK_COUNTS[step] == n:
        if where == ["group"]:
            os.killpg(os.getpgrp(), getattr(signal, "SIG" + sig))
        else:
            os.kill(os.getpid(), getattr(signal, "SIG" + sig))


def file_mode(path) -> int:
    """Permission bits for a file written to *path*: those of the existing file, else
    ``0o666`` minus the process umask (what ``open(path, "w")`` would give; a
    temporary from :func:`tempfile.mkstemp` starts as 0o600)."""
    try:
        return os.stat(path).st_mode & 0o7777
    except OSError:
        mask = os.umask(0)
        os.umask(mask)
        return 0o666 & ~mask


def _os_message(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.strerror:
        return exc.strerror + (f" (errno {errno.errorcode.get(exc.errno, exc.errno)})" if exc.errno else "")
    return str(exc) or type(exc).__name__


class _Deferred:
    """While active (main thread only), SIGINT and SIGTERM handled by Python are recorded
    instead of acted on; on exit the previous handlers come back and the first recorded
    signal is acted on then. (Blocking with ``pthread_sigmask`` is not enough: the
    kernel hands a process-directed signal to any thread that does not block it, e.g. a
    BLAS worker, and Python then runs the handler in the main thread at once.)"""

    def __init__(self):
        self.saved = {}
        self.pending = []

    def _record(self, signum, _frame):
        self.pending.append(signum)

    def start(self):
        if threading.current_thread() is not threading.main_thread():
            return self  # Python runs handlers in the main thread only: this thread is not interrupted
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                old = signal.getsignal(sig)
                if old is None or old == signal.SIG_IGN:  # a C handler of an embedding app, or ignored
                    continue
                signal.signal(sig, self._record)
                self.saved[sig] = old
            except (ValueError, OSError):  # pragma: no cover
                continue
        return self

    def stop(self):
        for sig, old in self.saved.items():
            signal.signal(sig, old)
        saved, self.saved = self.saved, {}
        if self.pending:
            signum = self.pending[0]
            self.pending = []
            old = saved.get(signum)
            if callable(old):
                old(signum, None)  # e.g. raises KeyboardInterrupt or Terminated
            elif old == signal.SIG_DFL:
                os.kill(os.getpid(), signum)


def _block_signals():
    """Defer SIGINT and SIGTERM (see :class:`_Deferred`); returns the token for
    :func:`_restore_signals`."""
    return _Deferred().start()


def _restore_signals(token) -> None:
    """Undo :func:`_block_signals`; a signal that arrived meanwhile is acted on now."""
    if token is not None:
        token.stop()


def _unlink_quiet(path) -> None:
    try:
        os.unlink(path)
    except OSError:
        pass


class OutputSet:
    """The output files of one run, committed together (see the module docstring).

    Use as a context manager: leaving the block normally commits, leaving it by an
    exception (or signal) discards every temporary::

        with OutputSet() as outputs:
            outputs.add("out.exr", lambda tmp: write_exr_data(tmp))
            outputs.add("out.png", lambda tmp: write_png_data(tmp))
        # both files replaced here, or neither

    Parameters
    ----------
    handle_sigterm : bool
        Turn SIGTERM into :class:`Terminated` while the set is open (see
        :class:`sigterm_raises`).
    """

    def __init__(self, handle_sigterm: bool = True):
        self.handle_sigterm = handle_sigterm
        self.pending = []  # (destination, temporary)
        self.committed = []
        self._sig = None

    # ---------------------------------------------------------------- context
    def __enter__(self):
        if self.handle_sigterm:
            self._sig = sigterm_raises().__enter__()
        return self

    def __exit__(self, exc_type, exc, tb):
        try:
            if exc_type is None:
                try:
                    self.commit()
                except BaseException:
                    self.discard()
                    raise
            else:
                self.discard()
        finally:
            if self._sig is not None:
                self._sig.__exit__(None, None, None)
                self._sig = None
        return False

    # ------------------------------------------------------------------ write
    def add(self, path, write, suffix=None) -> str:
        """Write one output to a temporary next to *path* with ``write(tmp_path)``.

        Parameters
        ----------
        path : str or PathLike
            Destination (replaced only by :meth:`commit`).
        write : callable(str)
            Writes the complete file to the temporary path it is given (the file
            exists, empty). May raise; any OSError becomes :class:`OutputError`.
        suffix : str or None
            Temporary's suffix (default: the destination's extension), for writers
            that pick the format from the name.

        Returns
        -------
        str, the absolute destination path.

        Raises
        ------
        OutputError
            If the temporary cannot be created or written (with the OS message).
        """
        path = os.path.abspath(os.fspath(path))
        if any(dest == path for dest, _ in self.pending):
            raise OutputError(f"cannot write {path}: the same file is given twice as an output of this run")
        if os.path.isdir(path):
            raise OutputError(f"cannot write {path}: it is a directory")
        directory = os.path.dirname(path)
        if suffix is None:
            suffix = os.path.splitext(path)[1]
        _test_hook("start")
        mask = _block_signals()  # no signal between creating the temporary and recording it
        try:
            fd, tmp = tempfile.mkstemp(prefix=TEMP_PREFIX, suffix=suffix, dir=directory)
            self.pending.append((path, tmp))
        except OSError as exc:
            raise OutputError(f"cannot write {path}: {_os_message(exc)}") from exc
        finally:
            _restore_signals(mask)
        try:
            os.close(fd)
            write(tmp)
            os.chmod(tmp, file_mode(path))
        except OutputError:
            self._drop(tmp)
            raise
        except OSError as exc:
            self._drop(tmp)
            raise OutputError(f"cannot write {path}: {_os_message(exc)}") from exc
        except BaseException:
            self._drop(tmp)
            raise
        _test_hook("written")
        return path

    def write_bytes(self, path, data: bytes) -> str:
        """:meth:`add` for an output whose content is *data*."""
        def write(tmp):
            with open(tmp, "wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
        return self.add(path, write)

    def _drop(self, tmp) -> None:
        _unlink_quiet(tmp)
        self.pending = [(d, t) for d, t in self.pending if t != tmp]

    # ----------------------------------------------------------------- finish
    def discard(self) -> None:
        """Remove every temporary not yet committed (existing files untouched)."""
        for _dest, tmp in self.pending:
            _unlink_quiet(tmp)
        self.pending = []

    def commit(self) -> list:
        """Rename every temporary over its destination, all or none.

        SIGINT and SIGTERM are deferred during the renames. If a rename fails, the
        destinations already replaced get their previous content back (from a hard
        link made before the renames; a destination that did not exist is removed)
        and :class:`OutputError` is raised.

        Returns
        -------
        list of str, the destinations written, in the order added.
        """
        _test_hook("commit")
        mask = _block_signals()
        try:
            backups = []
            done = []
            try:
                for dest, tmp in self.pending:
                    backup = None
                    if os.path.lexists(dest):
                        backup = tmp + ".old"
                        try:
                            os.link(dest, backup)
                        except OSError:
                            backup = None  # no hard links here: this one cannot be rolled back
                    backups.append(backup)
                for (dest, tmp), backup in zip(self.pending, backups):
                    os.replace(tmp, dest)
                    done.append((dest, backup))
                    _test_hook("renamed")  # a signal here is deferred until every rename is done
            except OSError as exc:
                failed = self.pending[len(done)][0] if len(done) < len(self.pending) else "?"
                for dest, backup in reversed(done):
                    try:
                        if backup is not None:
                            os.replace(backup, dest)
                        else:
                            _unlink_quiet(dest)
                    except OSError:
                        pass
                for b in backups:
                    if b is not None:
                        _unlink_quiet(b)
                self.discard()
                raise OutputError(f"cannot write {failed}: {_os_message(exc)} (no output was changed)") from exc
            for b in backups:
                if b is not None:
                    _unlink_quiet(b)
            self.committed.extend(dest for dest, _ in self.pending)
            self.pending = []
            return list(self.committed)
        finally:
            _restore_signals(mask)


def write_atomic(path, write, suffix=None) -> str:
    """Write one file atomically: ``write(tmp)`` then rename (an :class:`OutputSet` of one)."""
    with OutputSet() as outputs:
        outputs.add(path, write, suffix=suffix)
    return os.path.abspath(os.fspath(path))
