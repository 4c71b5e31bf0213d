"""GRPO in PyTorch with lrft (examples/python/grpo_torch.py).

- lrft's d loss / d logp equals torch autograd of the same loss written in torch, for each loss
  type, KL estimator and importance level the example can use;
- two processes (gloo, launched with torch.distributed.run on localhost) reach the parameters
  one process reaches with the same global batch, to floating-point tolerance;
- the example's flags and its refusal to split a group across ranks.

PyTorch is required (scripts/setup-deps installs Debian's python3-torch): without it every test
here fails on the import, rather than being skipped and counted as passing.
"""

import importlib.util
import os
import pathlib
import socket
import subprocess
import sys

import numpy as np
import pytest

import lrft

import torch

EXAMPLE = pathlib.Path(__file__).resolve().parents[2] / "examples" / "python" / "grpo_torch.py"


def load_example():
    spec = importlib.util.spec_from_file_location("grpo_torch_example", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# --- the gradient against torch autograd -----------------------------------------------------------


def torch_loss(logp, old, ref, mask, adv, *, loss_type, kl, kl_coef, importance, clip_low=0.2, clip_high=0.2,
               num_items=None):
    """The GRPO loss of docs/grpo.md written in torch, differentiable in logp."""
    lengths = mask.sum(dim=1, keepdim=True)
    if importance == "token":
        x = logp - old
    else:
        x = ((logp - old) * mask).sum(dim=1, keepdim=True)
        if importance == "sequence_mean":
            x = x / lengths.clamp(min=1)
        x = x.expand_as(logp)
    ratio = torch.exp(x)
    a = adv[:, None]
    pg = -torch.minimum(ratio * a, ratio.clamp(1 - clip_low, 1 + clip_high) * a)
    d = ref - logp
    if kl == "k1":
        estimate = logp - ref
    elif kl == "k2":
        estimate = 0.5 * (logp - ref) ** 2
    elif kl == "k3":
        estimate = torch.exp(d) - d - 1
    else:  # low_var_kl, inside its clamps for these inputs
        estimate = torch.exp(d) - d - 1
    per_token = (pg + kl_coef * estimate) * mask
    n, t = logp.shape
    if loss_type == "grpo":
        return (per_token.sum(dim=1) / lengths.squeeze(1).clamp(min=1)).mean()
    if loss_type == "bnpo":
        return per_token.sum() / mask.sum().clamp(min=1)
    if loss_type == "dr_grpo":
        return per_token.sum() / (n * t)
    return per_token.sum() / num_items  # dapo


def random_batch(seed, n=12, t=9):
    rng = np.random.default_rng(seed)
    logp = np.log(rng.uniform(0.05, 0.95, size=(n, t)))
    old = logp + rng.normal(0.0, 0.25, size=(n, t))  # ratios on both sides of the clip
    ref = logp + rng.normal(0.0, 0.3, size=(n, t))
    lengths = rng.integers(1, t + 1, size=n)
    mask = (np.arange(t)[None, :] < lengths[:, None]).astype(np.float64)
    adv = rng.normal(0.0, 1.0, size=n)
    return logp, old, ref, mask, adv


@pytest.mark.parametrize("loss_type", ["grpo", "bnpo", "dr_grpo", "dapo"])
@pytest.mark.parametrize("kl", ["k1", "k2", "k3"])
@pytest.mark.parametrize("importance", ["token", "sequence_sum", "sequence_mean"])
def test_lrft_gradient_equals_torch_autograd(loss_type, kl, importance):
    logp, old, ref, mask, adv = random_batch(hash((loss_type, kl, importance)) % 1000)
    kl_coef = 0.05
    num_items = 37.0 if loss_type == "dapo" else None
    out = lrft.grpo_loss(logp, old, mask, adv, ref, loss_type=loss_type, kl=kl, kl_coef=kl_coef,
                         importance=importance, num_items_in_batch=num_items)
    x = torch.tensor(logp, requires_grad=True)
    loss = torch_loss(x, torch.tensor(old), torch.tensor(ref), torch.tensor(mask), torch.tensor(adv),
                      loss_type=loss_type, kl=kl, kl_coef=kl_coef, importance=importance, num_items=num_items)
    loss.backward()
    assert out["loss"] == pytest.approx(loss.item(), rel=1e-12, abs=1e-14)
    np.testing.assert_allclose(out["grad"], x.grad.numpy(), rtol=1e-10, atol=1e-13)
    if importance == "token":
        assert 0.0 < out["clip_fraction"] < 1.0  # the clip binds for some tokens, not all


def test_gradient_as_the_example_feeds_it_to_backward():
    """logp.backward(gradient=lrft's grad) gives the parameters the gradient of the torch loss."""
    example = load_example()
    torch.manual_seed(3)
    policy = example.TokenPolicy(prompts=3, vocab=11, hidden=8).double()
    prompts = torch.tensor([0, 0, 2, 2])
    tokens = torch.randint(0, 12, (4, 6))
    mask = torch.tensor([[1.0] * 6, [1.0] * 3 + [0.0] * 3, [1.0] * 5 + [0.0], [1.0] + [0.0] * 5], dtype=torch.float64)
    adv = np.array([0.5, -0.5, 1.0, -1.0])
    with torch.no_grad():
        old = policy.token_logp(prompts, tokens, 1.0) + 0.1 * torch.randn(4, 6, dtype=torch.float64)
        ref = old - 0.05
    logp = policy.token_logp(prompts, tokens, 1.0)
    out = lrft.grpo_loss(logp.detach().numpy(), old.numpy(), mask.numpy(), adv, ref.numpy(), loss_type="grpo")
    logp.backward(gradient=torch.from_numpy(out["grad"]))
    via_lrft = [p.grad.clone() for p in policy.parameters()]
    policy.zero_grad()
    loss = torch_loss(policy.token_logp(prompts, tokens, 1.0), old, ref, mask, torch.tensor(adv),
                      loss_type="grpo", kl="k3", kl_coef=0.001, importance="token")
    loss.backward()
    for a, p in zip(via_lrft, policy.parameters()):
        torch.testing.assert_close(a, p.grad, rtol=1e-10, atol=1e-13)


# --- one process and two -------------------------------------------------------------------------


def free_port():
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


SETTINGS = ["--steps", "3", "--groups-per-step", "4", "--group-size", "4", "--max-tokens", "20", "--hidden", "24",
            "--prompts", "6", "--inner-steps", "2", "--lr", "1e-2", "--seed", "5", "--quiet"]


def test_two_processes_reach_the_parameters_of_one(tmp_path):
    example = load_example()
    one = tmp_path / "one.pt"
    history = example.train(example.parse_args(SETTINGS + ["--save", str(one)]))
    assert len(history) == 3 and all(np.isfinite(r["loss"]) for r in history)

    two = tmp_path / "two.pt"
    env = dict(os.environ, OMP_NUM_THREADS="1")
    # --redirects 1 --tee 1: torch 1.13's launcher on Python 3.11 fails on its default "0" (no
    # redirection) before it starts a worker; this sends stdout to the console and a log file.
    command = [sys.executable, "-m", "torch.distributed.run", "--redirects", "1", "--tee", "1",
               "--nnodes", "1", "--nproc_per_node", "2",
               "--master_addr", "127.0.0.1", "--master_port", str(free_port()), str(EXAMPLE),
               *SETTINGS, "--save", str(two)]
    run = subprocess.run(command, env=env, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stdout + run.stderr

    a = torch.load(one)
    b = torch.load(two)
    assert (a["world"], b["world"]) == (1, 2)
    for key, value in a["params"].items():
        torch.testing.assert_close(b["params"][key], value, rtol=1e-9, atol=1e-11, msg=key)
    for x, y in zip(a["history"], b["history"]):
        assert x["reward"] == pytest.approx(y["reward"], rel=1e-12)
        assert x["tokens"] == y["tokens"]
        assert x["loss"] == pytest.approx(y["loss"], rel=1e-9, abs=1e-12)
    # The policy moved: the comparison is not of two untrained copies.
    torch.manual_seed(5)  # the example's initial policy: seeded, then built
    initial = example.TokenPolicy(prompts=6, vocab=a["params"]["head.bias"].shape[0] - 1, hidden=24).double()
    moved = max((a["params"][k] - v).abs().max().item() for k, v in initial.state_dict().items())
    assert moved > 1e-3


# --- the script's interface ------------------------------------------------------------------------


def test_help_lists_the_settings(capsys):
    example = load_example()
    with pytest.raises(SystemExit) as info:
        example.parse_args(["--help"])
    assert info.value.code == 0
    text = capsys.readouterr().out
    for flag in ("--steps", "--seed", "--backend", "--device", "--group-size", "--groups-per-step", "--loss-type",
                 "--kl-coef", "--lr", "--save", "--reward-decode", "--max-tokens"):
        assert flag in text


def test_a_group_never_spans_ranks(monkeypatch):
    example = load_example()
    monkeypatch.setenv("WORLD_SIZE", "2")
    monkeypatch.setenv("RANK", "0")
    with pytest.raises(SystemExit, match="multiple of the 2 processes"):
        example.train(example.parse_args(["--groups-per-step", "3"]))
    with pytest.raises(SystemExit):
        example.parse_args(["--steps", "0"])
