"""The closed-loop demo (what ``make demo`` runs): the whole node graph as processes, started and
stopped by this project-owned launcher (``ros2 launch`` is not on PyPI):

  sim_robot -> /camera/points -> segmentation_node -> /object_points -> grasp_server -> /grasps/scored
  grasp_trial -> execute_grasp -> ur5_executor -> sim_robot (FollowJointTrajectory, GripperCommand actions)

For each planner, grasp_trial runs the lift protocol (objects x trials) and exits; the other
nodes stay up, and one that dies is respawned (at most ``max_restarts`` times each, as ROS
launch's ``respawn``): the trial it interrupted is recorded as failed with the reason, and the
run goes on. Then every node is stopped with SIGINT and the combined table is written to
``out/results.md`` (and printed), with ``results.json`` and one PNG per planner. grasp_trial
writes its results.json after every trial, so a run that stops early keeps what it finished.
"""
from __future__ import annotations

import json
import os
import time
from pathlib import Path

from gpnet_ros.eval.protocol_objects import DEFAULT_OBJECTS
from gpnet_ros.launch.processes import NodeProcess, Supervisor, ros_environment


def _yaml_list(items: list[str]) -> str:
    return "[" + ", ".join("'" + s.replace("'", "''") + "'" for s in items) + "]"


class _TrialLines:
    """Prints grasp_trial's per-trial log lines as they are written, each with the count, the
    rate and the time left (plain lines: the demo's output is a log as often as a terminal)."""

    def __init__(self, path: Path, total: int) -> None:
        self._path, self._offset = path, 0
        self._total, self._done, self._t0 = total, 0, time.monotonic()

    def print_new(self) -> bool:
        """Print the complete new trial lines; always False (to chain in a predicate)."""
        try:
            with open(self._path, "rb") as fh:
                fh.seek(self._offset)
                chunk = fh.read()
        except OSError:
            return False
        end = chunk.rfind(b"\n") + 1
        self._offset += end
        for line in chunk[:end].decode(errors="replace").splitlines():
            if " trial " in line and ("SUCCESS" in line or "fail" in line):
                self._done += 1
                per = (time.monotonic() - self._t0) / self._done
                left = round(max(0, self._total - self._done) * per)
                print(f"  [{self._done}/{self._total}, {60 / per:.1f} trials/min, {left // 60}:{left % 60:02d} "
                      f"left] " + line.split("]: ", 1)[-1], flush=True)
        return False


def _read_trials(run_out: Path, planner: str) -> list[dict] | None:
    """The records grasp_trial wrote for ``planner`` (all of them, or those of a run cut short)."""
    path = run_out / "results.json"
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())["trials"][planner]
    except (ValueError, KeyError):
        return None


