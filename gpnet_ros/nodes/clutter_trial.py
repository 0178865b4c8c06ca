"""clutter_trial: clutter removal over the node graph (VGN / GIGA's benchmark), then exit.

For each of ``rounds`` rounds: sim_robot/reset_clutter puts ``objects`` procedural objects on
the table (a pile or a packed row, seeded; gpnet_ros.eval.clutter_protocol.round_objects picks
them, shrunk to fit the gripper unless ``full_size``). Then, attempt after attempt, it waits for
the first /grasps/scored computed from a cloud of the scene as it is now (grasp_server with
plan_for 'any': the best grasps over every object, each planned with the others as obstacles),
sends them to ur5_executor's execute_grasp (lift, back to the start) and asks
sim_robot/scene_state which object the fingers hold. A success removes it
(sim_robot/remove_held: "dropped outside the table"); objects knocked off the table are
taken away (sim_robot/remove_fallen) and do not count as removed. A round ends when the table is clear,
when the planner finds nothing, or after ``max_failures`` failures in a row.

Writes into ``out_dir``: results.json (rewritten after every round, "complete": false until the
last), results.md (grasp success and declutter rates, how rounds ended) and one PNG strip per
round (the camera view of every attempt with its executed grasp), then shuts down (exit code 0
when the protocol ran, 1 when it could not).
"""
from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import numpy as np
from std_srvs.srv import Trigger

from gpnet_msgs.msg import GraspArray, SegmentedObjectArray
from gpnet_msgs.srv import GetSceneState, ResetClutter
from gpnet_ros.eval.clutter_protocol import Attempt, Round, nearest_object, round_objects, summarize
from gpnet_ros.eval.clutter_report import attempt_outcome, round_outcome, round_strip, write_results
from gpnet_ros.nodes.grasp_trial import TrialNode, run_protocol_node
from gpnet_ros.ros.names import OBJECTS
from gpnet_ros.ros.parameters import Param
from gpnet_ros.ros.robot_messages import pose_to_matrix, time_to_seconds
from gpnet_ros.ros.tf_buffer import TfBuffer, TransformLookupError


