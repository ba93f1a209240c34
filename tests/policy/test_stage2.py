"""Stage 2 end to end on tiny frozen world models: the feature cache agrees with the features a
rollout computes, a variant trains on it, and the planner drives the real play table."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from mowm.config import Params, load_params
from tests.conftest import ROOT


@pytest.fixture(scope="module")
def stage2(tmp_path_factory: pytest.TempPathFactory, tiny_clips: Path) -> Params:
    """Params of the smoke profile whose text cache, encoder and both world models are tiny
    untrained models saved in a temporary directory."""
    from transformers import VJEPA2Model

    from mowm.encoders.embed import instructions
    from mowm.encoders.text import encode_text, save_text_embeddings
    from mowm.encoders.vjepa import build_config
    from mowm.paths import model_dir, text_file
    from mowm.world_models.latent import LatentWorldModel, save_latent_wm
    from mowm.world_models.pixel import PixelWorldModel, save_pixel_wm

    tmp = tmp_path_factory.mktemp("stage2")
    overlay = tmp / "o.yaml"
    overlay.write_text(
        f"base: {{profile: smoke}}\nclips: {{root: {tiny_clips}}}\n"
        f"text: {{root: {tmp / 'text'}}}\nencoder: {{pretrained: {tmp / 'encoder'}}}\n"
        f"latent_wm: {{out: {tmp / 'latent_wm'}}}\npixel_wm: {{out: {tmp / 'pixel_wm'}}}\n"
        f"features: {{root: {tmp / 'features'}, batch_size: 5}}\n"
        f"policy: {{out: {tmp / 'policy'}, variants: [concat, none]}}\n"
        f"tracking: {{uri: 'sqlite:///{tmp / 'mlflow.db'}'}}\n")
    params = load_params(ROOT / "params.yaml", ROOT / "workflow/params/smoke.yaml", overlay)
    torch.manual_seed(0)
    text = encode_text(instructions(params), params.text)
    save_text_embeddings(text_file(params), text)
    enc = load_params(ROOT / "params.yaml", ROOT / "workflow/params/smoke.yaml").encoder
    cfg = build_config(enc, params.clips.image_size)
    VJEPA2Model(cfg).save_pretrained(tmp / "encoder")
    latent = LatentWorldModel(params.latent_wm, params.tokens.grid ** 2, cfg.hidden_size,
                              text.dim, params.clips.T, text.max_tokens)
    torch.nn.init.normal_(latent.head.weight, std=0.02)  # not the copy-last identity
    save_latent_wm(latent, model_dir(params.latent_wm, params))
    pixel = PixelWorldModel.build(params.pixel_wm, text_dim=text.dim, T=params.clips.T,
                                  image_size=params.clips.image_size, grid=params.tokens.grid)
    save_pixel_wm(pixel, model_dir(params.pixel_wm, params))
    return params


def test_cached_features_equal_online_features(stage2: Params) -> None:
    from mowm.data.clips import ClipDataset
    from mowm.paths import clips_split, features_dir
    from mowm.policy.features import FeatureCache, WorldModels, cache_features

    summary = cache_features(stage2, progress=False)
    wm = WorldModels(stage2)
    assert summary["hashes"] == wm.hashes
    ds = ClipDataset(clips_split(stage2, "validation"))
    cache = FeatureCache(features_dir(stage2, "validation"), wm.hashes, clips=len(ds))
    g, n_s = stage2.tokens.grid, stage2.tokens.grid ** 2
    assert cache.arrays["phi_pixel"].shape == (len(ds), stage2.clips.T, n_s,
                                               wm.pixel.c_low)
    assert cache.arrays["phi_latent"].shape == (len(ds), stage2.clips.T, g * g, 48)
    for i in (0, 3, len(ds) - 1):  # one clip alone, as a rollout sees it
        online = wm.features(ds[i]["frames"][:1], [ds.anns[int(ds.index["lang_index"][i])]])
        for s in ("phi_pixel", "phi_latent"):
            np.testing.assert_allclose(online[s][0].numpy(),
                                       cache.arrays[s][i].astype(np.float32),
                                       rtol=2e-2, atol=2e-2 * float(online[s].abs().max()))
    with pytest.raises(ValueError, match="stale feature cache"):
        FeatureCache(features_dir(stage2, "validation"), {"pixel_wm": "0" * 16})


@pytest.mark.parametrize("variant", ["concat", "none"])
def test_train_policy_then_plan_in_the_play_table(stage2: Params, variant: str,
                                                  monkeypatch, tmp_path) -> None:
    from mowm.eval.policy import POLICIES, load_policies
    from mowm.eval.worker import make_env
    from mowm.paths import features_dir
    from mowm.policy.features import cache_features
    from mowm.policy.train import train_policy
    from mowm.sim.language import EVAL_ANNOTATIONS

    monkeypatch.chdir(tmp_path)  # checkpoints/ is relative
    if not (features_dir(stage2, "training") / "meta.json").is_file():
        cache_features(stage2, progress=False)
    s = train_policy(stage2, variant, progress=False)
    assert (s["out"] / "model.safetensors").is_file() and s["metrics"]["step"] == 4
    assert set(s["metrics"]) >= {"action_mse", "action_mse_first", "gripper_acc"}

    load_policies()
    env = make_env(stage2, "D", render=True)
    try:
        planner = POLICIES.get(f"mowm_{variant}")(env, stage2)
        obs = env.reset()
        actions = []
        for _ in range(stage2.policy.execute_steps + 1):  # crosses a chunk boundary
            a = planner.step(obs, EVAL_ANNOTATIONS["open_drawer"])
            assert a.shape == (7,) and np.all(np.isfinite(a)) and abs(a[6]) == 1.0
            obs, _, _, _ = env.step(a)
            actions.append(a)
        planner.reset()
        assert not planner.queue
    finally:
        env.close()


def test_commanded_pose_policy_reads_the_robots_target(stage2: Params, monkeypatch,
                                                       tmp_path) -> None:
    """policy.commanded_pose trains on the clips' target_obs and plans from the env robot's
    target pose (the pose the relative actions add to), which a step moves ahead of the TCP."""
    import dataclasses

    from mowm.eval.policy import POLICIES, load_policies
    from mowm.eval.worker import make_env
    from mowm.policy.planner import commanded_pose
    from mowm.policy.train import train_policy
    from mowm.sim.language import EVAL_ANNOTATIONS

    monkeypatch.chdir(tmp_path)
    params = dataclasses.replace(stage2, policy=dataclasses.replace(
        stage2.policy, commanded_pose=True, out=str(tmp_path / "policy")))
    s = train_policy(params, "none", progress=False, track=False)
    assert (s["out"] / "model.safetensors").is_file()
    load_policies()
    env = make_env(params, "D", render=True)
    try:
        planner = POLICIES.get("mowm_none")(env, params)
        assert "target_obs" in planner.policy.needs()
        obs = env.reset()
        np.testing.assert_allclose(commanded_pose(env)[:3], obs["robot_obs"][:3], atol=1e-5)
        seen = []
        sample = planner.policy.sample
        monkeypatch.setattr(planner.policy, "sample",
                            lambda batch, **kw: seen.append(batch["target_obs"]) or
                            sample(batch, **kw))
        for i in range(params.policy.execute_steps + 1):
            if i == params.policy.execute_steps:  # the second chunk is planned now
                target = np.concatenate([env.robot.target_pos, env.robot.target_orn])
                assert np.abs(target[:3] - obs["robot_obs"][:3]).max() > 1e-4  # it leads
            obs, _, _, _ = env.step(planner.step(obs, EVAL_ANNOTATIONS["open_drawer"]))
        assert len(seen) == 2  # one chunk per execute_steps actions
        np.testing.assert_allclose(seen[1][0].numpy(), target, atol=1e-5)
    finally:
        env.close()


def test_scene_layout_policy_plans_from_the_envs_layout(stage2: Params, monkeypatch,
                                                        tmp_path) -> None:
    """The `state` objects policy with scene_layout trains on the clips' scenes and plans with
    the fixture positions of the env's own layout."""
    import dataclasses

    from mowm.eval.policy import POLICIES, load_policies
    from mowm.eval.worker import make_env
    from mowm.policy.train import train_policy
    from mowm.sim.language import EVAL_ANNOTATIONS
    from mowm.sim.scenes import fixture_positions

    monkeypatch.chdir(tmp_path)
    params = dataclasses.replace(stage2, policy=dataclasses.replace(
        stage2.policy, fusion={"state": {"scene_tokens": "objects", "scene_layout": True}},
        variants=("state",),
        out=str(tmp_path / "policy")))
    train_policy(params, "state", progress=False, track=False)
    load_policies()
    env = make_env(params, "B", render=False)
    try:
        planner = POLICIES.get("mowm_state")(env, params)
        seen = []
        sample = planner.policy.sample
        monkeypatch.setattr(planner.policy, "sample",
                            lambda batch, **kw: seen.append(batch["fixtures"]) or
                            sample(batch, **kw))
        obs = env.reset()
        a = planner.step(obs, EVAL_ANNOTATIONS["open_drawer"])
        assert a.shape == (7,) and np.all(np.isfinite(a))
        np.testing.assert_allclose(seen[0][0].numpy(),
                                   fixture_positions(env.layout, obs["scene_obs"]))
    finally:
        env.close()


