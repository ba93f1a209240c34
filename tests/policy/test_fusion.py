"""Contract tests run over every registered fusion variant (mowm.policy.fusion.FUSIONS)."""

from __future__ import annotations

import dataclasses

import pytest
import torch
from torch import nn

from mowm.config import ROOT, PolicyConfig, load_params
from mowm.config_sections import ParamsError
from mowm.policy.fusion import FUSIONS, INPUTS, Fusion, build_fusion, check_variants
from tests.policy.policy_helpers import (
    C_LATENT,
    C_LOW,
    D_TEXT,
    DIMS,
    N_S,
    B,
    T,
    make_inputs,
    tiny_cfg,
)

NAMES = FUSIONS.names()


def _build(name: str, cfg: PolicyConfig, seed: int = 0) -> Fusion:
    torch.manual_seed(seed)
    f = build_fusion(name, cfg, **DIMS)
    x = make_inputs(64, seed=99)
    f.fit_statistics(x["scene_obs"], x["robot_obs"])  # a no-op for most variants
    return f


def _needed(f: Fusion, inputs: dict[str, torch.Tensor]) -> dict[str, torch.Tensor | None]:
    """Only the inputs the variant declares, the others None (as a planner would pass)."""
    return {k: (inputs[k] if k in f.needs() else None) for k in INPUTS}


def _out_steps(f: Fusion) -> int:
    return T if (f.needs_pixel or f.needs_latent) else 1


def test_paper_rows_and_ours_are_registered() -> None:
    assert {"concat", "cross_attn", "pixel_only", "latent_only", "none", "adaptive"} <= set(NAMES)


def test_configured_variants_exist() -> None:
    for overlay in ((), (ROOT / "workflow" / "params" / "smoke.yaml",)):
        check_variants(load_params(ROOT / "params.yaml", *overlay).policy.variants)
    with pytest.raises(KeyError, match="unknown fusion 'nope'"):
        check_variants(["concat", "nope"])


class _Gain(Fusion):
    """What a new variant's file holds: its class with its own settings (no other edit)."""

    name = "gain"
    needs_pixel = True

    @dataclasses.dataclass(frozen=True)
    class Settings:
        gain: float = 1.0
        taps: int = 2

    def fuse(self, **inputs: torch.Tensor) -> torch.Tensor:
        return self.w_pixel(inputs["phi_pixel"]) * self.settings.gain


def test_a_variant_declares_its_own_settings() -> None:
    f = _Gain(tiny_cfg(fusion={"gain": {"gain": 3.0}}), **DIMS)
    assert f.settings == _Gain.Settings(gain=3.0, taps=2)  # the class's default where not given
    assert _Gain(tiny_cfg(), **DIMS).settings.gain == 1.0
    with pytest.raises(ParamsError, match=r"policy\.fusion\.gain\.gian: unknown"):
        _Gain(tiny_cfg(fusion={"gain": {"gian": 3.0}}), **DIMS)
    with pytest.raises(ParamsError, match=r"policy\.fusion\.gain\.taps.*integer"):
        _Gain(tiny_cfg(fusion={"gain": {"taps": 2.0}}), **DIMS)


def test_fusion_settings_are_checked_before_training() -> None:
    names = ["concat", "none"]
    check_variants(names, tiny_cfg(fusion={"none": {"frame_channels": [8]}}))
    for fusion, match in (({"nope": {}}, r"policy\.fusion\.nope: no such fusion variant"),
                          ({"concat": {"dim": 3}}, r"policy\.fusion\.concat: .* no settings"),
                          ({"none": {"frame_channels": [0]}}, r"policy\.fusion\.none: "
                                                              "frame_channels"),
                          ({"none": {"frame_channels": [8.0]}}, "integer")):
        with pytest.raises(ParamsError, match=match):
            check_variants(names, tiny_cfg(fusion=fusion))


def test_the_none_cnn_takes_its_widths_from_its_settings() -> None:
    a = build_fusion("none", tiny_cfg(fusion={"none": {"frame_channels": [4, 6]}}), **DIMS)
    convs = [m for m in a.cnn if isinstance(m, nn.Conv2d)]
    assert [c.out_channels for c in convs[:-1]] == [4, 6]


