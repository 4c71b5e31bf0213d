"""The module against the `lrft` command line (the C++ library driven through its own CLI) on the
same inputs: encode, decode, score and grpo must give the same numbers."""

import json
import os
import subprocess

import numpy as np
import pytest

import lrft
from conftest import D, H, smooth_chunks


@pytest.fixture(scope="module")
def cli():
    path = os.environ.get("LRFT_CLI")
    assert path and os.path.isfile(path), "LRFT_CLI must name the lrft command line"
    return path


def run(cli, args, lines):
    text = "".join(json.dumps(x) + "\n" for x in lines)
    result = subprocess.run([cli, *args], input=text, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    return [json.loads(line) for line in result.stdout.splitlines() if line.strip()]


def test_encode_and_decode_equal_the_cli(cli, tokenizer, tokenizer_dir):
    data = smooth_chunks(20, seed=21)
    replies = run(cli, ["encode", "--tokenizer", str(tokenizer_dir)], [{"actions": c.tolist()} for c in data])
    ids = tokenizer.encode_batch(data)
    assert [r["ids"] for r in replies] == ids
    inputs = ids + [ids[0] + ids[1], []]
    replies = run(cli, ["decode", "--tokenizer", str(tokenizer_dir), "--horizon", str(H), "--dim", str(D)],
                  [{"ids": x} for x in inputs])
    chunks, valid = tokenizer.decode_batch(inputs)
    assert [r["valid"] for r in replies] == valid.tolist()
    for r, c, v in zip(replies, chunks, valid):
        if v:
            np.testing.assert_array_equal(np.array(r["actions"]), c)


def test_score_equals_the_cli(cli, tokenizer, tokenizer_dir, tmp_path):
    data = smooth_chunks(6, seed=22)
    targets = tokenizer.encode_batch(data[:3])
    preds = [targets[0], tokenizer.encode(data[4]), targets[2][:-1] or [0]]
    config = tmp_path / "reward.json"
    config.write_text(json.dumps({"omega": 0.6, "alpha": 3.0, "gripper_threshold": 0.1}))
    lines = [{"pred": p, "target": t, "horizon": H, "dim": D} for p, t in zip(preds, targets)]
    lines += [{"pred": p, "target_actions": c.tolist()} for p, c in zip(preds, data[:3])]
    replies = run(cli, ["score", "--tokenizer", str(tokenizer_dir), "--config", str(config)], lines)
    reward = lrft.ProcessReward(tokenizer, lrft.ProcessRewardOptions.load(config))
    by_ids = reward.score_batch(targets, preds)
    by_actions = reward.score_batch(data[:3], preds)
    for i, r in enumerate(replies):
        out, k = (by_ids, i) if i < 3 else (by_actions, i - 3)
        assert r["valid"] == bool(out["valid"][k]) and r["error"] == out["error"][k]
        for cli_key, key in (("reward", "total"), ("fcr", "fcr"), ("qacr", "qacr"), ("ctar", "ctar")):
            assert r[cli_key] == pytest.approx(out[key][k], rel=0, abs=1e-15)


def test_grpo_equals_the_cli(cli, tmp_path):
    rng = np.random.default_rng(23)
    n, t = 8, 6
    rewards = rng.uniform(0, 1.1, size=n)
    group = np.repeat(np.arange(2), 4)
    logp = -rng.uniform(0.1, 2.0, size=(n, t))
    old = logp + 0.2 * rng.standard_normal((n, t))
    ref = logp + 0.1 * rng.standard_normal((n, t))
    mask = (np.arange(t)[None, :] < rng.integers(1, t + 1, size=n)[:, None]).astype(np.float64)
    config = tmp_path / "grpo.json"
    config.write_text(json.dumps({"loss_type": "bnpo", "kl": "low_var_kl", "kl_coef": 0.05, "adv_eps": 1e-6}))
    batch = {"rewards": rewards.tolist(), "group": group.tolist(), "logp": logp.tolist(), "old_logp": old.tolist(),
             "ref_logp": ref.tolist(), "mask": mask.tolist()}
    (reply,) = run(cli, ["grpo", "--config", str(config)], [batch])
    options = lrft.GrpoOptions.load(config)
    adv = lrft.group_advantages(rewards, group_ids=group, options=options)
    np.testing.assert_allclose(reply["advantages"], adv, rtol=0, atol=1e-15)
    out = lrft.grpo_loss(logp, old, mask, adv, ref, options=options)
    for key in ("loss", "policy_loss", "kl", "clip_fraction", "tokens"):
        assert reply[key] == pytest.approx(out[key], rel=1e-15, abs=1e-15)
    np.testing.assert_allclose(np.array(reply["grad_logp"]), out["grad"], rtol=0, atol=1e-15)
