"""The params sections: one typed, frozen dataclass per ``params.yaml`` section.

Each checks its own values in ``__post_init__`` (a bad value raises :class:`ParamsError` naming
the key); :mod:`mowm.config` loads, validates and assembles them into :class:`Params`. The
training stages' sections are in :mod:`mowm.config_training`.
"""

from __future__ import annotations

from dataclasses import dataclass


class ParamsError(ValueError):
    """A params file is missing, unreadable, or has an unknown or mistyped key."""


PRECISIONS = ("fp32", "bf16")


def _check_precision(value: str | None, key: str, allow_none: bool = True) -> None:
    if (value is None and not allow_none) or (value is not None and value not in PRECISIONS):
        raise ParamsError(f"{key}: {value!r} is not one of {'|'.join(PRECISIONS)}"
                          + (" (or null: base.precision)" if allow_none else ""))


def _check_threads(value: int | None, key: str) -> None:
    if value is not None and value < 1:
        raise ParamsError(f"{key}: {value} must be >= 1 (or null: base.threads)")


@dataclass(frozen=True, kw_only=True)
class BaseConfig:
    seed: int = 0
    profile: str = "default"
    # torch CPU threads of every stage command (`mowm <stage>`; not bench or ui). Float sums
    # depend on the thread count at rounding level, and a rollout can amplify that, so the
    # count is a param (the same numbers under Snakemake, DVC and any --cores) and not what the
    # engine happens to give; None: leave torch's default (OMP_NUM_THREADS or the core count).
    threads: int | None = 2
    # numeric precision of every training step and inference pass (fp32 | bf16 autocast with
    # fp32 master weights, :mod:`mowm.train.precision`); a stage's own ``precision`` overrides.
    # bf16: not worse for any stage at equal steps and faster for each
    # (experiments/results/precision_ab.md)
    precision: str = "bf16"

    def __post_init__(self) -> None:
        if self.threads is not None and self.threads < 1:
            raise ParamsError(f"base.threads: {self.threads} must be >= 1 (or null)")
        _check_precision(self.precision, "base.precision", allow_none=False)


@dataclass(frozen=True, kw_only=True)
class SimConfig:
    """The play table's rendering and robot options."""

    image_size: int = 64
    gripper_camera: bool = False
    gripper_image_size: int = 64
    robot_visual: str = "collision"
    oracle: str = "calvin"  # mowm.sim.tasks.ORACLES: calvin_env's code (default) or strict

    def __post_init__(self) -> None:
        if self.robot_visual not in ("mesh", "collision", "box"):
            raise ParamsError(f"sim.robot_visual: {self.robot_visual!r} is not mesh|collision|box")
        if self.oracle not in ("calvin", "strict"):
            raise ParamsError(f"sim.oracle: {self.oracle!r} is not calvin|strict")


@dataclass(frozen=True, kw_only=True)
class DataConfig:
    """Play data generation in CALVIN's format."""

    root: str = "data/calvin_sim"
    format: str = "calvin"  # the reader of data.root (mowm.data.formats): calvin | agilex
    train_scenes: tuple[str, ...] = ("A", "B", "C")
    val_scenes: tuple[str, ...] = ("D",)
    episodes_per_scene: int = 20  # ~28 demonstrated subtasks per task over A, B, C
    tasks_per_episode: int = 16
    val_episodes_per_scene: int = 2
    workers: int = 2
    # max frames of a language-annotated window: 360 (the expert's step limit) keeps whole
    # subtasks; CALVIN's 64 kept 56 % of the frames (policy_recipe.md)
    ann_window: int = 360
    action_noise: float = 0.0  # DART: noise std on the executed arm actions (labels clean)

    def __post_init__(self) -> None:
        if self.action_noise < 0:
            raise ParamsError(f"data.action_noise: {self.action_noise} must be >= 0")


@dataclass(frozen=True, kw_only=True)
class AgilexConfig:
    """``mowm generate-agilex-data``: the embedded dual-arm table (paper 4.1's AgileX platform)."""

    root: str = "data/agilex_sim"
    tasks: tuple[str, ...] = ("fold_cloth", "push_together")
    episodes_per_task: int = 20
    val_episodes_per_task: int = 4
    max_tries: int = 5
    image_size: int = 64
    robot_visual: str = "box"
    control_hz: int = 30
    workers: int = 2
    eval_seeds: tuple[int, ...] = (0, 1, 2)
    eval_episodes: int = 4
    ep_len: int = 200

    def __post_init__(self) -> None:  # task names: the schema's enum (= mowm.agilex.TASKS)
        if not self.tasks or len(set(self.tasks)) != len(self.tasks):
            raise ParamsError(f"agilex.tasks: {list(self.tasks)} must be distinct and non-empty")
        if self.robot_visual not in ("box", "mesh"):
            raise ParamsError(f"agilex.robot_visual: {self.robot_visual!r} is not box|mesh")
        if 240 % self.control_hz:
            raise ParamsError(f"agilex.control_hz: {self.control_hz} does not divide the "
                              "240 Hz physics rate")