@pytest.mark.parametrize("name", NAMES)
def test_registry_key_is_file_name(name: str) -> None:
    cls = FUSIONS.get(name)
    assert issubclass(cls, Fusion) and cls.name == name
    assert cls.__module__ == f"mowm.policy.fusion.{name}"
    f = _build(name, tiny_cfg())
    assert f.needs() and set(f.needs()) <= set(INPUTS)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("b", [1, 3])
def test_shapes(name: str, b: int, cfg: PolicyConfig) -> None:
    f = _build(name, cfg)
    out = f(**_needed(f, make_inputs(b)))
    assert out.shape == (b, _out_steps(f), N_S, cfg.dim) and out.dtype == torch.float32
    assert torch.isfinite(out).all()


@pytest.mark.parametrize("name", NAMES)
def test_missing_or_misshapen_input_is_an_error(name: str, cfg: PolicyConfig) -> None:
    f = _build(name, cfg)
    inputs = _needed(f, make_inputs())
    k = f.needs()[0]
    with pytest.raises(ValueError, match=f"needs {k}"):
        f(**{**inputs, k: None})
    bad = {"phi_pixel": torch.zeros(B, T, N_S, C_LOW + 1),
           "phi_latent": torch.zeros(B, T, N_S + 1, C_LATENT),
           "text_pooled": torch.zeros(B, D_TEXT + 1), "frame": torch.zeros(B, 3, 8, 8),
           "scene_obs": torch.zeros(B, 25)}[k]
    with pytest.raises(ValueError, match=k):
        f(**{**inputs, k: bad})


@pytest.mark.parametrize("name", NAMES)
def test_deterministic(name: str, cfg: PolicyConfig) -> None:
    a, b = _build(name, cfg, seed=3).eval(), _build(name, cfg, seed=3).eval()
    inputs = _needed(a, make_inputs())
    with torch.no_grad():
        ya, yb, ya2 = a(**inputs), b(**inputs), a(**inputs)
    assert torch.equal(ya, yb) and torch.equal(ya, ya2)
    other = _build(name, cfg, seed=4).eval()
    with torch.no_grad():
        assert not torch.allclose(other(**inputs), ya)


@pytest.mark.parametrize("name", NAMES)
def test_every_parameter_learns_at_init(name: str, cfg: PolicyConfig) -> None:
    f = _build(name, cfg)
    out = f(**_needed(f, make_inputs()))
    w = torch.randn(out.shape, generator=torch.Generator().manual_seed(1))
    (out * w).sum().backward()
    for pname, p in f.named_parameters():
        assert p.requires_grad, pname
        assert p.grad is not None, f"{name}: {pname} gets no gradient"
        assert torch.isfinite(p.grad).all(), f"{name}: {pname} has a non-finite gradient"
        assert p.grad.abs().sum() > 0, f"{name}: {pname} gets an all-zero gradient at init"


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("upstream_grad", [False, True])
def test_world_model_inputs_untouched(name: str, upstream_grad: bool,
                                      cfg: PolicyConfig) -> None:
    """Inputs made by frozen modules: never modified, frozen params get no gradient, and the
    fusion's own parameters are the only ones that learn."""
    torch.manual_seed(0)
    frozen = {"phi_pixel": nn.Linear(5, C_LOW), "phi_latent": nn.Linear(5, C_LATENT),
              "text_pooled": nn.Linear(5, D_TEXT)}
    for m in frozen.values():
        m.requires_grad_(False)
    raw = make_inputs()
    src = {k: torch.randn(*raw[k].shape[:-1], 5, requires_grad=upstream_grad) for k in frozen}
    inputs = {k: frozen[k](src[k]) for k in frozen}
    inputs["frame"] = raw["frame"].requires_grad_(upstream_grad)
    inputs["scene_obs"] = raw["scene_obs"].requires_grad_(upstream_grad)
    inputs["robot_obs"] = raw["robot_obs"].requires_grad_(upstream_grad)
    assert all(x.requires_grad == upstream_grad for x in inputs.values())
    before = {k: (x.detach().clone(), x._version) for k, x in inputs.items()}
    f = _build(name, cfg)
    out = f(**_needed(f, inputs))
    out.square().mean().backward()
    for k, x in inputs.items():
        assert torch.equal(x.detach(), before[k][0]) and x._version == before[k][1], k
    for m in frozen.values():
        assert all(not p.requires_grad and p.grad is None for p in m.parameters())
    own = {id(p) for p in f.parameters()}
    assert not own & {id(p) for m in frozen.values() for p in m.parameters()}
    if upstream_grad:  # gradients flow back through the inputs a variant reads, only those
        for k, s in src.items():
            assert (s.grad is not None) == (k in f.needs()), k


