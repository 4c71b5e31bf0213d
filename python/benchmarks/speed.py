"""Times the module's batch calls (best of 5) for docs/python.md's "Speed" table.

    PYTHONPATH=<build>/python python3 python/benchmarks/speed.py
"""

import time

import numpy as np

import lrft


def smooth_chunks(n, h, d, seed):
    """n smooth chunks in [-1, 1] (a few sinusoids per dimension plus small noise)."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, h)[None, :, None]
    x = rng.uniform(0.2, 0.8, (n, 1, d)) * np.sin(2 * np.pi * rng.uniform(0.2, 1.5, (n, 1, d)) * t
                                                  + rng.uniform(0, 2 * np.pi, (n, 1, d)))
    return np.clip(x + 0.02 * rng.standard_normal((n, h, d)), -1.0, 1.0)


def best(f, repeats=5):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        f()
        times.append(time.perf_counter() - start)
    return min(times)


def main():
    data = smooth_chunks(2000, 10, 7, seed=1)
    start = time.perf_counter()
    tok = lrft.FastTokenizer.fit(data, vocab_size=1024)
    print(f"FastTokenizer.fit, 2000 x 10 x 7, vocab 1024: {time.perf_counter() - start:.3f} s")
    test = smooth_chunks(1024, 10, 7, seed=2)
    ids = tok.encode_batch(test)
    reward = lrft.ProcessReward(tok)
    targets = ids[:128]
    completions = [ids[(i * 7) % 1024] for i in range(1024)]
    texts = ["".join(f"<robot_action_{k}>" for k in c) for c in completions]
    column = [targets[i // 8] for i in range(1024)]
    # One call at a time against the library's own time per chunk (a one-thread batch call,
    # whose conversions are per batch): the difference is what a call costs.
    n_calls = 2000
    one_encode = best(lambda: [tok.encode(c) for c in test[:n_calls // 2]] and
                      [tok.encode(c) for c in test[:n_calls // 2]]) / n_calls
    one_decode = best(lambda: [tok.decode(v) for v in ids[:n_calls // 2]] and
                      [tok.decode(v) for v in ids[:n_calls // 2]]) / n_calls
    batch_encode = best(lambda: tok.encode_batch(test, threads=1)) / len(test)
    batch_decode = best(lambda: tok.decode_batch(ids, threads=1)) / len(ids)
    print(f"encode, one call: {one_encode * 1e6:.2f} us (one-thread batch: {batch_encode * 1e6:.2f} us per chunk)")
    print(f"decode, one call: {one_decode * 1e6:.2f} us (one-thread batch: {batch_decode * 1e6:.2f} us per chunk)")
    for threads in (1, 0):
        print(f"threads={threads}")
        print(f"  encode_batch, 1024 chunks: {best(lambda: tok.encode_batch(test, threads=threads)) * 1e3:.2f} ms")
        print(f"  decode_batch, 1024 id lists: {best(lambda: tok.decode_batch(ids, threads=threads)) * 1e3:.2f} ms")
        print(f"  score_batch, 128 x 8: {best(lambda: reward.score_batch(targets, completions, threads=threads)) * 1e3:.2f} ms")
        fn = lrft.TrlReward(tok, lm_map=lrft.LmMap.offset(151665), threads=threads)
        print(f"  TrlReward, 1024 text completions: {best(lambda: fn(completions=texts, target_ids=column)) * 1e3:.2f} ms")
    verl = lrft.VerlReward(tok)
    print(f"VerlReward.compute_score, one sample: {best(lambda: verl.compute_score('x', texts[0], column[0]), 50) * 1e6:.1f} us")
    rng = np.random.default_rng(0)
    logp = -rng.uniform(0.1, 3.0, (64, 256))
    old = logp + 0.1 * rng.standard_normal(logp.shape)
    ref = logp + 0.1 * rng.standard_normal(logp.shape)
    mask = np.ones_like(logp)
    adv = rng.standard_normal(64)
    print(f"grpo_loss with gradient, 64 x 256: {best(lambda: lrft.grpo_loss(logp, old, mask, adv, ref)) * 1e6:.1f} us")


if __name__ == "__main__":
    main()
