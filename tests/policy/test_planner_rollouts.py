"""The planner in rollouts: the sampler's settings read from the params at rollout, and batched
(lockstep) rollouts that plan several envs' chunks in one call (mowm/policy/planner.py,
mowm/eval/lockstep.py), on the tiny frozen world models of the ``stage2`` fixture."""

from __future__ import annotations

import numpy as np
import pytest

from mowm.config import Params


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
