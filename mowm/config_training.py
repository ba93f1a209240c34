"""The params sections of the training stages: :class:`TrainSection` (the optimisation keys
they share) and one subclass per stage (the encoder's pre-training, the latent world model and
its decoder, the policy, the pixel world model). Split from :mod:`mowm.config_sections` (the
other sections), whose :class:`ParamsError` they raise; :mod:`mowm.config` re-exports both.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from mowm.config_sections import ParamsError, _check_precision


@dataclass(frozen=True, kw_only=True)
class TrainSection:
    """Optimisation keys every training stage shares (see :class:`mowm.train.TrainConfig`).

    The keys without a default here are the ones each stage sets to its own value: every
    subclass declares them again with its default (params.yaml's default profile), so a
    section built with no arguments is that profile's section.
    """

    steps: int
    batch_size: int
    lr: float
    final_lr: float
    warmup: int
    weight_decay: float
    final_weight_decay: float | None = None  # None: weight_decay throughout
    grad_clip: float = 1.0
    checkpoint_every: int
    log_every: int = 10
    num_workers: int = 0
    out: str  # the stage's model goes to <out>/<base.profile>/
    precision: str | None = None  # fp32 | bf16 | None: base.precision

    def __post_init__(self) -> None:
        _check_precision(self.precision, f"{type(self).__name__}.precision")
        if self.steps < 1 or self.batch_size < 1:
            raise ParamsError(f"{type(self).__name__}: steps and batch_size must be >= 1")
        if not 0 <= self.warmup <= self.steps:
            raise ParamsError(f"{type(self).__name__}: warmup {self.warmup} must be in "
                              f"0..steps ({self.steps})")


@dataclass(frozen=True, kw_only=True)
class PretrainEncoderConfig(TrainSection):
    """JEPA pre-training of the small encoder: a context encoder on the visible tokens, an EMA
    target encoder on all of them, the predictor regressing masked targets with L1."""

    out: str = "models/pretrain_encoder"
    steps: int = 300
    batch_size: int = 32
    lr: float = 1.5e-4
    final_lr: float = 1e-5
    warmup: int = 30
    weight_decay: float = 0.04
    final_weight_decay: float | None = 0.04
    checkpoint_every: int = 100
    mask_ratio: float = 0.6  # fraction of tokens the context encoder does not see
    mask_blocks: int = 2  # masked regions are the union of this many random rectangles
    ema_start: float = 0.996
    ema_end: float = 1.0
    probe_frames: int = 2000  # frames of the linear probe (split 80/20 train/held-out)
    probe_ridge: float = 1.0
    probe_random_seeds: int = 5  # random inits of the probe's baseline: seeds base.seed + i

    def __post_init__(self) -> None:
        super().__post_init__()
        if not 0.0 < self.mask_ratio < 1.0:
            raise ParamsError(f"pretrain_encoder.mask_ratio: {self.mask_ratio} not in (0, 1)")
        if not 0.0 <= self.ema_start <= self.ema_end <= 1.0:
            raise ParamsError("pretrain_encoder.ema_start/ema_end: need 0 <= start <= end <= 1")
        if self.probe_random_seeds < 1:
            raise ParamsError(f"pretrain_encoder.probe_random_seeds: {self.probe_random_seeds} "
                              "< 1")


@dataclass(frozen=True, kw_only=True)
class LatentWMConfig(TrainSection):
    """The latent world model F (eq. 2): attention + SwiGLU blocks, block-causal over frames."""

    out: str = "models/latent_wm"
    steps: int = 300
    batch_size: int = 32
    lr: float = 5e-4
    final_lr: float = 1e-5
    warmup: int = 50
    # paper 4.1: weight decay 0.04 (ViT-g scale); the default profile uses 0.1, which
    # regularises the small F here
    weight_decay: float = 0.1
    final_weight_decay: float | None = 0.1
    checkpoint_every: int = 100
    width: int = 192
    depth: int = 4
    heads: int = 4
    ffn_mult: float = 2.67  # SwiGLU hidden = ffn_mult * width
    dropout: float = 0.1  # with 0.0 (and decay 0.04, 600 steps) F lost to copy-last on D
    eval_every: int = 100
    eval_clips: int = 256  # validation clips of the val / rollout metrics


@dataclass(frozen=True, kw_only=True)
class LatentDecoderConfig(TrainSection):
    """Visualisation decoder (section 4.3): upsampling modules of transposed conv + BN + ReLU
    and an output conv, trained with MSE from frozen tokens to the frame."""

    out: str = "models/latent_decoder"
    steps: int = 600
    batch_size: int = 32
    lr: float = 1e-3
    final_lr: float = 1e-5
    warmup: int = 20
    weight_decay: float = 0.0
    checkpoint_every: int = 200
    channels: tuple[int, ...] = (128, 64, 32, 16)  # one upsampling module (x2) per entry
    strip_clips: int = 4  # clips of scene D in the PNG strip


@dataclass(frozen=True, kw_only=True)
class PolicyConfig(TrainSection):
    """Stage 2 (paper section 3.2, 4.1): a fusion variant (eq. 4-6, :mod:`mowm.policy.fusion`)
    and a diffusion-policy action head (eq. 7, :mod:`mowm.policy.head`), one model per entry
    of ``variants``, trained on frozen world-model features."""

    out: str = "models/policy"  # <out>/<base.profile>/<variant>/
    # 6,000 steps of batch 64 (384k clip draws, as 1,500 of batch 256): the `state` policy's
    # single-task success 0.32 / 0.35 (two seeds) against 0.26 / 0.09 at batch 256 x 1,500,
    # for 1.5x its training time and about the same for the image variants
    # (experiments/results/policy_recipe.md, session 18)
    steps: int = 6000
    batch_size: int = 64
    # paper 4.1, stage 2: AdamW, lr 1e-4, weight decay 0.05; the default profile uses lr 1e-3
    # for its short schedule (R^2 0.72 vs 0.57 at 3e-4, batch 256)
    lr: float = 1e-3
    final_lr: float = 0.0
    warmup: int = 100
    weight_decay: float = 0.05
    checkpoint_every: int = 500
    # the fusion names; `state`: the privileged-state diagnostic (no images)
    variants: tuple[str, ...] = ("concat", "cross_attn", "pixel_only", "latent_only", "none",
                                 "adaptive", "state")
    dim: int = 128  # D: the shared embedding width of eq. 4
    fusion_heads: int = 4  # cross_attn
    # a variant's own settings, policy.fusion.<variant>.<key>: each variant declares them with
    # their defaults in its own file (Fusion.Settings, mowm.policy.fusion), which checks them
    fusion: dict[str, dict[str, Any]] = field(
        default_factory=lambda: {"state": {"scene_tokens": "objects"}})
    # a frame front-end added to any image variant: keypoint tokens, an auxiliary object loss,
    # perceived object tokens (mowm.policy.perception.PerceptionSettings declares the keys);
    # {}: off (the paper's policy), the default; workflow/params/perception.yaml turns on its
    # cheap form (experiments/results/policy_recipe.md, sessions 20-24); `state` reads no
    # camera and trains without it
    perception: dict[str, Any] = field(default_factory=dict)
    # other cameras of the clips (clips.cameras: CALVIN's rgb_gripper, AgileX's wrist cameras)
    # that every image variant's head also reads, each through a small CNN to camera_grid^2
    # tokens read once (mowm.policy.cameras); (): none, the paper's policy
    cameras: tuple[str, ...] = ()
    camera_grid: int = 2
    head: str = "transformer"  # eps_theta's network: transformer | mlp (mowm.policy.denoisers)
    head_width: int = 128  # the denoiser's width
    head_depth: int = 3
    head_heads: int = 4
    head_global: bool = False  # the condition's summary also added to the timestep embedding
    ffn_mult: float = 4.0
    dropout: float = 0.0
    diffusion_steps_train: int = 100  # DDPMScheduler (training, eq. 7)
    diffusion_steps_sample: int = 10  # inference steps of the sampler
    sampler: str = "ddim"  # ddim | ddpm (both diffusers schedulers)
    # eps_theta's target: epsilon (eq. 7, the paper) | sample (the chunk a_0). The default
    # profile uses sample: on its budget it learns the conditioning ~2x faster (val action
    # MSE 0.055 vs 0.081 after 1200 steps, the `none` variant)
    prediction: str = "sample"
    beta_schedule: str = "squaredcos_cap_v2"
    execute_steps: int = 8  # actions of each sampled chunk executed at rollout
    eval_every: int = 500  # validation action error every this many steps (0: at the end only)
    eval_clips: int = 64  # validation clips (scene D) of that error
    threads: int | None = 1  # torch threads of train-policy (None: base.threads); 1 lets
    # Snakemake train two variants at once on 2 cores
    ema: float = 0.0  # decay of the EMA weights evaluated and saved (mowm.train.ema); 0: none
    text_noise: float = 0.0  # training only: Gaussian noise of this norm on the pooled text
    angles: str = "raw"  # robot_obs / scene_obs Euler angles: raw | sincos (they wrap at +-pi)
    paraphrases: bool = False  # training only: each draw of a clip takes a random instruction
    # of its task from the training split (mowm.policy.data.PolicyClips)
    state_noise: float = 0.0  # training only: Gaussian noise of this std on the standardised
    # robot state (and the `state` variant's scene state)
    text: str = "task"  # the text condition: phrase (the instruction's pooled embedding, the
    # paper's) | task (the mean of its task's training phrases'; a rollout's instruction takes
    # the task of the nearest training phrase: mowm.policy.instructions.TaskConditions)
    instruction_snap: bool = False  # rollouts only: an unseen instruction is replaced by the
    # nearest training instruction (pooled-embedding cosine; mowm.policy.instructions)
    robot_state: str = "full"  # robot_obs dims the policy reads: full (15) | tcp (TCP pose,
    # gripper width and command: no arm joints; mowm.policy.normalize.ROBOT_TCP)
    commanded_pose: bool = True  # the controller's commanded TCP pose minus the measured one
    # as a state input: the pose CALVIN's relative actions add to (mowm.policy.normalize)
    action_space: str = "relative"  # what the head denoises: relative (CALVIN's rel_actions) |
    # pose (the chunk's commanded TCP poses relative to the measured TCP: position control;
    # mowm.policy.action_space)

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.variants or len(set(self.variants)) != len(self.variants):
            raise ParamsError(f"policy.variants: need distinct names, got {self.variants}")
        if self.dim % self.fusion_heads or self.head_width % self.head_heads:
            raise ParamsError("policy: dim must be divisible by fusion_heads and head_width by "
                              "head_heads")
        if not 1 <= self.diffusion_steps_sample <= self.diffusion_steps_train:
            raise ParamsError(f"policy.diffusion_steps_sample: {self.diffusion_steps_sample} "
                              f"must be in 1..diffusion_steps_train "
                              f"({self.diffusion_steps_train})")
        if self.sampler not in ("ddim", "ddpm"):
            raise ParamsError(f"policy.sampler: {self.sampler!r} is not ddim|ddpm")
        if self.threads is not None and self.threads < 1:
            raise ParamsError(f"policy.threads: {self.threads} must be >= 1 (or null)")
        if self.prediction not in ("epsilon", "sample"):
            raise ParamsError(f"policy.prediction: {self.prediction!r} is not epsilon|sample")
        if self.head not in ("transformer", "mlp"):
            raise ParamsError(f"policy.head: {self.head!r} is not transformer|mlp")
        if self.angles not in ("raw", "sincos"):
            raise ParamsError(f"policy.angles: {self.angles!r} is not raw|sincos")
        if self.robot_state not in ("full", "tcp"):
            raise ParamsError(f"policy.robot_state: {self.robot_state!r} is not full|tcp")
        if self.state_noise < 0:
            raise ParamsError(f"policy.state_noise: {self.state_noise} must be >= 0")
        if self.text_noise < 0:
            raise ParamsError(f"policy.text_noise: {self.text_noise} must be >= 0")
        if self.execute_steps < 1:
            raise ParamsError("policy.execute_steps: must be >= 1")
        if self.text not in ("phrase", "task"):
            raise ParamsError(f"policy.text: {self.text!r} is not phrase|task")
        if self.text == "task" and self.paraphrases:
            raise ParamsError("policy.paraphrases: a task condition (policy.text: task) has no "
                              "phrase to draw")
        if self.action_space not in ("relative", "pose"):
            raise ParamsError(f"policy.action_space: {self.action_space!r} is not relative|pose")
        if len(set(self.cameras)) != len(self.cameras) or "rgb_static" in self.cameras:
            raise ParamsError(f"policy.cameras: {list(self.cameras)} must name distinct cameras "
                              "of clips.cameras (rgb_static is the fusion's own)")
        if self.camera_grid < 1:
            raise ParamsError(f"policy.camera_grid: {self.camera_grid} must be >= 1")


@dataclass(frozen=True, kw_only=True)
class PixelWMConfig(TrainSection):
    """The pixel world model G (eq. 1; SVD's UNet, text by cross-attention) and its single-pass
    features (eq. 3). ``pretrained`` null: a small UNet in the latent space ``latent`` (``s2d``:
    lossless space-to-depth of ``latent_factor``^2 patches; ``pixel``: frames resized by
    1/``latent_factor``); else a local SVD img2vid dir (UNet + ``vae``), the UNet fine-tuned."""

    out: str = "models/pixel_wm"
    steps: int = 400
    batch_size: int = 8  # clips of T+1 frames
    lr: float = 1e-3
    final_lr: float = 1e-5
    warmup: int = 20
    weight_decay: float = 0.0
    checkpoint_every: int = 100
    pretrained: str | None = None
    latent: str = "s2d"  # s2d | pixel | vae (vae = SVD's autoencoder, needs pretrained)
    latent_factor: int = 4
    scaling_factor: float = 6.0  # s2d / pixel latents times this: about unit std (SVD's VAE has
    # its own, 0.18215); the default's residuals x_t - x_0 in [-1, 1] have std 0.16 (absolute
    # frames 0.29: use 3.4 with residual false)
    residual: bool = True  # futures as latent(x_t) - latent(x_0): the zero latent copies x_0
    block_out_channels: tuple[int, ...] = (32, 64, 128)
    attention: tuple[bool, ...] = (False, True, True)  # cross-attention at this UNet level
    num_attention_heads: tuple[int, ...] = (1, 2, 4)
    layers_per_block: int = 1
    cross_attention_dim: int = 128  # text tokens are projected to this width
    addition_time_embed_dim: int = 32
    fps: int = 7  # added_time_ids = (fps - 1, motion_bucket_id, noise_aug_strength), as SVD
    motion_bucket_id: int = 127
    noise_aug_strength: float = 0.02  # conditioning-frame noise at inference (SVD default)
    # training sigma ~ logN(p_mean, p_std^2); SVD fine-tuning: 0.7. The default profile uses
    # 3.0: it trains the high-noise single pass of features() (one-step gain, scene D, 300
    # steps at scaling 3.4: 5% at 0.7, 11% at 2.0, 14% at 3.0)
    p_mean: float = 3.0
    p_std: float = 1.6
    cond_aug_mean: float = -3.0  # training conditioning noise ~ logN(mean, std^2)
    cond_aug_std: float = 0.5
    sigma_min: float = 0.002  # the sampler's Karras sigmas
    sigma_max: float = 700.0
    sample_steps: int = 25
    feature_sigma: float = 700.0  # noise level of the single features() pass (VPP: highest)
    feature_blocks: tuple[int, ...] = (0, 1, 2)  # up-blocks hooked for Phi_pixel
    eval_every: int = 100
    eval_clips: int = 64  # validation clips of the one-step metrics
    strip_clips: int = 4  # validation clips in the PNG strips (visualize-pixel-wm)
    sample_clips: int = 16  # validation clips of the multi-step sampled metrics
    viz_out: str = "results/visualize_pixel_wm"  # visualize-pixel-wm writes <viz_out>/<profile>/

    def __post_init__(self) -> None:
        super().__post_init__()
        n = len(self.block_out_channels)
        if n < 1 or len(self.attention) != n or len(self.num_attention_heads) != n:
            raise ParamsError("pixel_wm: block_out_channels, attention and num_attention_heads "
                              "need one entry per UNet level")
        if self.latent not in ("s2d", "pixel", "vae"):
            raise ParamsError(f"pixel_wm.latent: {self.latent!r} is not s2d|pixel|vae")
        if (self.latent == "vae") != bool(self.pretrained):
            raise ParamsError("pixel_wm: latent vae goes with a pretrained SVD dir, and a "
                              "pretrained dir with latent vae")
        if self.residual and self.pretrained:
            raise ParamsError("pixel_wm.residual: SVD's pretrained UNet predicts absolute "
                              "latents; residual is for the small UNet trained here")
        if self.latent_factor < 1 or not self.feature_blocks:
            raise ParamsError("pixel_wm: latent_factor must be >= 1 and feature_blocks non-empty")
        if not 0 < self.sigma_min < self.sigma_max or self.feature_sigma <= 0:
            raise ParamsError("pixel_wm: need 0 < sigma_min < sigma_max and feature_sigma > 0")


__all__ = ["LatentDecoderConfig", "LatentWMConfig", "PixelWMConfig", "PolicyConfig",
           "PretrainEncoderConfig", "TrainSection"]
