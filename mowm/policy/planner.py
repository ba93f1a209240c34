"""The planner the CALVIN-protocol evaluator runs: MoWM's policy behind CALVIN's interface.

Per chunk (paper 3.2): the static camera's frame (resized to the clips' size as preprocessing
does) and the instruction go once through the frozen world models a variant needs
(:class:`~mowm.policy.features.WorldModels`: the same single-pass, fixed-noise features as the
cache the policy trained on), the policy samples an action chunk (DDIM), and the first
``policy.execute_steps`` actions are executed, the gripper snapped to CALVIN's exact +-1.
The world models run in ``features.precision`` (as the cache did), the policy in
``policy.precision`` (as it trained; each falls back on ``base.precision``).
With ``policy.commanded_pose`` the policy also reads the robot controller's target pose
(:func:`commanded_pose`), with ``policy.cameras`` the other cameras' frames (resized as the
static one; CALVIN's gripper camera needs ``sim.gripper_camera``), with
``policy.fusion.state.scene_layout`` the env's fixture positions. With
``policy.instruction_snap`` an unseen instruction is replaced by the nearest training one
first (:mod:`mowm.policy.instructions`); a policy trained with ``policy.text: task`` reads the
condition of the nearest training instruction's task (the world models still read the
phrase). The rollout's own settings come from the params, not the saved model, so a trained
policy can be evaluated with others: ``policy.execute_steps`` (at most its chunk) and
``policy.diffusion_steps_sample`` (the DDIM steps; the saved value is the one it trained
with); a value other than the saved one is part of the results' identity (:func:`_factory`).
The sampler's noise is seeded from ``base.seed``, the
evaluation's sequences seed (a rollout seed, :mod:`mowm.eval.seeded`) and the robot state, so a
chain's outcome does not depend on which worker runs it.

Registered in :data:`mowm.eval.policy.POLICIES` as ``mowm_<variant>`` for every fusion variant;
the model is ``<policy.out>/<profile>/<variant>/``.
"""

from __future__ import annotations

import copy
import zlib
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import torch

from mowm.config import Params
from mowm.eval.policy import POLICIES
from mowm.paths import POLICY_PREFIX as PREFIX
from mowm.paths import policy_dir
from mowm.policy.fusion import FUSIONS


def commanded_pose(env: Any) -> np.ndarray:
    """[6] float32: the controller's commanded TCP pose (xyz, euler) of ``env``'s robot, the
    target CALVIN's relative actions are added to (``robot.target_pos`` / ``target_orn``, as
    in calvin_env's Robot with ``use_target_pose``)."""
    robot = env.robot
    return np.concatenate([np.asarray(robot.target_pos, np.float64),
                           np.asarray(robot.target_orn, np.float64)]).astype(np.float32)


def camera_image(obs: dict, key: str) -> np.ndarray:
    """``obs["rgb_obs"][key]``, or one error saying which setting renders it."""
    try:
        return obs["rgb_obs"][key]
    except KeyError:
        raise ValueError(f"policy.cameras reads {key!r}, which the env does not render "
                         "(CALVIN's rgb_gripper: sim.gripper_camera: true)") from None


def variant_needs_images(variant: str) -> bool:
    """Whether the variant reads a camera (a world model or the frame); ``state`` does not."""
    f = FUSIONS.get(variant)
    return bool(f.needs_pixel or f.needs_latent or f.needs_frame)


def inference_settings(policy: Any, params: Params, where: Any) -> tuple[int, int]:
    """``(policy.execute_steps, policy.diffusion_steps_sample)`` of the params for ``policy``
    (a loaded model saved at ``where``); an executed length beyond its chunk is an error."""
    execute = params.policy.execute_steps
    if execute > policy.chunk:
        raise ValueError(f"policy.execute_steps: {execute} exceeds the action chunk "
                         f"({policy.chunk}) of the policy in {where}")
    return execute, params.policy.diffusion_steps_sample


def settings_tag(policy: Any, params: Params) -> str:
    """The rollout settings that differ from the ones ``policy`` saved (``""`` if none)."""
    tag = ""
    for key in ("execute_steps", "diffusion_steps_sample"):
        value = getattr(params.policy, key)
        if value != getattr(policy.cfg, key):
            tag += f"+{key}={value}"
    return tag