def test_cli_trains_on_policy_threads_whatever_the_engine_gives(stage2: Params, tmp_path,
                                                                monkeypatch) -> None:
    """``mowm train-policy`` pins torch to ``policy.threads`` (1), so a run under an engine that
    exports OMP_NUM_THREADS=3 (DVC exports none) trains the weights of a 1-thread run."""
    import dataclasses
    import os
    import subprocess
    import sys

    from mlflow import MlflowClient
    from safetensors.torch import load_file

    from mowm.paths import features_dir
    from mowm.policy.features import cache_features
    from mowm.policy.train import train_policy

    if not (features_dir(stage2, "training") / "meta.json").is_file():
        cache_features(stage2, progress=False)
    assert stage2.policy.threads == 1 and torch.get_num_threads() == 1  # the tests' (conftest)
    monkeypatch.chdir(tmp_path)
    ours = dataclasses.replace(stage2, policy=dataclasses.replace(
        stage2.policy, out=str(tmp_path / "ours")))
    s = train_policy(ours, "none", progress=False, track=False)

    overlay = tmp_path / "theirs.yaml"  # the stage2 overlay, the policy written elsewhere
    doc = (Path(stage2.policy.out).parent / "o.yaml").read_text()
    overlay.write_text(doc.replace(stage2.policy.out, str(tmp_path / "theirs")))
    (tmp_path / "cli").mkdir()
    files = [ROOT / "params.yaml", ROOT / "workflow/params/smoke.yaml", overlay]
    subprocess.run([sys.executable, "-m", "mowm.cli", "train-policy", "--variant", "none",
                    "--no-progress", *[a for f in files for a in ("--params", str(f))]],
                   cwd=tmp_path / "cli", env={**os.environ, "OMP_NUM_THREADS": "3"},
                   check=True, capture_output=True)

    a = load_file(str(s["out"] / "model.safetensors"))
    b = load_file(str(tmp_path / "theirs" / "smoke" / "none" / "model.safetensors"))
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    client = MlflowClient(stage2.tracking.uri)
    latest = client.search_runs([client.get_experiment_by_name("mowm").experiment_id],
                                "tags.`mowm.stage` = 'train_policy_none'",
                                order_by=["attributes.start_time DESC"], max_results=1)[0]
    assert latest.data.tags["mowm.threads"] == "1"