def test_concat_is_eq_6(cfg: PolicyConfig) -> None:
    f = _build("concat", cfg).eval()
    x = make_inputs()
    with torch.no_grad():
        pixel, latent = f.w_pixel(x["phi_pixel"]), f.w_latent(x["phi_latent"])
        fused = f.fuse_proj(torch.cat([latent, pixel], dim=-1))  # eq. 5
        want = fused @ f.w_gate.weight.T + pixel  # eq. 6
        assert torch.allclose(f(phi_pixel=x["phi_pixel"], phi_latent=x["phi_latent"]), want,
                              atol=1e-5)


def test_single_stream_variants_ignore_the_other_stream(cfg: PolicyConfig) -> None:
    x, y = make_inputs(seed=0), make_inputs(seed=1)
    for name, keep in (("pixel_only", "phi_pixel"), ("latent_only", "phi_latent"),
                       ("none", "frame")):
        f = _build(name, cfg).eval()
        with torch.no_grad():
            a = f(**{k: (x[k] if k == keep else y[k]) for k in INPUTS})
            b = f(**{k: x[k] for k in INPUTS})
        assert torch.equal(a, b), name


def test_adaptive_gate_depends_on_instruction(cfg: PolicyConfig) -> None:
    f = _build("adaptive", cfg).eval()
    x = make_inputs()
    with torch.no_grad():
        g = f.gate(phi_pixel=x["phi_pixel"], phi_latent=x["phi_latent"],
                   text_pooled=x["text_pooled"])
        g2 = f.gate(phi_pixel=x["phi_pixel"], phi_latent=x["phi_latent"],
                    text_pooled=-x["text_pooled"])
    assert g.shape == (B, T, N_S, 1) and ((g > 0) & (g < 1)).all()
    assert not torch.allclose(g, g2)


def test_none_needs_room_for_the_grid() -> None:
    with pytest.raises(ValueError, match="token grid"):
        build_fusion("none", tiny_cfg(fusion={"none": {"frame_channels": (8, 8, 8, 8)}}), **DIMS)


def test_state_scene_relative_reads_the_tcp(cfg: PolicyConfig) -> None:
    """policy.fusion.state.scene_relative: the blocks' positions relative to the TCP are
    inputs, so the tokens change with robot_obs; without it they do not (and robot_obs is not
    needed)."""
    x = make_inputs()
    moved = {**x, "robot_obs": x["robot_obs"] + 1.0}
    plain = _build("state", tiny_cfg()).eval()
    assert "robot_obs" not in plain.needs() and "text_pooled" not in plain.needs()
    rel = _build("state", tiny_cfg(scene_relative=True)).eval()
    assert "robot_obs" in rel.needs()
    feats = rel._features(x["scene_obs"], x["robot_obs"])
    assert feats.shape == (B, 24 + 9)
    assert torch.allclose(feats[:, 24:27], x["scene_obs"][:, 6:9] - x["robot_obs"][:, :3])
    with torch.no_grad():
        assert not torch.allclose(rel(**_needed(rel, x)), rel(**_needed(rel, moved)))
    with pytest.raises(ValueError, match="robot_obs"):
        rel.fit_statistics(x["scene_obs"])


def test_state_scene_text_reads_the_instruction(cfg: PolicyConfig) -> None:
    """policy.fusion.state.scene_text: the scene tokens depend on the instruction."""
    x = make_inputs()
    f = _build("state", tiny_cfg(scene_text=True)).eval()
    assert "text_pooled" in f.needs()
    with torch.no_grad():
        a = f(**_needed(f, x))
        b = f(**_needed(f, {**x, "text_pooled": -x["text_pooled"]}))
    assert not torch.allclose(a, b)