class MoWMPlanner:
    """``reset()`` / ``step(obs, instruction) -> action`` over a trained policy."""

    def __init__(self, env: Any, params: Params, variant: str, device: str = "cpu") -> None:
        from mowm.policy import load_policy
        from mowm.policy.features import STREAMS, WorldModels
        from mowm.train.precision import stage_precision

        self.env, self.params, self.variant = env, params, variant
        self.needs_images = variant_needs_images(variant)
        self.policy = load_policy(policy_dir(params, variant), device)
        self.streams = tuple(s for s in STREAMS if s in self.policy.needs())
        self.wm = WorldModels(params, self.streams, device)
        trained = self.policy.extra.get("world_models", {})
        stale = {k: (trained.get(k), v) for k, v in self.wm.hashes.items() if trained.get(k) != v}
        if stale:
            raise ValueError(f"{policy_dir(params, variant)}: trained on other world models "
                             f"({stale}); rerun cache-features and train-policy")
        self.snap = None
        if params.policy.instruction_snap:  # unseen phrasings -> the nearest training one
            from mowm.paths import clips_split
            from mowm.policy.instructions import InstructionSnap, training_instructions

            self.snap = InstructionSnap(self.wm.text, training_instructions(
                clips_split(params, "training")))
        self.tasks = None  # policy.text task: the instruction's task's condition
        if "task_phrases" in self.policy.extra:
            from mowm.policy.instructions import TaskConditions

            self.tasks = TaskConditions(self.wm.text, self.policy.extra["task_phrases"])
        self.precision = stage_precision(params.base, params.policy)
        self.device = device
        self.execute, self.sample_steps = inference_settings(self.policy, params,
                                                             policy_dir(params, variant))
        self.size = params.clips.image_size
        self.queue: list[np.ndarray] = []

    def reset(self) -> None:
        """Drop the actions left of the current chunk."""
        self.queue.clear()

    def _generator(self, robot_obs: np.ndarray) -> torch.Generator:
        key = zlib.crc32(np.round(robot_obs, 5).astype(np.float32).tobytes())
        seed = (self.params.base.seed * 1_000_003 + self.params.eval.sequences_seed) * 7_919
        return torch.Generator().manual_seed(seed + key)

    def view(self, env: Any) -> MoWMPlanner:
        """The same planner (its models shared) for another env, with its own chunk queue:
        what a worker rolling out several chains at once holds per env."""
        other = copy.copy(self)
        other.env, other.queue = env, []
        return other

    def plan(self, obs: dict, instruction: str) -> np.ndarray:
        """A fresh action chunk [chunk, 7] for ``obs`` under ``instruction``."""
        return self.plan_many([self], [obs], [instruction])[0]

    def plan_many(self, views: Sequence[MoWMPlanner], obs: Sequence[dict],
                  instructions: Sequence[str]) -> list[np.ndarray]:
        """A fresh chunk for each ``views[i]``'s env in ``obs[i]`` under ``instructions[i]``
        (views of this planner: :meth:`view`), the world models and the policy run once on
        the batch; each item's sampler noise is its own (:meth:`_generator`), so a batch of
        one is :meth:`plan`."""
        from mowm.data.clips import resize_image
        from mowm.train.precision import precision

        if self.snap is not None:
            instructions = [self.snap(x) for x in instructions]
        robot_obs = [np.asarray(o["robot_obs"], dtype=np.float32) for o in obs]

        def stack(arrays: Sequence[np.ndarray]) -> torch.Tensor:
            return torch.from_numpy(np.stack([np.asarray(a, np.float32) for a in arrays]))

        batch: dict[str, torch.Tensor] = {}
        if self.needs_images:  # the camera is rendered only when read (LazyImages)
            imgs = [resize_image(np.asarray(o["rgb_obs"]["rgb_static"]), self.size) for o in obs]
            frame = torch.from_numpy(np.ascontiguousarray(np.stack(imgs))).permute(0, 3, 1, 2)
            frame = frame.float() / 255
            batch.update(self.wm.features(frame, list(instructions)), frame=frame)
        cameras = self.policy.cameras.cameras if self.policy.cameras is not None else ()
        for key in cameras:  # policy.cameras: the other cameras' current frames
            imgs = [resize_image(np.asarray(camera_image(o, key)), self.size) for o in obs]
            batch[key] = torch.from_numpy(np.ascontiguousarray(np.stack(imgs))) \
                .permute(0, 3, 1, 2).float() / 255
        if "scene_obs" in self.policy.needs():
            batch["scene_obs"] = stack([o["scene_obs"] for o in obs])
        if self.tasks is not None:
            batch["text_pooled"] = stack([self.tasks(x) for x in instructions]).to(self.device)
        else:
            batch["text_pooled"] = self.wm.text_inputs(list(instructions))[2]
        batch["robot_obs"] = stack(robot_obs)
        if "target_obs" in self.policy.needs():  # the pose the next relative action adds to
            batch["target_obs"] = stack([commanded_pose(v.env) for v in views])
        if "fixtures" in self.policy.needs():  # the env's layout (fusion.state.scene_layout)
            from mowm.sim.scenes import fixture_positions

            batch["fixtures"] = stack([fixture_positions(v.env.layout,
                                                         np.asarray(o["scene_obs"]))
                                       for v, o in zip(views, obs, strict=True)])
        gens = [self._generator(r) for r in robot_obs]
        with precision(self.precision, self.device):
            chunk = self.policy.sample(batch, generator=gens if len(gens) > 1 else gens[0],
                                       snap=True, steps=self.sample_steps)
        return list(chunk.float().cpu().numpy().astype(np.float64))

    def step(self, obs: dict, instruction: str) -> np.ndarray:
        """The next action of the current chunk (a new chunk when it is used up)."""
        if not self.queue:
            self.queue = list(self.plan(obs, instruction)[:self.execute])
        return self.queue.pop(0)


def _factory(variant: str) -> Callable[[Any, Params], MoWMPlanner]:
    def make(env: Any, params: Params) -> MoWMPlanner:
        return MoWMPlanner(env, params, variant)

    def identity(params: Params) -> str:
        """What decides a chain besides the code: the trained policy's files, whether
        instructions are snapped, and the rollout settings that differ from the saved ones
        (:func:`settings_tag`). The policy is loaded once here, so a broken one fails with its
        file named before any results file is opened."""
        from mowm.policy import load_policy
        from mowm.policy.features import model_hash

        where = policy_dir(params, variant)
        policy = load_policy(where, "cpu")
        inference_settings(policy, params, where)
        snap = "+instruction_snap" if params.policy.instruction_snap else ""
        return model_hash(where) + snap + settings_tag(policy, params)

    make.needs_images = variant_needs_images(variant)  # type: ignore[attr-defined]
    make.identity = identity  # type: ignore[attr-defined]
    make.__qualname__ = f"MoWMPlanner[{variant}]"
    return make


for _name in FUSIONS.names():
    POLICIES.register(f"{PREFIX}{_name}")(_factory(_name))

__all__ = ["PREFIX", "MoWMPlanner", "camera_image", "commanded_pose", "inference_settings",
           "settings_tag", "variant_needs_images"]
