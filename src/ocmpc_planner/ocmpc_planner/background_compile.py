"""Compiling the planning rollout while the planner already serves: a thread that compiles
(`BackgroundCompile`, the gate `fast_rollout.CompiledOrEager` waits on), a child process that fills
inductor's on-disk cache first (`run_compile_child`), and a clean exit while either still runs
(`exit_now_if_compiling`), and the cache kept loadable after such an exit
(`discard_broken_kernels`). docs/platforms.md has the measurements behind each choice.
"""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

_log = logging.getLogger(__name__)


class BackgroundCompile:
    """Runs `warm` (a compile of the rollout ahead of its use, e.g. `warm_up`; returns whether it
    compiled) on a daemon thread. `CompiledOrEager(..., gate=this)` runs eager until `ready`, then
    compiled if it compiled; an exception in `warm` leaves eager in place with one warning.

    The compiler cannot be interrupted, and finalizing the interpreter while it runs aborts the
    process (SIGABRT in torch's dispatch state): a process that may still be compiling ends
    through `exit_now_if_compiling`."""

    _running: set[BackgroundCompile] = set()

    def __init__(self, warm: Callable[[], bool], name: str = "rollout-compile",
                 start: bool = True) -> None:
        """`start=False`: compile only once `start()` is called (`ObjectCentricMPC` starts it
        after its first plan: the compiler holds the GIL most of the time, which that plan
        needs too)."""
        self.ready = threading.Event()
        self.compiled: bool | None = None  # None while compiling (or not started)
        self.seconds: float | None = None
        self.error: str | None = None
        self._told = False
        self._thread = threading.Thread(target=self._run, args=(warm,), name=name, daemon=True)
        if start:
            self.start()

    def start(self) -> None:
        """Start compiling (once; later calls do nothing)."""
        if self._thread.ident is None:
            self._thread.start()

    @property
    def started(self) -> bool:
        return self._thread.ident is not None

    def _run(self, warm: Callable[[], bool]) -> None:
        t0 = time.perf_counter()
        BackgroundCompile._running.add(self)
        try:
            self.compiled = bool(warm())
        except Exception as exc:  # noqa: BLE001 - any compiler trouble means: stay eager
            self.compiled, self.error = False, f"{type(exc).__name__}: {exc}"
            _log.warning("compiling the rollout failed (%s); planning stays eager", self.error)
        finally:
            self.seconds = time.perf_counter() - t0
            self.ready.set()
            BackgroundCompile._running.discard(self)

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the compile has finished (True) or `timeout` passed (False)."""
        return self.ready.wait(timeout)

    @property
    def use_compiled(self) -> bool:
        return self.ready.is_set() and bool(self.compiled)

    def news(self) -> str | None:
        """`describe()` once, the first time it is asked after the compile finished; else
        None (for a node's periodic check)."""
        if not self.ready.is_set() or self._told:
            return None
        self._told = True
        return self.describe()

    def describe(self) -> str:
        """One log line: where the compile stands."""
        if not self.started:
            return "the planning rollout compiles after the first plan; planning eager until then"
        if not self.ready.is_set():
            return "compiling the planning rollout in the background; planning eager meanwhile"
        if self.compiled:
            return (f"planning rollout compiled in the background in {self.seconds:.1f} s; "
                    "the compiled rollout plans from now on")
        why = f" ({self.error})" if self.error else ""
        return f"torch.compile is unavailable here{why}: planning stays eager (same plans)"


def inductor_cache_dir() -> Path:
    """Where torch.compile keeps compiled kernels: TORCHINDUCTOR_CACHE_DIR, else
    <tmp>/torchinductor_<user> (inductor's documented default; importing inductor to ask it
    takes ~2 s)."""
    import getpass
    import re
    import tempfile

    if os.environ.get("TORCHINDUCTOR_CACHE_DIR"):
        return Path(os.environ["TORCHINDUCTOR_CACHE_DIR"]).absolute()
    user = re.sub(r'[\\/:*?"<>|]', "_", getpass.getuser())
    return Path(tempfile.gettempdir()) / f"torchinductor_{user}"


def discard_broken_kernels(min_age_s: float = 120.0, root: Path | None = None) -> list[Path]:
    """Remove compiled kernels (.so) in the cache that are not whole ELF files, older than
    `min_age_s` (a build still linking is left alone); returns what was removed.

    A compile killed while linking (a node stopped in its first minute, `exit_now_if_compiling`,
    or any kill) leaves an empty .so behind; inductor then fails to load that kernel in every
    later process ("file too short") instead of building it again, and planning on this machine
    stays eager until the file is gone. Removed, the kernel is simply compiled again."""
    removed = []
    now = time.time()
    for so in (root or inductor_cache_dir()).rglob("*.so"):
        try:
            if now - so.stat().st_mtime < min_age_s:
                continue
            with open(so, "rb") as fh:
                whole = fh.read(4) == b"\x7fELF"
            if not whole:
                so.unlink()
                removed.append(so)
        except OSError:  # gone meanwhile, or not ours to read
            continue
    if removed:
        _log.warning("removed %d broken compiled kernel(s) from %s (a compile was killed while "
                     "linking); they are compiled again", len(removed), removed[0].parent.parent)
    return removed


_children: set[subprocess.Popen] = set()  # compile children still running


def run_compile_child(args: list[str], timeout_s: float) -> bool:
    """Run `python ARGS` (a compile that fills inductor's on-disk cache) in a session of its own,
    output discarded; True if it succeeded. `exit_now_if_compiling` kills it with its compiler
    workers if this process ends first."""
    try:
        proc = subprocess.Popen([sys.executable, *args], stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, start_new_session=True)
    except OSError:
        return False
    _children.add(proc)
    try:
        return proc.wait(timeout_s) == 0
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        return False
    finally:
        _children.discard(proc)


def exit_now_if_compiling(code: int) -> int:
    """End the process with `code` at once (compile children killed, streams flushed, no
    interpreter finalization) if a background compile is still running, so a node stopped in
    its first minute exits cleanly instead of aborting; else return `code`."""
    if BackgroundCompile._running:
        for proc in list(_children):
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        logging.shutdown()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code
