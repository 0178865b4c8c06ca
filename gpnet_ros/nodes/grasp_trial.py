"""grasp_trial: the paper's robot protocol over the node graph, then exit; the ROS adapter of
the trial core (gpnet_ros.eval.trial_core: seeds, success rule, reasons, records).

For each object in ``objects`` and each of ``trials`` trials: sim_robot/reset_scene (a random
resting pose, seeded), wait for the first /grasps/scored computed from a camera cloud of the
new scene, send the candidates to ur5_executor's execute_grasp (lift ``lift_height``, return
to start), then judge with sim_robot/object_state: success when the object rose at least
``success_height`` during the lift and is still held after the arm is back. Writes
results.json, results.md (per object k/n, overall %) and results_<planner>.png (one camera frame
per trial with the executed grasp) into ``out_dir``, then shuts down (exit code 0 when the
protocol ran, 1 when it could not). results.json is rewritten after every trial ("complete":
false until the last), so a run that is killed loses no finished trial.

A node that dies mid-trial fails that trial with the reason, and the protocol goes on with the
next (gpnet_ros.nodes.trial_node).

``objects`` entries: ``category:seed`` (procedural), a mesh/URDF path, or
``pybullet_data/<relative path>`` for the models inside pybullet_data.
"""
from __future__ import annotations

from pathlib import Path

from std_srvs.srv import Trigger

from gpnet_msgs.msg import GraspArray
from gpnet_msgs.srv import GetObjectState, ResetScene
from gpnet_ros.core.cell_defaults import SUCCESS_HEIGHT
from gpnet_ros.eval.protocol_objects import DEFAULT_OBJECTS
from gpnet_ros.eval.protocol_report import markdown_table, trial_outcome, write_report, write_results_json
from gpnet_ros.eval.trial_core import Execution, TrialRecord, no_grasps, run_protocol
from gpnet_ros.nodes.trial_node import TrialNode, run_protocol_node
from gpnet_ros.objects.loaders import parse_object_spec
from gpnet_ros.ros.parameters import Param
from gpnet_ros.ros.robot_messages import time_to_seconds


class GraspTrial(TrialNode):
    """The lift protocol, one object at a time (see the module docstring): the trial core's
    ``TrialCell`` over sim_robot's services, grasp_server's grasps and ur5_executor's action."""

    def __init__(self) -> None:
        super().__init__("grasp_trial", [
            Param("objects", DEFAULT_OBJECTS, "objects: 'category:seed', a mesh/URDF path, or 'pybullet_data/<path>'"),
            Param("trials", 3, "trials per object"),
            Param("success_height", SUCCESS_HEIGHT, "lift the object this high, m"),
        ])
        self._names: dict[str, str] = {}   # object spec -> the name sim_robot gave it
        self._specs = [str(o) for o in self._p["objects"]]
        self._ready, self._seed, self._msg = 0.0, None, None
        self.start_protocol()

    def _protocol(self) -> int:
        self._set_planner()
        trials = int(self._p["trials"])
        out = Path(str(self._p["out_dir"]))

        def done(rec: TrialRecord, records: list[TrialRecord]) -> None:
            write_results_json({self.planner_name: [r.report_row() for r in records]}, out, complete=False,
                               calibration=self.calibration)
            self.get_logger().info(f"{rec.object} trial {rec.trial + 1}/{trials}: " + trial_outcome(rec.to_dict()))

        # a node gone for good (respawned ones are retried) raises RuntimeError: that trial fails
        records = run_protocol(self, len(self._specs), trials, int(self._p["seed"]),
                               success_height=float(self._p["success_height"]), errors=(RuntimeError,),
                               on_record=done)
        rows = {self.planner_name: [r.report_row() for r in records]}
        write_report(rows, out, calibration=self.calibration)
        print(markdown_table(rows), flush=True)
        self.get_logger().info(f"results in {out}/results.md")
        return 0

    # -- the trial core's TrialCell --------------------------------------------------------------
    def object_name(self, object_index: int) -> str:
        spec = self._specs[object_index]
        return self._names.get(spec, spec)

    def reset(self, object_index: int, pose_seed: int) -> str:
        spec = self._specs[object_index]
        category, seed, path = parse_object_spec(spec)
        with self._lock:  # grasps of earlier scenes (a respawned sim_robot's clock starts again at 0)
            self._grasps.clear()
        self._set_server_seed(pose_seed)         # the first cloud goes out with the reset
        self._seed = pose_seed
        res = self._call(self._reset, ResetScene.Request(category=category, seed=seed, path=path, pose_seed=pose_seed))
        if res.object_name:
            self._names[spec] = res.object_name
        if not res.success:
            return res.message or "failed"
        self._ready = time_to_seconds(res.stamp)
        return ""

    def plan(self, seed: int, rec: TrialRecord) -> bool:
        if seed != self._seed:                   # a retry: a new cloud of the scene as it is, planned anew
            self._set_server_seed(seed)
            self._seed = seed
            self._ready = self.get_clock().now().nanoseconds * 1e-9
            self._call(self._capture, Trigger.Request())
        info: dict = {}
        msg: GraspArray | None = self._wait_grasps(self._ready, info)
        if "cloud_camera" in info:
            rec.picture["cloud_camera"] = info["cloud_camera"]
        if msg is None:
            rec.reason = info["reason"]
            return False
        rec.planning_s, rec.candidates = info["planning_s"], len(msg.grasps)
        if not msg.grasps:
            rec.reason = no_grasps()
            return False
        self._msg = msg
        return True

    def execute(self, rec: TrialRecord) -> Execution | None:
        info: dict = {}
        result = self._execute(self._msg, info, self._ready)
        rec.execution_s, rec.sim_time_s = info.get("execution_s", 0.0), info.get("sim_time_s", 0.0)
        rec.grasp_index, rec.skipped = info.get("grasp_index", -1), info.get("skipped", 0)
        if "grasp_camera" in info:
            rec.grasp_camera, rec.width = info["grasp_camera"], info["width"]
        rec.picture.update({k: info[k] for k in ("image_rgb", "image_k") if k in info})
        if result is None:
            rec.reason = info["reason"]
            return None
        return Execution(bool(result.success), str(result.reason))

    def judge(self) -> tuple[bool, float]:
        state = self._call(self._state, GetObjectState.Request())
        return bool(state.held), float(state.rise_max)


def main(args: list[str] | None = None) -> int:
    return run_protocol_node(GraspTrial, args)


if __name__ == "__main__":
    raise SystemExit(main())