class ClutterTrial(TrialNode):
    def __init__(self) -> None:
        super().__init__("clutter_trial", [
            Param("scene", "pile", "layout of each round: 'pile' or 'packed'"),
            Param("objects", 5, "objects per round", (1, 20)),
            Param("rounds", 20, "rounds", (1, 10000)),
            Param("max_failures", 2, "a round ends after this many failures in a row", (1, 100)),
            Param("full_size", False, "keep the objects at their generated size (else those too wide for the "
                  "gripper in some rest pose are shrunk: gpnet_ros.objects.scaling)"),
        ])
        self._reset_clutter = self.create_client(ResetClutter, "sim_robot/reset_clutter", callback_group=self._group)
        self._scene_state = self.create_client(GetSceneState, "sim_robot/scene_state", callback_group=self._group)
        self._scenes: dict = {}   # /objects by stamp
        self._remove_held = self.create_client(Trigger, "sim_robot/remove_held", callback_group=self._group)
        self._remove_fallen = self.create_client(Trigger, "sim_robot/remove_fallen", callback_group=self._group)
        self.create_subscription(SegmentedObjectArray, OBJECTS, self._on_scene, 10, callback_group=self._group)
        self._tf = TfBuffer(self, callback_group=self._group)   # where the executed grasp was, in sim_robot's world
        self.start_protocol()

    def _on_scene(self, msg: SegmentedObjectArray) -> None:
        self._keep(self._scenes, msg)

    def _protocol(self) -> int:
        self._set_planner()
        v = self._p
        out = Path(str(v["out_dir"]))
        rounds: list[Round] = []
        for r in range(int(v["rounds"])):
            rec = self._round(r, v)
            round_strip(rec, self.planner_name, out)
            rec.pictures.clear()
            rounds.append(rec)
            write_results({self.planner_name: rounds}, out, str(v["scene"]), int(v["objects"]),
                          complete=r == int(v["rounds"]) - 1, full_size=bool(v["full_size"]))
            self.get_logger().info(f"round {r + 1}/{v['rounds']}: {round_outcome(rec.to_dict())}")
        s = summarize(rounds)
        print((out / "results.md").read_text(), flush=True)
        self.get_logger().info(f"grasp success {100 * s['grasp_success_rate']:.1f}%, declutter "
                               f"{100 * s['declutter_rate']:.1f}%; results in {out}/results.md")
        return 0

    def _round(self, r: int, v: dict) -> Round:
        seed = int(v["seed"]) * 1000 + r
        objs = round_objects(r, int(v["objects"]), int(v["seed"]))
        with self._lock:
            self._grasps.clear()
        self._set_server_seed(seed)             # the first cloud goes out with the reset
        res = self._call(self._reset_clutter, ResetClutter.Request(
            categories=[c for c, _ in objs], seeds=[k for _, k in objs], layout=str(v["scene"]), seed=seed,
            fit_gripper=not v["full_size"]))
        rec = Round(r, seed, str(v["scene"]), list(res.object_names) if res.success else [])
        if not res.success:
            rec.end = f"reset: {res.message}"
            return rec
        ready, failures = time_to_seconds(res.stamp), 0
        while True:
            attempt, picture, ready = self._attempt(len(rec.attempts), ready, seed)
            if attempt is None:
                rec.end = picture["why"]
                break
            rec.attempts.append(attempt)
            rec.pictures.append(picture)
            failures = 0 if attempt.success else failures + 1
            self.get_logger().info(f"round {r + 1} attempt {attempt.attempt + 1}: "
                                   + attempt_outcome(asdict(attempt)))
            if picture["left"] == 0:
                rec.end = "table clear"
                break
            if failures >= int(v["max_failures"]):
                rec.end = f"{v['max_failures']} failures in a row"
                break
        return rec

    def _attempt(self, index: int, ready: float, seed: int) -> tuple[Attempt | None, dict, float]:
        """One attempt on the scene as it is since sim time ``ready``: (the attempt, its picture
        with the objects left on the table, the time the next attempt's cloud must follow), or
        (None, {"why": ...}, ready) when there was nothing to try. The next cloud is planned
        with seed ``seed + index + 1``."""
        rec: dict = {}
        msg = self._wait_grasps(ready, rec)
        if msg is None:
            return None, {"why": rec["reason"]}, ready
        if not msg.grasps:
            return None, {"why": "the planner found no grasp on any object"}, ready
        attempt = Attempt(index, False, "", objects_seen=self._objects_seen(msg), candidates=len(msg.grasps),
                          planning_s=rec["planning_s"])
        before = self._call(self._scene_state, GetSceneState.Request())
        result = self._execute(msg, rec, ready)
        attempt.execution_s = float(rec.get("execution_s", 0.0))
        attempt.target = self._target(before, msg.header.frame_id, rec)
        state = self._call(self._scene_state, GetSceneState.Request())
        held = [n for n, h in zip(state.object_names, state.held, strict=True) if h]
        if result is None or not result.success:
            attempt.reason = rec.get("reason") or (result.reason if result is not None else "") or "execution failed"
        elif not held:
            attempt.reason = "the executor ended holding, but no object was between the fingers when the judge looked"
        elif not (removed := self._call(self._remove_held, Trigger.Request())).success:
            attempt.reason = f"remove_held: {removed.message}"
        else:
            attempt.success, attempt.removed = True, held[0]
        fallen = self._call(self._remove_fallen, Trigger.Request())   # knocked off: gone, not removed
        if fallen.message.startswith("took away"):
            self.get_logger().info(f"attempt {index + 1}: {fallen.message} (knocked off the table)")
        after = self._call(self._scene_state, GetSceneState.Request())
        picture = {k: rec[k] for k in ("cloud_camera", "grasp_camera", "width", "image_rgb", "image_k") if k in rec}
        picture["left"] = sum(after.on_table)
        self._set_server_seed(seed + index + 1)
        self._call(self._capture, Trigger.Request())            # a cloud of the scene as it is now
        return attempt, picture, time_to_seconds(after.stamp)

    def _target(self, state: GetSceneState.Response, frame: str, rec: dict) -> str:
        """The object whose centre was nearest the executed grasp's centre (as the in-process
        protocol names it); '' when no grasp ran or the world frame is not in tf."""
        if "grasp_camera" not in rec:
            return ""
        try:
            T_world_frame = self._tf.lookup("world", frame, 1.0)
        except TransformLookupError:
            return ""
        centre = (T_world_frame @ np.asarray(rec["grasp_camera"]))[:3, 3]
        return nearest_object({n: pose_to_matrix(p)[:3, 3] for n, p in zip(state.object_names, state.poses,
                                                                           strict=True)}, centre)

    def _objects_seen(self, msg: GraspArray) -> int:
        """How many objects segmentation_node found in the cloud the grasps came from."""
        key = (msg.header.stamp.sec, msg.header.stamp.nanosec)
        with self._lock:
            scene = self._scenes.get(key)
        return len(scene.objects) if scene is not None else len({g.object_id for g in msg.grasps})


def main(args: list[str] | None = None) -> int:
    return run_protocol_node(ClutterTrial, args)


if __name__ == "__main__":
    raise SystemExit(main())
