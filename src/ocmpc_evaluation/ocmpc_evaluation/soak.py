"""`ros2 run ocmpc_evaluation soak --minutes M --out DIR`: the simulated cell left alone.

The cell with the arm (sim_bridge robot:=sawyer, push_executor, segmentation, push_recorder)
runs under ProcessGraph's supervision (a node that dies is respawned) for M minutes, cycling an
episode (the scene reset, tracker + planner + goal publisher started for it, ended by the planner
or `--episode-timeout`) and a recording phase (random_pusher, `--record-pushes` pushes, the
recorder numbering on). Every `--fault-every` seconds the next fault of a seeded schedule:
SIGKILL of each long-lived node in turn, a camera stall (the bridge SIGSTOPped 3 s), a controller
that rejects every trajectory for 5 s, a recorder restart. A monitor node in this process sees
every push and answer; /proc gives each process's memory and CPU every 10 s.

Writes DIR/soak.json (pushes sent / answered / lost / duplicated and by outcome, episodes and
their ends, recorded vs executed pushes, memory slope per process, frame -> push p50/p99 per
10-minute window, CPU per node, every fault and the seconds until a push was done after it),
DIR/soak.png and the logs; the last line printed is
`soak: P pushes, lost L, duplicated D, faults F, recovered R, worst memory slope S MB/h`.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from ocmpc_bringup.demo_graph import NodeSpec, recording_graph
from ocmpc_bringup.process_graph import ProcessGraph, isolated_ros_env

from .measurement_doc import MeasurementLog
from .soak_report import (
    PushLedger,
    latency_windows,
    memory_growth_mb,
    memory_slope_mb_per_h,
    recording_accounting,
    recovery_s,
    report_lines,
    summary_line,
)

LONG_LIVED = ("sim_bridge", "push_executor", "segmentation", "push_recorder")
FAULTS = ("kill:segmentation", "stall_camera", "kill:push_executor", "controller_rejects",
          "restart_recorder", "kill:sim_bridge", "kill:planner")
RECOVERY_LIMIT_S = 60.0


class Monitor:
    """The soak's own node: pushes, answers, planner status; calls the bridge's services."""

    def __init__(self, domain_id: int) -> None:
        import rclpy
        import rclpy.signals
        from diagnostic_msgs.msg import DiagnosticStatus
        from geometry_msgs.msg import PoseArray

        from ocmpc_core import qos, topics
        from ocmpc_core.push_answer import PushAnswer
        from ocmpc_core.stamps import seconds

        self.rclpy, self.topics = rclpy, topics
        self.context = rclpy.Context()
        # Ctrl-C is the soak's to handle (a report of what ran), not rclpy's
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        self.node = rclpy.create_node("soak_monitor", context=self.context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.ledger = PushLedger()
        self.done_at: list[float] = []
        self.latency: list[tuple[float, float]] = []  # (monotonic, frame -> push ms)
        self.planner_state: str | None = None

        def on_push(msg):
            start, end = msg.poses[0].position, msg.poses[-1].position
            self.ledger.push(seconds(msg.header.stamp), time.monotonic(),
                             (start.x, start.y, end.x, end.y))

        def on_answer(msg):
            a = PushAnswer.from_status(msg)
            if a.push_s is not None:
                self.ledger.answer(a.push_s, a.outcome.value)
                if a.outcome.value == "done":
                    self.done_at.append(time.monotonic())

        def on_planner(msg):
            values = {kv.key: kv.value for kv in msg.values}
            if values.get("state") in ("done", "failed"):
                self.planner_state = values["state"]
            if "image_to_push_ms" in values and values.get("step") != self._last_step:
                self._last_step = values.get("step")
                self.latency.append((time.monotonic(), float(values["image_to_push_ms"])))

        self._last_step = None
        sub = self.node.create_subscription
        sub(PoseArray, topics.PUSH, on_push, qos.RELIABLE_QOS)
        sub(DiagnosticStatus, topics.PUSH_STATUS, on_answer, qos.RELIABLE_QOS)
        sub(DiagnosticStatus, topics.PLANNER_STATUS, on_planner, qos.RELIABLE_QOS)
        # who resets the table tells the recorder, as random_pusher does: a video never spans it
        self.pub_scene = self.node.create_publisher(DiagnosticStatus, topics.RANDOM_PUSHER_STATUS,
                                                    qos.RELIABLE_QOS)

    def spin(self, seconds_: float) -> None:
        end = time.monotonic() + seconds_
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.05, max(0.0, end - time.monotonic())))

    def call(self, srv_type, name: str, request, timeout_s: float = 10.0):
        client = self.node.create_client(srv_type, name)
        try:
            end = time.monotonic() + timeout_s
            while not client.service_is_ready() and time.monotonic() < end:
                self.spin(0.1)
            future = client.call_async(request)
            while not future.done() and time.monotonic() < end:
                self.spin(0.05)
            return future.result() if future.done() else None
        finally:
            self.node.destroy_client(client)

    def reset_scene(self) -> int | None:
        """A new scene on the bridge; its seed (from the reply), None if it did not answer."""
        from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
        from std_srvs.srv import Trigger

        reply = self.call(Trigger, f"/{self.topics.SIM_RESET}", Trigger.Request(), 30.0)
        if reply is None or not reply.success:
            return None
        seed = int(reply.message.split()[1].rstrip(","))
        self.pub_scene.publish(DiagnosticStatus(name="soak", message="table reset", values=[
            KeyValue(key=self.topics.SCENE_KEY, value=f"soak scene {seed}")]))
        return seed

    def set_bridge_fault(self, value: bool) -> bool:
        from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
        from rcl_interfaces.srv import SetParameters

        p = Parameter(name="fault_reject_trajectories", value=ParameterValue(
            type=ParameterType.PARAMETER_BOOL, bool_value=value))
        reply = self.call(SetParameters, "/sim_bridge/set_parameters",
                          SetParameters.Request(parameters=[p]))
        return bool(reply and reply.results[0].successful)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


def _proc_sample(pid: int) -> tuple[float, float] | None:
    """(resident MB, CPU seconds) of a live process from /proc; None once it is gone."""
    try:
        with open(f"/proc/{pid}/statm") as f:
            rss_pages = int(f.read().split()[1])
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        tick = os.sysconf("SC_CLK_TCK")
        return rss_pages * os.sysconf("SC_PAGE_SIZE") / 2**20, \
            (int(fields[11]) + int(fields[12])) / tick
    except (OSError, IndexError, ValueError):
        return None


class Soak:
    def __init__(self, out: Path, minutes: float, seed: int, fault_every_s: float,
                 record_pushes: int, episode_timeout_s: float, max_steps: int,
                 camera: dict, quiet_end_s: float = RECOVERY_LIMIT_S,
                 pushes_per_video: int = 10, faults: list[str] | None = None) -> None:
        """`quiet_end_s`: no fault this close to the end, so each one can be seen recovered.
        `faults`: their order (default: every kind of FAULTS, shuffled by the seed)."""
        self.out, self.seconds = out, 60.0 * minutes
        self.rng = random.Random(seed)
        self.seed, self.fault_every_s, self.record_pushes = seed, fault_every_s, record_pushes
        self.episode_timeout_s, self.max_steps, self.camera = episode_timeout_s, max_steps, camera
        self.quiet_end_s, self.pushes_per_video = quiet_end_s, pushes_per_video
        if unknown := set(faults or ()) - set(FAULTS):
            raise ValueError(f"unknown faults {sorted(unknown)} (known: {', '.join(FAULTS)})")
        self.faults_asked = faults
        self.memory: dict[str, list[tuple[float, float, int]]] = {}  # name -> (t, MB, pid)
        self.cpu: dict[str, dict[int, float]] = {}  # name -> pid -> CPU seconds (per process)
        self.faults: list[dict] = []
        self.episodes: list[dict] = []
        self.recordings: list[dict] = []
        self.interrupted = False

    # ---- the run ------------------------------------------------------------------------------
    def run(self) -> dict:
        env = isolated_ros_env()
        logs = self.out / "logs"
        cell = recording_graph(str(self.out / "recorded"), self.record_pushes,
                               self.pushes_per_video, self.seed, 2, self.camera, "sawyer")
        self.specs = {s.name: s for s in cell}
        self.t0 = time.monotonic()
        self.next_fault = self.t0 + self.fault_every_s
        self.fault_order = list(self.faults_asked or FAULTS)
        if self.faults_asked is None:
            self.rng.shuffle(self.fault_order)
        with ProcessGraph(logs, env, respawn=True) as g:
            self.g = g
            for name in LONG_LIVED:
                g.start_spec(self.specs[name])
            self.mon = Monitor(g.domain_id)
            try:
                self._sample()
                cycle = 0
                try:
                    while self._left() > 0:
                        self._episode(cycle)
                        if self._left() > 0:
                            self._recording(cycle)
                        cycle += 1
                except KeyboardInterrupt:
                    self.interrupted = True
                    print("soak: interrupted; reporting what ran", flush=True)
                self.mon.spin(5.0)  # the last answers
                self._sample()
                return self._report()
            finally:
                self.mon.close()

    def _left(self) -> float:
        return self.t0 + self.seconds - time.monotonic()

    def _wait(self, done, limit_s: float) -> bool:
        """Spin the monitor until `done()` or `limit_s`, sampling and injecting faults."""
        end = min(time.monotonic() + limit_s, self.t0 + self.seconds)
        last_sample = time.monotonic()
        while time.monotonic() < end:
            self.mon.spin(0.2)
            if done():
                return True
            now = time.monotonic()
            if now - last_sample >= 10.0:
                self._sample()
                last_sample = now
            if now >= self.next_fault and self._left() > self.quiet_end_s:
                self._fault()
                self.next_fault = now + self.fault_every_s
        return False

    def _episode(self, cycle: int) -> None:
        scene = self.mon.reset_scene()
        started = time.monotonic()
        if scene is None:
            self.episodes.append({"cycle": cycle, "end": "no scene (the bridge did not answer)"})
            self._wait(lambda: False, 10.0)
            return
        self.mon.planner_state = None
        sent0 = len(self.mon.ledger.sent)
        specs = [NodeSpec("tracker", "ocmpc_perception", "tracker"),
                 # its pushes have three subscribers: the executor, the recorder and this monitor
                 NodeSpec("planner", "ocmpc_planner", "planner",
                          {"max_steps": self.max_steps, "push_subscribers": 3}),
                 NodeSpec("goal_publisher", "ocmpc_sim_bridge", "goal_publisher",
                          {"seed": scene, "n_objects": 2, "goal_distance_m": 0.1,
                           **self.camera})]
        specs = [replace(s, params_file=self.specs["sim_bridge"].params_file) for s in specs]
        for s in specs:
            self.g.start_spec(s)
        ended = self._wait(lambda: self.mon.planner_state is not None, self.episode_timeout_s)
        for s in specs:
            self.g.stop(s.name)
        self.episodes.append({"cycle": cycle, "scene_seed": scene,
                              "end": self.mon.planner_state if ended else "timeout",
                              "pushes": len(self.mon.ledger.sent) - sent0,
                              "minutes": round((time.monotonic() - started) / 60.0, 2)})

    def _recording(self, cycle: int) -> None:
        spec = self.specs["random_pusher"]
        spec = replace(spec, respawn_delay_s=None, parameters={
            **spec.parameters, "pushes": self.record_pushes, "seed": self.seed + 1000 + cycle,
            "push_subscribers": 3})  # the executor, the recorder and this monitor
        sent0, started = len(self.mon.ledger.sent), time.monotonic()
        proc = self.g.start_spec(spec)
        finished = self._wait(lambda: proc.poll() is not None, 60.0 * self.record_pushes)
        code = self.g.stop("random_pusher")
        self.mon.spin(5.0)  # the last push's answer
        self.recordings.append({"cycle": cycle, "exit": code if finished else "time up",
                                "pushes": len(self.mon.ledger.sent) - sent0,
                                "minutes": round((time.monotonic() - started) / 60.0, 2),
                                "_window": (started, time.monotonic())})

    # ---- faults and samples -------------------------------------------------------------------
    def _fault(self) -> None:
        kind = self.fault_order[len(self.faults) % len(self.fault_order)]
        at = time.monotonic()
        record = {"at_min": round((at - self.t0) / 60.0, 2), "fault": kind, "_at": at}
        if kind.startswith("kill:"):
            name = kind.split(":", 1)[1]
            if name not in self.g.procs or self.g.procs[name].poll() is not None:
                record["skipped"] = f"{name} not running"
            else:
                self.g.crash(name)
        elif kind == "stall_camera":
            pid = self.g.procs["sim_bridge"].pid
            os.kill(pid, signal.SIGSTOP)
            self.mon.spin(3.0)
            os.kill(pid, signal.SIGCONT)
        elif kind == "controller_rejects":
            record["set"] = self.mon.set_bridge_fault(True)
            self.mon.spin(5.0)
            record["cleared"] = self.mon.set_bridge_fault(False)
        elif kind == "restart_recorder":
            os.killpg(self.g.procs["push_recorder"].pid, signal.SIGINT)  # respawned
        print(f"soak: {record['at_min']:.1f} min: fault {kind}"
              f"{' (' + record['skipped'] + ')' if 'skipped' in record else ''}", flush=True)
        self.faults.append(record)

    def _sample(self) -> None:
        now = time.monotonic() - self.t0
        for name, proc in list(self.g.procs.items()):
            if (s := _proc_sample(proc.pid)) is None:
                continue
            self.memory.setdefault(name, []).append((now, s[0], proc.pid))
            self.cpu.setdefault(name, {})[proc.pid] = s[1]

    # ---- the report ---------------------------------------------------------------------------
    def _report(self) -> dict:
        wall = time.monotonic() - self.t0
        counts = self.mon.ledger.counts(time.monotonic(), 60.0,
                                        [f["_at"] for f in self.faults if "skipped" not in f])
        skip = min(600.0, wall / 3)
        growth = {}  # the most one process of the node grew after the warm-up
        slopes = {}  # each long-lived node's worst slope over one process (a respawn restarts it)
        for name, samples in self.memory.items():
            if name not in LONG_LIVED:
                continue
            t, m, pids = np.array(samples).T
            per_process = [memory_slope_mb_per_h(t[pids == pid], m[pids == pid], skip)
                           for pid in np.unique(pids)]
            slopes[name] = max((s for s in per_process if s is not None), default=None)
            growth[name] = max(memory_growth_mb(t[pids == pid], m[pids == pid], skip)
                               for pid in np.unique(pids))
        for f in self.faults:
            f["recovered_after_s"] = None if "skipped" in f else recovery_s(
                f.pop("_at"), self.mon.done_at)
            f.pop("_at", None)
        measured = [f for f in self.faults if "skipped" not in f]
        recovered = sum(f["recovered_after_s"] is not None
                        and f["recovered_after_s"] <= RECOVERY_LIMIT_S for f in measured)
        lat = np.array(self.mon.latency) if self.mon.latency else np.zeros((0, 2))
        executed = [xy for r in self.recordings for xy in self.mon.ledger.done_between(
            *r.pop("_window"))]
        everything = self.mon.ledger.done_between(self.t0, time.monotonic())
        recorded = recording_accounting(executed, self._recorded(),
                                        [xy for xy in everything if xy not in executed])
        worst = max((s for s in slopes.values() if s is not None), default=None)
        report = {
            "minutes": round(wall / 60.0, 1), "seed": self.seed, "camera": self.camera,
            "interrupted": self.interrupted, "fault_every_s": self.fault_every_s,
            "pushes": counts, "episodes": self.episodes, "recordings": self.recordings,
            "recording": recorded,  # executed pushes of the recording phases vs the shards
            "memory_slope_mb_per_h": slopes, "memory_growth_mb": growth, "memory_skip_s": skip,
            "memory_mb": {n: [round(v, 1) for v in np.array(s)[:, 1]]
                          for n, s in self.memory.items()},
            "memory_t_s": {n: [round(v, 1) for v in np.array(s)[:, 0]]
                           for n, s in self.memory.items()},
            "cpu_s": {n: round(sum(c.values()), 1) for n, c in self.cpu.items()},
            "latency_windows": latency_windows(lat[:, 0], lat[:, 1], 600.0, self.t0),
            "latency_hours": latency_windows(lat[:, 0], lat[:, 1], 3600.0, self.t0),
            "latency_ms": [[round((t - self.t0) / 60.0, 2), round(v, 1)] for t, v in lat],
            "faults": self.faults, "recovered": recovered, "restarts": dict(self.g.restarts),
        }
        report["summary"] = summary_line(counts, len(measured), recovered, worst)
        report["commit"], report["weights"] = _commit(), _weights_digests()
        return report

    def _recorded(self) -> np.ndarray:
        """[sx, sy, ex, ey] of every push the recorder wrote as executed, from every complete
        shard (each one read back: a shard that cannot be is a DatasetError here)."""
        from ocmpc_core.push_dataset import complete_shards, open_shard

        rows = [np.zeros((0, 4))]
        folder = self.out / "recorded"
        for path in (complete_shards(folder).values() if folder.exists() else ()):
            with open_shard(path) as f:
                actions = f["actions_m"][()]
                executed = f["executed"][()].astype(bool) if "executed" in f \
                    else np.ones(actions.shape[:2], bool)
                f["images"][:, -1]  # the last frame of every video reads back
            rows.append(actions[executed].reshape(-1, 4))
        return np.concatenate(rows)


def _commit() -> str:
    """The checkout the soak was started in (`make soak` runs from it), if it is one."""
    import subprocess

    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, timeout=10, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "not a git checkout"


def _weights_digests() -> dict[str, str]:
    """sha256 (16 hex digits) of the weights the graph's nodes load by default (sim.yaml)."""
    import hashlib

    from ocmpc_models.weights_file import resolve_weights, weights_paths

    return {name: hashlib.sha256(weights_paths(resolve_weights(name, package))[0]
                                 .read_bytes()).hexdigest()[:16]
            for name, package in (("forward_in", "ocmpc_planner"),
                                  ("correction", "ocmpc_perception"))}


