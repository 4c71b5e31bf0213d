"""lrft.ProcessReward, the format check and the TRL / verl reward functions, against a numpy
implementation of the LifeLong-RFT reward (QACR, CTAR, FCR) on chunks decoded by lrft (whose
decoding test_tokenizer.py checks against scipy), called as TRL and verl call them."""

import json
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

import lrft
from conftest import D, H, smooth_chunks

NORA = 151665  # NORA's <robot_action_0>


def np_reward(tokenizer, target_ids, ids, target_chunk=None, alpha=5.0, beta=0.8, omega=0.7, lam=0.1, thr=0.0):
    """The process reward of action ids against target ids, from the formulas of docs/rewards.md."""
    try:
        pred = tokenizer.decode(ids)
    except lrft.DecodeError:
        return dict(total=0.0, fcr=0.0, qacr=0.0, ctar=0.0, valid=False)
    target = tokenizer.decode(target_ids) if target_chunk is None else target_chunk
    qacr = sum(a == b for a, b in zip(ids, target_ids)) / max(len(ids), len(target_ids))
    d = np.abs(pred[:, :-1] - target[:, :-1]).mean(axis=1)
    g = (pred[:, -1] > thr) == (target[:, -1] > thr)
    ctar = float(np.mean(beta * np.exp(-alpha * d) + (1 - beta) * g))
    return dict(total=omega * qacr + (1 - omega) * ctar + lam, fcr=1.0, qacr=qacr, ctar=ctar, valid=True)


def text_of(ids):
    return "".join(f"<robot_action_{k}>" for k in ids)


