"""Run ROS 2 nodes as separate processes without ros2cli or launch, and always reap them.

`resolve_executable` finds `<prefix>/lib/<pkg>/<exe>` through the ament index, as `ros2 run` does.
`ProcessGraph` starts each node in its own process group with a log file, in one isolated ROS
domain (`ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`), and on exit sends SIGINT, then SIGTERM, then
SIGKILL — also when this process is sent SIGTERM (a timeout, `kill`): the nodes run in sessions of
their own, so nothing else would stop them. A domain is claimed with a lock file, so two graphs
started on one machine (a test run beside a recording, say) never share one. With
`respawn=True` it supervises the nodes started from a graph list as `ros2 launch` does with
`respawn`: one that dies is started again `NodeSpec.respawn_delay_s` later with the same command
line, its log continued (`restarts` counts them; `crash` kills one the way a fault does). No
rclpy here: the demo, the graph tests and users' scripts share it.
"""

from __future__ import annotations

import fcntl
import os
import random
import signal
import subprocess
import tempfile
import threading
import time
from pathlib import Path

from .demo_graph import graph_environment


class ExecutableNotFound(LookupError):
    pass


def resolve_executable(package: str, executable: str) -> Path:
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    try:
        prefix = Path(get_package_prefix(package))
    except (PackageNotFoundError, OSError) as exc:  # OSError: AMENT_PREFIX_PATH unset
        raise ExecutableNotFound(
            f"package '{package}' is not in the ament index "
            f"(AMENT_PREFIX_PATH={os.environ.get('AMENT_PREFIX_PATH', '')!r}); "
            "build ros_ws and source install/setup.bash"
        ) from exc
    path = prefix / "lib" / package / executable
    if not (path.is_file() and os.access(path, os.X_OK)):
        available = (
            sorted(p.name for p in (prefix / "lib" / package).glob("*"))
            if (prefix / "lib" / package).is_dir()
            else []
        )
        raise ExecutableNotFound(
            f"no executable '{executable}' in package '{package}' "
            f"(has: {', '.join(available) or 'none'})"
        )
    return path


DOMAINS = range(1, 102)  # Fast DDS's localhost ports fit domains up to 232
_CLAIMED: dict[int, object] = {}  # domain -> its open, locked file (held while this process runs)


class DomainInUse(RuntimeError):
    pass


def _lock_path(domain_id: int) -> Path:
    return Path(tempfile.gettempdir()) / f"ocmpc-ros-domain-{domain_id}.lock"


def _try_claim(domain_id: int) -> bool:
    if domain_id in _CLAIMED:
        return False
    f = open(_lock_path(domain_id), "a")
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        f.close()
        return False
    _CLAIMED[domain_id] = f
    return True


def claim_ros_domain(domain_id: int | None = None) -> int:
    """A ROS domain no other ocmpc graph on this machine holds (random in DOMAINS unless given),
    locked until `release_ros_domain` or this process's exit. Graphs that do not use this lock
    (a user's own) are not seen: give those another domain."""
    if domain_id is not None:
        if not _try_claim(domain_id):
            raise DomainInUse(f"ROS domain {domain_id} is held by another ocmpc graph on this "
                              f"machine ({_lock_path(domain_id)}); choose another")
        return domain_id
    for candidate in random.sample(DOMAINS, len(DOMAINS)):
        if _try_claim(candidate):
            return candidate
    raise DomainInUse(f"every ROS domain in {DOMAINS.start}..{DOMAINS.stop - 1} is held by an "
                      "ocmpc graph on this machine")


def release_ros_domain(domain_id: int) -> None:
    f = _CLAIMED.pop(domain_id, None)
    if f is not None:
        f.close()  # closing drops the lock


def isolated_ros_env(domain_id: int | None = None) -> dict[str, str]:
    """This environment with a ROS domain of its own (`claim_ros_domain`), localhost only."""
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(claim_ros_domain(domain_id))
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.update(graph_environment(env))  # frames through shared memory, headless rendering
    env["PYTHONUNBUFFERED"] = "1"
    env.setdefault(
        "RCUTILS_LOGGING_BUFFERED_STREAM", "0"
    )  # node logs reach their files as they happen
    return env