def plot(report: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4))
    for name, mb in report["memory_mb"].items():
        a.plot(np.array(report["memory_t_s"][name]) / 60.0, mb, ".-", ms=2, label=name)
    for f in report["faults"]:
        a.axvline(f["at_min"], color="grey", lw=0.5)
    a.set(xlabel="minutes", ylabel="resident MB", title="memory (grey: faults)")
    a.legend(fontsize=7)
    w = report["latency_windows"]
    b.plot([x["from_min"] for x in w], [x["p50_ms"] for x in w], "o-", label="p50")
    b.plot([x["from_min"] for x in w], [x["p99_ms"] for x in w], "s-", label="p99")
    b.set(xlabel="window start (min)", ylabel="frame -> push (ms)", title="latency per window")
    b.legend()
    fig.suptitle(report["summary"], fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=5.0, help="how long (default 5)")
    ap.add_argument("--out", default="out/soak", help="report, figure, logs, recordings")
    ap.add_argument("--seed", type=int, default=0, help="scenes, pushes and the fault order")
    ap.add_argument("--fault-every", type=float, default=120.0, help="seconds between faults")
    ap.add_argument("--record-pushes", type=int, default=20,
                    help="random pushes per recording phase (default 20)")
    ap.add_argument("--episode-timeout", type=float, default=600.0, help="seconds an episode")
    ap.add_argument("--max-steps", type=int, default=20, help="push budget of an episode")
    ap.add_argument("--camera", default=None, help="sim camera preset (default: Kinect V2 qhd)")
    ap.add_argument("--doc", default=None,
                    help="write the report's figures into this page's 'soak' section")
    ap.add_argument("--report", default=None, metavar="SOAK_JSON",
                    help="run nothing: the figures of this earlier report (with --doc: its page)")
    ap.add_argument("--section", default="soak", help="the page's section to write (--doc)")
    ap.add_argument("--title", default="The simulated cell left alone, with faults",
                    help="the section's title (--doc)")
    a = ap.parse_args(argv)
    log = MeasurementLog("soak", a.title, argv, section=a.section)
    if a.report:
        for line in report_lines(json.loads(Path(a.report).read_text())):
            log.print(line)
        log.write(a.doc)
        return 0
    if a.minutes <= 0 or a.fault_every <= 0 or a.record_pushes < 1:
        print("soak: --minutes and --fault-every > 0, --record-pushes >= 1", file=sys.stderr)
        return 2
    out = Path(a.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    camera = {"camera": a.camera} if a.camera else {}
    os.environ.setdefault("MUJOCO_GL", "egl")
    report = Soak(out, a.minutes, a.seed, a.fault_every, a.record_pushes, a.episode_timeout,
                  a.max_steps, camera).run()
    report["command"] = log.command
    (out / "soak.json").write_text(json.dumps(report, indent=1))
    plot(report, out / "soak.png")
    print(f"soak: wrote {out}/soak.json, soak.png")
    if a.doc:
        log.lines = report_lines(report)
        log.write(a.doc)
    print(report["summary"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