@pytest.fixture(scope="module")
def group(tokenizer):
    """Two prompts' targets and four completions each (action ids): identical, another chunk,
    one token changed, and an invalid one."""
    data = smooth_chunks(8, seed=11)
    targets = [tokenizer.encode(data[0]), tokenizer.encode(data[1])]
    completions = []
    for b, target in enumerate(targets):
        other = tokenizer.encode(data[2 + b])
        changed = list(target)
        changed[len(changed) // 2] = (changed[len(changed) // 2] + 1) % tokenizer.vocab_size
        completions += [list(target), other, changed, target + target]
    return targets, completions, data


def assert_scores(out, expected):
    for key in ("total", "fcr", "qacr", "ctar"):
        np.testing.assert_allclose(out[key], [e[key] for e in expected], rtol=0, atol=1e-12, err_msg=key)
    assert out["valid"].tolist() == [e["valid"] for e in expected]


def expected_group(tokenizer, targets, completions, **kw):
    g = len(completions) // len(targets)
    return [np_reward(tokenizer, targets[i // g], c, **kw) for i, c in enumerate(completions)]


def test_score_batch_equals_numpy(tokenizer, group):
    targets, completions, _ = group
    reward = lrft.ProcessReward(tokenizer)
    out = reward.score_batch(targets, completions, threads=2)
    assert set(out) == {"total", "fcr", "qacr", "ctar", "valid", "error"}
    assert out["total"].dtype == np.float64 and out["valid"].dtype == np.bool_
    assert_scores(out, expected_group(tokenizer, targets, completions))
    assert out["total"][0] == pytest.approx(1.1) and out["error"][0] is None
    assert out["total"][3] == 0.0 and out["error"][3] == "wrong_count"
    single = reward.score(targets[0], completions[2])
    assert single["total"] == pytest.approx(out["total"][2], abs=1e-15)


def test_options_change_the_terms(tokenizer, group):
    targets, completions, _ = group
    reward = lrft.ProcessReward(tokenizer, alpha=2.0, beta=0.5, omega=0.4, lambda_=0.3, gripper_threshold=0.2)
    expected = expected_group(tokenizer, targets, completions, alpha=2.0, beta=0.5, omega=0.4, lam=0.3, thr=0.2)
    assert_scores(reward.score_batch(targets, completions), expected)
    options = lrft.ProcessRewardOptions(**{"lambda": 0.3, "omega": 0.4})
    assert options.lambda_ == 0.3 and options.omega == 0.4 and options.to_dict()["lambda"] == 0.3
    assert options.replace(alpha=1.0).alpha == 1.0 and options.alpha == 5.0


def test_lm_ids_text_and_eos_give_the_same_scores(tokenizer, group):
    targets, completions, _ = group
    plain = lrft.ProcessReward(tokenizer).score_batch(targets, completions)
    nora = lrft.ProcessReward(tokenizer, lm_map=lrft.LmMap.offset(NORA), eos_id=7)
    lm_ids = [[NORA + k for k in c] for c in completions]
    assert_same = lambda a: [np.testing.assert_array_equal(a[k], plain[k]) for k in ("total", "fcr", "qacr", "ctar")]
    assert_same(nora.score_batch(targets, lm_ids))
    assert_same(nora.score_batch(targets, [c + [7, 1, 2, 3] for c in lm_ids]))  # eos ends the completion
    assert_same(nora.score_batch(targets, [text_of(c) for c in completions]))
    assert_same(nora.score_batch(targets, [" " + text_of(c) + "\n" for c in completions]))
    # Other text between action tokens fails the format check, unless strict_text is off.
    junk = [text_of(c[:1]) + " and " + text_of(c[1:]) for c in completions]
    assert not nora.score_batch(targets, junk)["valid"].any()
    assert_same(nora.score_batch(targets, junk, strict_text=False))
    # A k above the id range fails the format check in both modes, however many digits it has.
    for big in ("<robot_action_9999999999>", "<robot_action_99999999999>"):
        over = [text_of(c) + big for c in completions]
        assert not nora.score_batch(targets, over, strict_text=False)["valid"].any()
    # An LM id outside the action range.
    out = nora.score_batch(targets[:1], [[5] + lm_ids[0]])
    assert out["error"] == ["id_out_of_range"] and out["total"][0] == 0.0


def test_targets_as_actions(tokenizer, group):
    targets, completions, data = group
    reward = lrft.ProcessReward(tokenizer)
    # By default CTAR compares with the target actions themselves (as `lrft score` does).
    raw = reward.score_batch(data[:2], completions)  # an N x H x D array, encoded by lrft
    expected = [np_reward(tokenizer, targets[i // 4], c, target_chunk=data[i // 4]) for i, c in enumerate(completions)]
    assert_scores(raw, expected)
    assert 1.0 < raw["total"][0] < 1.1  # the identical completion: QACR 1, CTAR below 1 by quantization
    nested = reward.score_batch([data[0].tolist(), data[1].tolist()], completions)
    np.testing.assert_array_equal(nested["total"], raw["total"])
    # ctar_against="decoded": against the decoded encoding of the actions, as for id targets.
    as_ids = reward.score_batch(targets, completions)
    decoded = reward.score_batch(data[:2], completions, ctar_against="decoded")
    np.testing.assert_array_equal(decoded["total"], as_ids["total"])


def test_format_check_maps_lm_ids(tokenizer, group):
    targets, completions, _ = group
    ids = completions[1]
    nora = lrft.LmMap.offset(NORA)
    assert lrft.format_check(tokenizer, [NORA + k for k in ids], lm_map=nora)
    assert lrft.format_check(tokenizer, text_of(ids), lm_map=nora)
    assert lrft.format_check(tokenizer, ids).ok
    assert lrft.format_check(tokenizer, [NORA + k for k in ids] + [99], lm_map=nora, eos_id=99)
    assert lrft.format_check(tokenizer, [NORA + k for k in ids], lm_map=nora).code is None
    assert lrft.format_check(tokenizer, [1] + ids, lm_map=nora).code == "id_out_of_range"
    assert lrft.format_check(tokenizer, [], lm_map=nora).code == "empty_input"
    assert lrft.format_check(tokenizer, ids + ids).code == "wrong_count"
    assert lrft.format_check(tokenizer, "<robot_action_1> hello").code == "id_out_of_range"
    pi0 = lrft.LmMap.from_end(257152)
    assert lrft.format_check(tokenizer, [pi0.to_lm(k) for k in ids], lm_map=pi0)
    assert pi0.to_action(pi0.to_lm(5), tokenizer.vocab_size) == 5 and pi0.to_action(3, 10) is None
    valid, errors = lrft.format_check_batch(tokenizer, completions, threads=2)
    assert valid.tolist() == [True, True, True, False] * 2
    assert errors == [None, None, None, "wrong_count"] * 2


def test_trl_reward_function(tokenizer, group):
    targets, completions, data = group
    expected = lrft.ProcessReward(tokenizer).score_batch(targets, completions)["total"].tolist()
    fn = lrft.TrlReward(tokenizer, lm_map=lrft.LmMap.offset(NORA))
    assert fn.__name__ == "lrft_process_reward" and type(fn).__name__ == "TrlReward"
    target_column = [targets[i // 4] for i in range(8)]  # TRL repeats each row's columns per completion
    prompts = ["pick up the cup"] * 8
    texts = [text_of(c) for c in completions]
    lm_ids = [[NORA + k for k in c] for c in completions]
    got = fn(prompts=prompts, completions=texts, completion_ids=lm_ids, target_ids=target_column, trainer_state=None)
    assert isinstance(got, list) and all(isinstance(x, float) for x in got)
    assert got == pytest.approx(expected, abs=1e-15)
    assert fn(texts, target_ids=target_column) == got  # (completions, **kwargs)
    conversational = [[{"role": "assistant", "content": t}] for t in texts]
    assert fn(completions=conversational, target_ids=target_column) == got
    by_ids = lrft.TrlReward(tokenizer, lm_map=lrft.LmMap.offset(NORA), use_completion_ids=True)
    assert by_ids(completions=["ignored"] * 8, completion_ids=lm_ids, target_ids=target_column) == got
    np.testing.assert_array_equal(fn.last["total"], got)
    fcr = lrft.TrlReward(tokenizer, component="fcr", lm_map=lrft.LmMap.offset(NORA))
    assert fcr.__name__ == "lrft_fcr"
    assert fcr(completions=texts, target_ids=target_column) == [1.0, 1.0, 1.0, 0.0] * 2
    actions = [data[i // 4].tolist() for i in range(8)]  # a dataset column of H x D lists
    by_actions = [np_reward(tokenizer, targets[i // 4], c, target_chunk=data[i // 4])["total"]
                  for i, c in enumerate(completions)]
    assert fn(completions=texts, target_actions=actions) == pytest.approx(by_actions, abs=1e-12)
    named = lrft.TrlReward(tokenizer, target_column="demo", name="fast_reward", lm_map=lrft.LmMap.offset(NORA))
    assert named.__name__ == "fast_reward"
    assert named(completions=texts, demo=[text_of(t) for t in target_column]) == got
    assert fn(completions=[], target_ids=[]) == []
    with pytest.raises(TypeError, match="target"):
        fn(completions=texts)
    with pytest.raises(ValueError, match="8 completions"):
        fn(completions=texts, target_ids=target_column[:4])
    with pytest.raises(TypeError, match="completion_ids"):
        by_ids(completions=texts, target_ids=target_column)
    with pytest.raises(TypeError):
        fn(completions=None, target_ids=target_column)
    with pytest.raises(AttributeError):
        fn.no_such_attribute


def test_trl_reward_from_many_threads(tokenizer, group):
    targets, completions, _ = group
    fn = lrft.TrlReward(tokenizer, threads=2)
    column = [targets[i // 4] for i in range(8)]
    first = fn(completions=completions, target_ids=column)
    with ThreadPoolExecutor(4) as pool:
        results = list(pool.map(lambda _: fn(completions=completions, target_ids=column), range(8)))
    assert all(r == first for r in results)


def test_verl_custom_reward_function(tokenizer, group):
    targets, completions, data = group
    plain = lrft.ProcessReward(tokenizer).score_batch(targets, completions)["total"].tolist()
    reward = lrft.VerlReward(tokenizer, lm_map=lrft.LmMap.offset(NORA))
    compute_score = reward.compute_score
    truths = [targets[i // 4] for i in range(8)]
    texts = [text_of(c) for c in completions]
    for i in range(8):
        score = compute_score("libero_spatial", texts[i], truths[i], extra_info={"index": i})
        assert isinstance(score, float) and score == pytest.approx(plain[i], abs=1e-15)
        assert reward("libero_spatial", texts[i], truths[i]) == score
        assert compute_score(data_source="x", solution_str=[NORA + k for k in completions[i]],
                             ground_truth=np.array(truths[i], dtype=np.int64)) == score
        assert compute_score("x", texts[i], text_of(truths[i])) == score
    batch = reward.compute_score_batch(data_sources=np.array(["x"] * 8, dtype=object), solution_strs=texts,
                                       ground_truths=truths, extra_infos=[None] * 8)
    assert batch == pytest.approx(plain, abs=1e-15)
    # Ground truths as actions, the way parquet hands nested lists back: object arrays of rows.
    parquet_like = [np.array([np.array(row) for row in data[i // 4]], dtype=object) for i in range(8)]
    by_actions = [np_reward(tokenizer, targets[i // 4], c, target_chunk=data[i // 4])["total"]
                  for i, c in enumerate(completions)]
    assert reward.compute_score_batch(None, texts, parquet_like) == pytest.approx(by_actions, abs=1e-12)
    detailed = lrft.VerlReward(tokenizer, lm_map=lrft.LmMap.offset(NORA), return_dict=True)
    d = detailed.compute_score("x", texts[3], truths[3])
    assert d == {"score": 0.0, "fcr": 0.0, "qacr": 0.0, "ctar": 0.0, "valid": False}
    assert detailed.compute_score_batch(["x"] * 8, texts, truths)[0]["score"] == pytest.approx(1.1)
    with pytest.raises(ValueError, match="ground_truths"):
        reward.compute_score_batch(["x"] * 8, texts, truths[:3])
    with pytest.raises(ValueError, match="data_sources"):
        reward.compute_score_batch(["x"] * 3, texts, truths)
    with pytest.raises(TypeError):
        compute_score("x", None, truths[0])
    with pytest.raises(TypeError):
        compute_score("x", texts[0], None)


def test_options_files(tmp_path):
    path = tmp_path / "reward.json"
    path.write_text(json.dumps({"omega": 0.5, "lm_map": {"offset": NORA}, "gripper_threshold": 0.5}))
    o = lrft.ProcessRewardOptions.load(path)
    assert o.omega == 0.5 and o.lm_map.kind == "offset" and o.lm_map.to_lm(3) == NORA + 3 and o.gripper_threshold == 0.5
    assert o.lm_map.to_dict() == {"offset": NORA}
    path.write_text(json.dumps({"beta": "high"}))
    with pytest.raises(lrft.FileError) as error:
        lrft.ProcessRewardOptions.load(path)
    assert error.value.field == "beta" and error.value.file == str(path)


def test_bad_input_raises(tokenizer, group):
    targets, completions, _ = group
    reward = lrft.ProcessReward(tokenizer)
    with pytest.raises(TypeError, match="FastTokenizer"):
        lrft.ProcessReward(None)
    with pytest.raises(TypeError, match="FastTokenizer"):
        lrft.TrlReward("tokenizer")
    with pytest.raises(ValueError, match="beta"):
        lrft.ProcessReward(tokenizer, beta=2.0)
    with pytest.raises(ValueError, match="alpah"):
        lrft.ProcessRewardOptions(alpah=1.0)
    with pytest.raises(ValueError, match="pose_dims"):
        lrft.ProcessReward(tokenizer, pose_dims=[0, 9]).score_batch(targets, completions)
    with pytest.raises(ValueError, match="equal groups"):
        reward.score_batch(targets, completions[:7])
    with pytest.raises(ValueError, match="empty"):
        reward.score_batch([], [])
    with pytest.raises(TypeError, match="None"):
        reward.score_batch(targets, None)
    with pytest.raises(TypeError, match="None"):
        reward.score_batch(None, completions)
    with pytest.raises(TypeError, match="completions\\[1\\]"):
        reward.score_batch(targets, [completions[0], 3.5])
    with pytest.raises(TypeError, match="flat list of floats"):
        reward.score_batch([[0.1, 0.2]], completions)
    with pytest.raises(ValueError, match="does not decode"):
        reward.score_batch([targets[0] + targets[0]], completions[:4])
    longer = smooth_chunks(1, h=H + 1)
    assert reward.score_batch(longer, completions[:4])["error"] == ["wrong_count"] * 4
    with pytest.raises(ValueError, match="shape"):
        reward.score_batch(longer, completions[:4], shape=(H, D))
    with pytest.raises(ValueError, match="not finite"):
        reward.score_batch([np.full((H, D), np.nan)], completions[:4])
    with pytest.raises(ValueError, match="component"):
        lrft.TrlReward(tokenizer, component="everything")
    with pytest.raises(ValueError, match="ctar_against"):
        lrft.VerlReward(tokenizer, ctar_against="both")
    with pytest.raises(TypeError, match="eos_id"):
        lrft.format_check(tokenizer, completions[0], eos_id="eos")
    with pytest.raises(TypeError):
        lrft.format_check(tokenizer, None)