class ProcessGraph:
    """A set of node processes sharing one environment; a context manager that reaps them all."""

    def __init__(self, log_dir: Path | str, env: dict[str, str] | None = None,
                 respawn: bool = False) -> None:
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.env = env if env is not None else isolated_ros_env()
        self.procs: dict[str, subprocess.Popen] = {}
        self._logs: dict[str, object] = {}
        self._previous_sigterm = None
        self.respawn = respawn
        self.restarts: dict[str, int] = {}
        self._commands: dict[str, list[str]] = {}
        self._respawn_delay: dict[str, float] = {}  # supervised nodes
        self._lock = threading.RLock()  # procs, between the supervisor and the caller
        self._supervising = threading.Event()
        self._supervisor: threading.Thread | None = None

    @property
    def domain_id(self) -> int:
        return int(self.env["ROS_DOMAIN_ID"])

    def start(
        self,
        name: str,
        package: str,
        executable: str,
        args: list[str] | None = None,
        ros_args: list[str] | None = None,
    ) -> subprocess.Popen:
        cmd = [str(resolve_executable(package, executable)), *(args or [])]
        if ros_args:
            cmd += ["--ros-args", *ros_args]
        with self._lock:
            self._commands[name] = cmd
            return self._launch(name, "wb")

    def _launch(self, name: str, mode: str) -> subprocess.Popen:
        log = open(self.log_dir / f"{name}.log", mode)
        self._logs[name] = log
        proc = subprocess.Popen(
            self._commands[name],
            env=self.env,
            stdout=log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
        )
        self.procs[name] = proc
        return proc

    def _supervise(self) -> None:
        """The supervisor's thread: restart each supervised node that died, after its delay."""
        died_at: dict[str, float] = {}
        while not self._supervising.wait(0.1):
            with self._lock:
                for name, delay in self._respawn_delay.items():
                    proc = self.procs.get(name)
                    if proc is None or proc.poll() is None:
                        continue
                    now = time.monotonic()
                    died_at.setdefault(name, now)
                    if now - died_at[name] < delay:
                        continue
                    del died_at[name]
                    self._logs[name].close()
                    self.restarts[name] = self.restarts.get(name, 0) + 1
                    with open(self.log_dir / f"{name}.log", "ab") as log:
                        log.write(f"--- [process_graph] {name} exited with {proc.returncode}; "
                                  f"respawn {self.restarts[name]} after {delay:.1f} s\n"
                                  .encode())
                    self._launch(name, "ab")

    def crash(self, name: str) -> int:
        """SIGKILL `name` as a fault would (under `respawn` it is started again); its code."""
        proc = self.procs[name]
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        return proc.wait()

    def start_spec(self, spec, name: str | None = None) -> subprocess.Popen:
        """Start one node of a graph list (`demo_graph.NodeSpec`: name, package, executable,
        parameter file, parameters, remaps, namespace) as process `name` (default: the node's);
        its own parameters beside a parameter file go in `<log_dir>/<name>.params.yaml`, loaded
        after the file."""
        name = name or spec.name
        overrides = None
        if spec.params_file and spec.parameters:
            overrides = self.log_dir / f"{name}.params.yaml"
            overrides.write_text(spec.overrides_yaml())
        proc = self.start(name, spec.package, spec.executable, args=list(spec.arguments),
                          ros_args=spec.ros_args(overrides) or None)
        if self.respawn and spec.respawn_delay_s is not None:
            with self._lock:
                self._respawn_delay[name] = float(spec.respawn_delay_s)
            if self._supervisor is None:
                self._supervisor = threading.Thread(target=self._supervise, daemon=True,
                                                    name="process_graph_supervisor")
                self._supervisor.start()
        return proc

    def start_all(self, specs) -> None:
        """`start_spec` every node of a graph list."""
        for spec in specs:
            self.start_spec(spec)

    def log(self, name: str) -> str:
        path = self.log_dir / f"{name}.log"
        return path.read_text(errors="replace") if path.exists() else ""

    def wait(self, name: str, timeout_s: float) -> int:
        """Exit code of `name`; raises TimeoutError (with its log tail) if it is still running."""
        try:
            return self.procs[name].wait(timeout=timeout_s)
        except subprocess.TimeoutExpired as exc:
            raise TimeoutError(
                f"{name} still running after {timeout_s:.0f} s; log tail:\n"
                f"{self.log(name)[-2000:]}"
            ) from exc

    def stop(self, name: str, grace_s: float = 5.0) -> int:
        """SIGINT (the node's clean shutdown path), then SIGTERM, then SIGKILL; returns the exit
        code. A supervised node stopped so stays stopped.
        """
        with self._lock:
            self._respawn_delay.pop(name, None)
            proc = self.procs[name]
        for sig, wait_s in (
            (signal.SIGINT, grace_s),
            (signal.SIGTERM, 2.0),
            (signal.SIGKILL, 2.0),
        ):
            if proc.poll() is not None:
                break
            try:
                os.killpg(proc.pid, sig)
            except ProcessLookupError:
                break
            try:
                proc.wait(timeout=wait_s)
            except subprocess.TimeoutExpired:
                continue
        code = proc.wait()
        self._logs[name].close()
        return code

    def kill(self, name: str) -> int:
        """SIGKILL `name` (a crash, as far as the rest of the graph can tell) and forget it; its
        exit code.
        """
        with self._lock:
            self._respawn_delay.pop(name, None)
            proc = self.procs.pop(name)
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        code = proc.wait()
        self._logs.pop(name).close()
        return code

    def stop_all(self) -> dict[str, int]:
        self._supervising.set()
        if self._supervisor is not None:
            self._supervisor.join()
        return {name: self.stop(name) for name in list(self.procs)}

    def __enter__(self) -> "ProcessGraph":
        if threading.current_thread() is threading.main_thread():  # (signals: main thread only)
            self._previous_sigterm = signal.signal(signal.SIGTERM, _exit_on_sigterm)
        return self

    def __exit__(self, *exc) -> None:
        try:
            self.stop_all()
            release_ros_domain(self.domain_id)  # a no-op where this process did not claim it
        finally:
            if self._previous_sigterm is not None:
                signal.signal(signal.SIGTERM, self._previous_sigterm)
                self._previous_sigterm = None


def _exit_on_sigterm(signum: int, frame) -> None:
    """SIGTERM unwinds the stack (SystemExit) so that every ProcessGraph.__exit__ reaps its
    nodes."""
    raise SystemExit(128 + signum)


def wait_until(predicate, timeout_s: float, poll_s: float = 0.05) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(poll_s)
    return bool(predicate())