def test_paraphrases_draw_instructions_of_the_clips_task(stage2: Params, tmp_path) -> None:
    """policy.paraphrases: every draw is a training instruction of the clip's own task, the
    draws vary, and without it a clip keeps its own instruction."""
    import json
    import shutil

    from mowm.encoders.text import load_text_embeddings
    from mowm.paths import clips_split, text_file
    from mowm.policy.data import PolicyClips

    split = tmp_path / "training"  # the tiny clips, their first two tasks made one
    shutil.copytree(clips_split(stage2, "training"), split)
    meta = json.loads((split / "meta.json").read_text())
    tasks = meta["lang"]["task"]
    assert len(set(meta["lang"]["ann"])) > 1
    meta["lang"]["task"] = [tasks[0] if t == tasks[-1] else t for t in tasks]
    (split / "meta.json").write_text(json.dumps(meta))
    text = load_text_embeddings(text_file(stage2))
    args = (split, tmp_path / "no-features", text, ("text_pooled", "robot_obs"))
    plain, mixed = PolicyClips(*args), PolicyClips(*args, paraphrases=True)
    ix = list(range(len(plain)))
    own = plain.__getitems__(ix)["text_pooled"]
    assert torch.equal(plain.__getitems__(ix)["text_pooled"], own)
    anns, tasks = plain.clips.anns, plain.clips.tasks
    lang = plain.clips.index["lang_index"][plain.clips.clips]
    of_task = {t: {a for a, u in zip(anns, tasks, strict=True) if u == t} for t in tasks}
    assert any(len(of_task[tasks[int(i)]]) > 1 for i in lang)
    by_row = {tuple(np.round(text.pooled[i], 6)): s for i, s in enumerate(text.sentences)}
    torch.manual_seed(0)
    changed = 0
    for _ in range(4):
        got = mixed.__getitems__(ix)["text_pooled"].numpy()
        for i, row in enumerate(got):
            s = by_row[tuple(np.round(row, 6))]
            assert s in of_task[tasks[int(lang[i])]]
            changed += s != anns[int(lang[i])]
    assert changed > 0


