"""Stage 2 end to end on tiny frozen world models: the feature cache agrees with the features a
rollout computes, a variant trains on it, and the planner drives the real play table."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from mowm.config import Params
from tests.conftest import ROOT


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


def test_bench_train_collates_real_policy_clips(stage2: Params) -> None:
    """``mowm bench train``'s data figure reads the profile's clips through the policy
    trainer's own collate (PolicyClips stacks a batch in ``__getitems__``)."""
    from mowm.bench.train import policy_step

    st = policy_step(stage2, "none")
    assert st.loader is not None
    batch = st.loader()
    assert batch["frame"].shape == (stage2.policy.batch_size, 3, stage2.clips.image_size,
                                    stage2.clips.image_size)
    assert set(batch) >= set(st.model.needs())