@dataclass(frozen=True, kw_only=True)
class EvalConfig:
    """CALVIN-protocol evaluation."""

    ep_len: int = 360
    chain_length: int = 5
    num_sequences: int = 100
    scene: str = "D"
    # worker processes of one evaluation (`mowm eval`, `rollout-policy`), sharing ``threads``
    # torch threads (each ``threads // workers``, at least 1); a chain's outcome never depends
    # on either (fixed blocks, below). One of one thread: under Snakemake two evaluations run
    # at once on 2 cores, or one beside a training (policy.threads), where an evaluation of two
    # workers waits for both cores (README, under the timing table)
    workers: int = 1
    threads: int | None = 1  # None: base.threads
    # chains one worker rolls out together in lockstep, the planner sampling their chunks as
    # one batch (mowm.eval.lockstep); chains are grouped in fixed blocks of consecutive
    # indices, so an outcome depends on its block, never on the worker count
    batch: int = 8
    videos: int = 2
    video_size: int = 128
    sequences_seed: int = 0

    def __post_init__(self) -> None:
        if self.batch < 1:
            raise ParamsError(f"eval.batch: {self.batch} must be >= 1")
        _check_threads(self.threads, "eval.threads")


@dataclass(frozen=True, kw_only=True)
class RolloutConfig:
    """``rollout-policy``: a trained policy's CALVIN-protocol rollouts on ``eval.scene``
    (``--split unseen``) or on ``seen_scenes`` (``--split seen``).

    Per seed, ``num_sequences`` chains drawn with that seed (the sequences seed, so every
    variant meets the same chains) and the planner's sampler noise seeded by it; the other
    settings are ``eval``'s. The summary pools every chain and gives the spread over seeds.
    """

    seeds: tuple[int, ...] = (0, 1, 2)
    num_sequences: int = 8  # chains per seed
    ep_len: int = 270  # max steps per subtask (CALVIN's 360 is ``eval.ep_len``)
    videos: int = 2  # mp4s of the first chains of the first seed
    seen_scenes: tuple[str, ...] = ("A", "B", "C")  # `--split seen`: the training scenes

    def __post_init__(self) -> None:
        if not self.seeds or len(set(self.seeds)) != len(self.seeds):
            raise ParamsError("rollout.seeds: must be a non-empty list of distinct seeds")


@dataclass(frozen=True, kw_only=True)
class EvalTasksConfig:
    """``eval-tasks``: single-task success, every task from ``starts`` fresh valid states on
    ``scenes`` taken in turn (the seen training scenes by default), ``ep_len`` steps each."""

    scenes: tuple[str, ...] = ("A", "B", "C")
    tasks: tuple[str, ...] | None = None  # None: all 34 CALVIN tasks
    starts: int = 1  # per task (start k of task i on scenes[(i * starts + k) % len(scenes)])
    ep_len: int = 270
    workers: int = 1  # as eval.workers and eval.threads
    threads: int | None = 1  # None: base.threads
    batch: int = 8  # starts a worker runs together in lockstep (fixed blocks), as eval.batch
    phrase: str = "eval"  # eval: the held-out evaluation phrase | train: the task's first
    # training phrase (a diagnostic that takes language generalisation out)

    def __post_init__(self) -> None:
        from mowm.sim.task_specs import TASK_NAMES

        if self.phrase not in ("eval", "train"):
            raise ParamsError(f"eval_tasks.phrase: {self.phrase!r} is not eval|train")
        if self.batch < 1:
            raise ParamsError(f"eval_tasks.batch: {self.batch} must be >= 1")
        _check_threads(self.threads, "eval_tasks.threads")

        unknown = sorted(set(self.tasks or ()) - set(TASK_NAMES))
        if unknown:
            raise ParamsError(f"eval_tasks.tasks: unknown task(s) {', '.join(unknown)}")


@dataclass(frozen=True, kw_only=True)
class SimReportConfig:
    """``mowm sim report``: expert success per task and scene."""

    starts: int = 20
    scenes: tuple[str, ...] = ("A", "B", "C", "D")