def test_task_text_condition_trains_and_plans_on_the_tasks_condition(stage2: Params, tmp_path,
                                                                     monkeypatch) -> None:
    """policy.text task: every clip of a task has one condition (its training phrases' mean),
    the saved policy keeps the task phrases, and a rollout's unseen instruction takes the
    condition of its nearest training phrase's task."""
    import dataclasses

    from mowm.encoders.text import load_text_embeddings
    from mowm.eval.policy import POLICIES, load_policies
    from mowm.eval.worker import make_env
    from mowm.paths import clips_split, text_file
    from mowm.policy.data import PolicyClips
    from mowm.policy.instructions import TaskConditions, task_phrases
    from mowm.policy.train import train_policy
    from mowm.sim.language import EVAL_ANNOTATIONS

    monkeypatch.chdir(tmp_path)
    text = load_text_embeddings(text_file(stage2))
    phrases = task_phrases(clips_split(stage2, "training"))
    tc = TaskConditions(text, phrases)
    clips = PolicyClips(clips_split(stage2, "training"), tmp_path / "none", text,
                        ("text_pooled", "robot_obs"), tasks=tc)
    got = clips.batch()["text_pooled"].numpy()
    lang = clips.clips.index["lang_index"][clips.clips.clips]
    tasks = [clips.clips.tasks[int(i)] for i in lang]
    for t in set(tasks):
        mean = text.pooled[text.rows(phrases[t])].astype(np.float64).mean(0)
        for row in got[[i for i, u in enumerate(tasks) if u == t]]:
            np.testing.assert_allclose(row, mean / np.linalg.norm(mean), rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="exclude each other"):
        PolicyClips(clips_split(stage2, "training"), tmp_path / "none", text,
                    ("text_pooled",), tasks=tc, paraphrases=True)

    params = dataclasses.replace(stage2, policy=dataclasses.replace(
        stage2.policy, text="task", out=str(tmp_path / "policy")))
    s = train_policy(params, "none", progress=False, track=False)
    load_policies()
    env = make_env(params, "D", render=True)
    try:
        planner = POLICIES.get("mowm_none")(env, params)
        assert planner.policy.extra["task_phrases"] == phrases
        seen = []
        sample = planner.policy.sample
        monkeypatch.setattr(planner.policy, "sample",
                            lambda batch, **kw: seen.append(batch["text_pooled"]) or
                            sample(batch, **kw))
        phrase = EVAL_ANNOTATIONS["open_drawer"]
        planner.step(env.reset(), phrase)
        np.testing.assert_allclose(seen[0][0].numpy(), tc(phrase))
        assert tc.task(phrase) in phrases
    finally:
        env.close()
    assert (s["out"] / "model.safetensors").is_file()


