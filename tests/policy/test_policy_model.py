"""Tests of mowm.policy.Policy (fusion + head + normalisers), its save/load, and the policy
params section."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
import torch
from torch import nn

from mowm.config import ROOT, ParamsError, PolicyConfig, load_params
from mowm.policy import (
    ARCH_DEFAULTS,
    CONFIG_FILE,
    Policy,
    build_policy,
    load_policy,
    save_policy,
)
from mowm.policy.fusion import FUSIONS
from mowm.policy.normalize import GRIPPER_DIM
from tests.policy.policy_helpers import (
    ACTION_DIM,
    CHUNK,
    DIMS,
    STATE_DIM,
    STATE_KEYS,
    B,
    T,
    make_inputs,
    tiny_cfg,
)

PARAMS, SMOKE = ROOT / "params.yaml", ROOT / "workflow" / "params" / "smoke.yaml"


def _policy(variant: str, cfg: PolicyConfig | None = None, seed: int = 0) -> Policy:
    torch.manual_seed(seed)
    p = Policy(cfg or tiny_cfg(), variant, **DIMS, T=T, chunk=CHUNK)
    g = torch.Generator().manual_seed(100)
    actions = torch.rand(64, ACTION_DIM, generator=g) * 1.2 - 0.6
    actions[:, GRIPPER_DIM] = torch.where(actions[:, 0] > 0, 1.0, -1.0)
    robot = torch.randn(32, STATE_DIM, generator=g) * 5
    target = robot[:, :6] + torch.randn(32, 6, generator=g) * 0.01
    p.fit_statistics(actions, robot, torch.randn(32, 24, generator=g),
                     target if p.cfg.commanded_pose else None,
                     torch.rand(32, 6, 3, generator=g) if "fixtures" in p.needs() else None)
    return p


def _batch(p: Policy, b: int = B, seed: int = 0) -> dict[str, torch.Tensor]:
    """Only what the variant needs, plus actions: absent world-model features must be fine."""
    g = torch.Generator().manual_seed(seed + 50)
    x = make_inputs(b, seed)
    out = {k: x[k] for k in p.needs() if k in x}
    out["robot_obs"] = torch.randn(b, STATE_DIM, generator=g) * 5
    if "target_obs" in p.needs():
        out["target_obs"] = out["robot_obs"][:, :6] + torch.randn(b, 6, generator=g) * 0.01
    out["actions"] = torch.rand(b, CHUNK, ACTION_DIM, generator=g) * 1.2 - 0.6
    return out


@pytest.mark.parametrize("name, opts", [*((n, {}) for n in FUSIONS.names()),
                                        ("state", {"scene_tokens": "objects"}),
                                        ("state", {"scene_tokens": "objects",
                                                   "robot_state": "tcp"}),
                                        ("concat", {"robot_state": "tcp"}),
                                        ("none", {"commanded_pose": True})])
def test_loss_and_sample(name: str, opts: dict[str, str]) -> None:
    p = _policy(name, tiny_cfg(**opts))
    batch = _batch(p)
    assert set(p.needs()) >= {"text_pooled", "robot_obs"}
    assert set(p.fusion.needs()) <= set(p.needs())
    loss = p(batch)
    assert loss.ndim == 0 and torch.isfinite(loss)
    loss.backward()
    for pname, prm in p.named_parameters():
        assert prm.grad is not None and torch.isfinite(prm.grad).all(), pname
        assert prm.grad.abs().sum() > 0, f"{name}: {pname} gets an all-zero gradient at init"
    p.eval()
    a = p.sample(batch, generator=torch.Generator().manual_seed(0))
    assert a.shape == (B, CHUNK, ACTION_DIM)
    lo = p.action_norm.offset - p.action_norm.scale
    hi = p.action_norm.offset + p.action_norm.scale
    assert ((a >= lo - 1e-5) & (a <= hi + 1e-5)).all()  # inside the training actions' range
    s = p.sample(batch, generator=torch.Generator().manual_seed(0), snap=True)
    assert set(s[..., GRIPPER_DIM].unique().tolist()) <= {-1.0, 1.0}
    assert torch.equal(s[..., :GRIPPER_DIM], a[..., :GRIPPER_DIM])


def test_parameters_are_fusion_and_head_only() -> None:
    p = _policy("concat")
    frozen_wm = nn.Linear(3, DIMS["c_low"]).requires_grad_(False)
    batch = _batch(p)
    batch["phi_pixel"] = frozen_wm(torch.randn(B, T, DIMS["n_tokens"], 3))
    p(batch).backward()
    assert all(prm.grad is None for prm in frozen_wm.parameters())
    prefixes = {k.split(".")[0] for k in p.state_dict()}
    assert prefixes == {"fusion", "head", "action_norm", "state_norm"}
    assert {k.split(".")[0] for k, _ in p.named_parameters()} == {"fusion", "head"}


def test_needs_statistics_and_inputs() -> None:
    torch.manual_seed(0)
    p = Policy(tiny_cfg(), "pixel_only", **DIMS, T=T, chunk=CHUNK)
    with pytest.raises(RuntimeError, match="no statistics"):
        p.loss(_batch(p))
    p = _policy("pixel_only")
    batch = _batch(p)
    with pytest.raises(ValueError, match="robot_obs"):
        p.loss({k: v for k, v in batch.items() if k != "robot_obs"})
    with pytest.raises(ValueError, match="actions"):
        p.loss({k: v for k, v in batch.items() if k != "actions"})
    with pytest.raises(ValueError, match="needs phi_pixel"):
        p.sample({k: v for k, v in batch.items() if k != "phi_pixel"})
    with pytest.raises(ValueError, match="execute_steps"):
        Policy(tiny_cfg(execute_steps=CHUNK + 1), "concat", **DIMS, T=T, chunk=CHUNK)
    with pytest.raises(KeyError, match="unknown fusion"):
        Policy(tiny_cfg(), "mystery", **DIMS, T=T, chunk=CHUNK)


@pytest.mark.parametrize("name, opts", [("concat", {}), ("none", {}),
                                        ("state", {"scene_relative": True, "scene_text": True}),
                                        ("state", {"scene_tokens": "objects"}),
                                        ("none", {"robot_state": "tcp"}),
                                        ("concat", {"commanded_pose": True}),
                                        ("state", {"scene_tokens": "objects",
                                                   "scene_layout": True})])
def test_save_load_round_trip(name: str, opts: dict[str, bool], tmp_path: Path) -> None:
    p = _policy(name, tiny_cfg(**opts)).eval()
    batch = _batch(p)
    want = p.sample(batch, generator=torch.Generator().manual_seed(3))
    save_policy(p, tmp_path / name, extra={"latent_wm": "abc"})
    cfg = json.loads((tmp_path / name / CONFIG_FILE).read_text())
    assert cfg["variant"] == name and cfg["extra"] == {"latent_wm": "abc"}
    own = {k: v for k, v in opts.items() if k in STATE_KEYS}
    assert cfg["perception"] == {}
    assert cfg["fusion"] == ({"none": {"frame_channels": [8, 8]}} if name == "none" else
                             {"state": {**dataclasses.asdict(p.fusion.settings)}}
                             if name == "state" else {})
    assert all(cfg["fusion"]["state"][k] == v for k, v in own.items())
    q = load_policy(tmp_path / name)
    assert not q.training and q.variant == name and q.extra == {"latent_wm": "abc"}
    assert torch.equal(q.action_norm.scale, p.action_norm.scale) and bool(q.state_norm.fitted)
    assert torch.equal(q.sample(batch, generator=torch.Generator().manual_seed(3)), want)
    assert q.fusion.settings == p.fusion.settings
    assert all(getattr(q.cfg, k) == v for k, v in opts.items() if k not in STATE_KEYS)
    old = {k: v for k, v in cfg.items() if k != "prediction"}
    assert build_policy(old).cfg.prediction == "epsilon"  # saved before the key existed
    if name in ("none", "state"):  # saved before policy.fusion: the variant's keys top-level
        older = {k: v for k, v in cfg.items() if k != "fusion"}
        older.update(cfg["fusion"][name])
        assert build_policy(older).fusion.settings == p.fusion.settings
        assert build_policy({**older, "fusion": {}}).fusion.settings == p.fusion.settings
    with pytest.raises(FileNotFoundError, match="no policy"):
        load_policy(tmp_path / "absent")


def test_weights_saved_before_the_denoiser_registry_load(tmp_path: Path) -> None:
    """A policy saved when the head's modules sat on the head itself (``head.blocks...``, not
    ``head.net.blocks...``) loads into the same weights; foreign weights are one clear error."""
    from safetensors.torch import load_file, save_file

    p = _policy("concat").eval()
    save_policy(p, tmp_path / "new")
    weights = tmp_path / "new" / "model.safetensors"
    state = load_file(str(weights))
    old = {k.replace("head.net.", "head.", 1): v for k, v in state.items()}
    save_file(old, str(weights))
    q = load_policy(tmp_path / "new")
    batch = _batch(p)
    g = lambda: torch.Generator().manual_seed(3)  # noqa: E731
    assert torch.equal(q.sample(batch, generator=g()), p.sample(batch, generator=g()))
    save_file({k: v for k, v in state.items() if "blocks" not in k}, str(weights))
    with pytest.raises(ValueError, match="weights do not fit"):
        load_policy(tmp_path / "new")


@pytest.mark.parametrize("breakage, match", [
    ("truncate", r"model\.safetensors: unreadable weights of the policy, truncated"),
    ("config_json", r"model_config\.json: not a readable policy config"),
    ("config_list", r"model_config\.json: a policy config is a JSON object, not list"),
    ("config_keys", r"model_config\.json: does not describe a policy"),
    ("other_variant", r"model\.safetensors: weights do not fit .*another variant or size"),
])
def test_broken_saved_policy_is_one_error_naming_the_file(tmp_path: Path, breakage: str,
                                                          match: str) -> None:
    save_policy(_policy("concat").eval(), tmp_path / "p")
    save_policy(_policy("none").eval(), tmp_path / "other")
    weights, config = tmp_path / "p" / "model.safetensors", tmp_path / "p" / CONFIG_FILE
    if breakage == "truncate":
        weights.write_bytes(weights.read_bytes()[:200])
    elif breakage == "config_json":
        config.write_text("{format: ")
    elif breakage == "config_list":
        config.write_text("[1, 2]")
    elif breakage == "config_keys":
        cfg = json.loads(config.read_text())
        config.write_text(json.dumps({"format": cfg["format"], "extra": {}}))
    else:
        weights.write_bytes((tmp_path / "other" / "model.safetensors").read_bytes())
    with pytest.raises(ValueError, match=match):
        load_policy(tmp_path / "p")


def test_sincos_angles_make_wrapped_poses_close() -> None:
    """policy.angles: sincos: two states whose TCP roll is +pi - e and -pi + e (the same pose)
    give the head nearly the same state; raw angles give it opposite entries."""
    from mowm.policy.normalize import ROBOT_ANGLES, angle_features

    x = torch.zeros(2, STATE_DIM)
    x[0, 3], x[1, 3] = 3.14, -3.14
    f = angle_features(x, ROBOT_ANGLES)
    assert f.shape == (2, STATE_DIM + 3)
    assert float((f[0] - f[1]).abs().max()) < 0.01
    assert B == 2
    for name in ("state", "concat"):
        p = _policy(name, tiny_cfg(angles="sincos"))
        b = {**_batch(p), "robot_obs": x}
        s = p.condition(b).state
        assert s.shape == (B, STATE_DIM + 3) and torch.isfinite(p.loss(b))
        assert float((s[0] - s[1]).abs().max()) < 0.05
    p = _policy("state")
    raw = p.condition({**_batch(p), "robot_obs": x}).state
    assert float((raw[0] - raw[1]).abs().max()) > 0.5


def test_text_noise_only_in_training() -> None:
    """policy.text_noise perturbs the pooled text by about its norm while training, never at
    evaluation."""
    p = _policy("state", tiny_cfg(text_noise=0.5))
    b = _batch(p)
    p.train()
    torch.manual_seed(0)
    delta = p.condition(b).text - b["text_pooled"]
    assert 0.2 < float(delta.norm(dim=-1).mean()) < 0.9
    p.eval()
    assert torch.equal(p.condition(b).text, b["text_pooled"])
    assert torch.equal(_policy("state").train().condition(b).text, b["text_pooled"])


@pytest.mark.parametrize("tokens", ["mlp", "objects"])
def test_state_noise_only_in_training(tokens: str) -> None:
    """policy.state_noise perturbs the standardised robot state (and the `state` variant's
    scene tokens) while training, never at evaluation."""
    p = _policy("state", tiny_cfg(state_noise=0.5, scene_tokens=tokens))
    b = _batch(p)
    p.eval()
    clean = p.condition(b)
    p.train()
    torch.manual_seed(0)
    noisy = p.condition(b)
    assert 0.2 < float((noisy.state - clean.state).std()) < 0.8
    assert not torch.allclose(noisy.tokens, clean.tokens)
    p.eval()
    assert torch.equal(p.condition(b).state, clean.state)


def test_robot_state_tcp_ignores_the_arm_joints() -> None:
    """robot_state: tcp reads the TCP pose and the gripper (dims 0-6, 14), never the joints."""
    from mowm.policy.normalize import ROBOT_TCP

    for name, opts in (("concat", {}), ("state", {"scene_tokens": "objects"})):
        p = _policy(name, tiny_cfg(robot_state="tcp", **opts)).eval()
        b = _batch(p)
        assert p.state_norm.dim == len(ROBOT_TCP)
        g = lambda: torch.Generator().manual_seed(1)  # noqa: E731
        want = p.sample(b, generator=g())
        joints = dict(b, robot_obs=b["robot_obs"].clone())
        joints["robot_obs"][:, 7:14] += 3.0
        assert torch.equal(p.sample(joints, generator=g()), want), name
        tcp = dict(b, robot_obs=b["robot_obs"].clone())
        tcp["robot_obs"][:, 0] += 3.0
        assert not torch.equal(p.sample(tcp, generator=g()), want), name


def test_commanded_pose_reads_the_target_minus_the_tcp() -> None:
    """commanded_pose: the head reads target_obs - robot_obs[:6] (6 more state dims); a target
    whose roll differs by 2 pi is the same pose; without target_obs the batch is refused."""
    for name, opts in (("concat", {}), ("state", {"scene_tokens": "objects"})):
        p = _policy(name, tiny_cfg(commanded_pose=True, **opts)).eval()
        b = _batch(p)
        assert "target_obs" in p.needs() and p.state_norm.dim == STATE_DIM + 6
        g = lambda: torch.Generator().manual_seed(1)  # noqa: E731
        want = p.sample(b, generator=g())
        moved = dict(b, target_obs=b["target_obs"] + torch.tensor([0.02, 0, 0, 0, 0, 0]))
        assert not torch.equal(p.sample(moved, generator=g()), want), name
        wrapped = dict(b, target_obs=b["target_obs"] + torch.tensor([0, 0, 0, 2 * torch.pi, 0,
                                                                        0]))
        torch.testing.assert_close(p.sample(wrapped, generator=g()), want, atol=1e-4,
                                   rtol=0)
        with pytest.raises(ValueError, match="target_obs"):
            p.sample({k: v for k, v in b.items() if k != "target_obs"})
    assert "target_obs" not in _policy("concat").needs()


def test_scene_layout_reads_the_fixture_positions() -> None:
    """scene_layout (object tokens only): the policy needs ``fixtures``; moving the button
    changes the sample; without objects the params are refused."""
    p = _policy("state", tiny_cfg(scene_tokens="objects", scene_layout=True)).eval()
    b = _batch(p)
    assert "fixtures" in p.needs()
    g = lambda: torch.Generator().manual_seed(1)  # noqa: E731
    want = p.sample(b, generator=g())
    moved = dict(b, fixtures=b["fixtures"].clone())
    moved["fixtures"][:, 2, 0] += 0.3
    assert not torch.equal(p.sample(moved, generator=g()), want)
    with pytest.raises(ValueError, match="fixtures"):
        p.sample({k: v for k, v in b.items() if k != "fixtures"})
    assert "fixtures" not in _policy("state", tiny_cfg(scene_tokens="objects")).needs()
    with pytest.raises(ParamsError, match=r"policy\.fusion\.state: scene_layout"):
        _policy("state", tiny_cfg(scene_layout=True))
    with pytest.raises(ParamsError, match=r"policy\.fusion\.state: scene_text"):
        _policy("state", tiny_cfg(scene_tokens="objects", scene_text=True))


def test_object_tokens_bind_the_named_block() -> None:
    """scene_tokens: objects gives 1 + K tokens; moving a block changes them, and so does the
    instruction alone (FiLM), on every object token."""
    from mowm.policy.scene_objects import OBJECTS

    p = _policy("state", tiny_cfg(scene_tokens="objects")).eval()
    b = _batch(p)
    base = p.fusion(**{k: b[k] for k in p.fusion.needs()})
    assert base.shape == (B, 1, 1 + len(OBJECTS), p.cfg.dim) == (B, 1, p.fusion.out_tokens,
                                                                   p.cfg.dim)
    moved = dict(b, scene_obs=b["scene_obs"].clone())
    moved["scene_obs"][:, 12:15] += 0.3  # the blue block
    out = p.fusion(**{k: moved[k] for k in p.fusion.needs()})
    assert not torch.allclose(out, base)  # self-attention mixes it into the others too
    other = dict(b, text_pooled=b["text_pooled"].roll(1, dims=-1))  # LayerNorm-proof
    diff = (p.fusion(**{k: other[k] for k in p.fusion.needs()}) - base).abs().amax(-1)
    assert (diff[:, :, 1:] > 1e-4).all()


def test_policy_params_sections() -> None:
    d, s = load_params(PARAMS).policy, load_params(PARAMS, SMOKE).policy
    assert d.variants == ("concat", "cross_attn", "pixel_only", "latent_only", "none",
                          "adaptive", "state")
    assert (d.lr, d.weight_decay, d.out) == (1e-3, 0.05, "models/policy")
    assert d.prediction == "sample" and PolicyConfig() == d  # the dataclass is the profile
    assert ARCH_DEFAULTS["prediction"] == "epsilon"  # eq. 7: models saved before the key
    assert d.diffusion_steps_sample <= d.diffusion_steps_train and d.sampler == "ddim"
    assert s.variants == d.variants and s.dim < d.dim and s.steps < d.steps
    assert s.fusion == {"none": {"frame_channels": [8, 8]}, "state": {"scene_tokens": "objects"}}
    # the measured recipe (policy_recipe.md, sessions 11-21), not the paper's inputs
    assert d.commanded_pose and d.text == "task" and d.fusion["state"]["scene_tokens"] == "objects"
    assert not load_params(PARAMS, ROOT / "workflow/params/agilex.yaml").policy.commanded_pose


@pytest.mark.parametrize("text, key", [
    ("policy: {diffusion_steps_train: 5, diffusion_steps_sample: 6}\n", "diffusion_steps"),
    ("policy: {sampler: euler}\n", "policy.sampler"),
    ("policy: {dim: 30, fusion_heads: 4}\n", "divisible"),
    ("policy: {variants: []}\n", "policy.variants"),
    ("policy: {head_layers: 2}\n", "policy.head_layers"),
    ("policy: {text_noise: -0.1}\n", "policy.text_noise"),
    ("policy: {angles: degrees}\n", "policy.angles"),
])
def test_bad_policy_params(tmp_path: Path, text: str, key: str) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    with pytest.raises(ParamsError, match=key):
        load_params(PARAMS, bad)


@pytest.mark.parametrize("overlay", [(), (SMOKE,)], ids=["default", "smoke"])
def test_profiles_build_every_variant(overlay: tuple[Path, ...]) -> None:
    """Each profile's policy section fits its clips and token grid (smoke: one loss too)."""
    params = load_params(PARAMS, *overlay)
    grid, clips = params.tokens.grid or 4, params.clips
    for v in params.policy.variants:
        p = Policy(params.policy, v, c_low=40, c_latent=params.encoder.hidden_size, d_text=384,
                   n_tokens=grid * grid, image_size=clips.image_size, T=clips.T,
                   chunk=clips.chunk_len)
        if overlay:
            x = {"phi_pixel": torch.randn(1, clips.T, grid * grid, 40),
                 "phi_latent": torch.randn(1, clips.T, grid * grid, params.encoder.hidden_size),
                 "text_pooled": torch.randn(1, 384), "robot_obs": torch.randn(1, STATE_DIM),
                 "frame": torch.rand(1, 3, clips.image_size, clips.image_size),
                 "scene_obs": torch.randn(1, 24), "target_obs": torch.randn(1, 6),
                 "fixtures": torch.rand(1, 6, 3) - 0.5,
                 "actions": torch.rand(1, clips.chunk_len, ACTION_DIM) * 2 - 1}
            p.fit_statistics(x["actions"][0], x["robot_obs"], torch.randn(4, 24),
                             torch.randn(1, 6))
            assert torch.isfinite(p.loss(x))
            assert p.eval().sample(x).shape == (1, clips.chunk_len, ACTION_DIM)