@dataclass(frozen=True, kw_only=True)
class ClipsConfig:
    """``mowm preprocess``: clips with aligned temporal sampling (paper section 3.1).

    A clip is a current frame ``k``, ``T`` future frames ``k + i * interval`` (i = 1..T) and the
    action chunk of the same physical time at the control rate: ``rel_actions`` of frames
    ``k .. k + chunk - 1`` with ``chunk`` <= ``T * interval`` (default: equal).
    ``episode_end``: what a clip whose span runs past its episode's last frame becomes:
    ``drop`` (CALVIN's long play episodes lose little) or ``hold`` (the last frame and the
    last absolute target repeat, the robot at rest after the episode: short demonstrations
    keep their final phase, e.g. a gripper opening in the last second; absolute-target
    formats only). ``idle``: ``keep`` every frame, or ``drop`` the idle ones (the action leaves
    the commanded target unchanged, within ``idle_eps``, and the fingers rest:
    :mod:`mowm.data.idle`), so clips, frame offsets and chunks run on the non-idle frames.
    ``cameras``: the format's other cameras stored beside the static one (``frames_<key>.npy``,
    the same rows), for a policy that reads them (``policy.cameras``).
    """

    root: str = "data/clips"
    T: int = 4
    interval: int = 4
    stride: int = 8
    image_size: int = 64
    chunk: int | None = None
    episode_end: str = "drop"
    idle: str = "keep"
    idle_eps: float = 0.02
    cameras: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        bad = [c for c in self.cameras if not c.startswith("rgb_") or c == "rgb_static"]
        if bad or len(set(self.cameras)) != len(self.cameras):
            raise ParamsError(f"clips.cameras: {list(self.cameras)} must name distinct frame "
                              "keys other than rgb_static (rgb_gripper; AgileX's "
                              "rgb_left_wrist, rgb_right_wrist)")
        if self.episode_end not in ("drop", "hold"):
            raise ParamsError(f"clips.episode_end: drop or hold, got {self.episode_end!r}")
        if self.idle not in ("keep", "drop"):
            raise ParamsError(f"clips.idle: keep or drop, got {self.idle!r}")
        if not self.idle_eps > 0:
            raise ParamsError(f"clips.idle_eps: must be > 0, got {self.idle_eps}")
        for name in ("T", "interval", "stride", "image_size"):
            if getattr(self, name) < 1:
                raise ParamsError(f"clips.{name}: must be >= 1, got {getattr(self, name)}")
        if self.chunk is not None and not 1 <= self.chunk <= self.T * self.interval:
            raise ParamsError(f"clips.chunk: {self.chunk} must be in 1..T*interval = "
                              f"{self.T * self.interval}")

    @property
    def span(self) -> int:
        """Frames from the current frame to the last future frame (``T * interval``)."""
        return self.T * self.interval

    @property
    def chunk_len(self) -> int:
        """Length of the action chunk (``chunk``, or ``T * interval`` when unset)."""
        return self.span if self.chunk is None else self.chunk


@dataclass(frozen=True, kw_only=True)
class TrackingConfig:
    """MLflow: ``uri`` null means ``MLFLOW_TRACKING_URI``, else ``sqlite:///<project>/mlflow.db``."""

    uri: str | None = None
    experiment: str = "mowm"


@dataclass(frozen=True, kw_only=True)
class TextConfig:
    """Instruction encoder: per-token features [N_c, D_text] and a pooled embedding."""

    encoder: str = "minilm"  # minilm (bundled, offline) | clip (local dir in ``path``)
    path: str | None = None
    max_tokens: int = 16  # N_c: token features are padded / truncated to this length
    root: str = "data/text"  # <root>/<base.profile>/text_embeddings.npz

    def __post_init__(self) -> None:
        if self.encoder not in ("minilm", "clip"):
            raise ParamsError(f"text.encoder: {self.encoder!r} is not minilm|clip")
        if self.encoder == "clip" and not self.path:
            raise ParamsError("text.path: the clip encoder needs a local model directory")


@dataclass(frozen=True, kw_only=True)
class EncoderConfig:
    """V-JEPA 2 (transformers ``VJEPA2Model``): a local pretrained dir, or a small config that
    ``pretrain_encoder`` trains with the JEPA objective (crop size = ``clips.image_size``)."""

    pretrained: str | None = None
    patch_size: int = 8
    tubelet_size: int = 2
    hidden_size: int = 192
    num_hidden_layers: int = 6
    num_attention_heads: int = 4
    mlp_ratio: float = 4.0
    pred_hidden_size: int = 96
    pred_num_hidden_layers: int = 3
    pred_num_attention_heads: int = 4


@dataclass(frozen=True, kw_only=True)
class TokensConfig:
    """``cache_tokens``: frozen-encoder tokens of every clip frame, fp16, memory-mapped.

    ``grid`` is the token grid (h = w) of the latent world model, the fusion and the pixel
    features; the encoder's patch grid is average-pooled to it (null: keep the patch grid).
    """

    root: str = "data/tokens"  # <root>/<base.profile>/<split>/
    grid: int | None = 4
    batch_size: int = 64
    precision: str | None = None  # the encoder pass: fp32 | bf16 | None: base.precision

    def __post_init__(self) -> None:
        _check_precision(self.precision, "tokens.precision")


@dataclass(frozen=True, kw_only=True)
class FeaturesConfig:
    """``cache-features``: frozen world-model features of every clip, shared by the variants."""

    root: str = "data/features"  # <root>/<base.profile>/<split>/
    batch_size: int = 32
    # the world models' passes, here and in the planner (the same numbers at training and at
    # rollout): fp32 | bf16 | None: base.precision
    precision: str | None = None

    def __post_init__(self) -> None:
        _check_precision(self.precision, "features.precision")


__all__ = ["PRECISIONS", "ParamsError", "BaseConfig", "SimConfig", "DataConfig", "EvalConfig",
           "RolloutConfig", "EvalTasksConfig", "SimReportConfig", "ClipsConfig", "TrackingConfig",
           "TextConfig", "EncoderConfig", "TokensConfig", "FeaturesConfig"]