def run_closed_loop_demo(objects: list[str] | None = None, trials: int = 3, planners: list[str] | None = None,
                         out_dir: Path = Path("out/demo"), domain_id: int | None = None, seed: int = 0,
                         real_time_factor: float = 10.0, gui: bool = False, max_restarts: int = 3,
                         record: Path | None = None, view: bool = False, view_port: int = 8765) -> int:
    """Run the demo (see the module docstring). ``record``: a rosbag2 bag folder to create (the
    recorder node, its default topics); ``view``: also run the Foxglove viewer on ``view_port``."""
    from gpnet_ros.eval.protocol_report import markdown_table, write_report

    objects = list(objects or DEFAULT_OBJECTS)
    planners = list(planners or ["gpnet", "antipodal"])
    out_dir = Path(out_dir).resolve()
    logs = out_dir / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    domain_id = domain_id if domain_id is not None else 30 + os.getpid() % 60
    env = ros_environment(domain_id)
    nodes = [
        NodeProcess("sim_robot", ["-p", "camera_period:=0.0", "-p", f"real_time_factor:={real_time_factor}",
                                  "-p", f"gui:={'true' if gui else 'false'}"],
                    env=env, log_path=logs / "sim_robot.log"),
        NodeProcess("segmentation_node", [], env=env, log_path=logs / "segmentation_node.log"),
        NodeProcess("grasp_server", ["-p", f"planner:={planners[0]}"], env=env, log_path=logs / "grasp_server.log"),
        # no use_sim_time: ur5_executor keeps no time of its own (its timeouts are wall time), and
        # every /clock message would wake its executor for nothing
        NodeProcess("ur5_executor", [], env=env, log_path=logs / "ur5_executor.log"),
    ]
    extras = []
    if record is not None:
        record = Path(record).resolve()
        if record.exists():
            print(f"[demo] {record} exists already; a bag is never overwritten: choose another --record folder")
            return 2
        extras.append(NodeProcess("recorder", ["-p", f"output:={record}"], env=env, log_path=logs / "recorder.log"))
    if view:
        extras.append(NodeProcess("viewer", ["-p", f"port:={view_port}"], env=env, log_path=logs / "viewer.log"))
    print("[demo] starting sim_robot, segmentation_node, grasp_server, ur5_executor"
          + "".join(f", {n.name}" for n in extras) + f" (ROS_DOMAIN_ID={domain_id}, logs {logs})", flush=True)
    if record is not None:
        print(f"[demo] recording to {record} (open it in Foxglove, `ros2 bag info`, or `gpnet replay {record}`)")
    if view:
        print(f"[demo] live view: open ws://127.0.0.1:{view_port} in Foxglove (Open connection -> "
              "Foxglove WebSocket), then add a 3D panel", flush=True)
    t_start = time.monotonic()
    results: dict[str, list[dict]] = {}
    codes: list[int] = []
    supervisor = Supervisor(nodes, max_restarts=max_restarts, prefix="[demo]")
    complete = False
    try:
        for n in extras:  # not respawned: a restarted recorder would refuse its existing bag
            n.start()
        supervisor.start()
        if record is not None:   # the first clouds must not go out before the recorder hears them
            recorder = extras[0]
            if not supervisor.wait_while(lambda: "recording /camera/points" not in recorder.log_text(), 60.0):
                print("[demo] the recorder has not subscribed to /camera/points after 60 s; going on", flush=True)
            time.sleep(1.0)      # its subscription matched on both sides (best-effort clouds)
        for planner in planners:
            print(f"[demo] protocol with planner '{planner}': {len(objects)} objects x {trials} trials", flush=True)
            run_out = out_dir / planner
            trial = NodeProcess("grasp_trial", ["-p", "use_sim_time:=true", "-p", f"objects:={_yaml_list(objects)}",
                                                "-p", f"trials:={trials}", "-p", f"seed:={seed}",
                                                "-p", f"planner:={planner}", "-p", f"out_dir:={run_out}"],
                                env=env, log_path=logs / f"grasp_trial_{planner}.log").start()
            follower = _TrialLines(trial.log_path, len(objects) * trials)
            finished = supervisor.wait_while(
                lambda follower=follower, trial=trial: follower.print_new() or trial.alive(), 3600.0)
            if not finished:
                trial.stop()
            follower.print_new()
            partial = _read_trials(run_out, planner)
            if partial is not None:
                results[planner] = partial
            if not finished:
                print(f"[demo] stopped during the '{planner}' run: "
                      + (f"{', '.join(supervisor.given_up)} kept dying" if supervisor.given_up else "time limit")
                      + f"; {len(partial or [])} finished trials kept; see {logs}", flush=True)
                break
            if trial.process.returncode != 0 or partial is None:
                print(f"[demo] grasp_trial failed for '{planner}':\n{trial.log_text()[-3000:]}", flush=True)
                break
        else:
            complete = True
    finally:
        extra_codes = [n.stop() for n in extras]  # the recorder closes its bag on SIGINT
        codes = supervisor.stop() + extra_codes
        respawned = {k: v for k, v in supervisor.restarts.items() if v}
        print(f"[demo] nodes stopped, exit codes {codes}"
              + (f"; respawned {respawned}" if respawned else ""), flush=True)
    if not complete:
        if results:
            write_report(results, out_dir, "Lift protocol in simulation (UR5 + 2F-85, PyBullet), incomplete")
        return 1
    for planner in planners:  # pictures: reuse each run's PNG
        src = out_dir / planner / f"results_{planner}.png"
        if src.is_file():
            (out_dir / src.name).write_bytes(src.read_bytes())
    sums = write_report(results, out_dir, "Lift protocol in simulation (UR5 + 2F-85, PyBullet)")
    table = markdown_table(results)
    print("\n" + table)
    for p, s in sums.items():
        print(f"{p}: {100 * s['success_rate']:.1f}% ({s['successes']}/{s['trials']}); simulation "
              f"{s['sim_speedup']:.1f}x faster than real time during execution; median planning "
              f"{s['median_planning_s']:.2f} s")
    print(f"[demo] {time.monotonic() - t_start:.0f} s in all; results in {out_dir}/results.md")
    return int(any(codes))
