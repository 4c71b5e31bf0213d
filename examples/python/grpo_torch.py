#!/usr/bin/env python3
"""GRPO in PyTorch with lrft: a small torch policy over FAST action tokens, trained on one
process or on several with torch.distributed.

lrft does the reward (the process reward of each completion against its prompt's demonstration:
QACR on the tokens, CTAR on the decoded chunk, FCR the format check), the group advantages and
the GRPO loss with its gradient d loss / d logp, which is fed to torch's backward
(logp.backward(gradient=...)); torch does the policy, sampling and the optimizer.

    export PYTHONPATH=build/default/python     # unless the lrft package is installed
    /usr/bin/python3 examples/python/grpo_torch.py --steps 40
    /usr/bin/python3 -m torch.distributed.run --nproc_per_node 2 examples/python/grpo_torch.py --steps 5
    torchrun --nproc_per_node 8 examples/python/grpo_torch.py --backend nccl --device cuda

(Debian's torch 1.13 on Python 3.11 needs --redirects 1 --tee 1 after torch.distributed.run:
its launcher fails on their default, see docs/python.md.)

On several processes each rank samples, scores and differentiates whole groups (a group never
spans ranks, so its advantages are the ones one process computes), the losses are normalized
by the global batch, and gradients are averaged over ranks with all_reduce before each
optimizer step, as DistributedDataParallel does. Sampling draws from one generator per group,
seeded by (seed, step, group), so the run is deterministic given --seed and reaches the same
parameters on any number of processes that divides --groups-per-step (to rounding).
See docs/python.md.
"""

import argparse
import json
import os
import sys
import time

import numpy as np
import torch
import torch.distributed as dist
from torch import nn

import lrft


