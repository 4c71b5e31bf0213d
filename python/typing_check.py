"""Code a user writes against lrft, checked with `mypy --strict` against the installed stubs
(scripts/test-python-install); it is not run."""

import numpy as np
import numpy.typing as npt

import lrft


def score(directory: str, chunk: npt.NDArray[np.float64]) -> float:
    tok = lrft.FastTokenizer.load(directory)
    ids: list[int] = tok.encode(chunk)
    reward = lrft.ProcessReward(tok, lm_map=lrft.LmMap.offset(151665), eos_id=151645)
    out = reward.score_batch([ids], [[151665 + k for k in ids] + [151645]])
    fn = lrft.TrlReward(tok, use_completion_ids=True, log_terms=True)
    rewards = fn(completions=[""], completion_ids=[[151665 + k for k in ids]], target_ids=[ids])
    adv = lrft.group_advantages(np.asarray([0.5, 1.0]), group_ids=["a", "a"], adv_eps=1e-6)
    loss = lrft.grpo_loss(np.zeros((2, 3)), np.zeros((2, 3)), np.ones((2, 3)), adv, kl_coef=0.0,
                          importance="sequence", clip_ratio_c=3.0)
    first = rewards[0]
    return float(out["total"][0]) + float(loss["loss"]) + (first if first is not None else 0.0)


def fast_processor(directory: str, chunks: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    proc = lrft.FastProcessor.from_pretrained(directory, trust_remote_code=True)
    tokens: list[list[int]] = proc(chunks)
    strict = lrft.FastProcessor.fit(chunks, scale=10.0, vocab_size=256, mode="strict", on_error="raise")
    strict.save_pretrained(directory)
    constraint = lrft.FastLogitsProcessor(strict.tokenizer, time_horizon=8, action_dim=4)
    scores = constraint(np.zeros((1, 3), dtype=np.int64), np.zeros((1, 300), dtype=np.float32))
    allowed = constraint.allowed([]).sum() + scores.shape[0]
    return proc.decode(tokens, time_horizon=8, action_dim=4, on_error="zeros") + float(allowed)