def test_rollout_settings_come_from_the_params_and_name_the_results(stage2: Params, tmp_path,
                                                                    monkeypatch) -> None:
    """policy.diffusion_steps_sample and policy.execute_steps are read at rollout: a trained
    policy runs with other values, which enter the results' identity (so no resumed chain mixes
    settings); an executed length beyond the chunk is refused with the key named."""
    import dataclasses

    from mowm.eval.policy import POLICIES, factory_identity, load_policies
    from mowm.eval.worker import make_env
    from mowm.policy.train import train_policy
    from mowm.sim.language import EVAL_ANNOTATIONS

    monkeypatch.chdir(tmp_path)
    trained = dataclasses.replace(stage2, policy=dataclasses.replace(
        stage2.policy, out=str(tmp_path / "policy")))
    train_policy(trained, "none", progress=False, track=False)
    load_policies()
    factory = POLICIES.get("mowm_none")
    same = factory_identity(factory, trained)
    other = dataclasses.replace(trained, policy=dataclasses.replace(
        trained.policy, diffusion_steps_sample=3, execute_steps=2))
    assert factory_identity(factory, other) == (
        same + "+execute_steps=2+diffusion_steps_sample=3")
    env = make_env(other, "D", render=True)
    try:
        planner = factory(env, other)
        steps = []
        sample = planner.policy.sample
        monkeypatch.setattr(planner.policy, "sample",
                            lambda batch, **kw: steps.append(kw["steps"]) or sample(batch, **kw))
        obs = env.reset()
        for _ in range(3):  # 2 executed actions per chunk: the third step plans again
            obs, _, _, _ = env.step(planner.step(obs, EVAL_ANNOTATIONS["open_drawer"]))
        assert steps == [3, 3]
    finally:
        env.close()
    chunk = planner.policy.chunk
    long = dataclasses.replace(trained, policy=dataclasses.replace(
        trained.policy, execute_steps=chunk + 1))
    with pytest.raises(ValueError, match=rf"policy.execute_steps: {chunk + 1} exceeds"):
        factory_identity(factory, long)


def test_batched_rollouts_plan_each_chain_as_alone_and_resume_by_block(stage2: Params,
                                                                        tmp_path,
                                                                        monkeypatch) -> None:
    """eval.batch: the planner samples several envs' chunks in one call, each with its own
    noise (close to planning each alone: only the batch's rounding differs); evaluations in
    blocks give the same chains with one or two workers, and a block with a chain missing runs
    again whole and appends only that chain, equal to the uninterrupted run's."""
    import dataclasses
    import json

    from mowm.eval.policy import POLICIES, load_policies
    from mowm.eval.results import read_jsonl
    from mowm.eval.rollout import evaluate
    from mowm.eval.worker import make_env
    from mowm.policy.train import train_policy
    from mowm.sim.language import EVAL_ANNOTATIONS

    monkeypatch.chdir(tmp_path)
    params = dataclasses.replace(stage2, policy=dataclasses.replace(
        stage2.policy, out=str(tmp_path / "policy")))
    train_policy(params, "none", progress=False, track=False)
    load_policies()
    envs = [make_env(params, "D", render=True) for _ in range(2)]
    try:
        planner = POLICIES.get("mowm_none")(envs[0], params)
        views = [planner, planner.view(envs[1])]
        assert views[1].policy is planner.policy and views[1].env is envs[1]
        obs = [envs[0].reset(), envs[1].reset(robot_obs=None, scene_obs=None)]
        obs[1], _, _, _ = envs[1].step(np.array([0.5, 0, 0, 0, 0, 0, 1.0]))
        phrases = [EVAL_ANNOTATIONS["open_drawer"], EVAL_ANNOTATIONS["turn_on_led"]]
        both = planner.plan_many(views, obs, phrases)
        alone = [v.plan(o, p) for v, o, p in zip(views, obs, phrases, strict=True)]
        assert not np.allclose(alone[0], alone[1])
        for b, a in zip(both, alone, strict=True):
            np.testing.assert_allclose(b[:, :6], a[:, :6], atol=0.05)
            np.testing.assert_array_equal(b[:, 6], a[:, 6])
    finally:
        for env in envs:
            env.close()

    batched = dataclasses.replace(params, eval=dataclasses.replace(
        params.eval, batch=2, chain_length=2, ep_len=20, videos=0))
    kw = {"num_sequences": 3, "sequences_dir": tmp_path / "seqs", "progress": False}
    evaluate(batched, "mowm_none", scene="D", workers=1, out=tmp_path / "one", **kw)
    evaluate(batched, "mowm_none", scene="D", workers=2, out=tmp_path / "two", **kw)

    def chains(name: str) -> dict[int, tuple]:
        recs = read_jsonl(tmp_path / name / "results.jsonl")[0][1:]
        return {r["index"]: (r["tasks"], r["successes"], r["steps"]) for r in recs}

    assert chains("one") == chains("two") and sorted(chains("one")) == [0, 1, 2]
    lines = (tmp_path / "one" / "results.jsonl").read_text().splitlines()
    kept = [x for x in lines if json.loads(x).get("index") != 1]  # as if killed before it
    (tmp_path / "one" / "results.jsonl").write_text("\n".join(kept) + "\n")
    s = evaluate(batched, "mowm_none", scene="D", workers=1, out=tmp_path / "one", **kw)
    assert s["resumed"] == 2 and chains("one") == chains("two")
