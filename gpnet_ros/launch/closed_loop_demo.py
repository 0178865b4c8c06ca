"""The closed-loop demo (what ``make demo`` runs): the whole node graph as processes, started and
stopped by this project-owned launcher (``ros2 launch`` is not on PyPI):

  sim_robot -> /camera/points -> segmentation_node -> /object_points -> grasp_server -> /grasps/scored
  grasp_trial -> execute_grasp -> ur5_executor -> sim_robot (FollowJointTrajectory, GripperCommand actions)

For each planner, grasp_trial runs the lift protocol (objects x trials) and exits (with
``clutter``: clutter_trial runs rounds of clutter removal, grasp_server planning for any
object, sim_robot building the scenes and taking grasped objects away); the other
nodes stay up, and one that dies is respawned (at most ``max_restarts`` times each, as ROS
launch's ``respawn``): the trial it interrupted is recorded as failed with the reason, and the
run goes on. Then every node is stopped with SIGINT and the combined table is written to
``out/results.md`` (and printed), with ``results.json`` and one PNG per planner. grasp_trial
writes its results.json after every trial, so a run that stops early keeps what it finished.
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gpnet_ros.core.cell_defaults import WORKSPACE_MAX, WORKSPACE_MIN
from gpnet_ros.eval.clutter_report import attempt_outcome, round_outcome
from gpnet_ros.eval.protocol_objects import DEFAULT_OBJECTS
from gpnet_ros.eval.protocol_report import trial_outcome
from gpnet_ros.launch.processes import NodeProcess, Supervisor, launch_domain_id, ros_environment
from gpnet_ros.planning.scene import CLUTTER_NMS
from gpnet_ros.ros.names import SIM_CAPTURE


def _yaml_list(items: list[str]) -> str:
    return "[" + ", ".join("'" + s.replace("'", "''") + "'" for s in items) + "]"


@dataclass(frozen=True)
class ClutterRun:
    """A clutter-removal run instead of the lift protocol: clutter_trial with these settings
    (``gpnet demo --scene pile --objects 5 --rounds R``)."""

    scene: str = "pile"
    objects: int = 5
    rounds: int = 20
    full_size: bool = False


class _Progress:
    """Prints each trial (or clutter round, with its attempts) as the protocol node records it in
    its results.json (rewritten after every one), with the count, the rate and the time left
    (plain lines: the demo's output is a log as often as a terminal)."""

    def __init__(self, run_out: Path, planner: str, total: int, clutter: bool) -> None:
        self._run_out, self._planner, self._clutter = run_out, planner, clutter
        self._total, self._done, self._t0 = total, 0, time.monotonic()

    def print_new(self) -> bool:
        """Print the records written since the last call; always False (to chain in a predicate)."""
        found = _read_trials(self._run_out, self._planner, self._clutter)
        records = (found or {}).get("rounds", []) if self._clutter else (found or [])
        for rec in records[self._done:]:
            self._done += 1
            per = (time.monotonic() - self._t0) / self._done
            left = round(max(0, self._total - self._done) * per)
            if self._clutter:
                for a in rec["attempts"]:
                    print(f"    round {rec['round'] + 1} attempt {a['attempt'] + 1}: {attempt_outcome(a)}", flush=True)
                line = f"round {rec['round'] + 1}/{self._total}: {round_outcome(rec)}"
            else:
                line = f"{rec['object']} trial {rec['trial'] + 1}: {trial_outcome(rec)}"
            unit = "rounds" if self._clutter else "trials"
            print(f"  [{self._done}/{self._total}, {60 / per:.1f} {unit}/min, {left // 60}:{left % 60:02d} left] "
                  + line, flush=True)
        return False


def _read_results(run_out: Path) -> dict | None:
    """The results.json the protocol node wrote in ``run_out`` (all of it, or that of a run cut
    short); None when there is none yet or it cannot be read."""
    try:
        return json.loads((run_out / "results.json").read_text())
    except (OSError, ValueError):
        return None


def _planner_part(doc: dict | None, planner: str, clutter: bool = False) -> list[dict] | dict | None:
    """``planner``'s part of a protocol node's results: grasp_trial's trial records, or
    clutter_trial's {summary, rounds}; None when ``doc`` has none."""
    try:
        return doc["planners"][planner] if clutter else doc["trials"][planner]
    except (TypeError, KeyError):
        return None


def _read_trials(run_out: Path, planner: str, clutter: bool = False) -> list[dict] | dict | None:
    """What the protocol node wrote for ``planner`` (:func:`_planner_part` of :func:`_read_results`)."""
    return _planner_part(_read_results(run_out), planner, clutter)


def _protocol_node(clutter: ClutterRun | None, objects: list[str], trials: int, seed: int, planner: str,
                   run_out: Path, env: dict, logs: Path, calibrate: bool = False) -> tuple[NodeProcess, _Progress]:
    """The protocol node of one planner's run (grasp_trial, or clutter_trial), started, and the
    follower of its results (any results.json of an earlier run there is removed first);
    ``calibrate``: it runs ur5_executor's hand-eye calibration first."""
    (run_out / "results.json").unlink(missing_ok=True)
    common = ["-p", "use_sim_time:=true", "-p", f"seed:={seed}", "-p", f"planner:={planner}",
              "-p", f"out_dir:={run_out}", "-p", f"calibrate:={'true' if calibrate else 'false'}"]
    if clutter is None:
        node = NodeProcess("grasp_trial", [*common, "-p", f"objects:={_yaml_list(objects)}", "-p", f"trials:={trials}"],
                           env=env, log_path=logs / f"grasp_trial_{planner}.log").start()
        return node, _Progress(run_out, planner, len(objects) * trials, clutter=False)
    node = NodeProcess("clutter_trial", [*common, "-p", f"scene:={clutter.scene}", "-p", f"objects:={clutter.objects}",
                                         "-p", f"rounds:={clutter.rounds}",
                                         "-p", f"full_size:={'true' if clutter.full_size else 'false'}"],
                       env=env, log_path=logs / f"clutter_trial_{planner}.log").start()
    return node, _Progress(run_out, planner, clutter.rounds, clutter=True)


def clutter_server_arguments() -> list[str]:
    """grasp_server's arguments for clutter removal: plan for any object of /objects, with the
    NMS that leaves the executor alternatives (gpnet_ros.planning.scene.CLUTTER_NMS)."""
    return ["-p", "plan_for:=any", "-p", f"nms_distance:={CLUTTER_NMS[0]:.4f}",
            "-p", f"nms_angle_deg:={float(np.rad2deg(CLUTTER_NMS[1])):.1f}"]


def cell_segmentation_arguments(level: bool = True) -> list[str]:
    """segmentation_node's workspace box: the simulated cell's (world frame), as the in-process
    protocol keeps it (gpnet_ros.eval.grasp_protocol.CELL_WORKSPACE); ``level``: the table known
    level at z = 0 of the world, each cloud's camera tilt and height corrected (as the in-process
    protocol's segment_cell_cloud)."""
    lo, hi = ([float(v) for v in c] for c in (WORKSPACE_MIN, WORKSPACE_MAX))
    return ["-p", "workspace_frame:=world", "-p", f"workspace_min:={lo}", "-p", f"workspace_max:={hi}",
            "-p", "tf_timeout:=2.0",
            *(["-p", "level_frame:=world", "-p", "table_z:=0.0"] if level else [])]


def calibration_arguments(logs: Path) -> tuple[list[str], list[str]]:
    """(sim_robot's, ur5_executor's) arguments for the hand-eye calibration over ROS: sim_robot
    leaves the camera's mount to ur5_executor, which publishes the configured one until its
    ~/calibrate replaces it (written to ``logs``/hand_eye.yaml)."""
    from scipy.spatial.transform import Rotation

    from gpnet_ros.nodes.sim_robot_camera import T_LINK_OPTICAL
    from gpnet_ros.sim.robot_world import CellConfig

    T = CellConfig().camera.matrix() @ np.linalg.inv(T_LINK_OPTICAL)
    initial = [*map(float, T[:3, 3]), *map(float, Rotation.from_matrix(T[:3, :3]).as_quat())]
    return (["-p", "camera_tf:=false"],
            ["-p", "calibration.publish:=true", "-p", f"calibration.initial:={initial}",
             "-p", f"calibration.file:={logs / 'hand_eye.yaml'}", "-p", f"calibration.capture_service:={SIM_CAPTURE}"])


def _hand_eye_arguments(error) -> list[str]:
    """sim_robot's extrinsic_error parameters for a HandEyeError (none for None)."""
    if error is None or error.is_zero:
        return []
    return ["-p", f"extrinsic_error:=[{error.translation!r}, {error.rotation_deg!r}]",
            "-p", f"extrinsic_error_seed:={error.seed}"]


def run_closed_loop_demo(objects: list[str] | None = None, trials: int = 3, planners: list[str] | None = None,
                         out_dir: Path = Path("out/demo"), domain_id: int | None = None, seed: int = 0,
                         real_time_factor: float = 10.0, gui: bool = False, max_restarts: int = 3,
                         record: Path | None = None, view: bool = False, view_port: int = 8765,
                         clutter: ClutterRun | None = None, camera: str = "ideal",
                         extrinsic_error=None, level_table: bool = True, calibrate: bool = False) -> int:
    """Run the demo (see the module docstring). ``record``: a rosbag2 bag folder to create (the
    recorder node, its default topics); ``view``: also run the Foxglove viewer on ``view_port``;
    ``clutter``: clutter removal (clutter_trial, grasp_server planning for any object) instead of
    the lift protocol. ``camera``: sim_robot's camera_model; ``extrinsic_error``: its hand-eye
    error (a gpnet_ros.sim.depth_camera.HandEyeError; None: none); ``level_table``:
    segmentation_node corrects each cloud's camera tilt and height from the level table;
    ``calibrate``: the first planner's run starts with ur5_executor's hand-eye calibration."""
    from gpnet_ros.eval.protocol_report import markdown_table, write_report

    objects = list(objects or DEFAULT_OBJECTS)
    planners = list(planners or ["gpnet", "antipodal"])
    out_dir = Path(out_dir).resolve()
    logs = out_dir / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    domain_id = launch_domain_id(domain_id)
    env = ros_environment(domain_id)
    sim_calibration, executor_calibration = calibration_arguments(logs) if calibrate else ([], [])
    nodes = [
        NodeProcess("sim_robot", ["-p", "camera_period:=0.0", "-p", f"real_time_factor:={real_time_factor}",
                                  "-p", f"gui:={'true' if gui else 'false'}", "-p", f"camera_model:={camera}",
                                  *_hand_eye_arguments(extrinsic_error), *sim_calibration],
                    env=env, log_path=logs / "sim_robot.log"),
        NodeProcess("segmentation_node", cell_segmentation_arguments(level_table), env=env,
                    log_path=logs / "segmentation_node.log"),
        NodeProcess("grasp_server", ["-p", f"planner:={planners[0]}",
                                     *(clutter_server_arguments() if clutter is not None else [])],
                    env=env, log_path=logs / "grasp_server.log"),
        # no use_sim_time: ur5_executor keeps no time of its own (its timeouts are wall time), and
        # every /clock message would wake its executor for nothing
        NodeProcess("ur5_executor", executor_calibration, env=env, log_path=logs / "ur5_executor.log"),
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
    calibration = ""   # the hand-eye calibration's answer, from the first run's results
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
            print(f"[demo] protocol with planner '{planner}': " + (
                f"{len(objects)} objects x {trials} trials" if clutter is None else
                f"clutter removal, {clutter.rounds} rounds of a {clutter.scene} of {clutter.objects} objects"),
                flush=True)
            run_out = out_dir / planner
            trial, follower = _protocol_node(clutter, objects, trials, seed, planner, run_out, env, logs,
                                             calibrate=calibrate and planner == planners[0])
            finished = supervisor.wait_while(
                lambda follower=follower, trial=trial: follower.print_new() or trial.alive(), 3600.0 * 4)
            if not finished:
                trial.stop()
            follower.print_new()
            doc = _read_results(run_out)
            partial = _planner_part(doc, planner, clutter is not None)
            calibration = calibration or str((doc or {}).get("calibration", ""))
            if partial is not None:
                results[planner] = partial
            if not finished:
                kept = len(partial or []) if clutter is None else len((partial or {}).get("rounds", []))
                print(f"[demo] stopped during the '{planner}' run: "
                      + (f"{', '.join(supervisor.given_up)} kept dying" if supervisor.given_up else "time limit")
                      + f"; {kept} finished {'trials' if clutter is None else 'rounds'} kept; see {logs}", flush=True)
                break
            if trial.process.returncode != 0 or partial is None:
                print(f"[demo] {trial.name} failed for '{planner}':\n{trial.log_text()[-3000:]}", flush=True)
                break
        else:
            complete = True
    finally:
        extra_codes = [n.stop() for n in extras]  # the recorder closes its bag on SIGINT
        codes = supervisor.stop() + extra_codes
        respawned = {k: v for k, v in supervisor.restarts.items() if v}
        print(f"[demo] nodes stopped, exit codes {codes}"
              + (f"; respawned {respawned}" if respawned else ""), flush=True)
    if clutter is not None:
        return _clutter_report(results, clutter, out_dir, complete, t_start) or int(any(codes))
    if not complete:
        if results:
            write_report(results, out_dir, "Lift protocol in simulation (UR5 + 2F-85, PyBullet), incomplete")
        return 1
    for planner in planners:  # pictures: reuse each run's PNG
        src = out_dir / planner / f"results_{planner}.png"
        if src.is_file():
            (out_dir / src.name).write_bytes(src.read_bytes())
    sums = write_report(results, out_dir, "Lift protocol in simulation (UR5 + 2F-85, PyBullet)",
                        calibration=calibration)
    table = markdown_table(results)
    print("\n" + table)
    for p, s in sums.items():
        print(f"{p}: {100 * s['success_rate']:.1f}% ({s['successes']}/{s['trials']}); simulation "
              f"{s['sim_speedup']:.1f}x faster than real time during execution; median planning "
              f"{s['median_planning_s']:.2f} s")
    print(f"[demo] {time.monotonic() - t_start:.0f} s in all; results in {out_dir}/results.md")
    return int(any(codes))


def _clutter_report(results: dict[str, dict], clutter: ClutterRun, out_dir: Path, complete: bool,
                    t_start: float) -> int:
    """The planners' clutter results side by side in out_dir (results.json, results.md); the
    strips stay in each planner's folder. Returns 1 when the run is incomplete, else 0."""
    from gpnet_ros.eval.clutter_report import write_summaries

    table = write_summaries(results, out_dir, clutter.scene, clutter.objects, complete, full_size=clutter.full_size)
    print("\n" + table)
    print(f"[demo] {time.monotonic() - t_start:.0f} s in all; results in {out_dir}/results.md, a picture per round "
          f"in {out_dir}/<planner>/round_NN_<planner>.png", flush=True)
    return 0 if complete else 1