def parse_args(argv=None):
    p = argparse.ArgumentParser(
        description="GRPO on FAST tokens in PyTorch, with lrft's process reward, advantages and loss "
        "(one process, or several under torch.distributed.run / torchrun).",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    run = p.add_argument_group("run")
    run.add_argument("--steps", type=int, default=20, help="GRPO steps (each: sample, score, update)")
    run.add_argument("--seed", type=int, default=0, help="seed of the data, the initial policy and every sample")
    run.add_argument("--backend", default="gloo", help="torch.distributed backend under a launcher (gloo; nccl on GPUs)")
    run.add_argument("--device", default="cpu", help="cpu, or cuda (one GPU per process: cuda:LOCAL_RANK)")
    run.add_argument("--torch-threads", type=int, default=1, help="torch.set_num_threads per process")
    run.add_argument("--save", default=None, help="rank 0 writes the final parameters and the metrics here (torch.save)")
    run.add_argument("--quiet", action="store_true", help="no per-step lines")

    data = p.add_argument_group("data and tokenizer")
    data.add_argument("--prompts", type=int, default=4, help="demonstrations (prompts) in the synthetic data set")
    data.add_argument("--horizon", type=int, default=8, help="time steps H of an action chunk")
    data.add_argument("--action-dim", type=int, default=4, help="action dimensions D (the last is the gripper)")
    data.add_argument("--tokenizer", default=None, help="a FAST tokenizer directory; default: fit one to the data")
    data.add_argument("--vocab-size", type=int, default=128, help="FAST vocabulary when fitting")
    data.add_argument("--scale", type=float, default=10.0, help="FAST scale when fitting")

    grpo = p.add_argument_group("GRPO")
    grpo.add_argument("--groups-per-step", type=int, default=4, help="prompts per step, over all ranks (G completions each)")
    grpo.add_argument("--group-size", type=int, default=8, help="completions per prompt (G)")
    grpo.add_argument("--max-tokens", type=int, default=32, help="completion length limit (the eos included)")
    grpo.add_argument("--temperature", type=float, default=1.0, help="sampling temperature")
    grpo.add_argument("--inner-steps", type=int, default=2, help="optimizer steps per batch (TRL's num_iterations)")
    grpo.add_argument("--loss-type", default="dapo", choices=["grpo", "dapo", "dr_grpo", "bnpo"],
                      help="lrft loss_type (bnpo normalizes per rank, as per-device trainers do)")
    grpo.add_argument("--kl", default="k3", choices=["k1", "k2", "k3", "low_var_kl", "abs"], help="KL estimator")
    grpo.add_argument("--kl-coef", type=float, default=0.001, help="KL weight (0: no reference model)")
    grpo.add_argument("--clip-low", type=float, default=0.2, help="PPO clip below 1")
    grpo.add_argument("--clip-high", type=float, default=0.2, help="PPO clip above 1")
    grpo.add_argument("--reward-decode", default="pad_or_truncate", choices=["strict", "pad_or_truncate"],
                      help="how QACR and CTAR read a completion of the wrong length (FCR stays strict)")
    grpo.add_argument("--constrained", action=argparse.BooleanOptionalAction, default=True,
                      help="sample through lrft.FastLogitsProcessor (every completion a valid chunk)")
    grpo.add_argument("--omega", type=float, default=0.7, help="reward weight of QACR against CTAR")
    grpo.add_argument("--lambda", dest="lambda_", type=float, default=0.1, help="reward weight of FCR")

    model = p.add_argument_group("policy")
    model.add_argument("--hidden", type=int, default=64, help="GRU width")
    model.add_argument("--lr", type=float, default=1e-2, help="Adam learning rate")
    args = p.parse_args(argv)
    for name in ("steps", "prompts", "horizon", "action_dim", "groups_per_step", "group_size", "max_tokens",
                 "inner_steps", "hidden", "torch_threads"):
        if getattr(args, name) <= 0:
            p.error(f"--{name.replace('_', '-')} must be positive")
    if not args.temperature > 0:
        p.error("--temperature must be positive")
    return args


# --- data ------------------------------------------------------------------------------------------


def smooth_chunks(rng, n, horizon, dim):
    """n smooth chunks in [-1, 1]: a few slow sinusoids per pose dimension, the gripper open or closed."""
    t = np.linspace(0.0, 1.0, horizon)[None, :, None]
    freq = rng.uniform(0.2, 1.2, size=(n, 1, dim))
    phase = rng.uniform(0.0, 2 * np.pi, size=(n, 1, dim))
    amp = rng.uniform(0.2, 0.8, size=(n, 1, dim))
    x = amp * np.sin(2 * np.pi * freq * t + phase)
    x[:, :, -1] = np.where(rng.random((n, 1)) < 0.5, -0.8, 0.8)
    return np.clip(x, -1.0, 1.0)


# --- the policy --------------------------------------------------------------------------------------


class TokenPolicy(nn.Module):
    """An autoregressive policy over FAST tokens: a GRU whose state starts from the prompt's
    embedding. Outputs are the V action tokens and the eos (id V); id V + 1 is the input-only
    start token."""

    def __init__(self, prompts, vocab, hidden):
        super().__init__()
        self.vocab = vocab
        self.prompt = nn.Embedding(prompts, hidden)
        self.embed = nn.Embedding(vocab + 2, hidden)
        self.cell = nn.GRUCell(hidden, hidden)
        self.head = nn.Linear(hidden, vocab + 1)

    @property
    def eos(self):
        return self.vocab

    def start(self, prompt_ids):
        h = torch.tanh(self.prompt(prompt_ids))
        x = torch.full_like(prompt_ids, self.vocab + 1)
        return h, x

    def step(self, h, x):
        h = self.cell(self.embed(x), h)
        return h, self.head(h)

    def token_logp(self, prompt_ids, tokens, temperature, allowed=None):
        """Teacher-forced log-probabilities of `tokens` (B x T; ids after the eos are eos) at the
        temperature; `allowed` (B x T x V + 1 bools, from sample) masks the ids the format
        constraint ruled out, so that they are the log-probabilities of what was sampled."""
        h, x = self.start(prompt_ids)
        out = []
        for t in range(tokens.shape[1]):
            h, logits = self.step(h, x)
            if allowed is not None:
                logits = logits.masked_fill(~allowed[:, t], float("-inf"))
            logp = torch.log_softmax(logits / temperature, dim=-1)
            out.append(logp.gather(1, tokens[:, t : t + 1]).squeeze(1))
            x = tokens[:, t]
        return torch.stack(out, dim=1)

    @torch.no_grad()
    def sample(self, prompt_ids, generators, group_size, max_tokens, temperature, constraint=None):
        """G completions per prompt (prompt-major), each group drawn from its own generator so that
        a group's samples do not depend on which rank or batch draws them. Returns B x T ids (eos
        after the end), the B x T mask of completion tokens (the eos included) and, with a
        constraint (an lrft.FastLogitsProcessor), the B x T x V + 1 ids it allowed (else None)."""
        rows = prompt_ids.repeat_interleave(group_size)
        h, x = self.start(rows)
        device = rows.device
        n = rows.shape[0]
        tokens = torch.full((n, max_tokens), self.eos, dtype=torch.long, device=device)
        alive = torch.ones(n, dtype=torch.bool, device=device)
        mask = torch.zeros(n, max_tokens, dtype=torch.float64, device=device)
        allowed = None
        if constraint is not None:
            constraint.reset()
            allowed = torch.zeros(n, max_tokens, self.vocab + 1, dtype=torch.bool, device=device)
            start = np.full((n, 1), self.vocab + 1, dtype=np.int64)  # a one-token "prompt"
        for t in range(max_tokens):
            h, logits = self.step(h, x)
            if constraint is not None:
                scores = logits.double().cpu().numpy()
                constraint(np.concatenate([start, tokens[:, :t].cpu().numpy()], axis=1), scores)
                allowed[:, t] = torch.from_numpy(np.isfinite(scores)).to(device)
                logits = logits.masked_fill(~allowed[:, t], float("-inf"))
            probs = torch.softmax(logits.double() / temperature, dim=-1)
            u = torch.cat([torch.rand(group_size, generator=g, dtype=torch.float64) for g in generators]).to(device)
            cdf = probs.cumsum(dim=-1)
            choice = (cdf < u[:, None] * cdf[:, -1:]).sum(dim=-1).clamp(max=self.eos)
            choice = torch.where(alive, choice, torch.full_like(choice, self.eos))
            tokens[:, t] = choice
            mask[:, t] = alive.double()
            alive = alive & (choice != self.eos)
            x = choice
        return tokens, mask, allowed


# --- distributed helpers ---------------------------------------------------------------------------


def setup_distributed(args):
    """(rank, world, device): a process group when a launcher (torch.distributed.run, torchrun)
    set WORLD_SIZE, even of one process; else one process without torch.distributed."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    if args.groups_per_step % world != 0:
        raise SystemExit(
            f"--groups-per-step {args.groups_per_step} must be a multiple of the {world} processes "
            "(a group never spans ranks)"
        )
    if args.device == "cuda":
        local = int(os.environ.get("LOCAL_RANK", "0"))
        torch.cuda.set_device(local)
        device = torch.device("cuda", local)
    else:
        device = torch.device(args.device)
    if "WORLD_SIZE" in os.environ:
        dist.init_process_group(backend=args.backend, init_method="env://")
    return rank, world, device


def all_reduce_sum(values, device):
    """Sums a list of floats over ranks."""
    t = torch.tensor(values, dtype=torch.float64, device=device)
    if dist.is_initialized():
        dist.all_reduce(t, op=dist.ReduceOp.SUM)
    return t.cpu().tolist()


def average_gradients(model, world):
    """What DistributedDataParallel does after backward: every gradient averaged over ranks."""
    if not dist.is_initialized():
        return
    for param in model.parameters():
        if param.grad is not None:
            dist.all_reduce(param.grad, op=dist.ReduceOp.SUM)
            param.grad /= world


def group_generator(seed, step, group):
    """The generator of one group's samples: a function of (seed, step, global group index) only."""
    g = torch.Generator()
    g.manual_seed(((seed * 1_000_003 + step) * 1_000_033 + group) % (2**63 - 1))
    return g


# --- training --------------------------------------------------------------------------------------


def train(args):
    rank, world, device = setup_distributed(args)
    torch.set_num_threads(args.torch_threads)
    local_groups = args.groups_per_step // world

    # Data and tokenizer: the same on every rank (a function of the seed).
    rng = np.random.default_rng(args.seed)
    demos = smooth_chunks(rng, args.prompts, args.horizon, args.action_dim)
    if args.tokenizer:
        tok = lrft.FastTokenizer.load(args.tokenizer)
    else:
        fit_data = np.concatenate([demos, smooth_chunks(rng, 400, args.horizon, args.action_dim)])
        tok = lrft.FastTokenizer.fit(fit_data, vocab_size=args.vocab_size, scale=args.scale, threads=1)
    vocab = tok.vocab_size
    reward = lrft.ProcessReward(tok, eos_id=vocab, decode=args.reward_decode, omega=args.omega, lambda_=args.lambda_)
    options = lrft.GrpoOptions(
        loss_type=args.loss_type, kl=args.kl, kl_coef=args.kl_coef, clip_low=args.clip_low,
        clip_high=args.clip_high, max_len=args.max_tokens,
    )

    # The policy, identical on every rank (seeded, then broadcast from rank 0 as DDP does), and
    # its frozen copy as the KL reference.
    torch.manual_seed(args.seed)
    policy = TokenPolicy(args.prompts, vocab, args.hidden).double().to(device)
    if dist.is_initialized():
        for param in policy.parameters():
            dist.broadcast(param.data, src=0)
    reference = TokenPolicy(args.prompts, vocab, args.hidden).double().to(device)
    reference.load_state_dict(policy.state_dict())
    reference.requires_grad_(False)
    optimizer = torch.optim.Adam(policy.parameters(), lr=args.lr)
    # lrft's format constraint as a logits processor: every sample decodes to an H x D chunk.
    constraint = None
    if args.constrained:
        constraint = lrft.FastLogitsProcessor(
            tok, time_horizon=args.horizon, action_dim=args.action_dim, max_new_tokens=args.max_tokens
        )

    history = []
    schedule = np.random.default_rng([args.seed, 1])
    for step in range(args.steps):
        started = time.perf_counter()
        # The step's prompts (all ranks draw the same list) and this rank's whole groups.
        prompts = schedule.integers(0, args.prompts, size=args.groups_per_step)
        mine = range(rank * local_groups, (rank + 1) * local_groups)
        prompt_ids = torch.as_tensor(prompts[list(mine)], dtype=torch.long, device=device)
        generators = [group_generator(args.seed, step, g) for g in mine]
        policy.eval()
        tokens, mask, allowed = policy.sample(
            prompt_ids, generators, args.group_size, args.max_tokens, args.temperature, constraint
        )
        rows = prompt_ids.repeat_interleave(args.group_size)

        # lrft: the process reward of each completion against its prompt's demonstration ...
        lengths = mask.sum(dim=1).long().cpu().tolist()
        ids = tokens.cpu().numpy()
        completions = [ids[i, :n].tolist() for i, n in enumerate(lengths)]
        scores = reward.score_batch(demos[prompts[list(mine)]], completions, threads=1)
        # ... and the group advantages (whole groups on this rank: the same as on one process).
        advantages = lrft.group_advantages(scores["total"], group_size=args.group_size, options=options)

        with torch.no_grad():
            old_logp = policy.token_logp(rows, tokens, args.temperature, allowed)
            ref_logp = reference.token_logp(rows, tokens, args.temperature, allowed) if args.kl_coef > 0 else None
        mask_np = mask.cpu().numpy()
        # dapo divides by the token count of the global batch; each rank's share of it makes the
        # average over ranks (the all-reduce) the loss of the whole batch.
        global_tokens, = all_reduce_sum([float(mask_np.sum())], device)
        num_items = global_tokens / world if args.loss_type == "dapo" else None

        losses = []
        for _ in range(args.inner_steps):
            policy.train()
            logp = policy.token_logp(rows, tokens, args.temperature, allowed)
            out = lrft.grpo_loss(
                logp.detach().cpu().numpy(), old_logp.cpu().numpy(), mask_np, advantages,
                None if ref_logp is None else ref_logp.cpu().numpy(),
                options=options, num_items_in_batch=num_items,
            )
            optimizer.zero_grad(set_to_none=True)
            # lrft's d loss / d logp as the upstream gradient: torch backpropagates it into the policy.
            logp.backward(gradient=torch.from_numpy(out["grad"]).to(device))
            average_gradients(policy, world)
            optimizer.step()
            losses.append(out)

        n = float(len(completions))
        totals = all_reduce_sum(
            [float(scores["total"].sum()), float(scores["fcr"].sum()), float(scores["qacr"].sum()),
             float(scores["ctar"].sum()), n, losses[0]["loss"], losses[0]["kl"] * losses[0]["tokens"],
             losses[-1]["clip_fraction"] * losses[-1]["tokens"]],
            device,
        )
        count = totals[4]
        row = {
            "step": step + 1,
            "reward": totals[0] / count,
            "fcr": totals[1] / count,
            "qacr": totals[2] / count,
            "ctar": totals[3] / count,
            "loss": totals[5] / world,
            "kl": totals[6] / global_tokens,
            "clip_fraction": totals[7] / global_tokens,
            "tokens": global_tokens,
            "seconds": time.perf_counter() - started,
        }
        history.append(row)
        if rank == 0 and not args.quiet:
            print(
                f"step {row['step']:3d}/{args.steps}  reward {row['reward']:.3f}  fcr {row['fcr']:.2f}  "
                f"qacr {row['qacr']:.3f}  ctar {row['ctar']:.3f}  loss {row['loss']:+.4f}  kl {row['kl']:.5f}  "
                f"clip {row['clip_fraction']:.3f}  ({row['seconds']:.2f} s, {world} process{'es' if world > 1 else ''})",
                flush=True,
            )

    if rank == 0 and args.save:
        state = {k: v.detach().cpu() for k, v in policy.state_dict().items()}
        torch.save({"params": state, "history": history, "world": world, "args": vars(args)}, args.save)
    if rank == 0 and not args.quiet:
        first = history[: max(1, len(history) // 4)]
        last = history[-max(1, len(history) // 4):]
        summary = {
            "first_reward": float(np.mean([r["reward"] for r in first])),
            "last_reward": float(np.mean([r["reward"] for r in last])),
        }
        print(json.dumps(summary), flush=True)
    if dist.is_initialized():
        dist.barrier()
        dist.destroy_process_group()
    return history


def main(argv=None):
    args = parse_args(argv)
    train(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
