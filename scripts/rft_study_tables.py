#!/usr/bin/python3
"""Tables of the RFT study (docs/experiments.md) from its run directories.

    scripts/rft_study_tables.py STUDY_DIR [--write docs/experiments.md]

STUDY_DIR is what scripts/rft-study fills: validation runs v_* (seed 0, episodes 0-9), held-out
runs h<seed>_<config> (seeds 1-3, 20 episodes), bases s<seed>base (with the diagnosis),
forgetting runs f<seed>, continual runs v_cl_* (validation) and c<seed>_relaxed (held out, beside
default_s<seed>), data-efficiency runs d<demos>_s<seed> and the default protocol default_s<seed>. Prints the tables as Markdown; with --write, replaces each block
between "<!-- rft-study:NAME -->" and "<!-- /rft-study:NAME -->" in the given file.
Standard library only.
"""
import json
import math
import os
import re
import sys


def load(path):
    try:
        with open(os.path.join(path, "results.json")) as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def mean(xs):
    return sum(xs) / len(xs)


def se(xs):
    if len(xs) < 2:
        return float("nan")
    m = mean(xs)
    return math.sqrt(sum((x - m) ** 2 for x in xs) / (len(xs) - 1) / len(xs))


def pm(xs, digits=3):
    if not xs:
        return "n/a"
    if len(xs) == 1:
        return f"{xs[0]:.{digits}f} (one seed)"
    return f"{mean(xs):.{digits}f} ± {se(xs):.{digits}f}"


def curve_means(rows, key, n=10):
    first, last = rows[:n], rows[-n:]
    return mean([r[key] for r in first]), mean([r[key] for r in last])


# Validation runs: directory -> (reward decode, lambda, iterations, lr, steps, constrained).
VALIDATION = [
    ("v_strict_1e-5_90", "strict (the default)", "strict", 0.1, 1, "1e-5", 90, False),
    ("v_strict_1e-5_300", "strict", "strict", 0.1, 1, "1e-5", 300, False),
    ("v_strict_3e-5_300", "strict", "strict", 0.1, 1, "3e-5", 300, False),
    ("v_strict_1e-4_300", "strict", "strict", 0.1, 1, "1e-4", 300, False),
    ("v_strict_1e-5_90_it2", "strict", "strict", 0.1, 2, "1e-5", 90, False),
    ("v_strict_3e-5_300_lambda0_it2", "strict", "strict", 0.0, 2, "3e-5", 300, False),
    ("v_pad_or_truncate_1e-5_300", "relaxed", "pad_or_truncate", 0.1, 1, "1e-5", 300, False),
    ("v_relax_3e-5_300", "relaxed", "pad_or_truncate", 0.1, 1, "3e-5", 300, False),
    ("v_pt_5e-5_300", "relaxed", "pad_or_truncate", 0.1, 1, "5e-5", 300, False),
    ("v_pad_or_truncate_1e-4_300", "relaxed", "pad_or_truncate", 0.1, 1, "1e-4", 300, False),
    ("v_pt_3e-5_600", "relaxed", "pad_or_truncate", 0.1, 1, "3e-5", 600, False),
    ("v_pt_3e-5_300_kl01", "relaxed, KL 0.01", "pad_or_truncate", 0.1, 1, "3e-5", 300, False),
    ("v_pt_2e-5_300_it2", "relaxed", "pad_or_truncate", 0.1, 2, "2e-5", 300, False),
    ("v_pt_3e-5_300_it2", "relaxed", "pad_or_truncate", 0.1, 2, "3e-5", 300, False),
    ("v_pt_3e-5_300_lambda0", "relaxed", "pad_or_truncate", 0.0, 1, "3e-5", 300, False),
    ("v_pt_3e-5_300_lambda0_it2", "relaxed", "pad_or_truncate", 0.0, 2, "3e-5", 300, False),
    ("v_c_1e-5_300", "constrained", "strict", 0.1, 1, "1e-5", 300, True),
    ("v_c_3e-5_300", "constrained", "strict", 0.1, 1, "3e-5", 300, True),
    ("v_c_3e-5_300_it2", "constrained", "strict", 0.1, 2, "3e-5", 300, True),
]

# Held-out configurations: suffix -> description.
HELDOUT = [
    ("strict", "strict reward (paper), lr 1e-5, 90 steps (the default)"),
    ("relaxed_paper", "pad_or_truncate, paper weights, lr 3e-5, 300 steps, 2 iterations"),
    ("relaxed", "pad_or_truncate, lambda 0, lr 3e-5, 300 steps, 2 iterations"),
    ("constrained", "constrained sampling (every method), strict reward, lr 1e-5, 300 steps"),
]
SEEDS = [1, 2, 3]


def validation_table(root):
    lines = ["| run | reward decode | lambda | iterations | lr | steps | pretrained | SFT | RFT | "
             "validity (first -> last 10 steps) | validity explains | KL (last 10) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for d, label, decode, lam, it, lr, steps, constrained in VALIDATION:
        r = load(os.path.join(root, d))
        if r is None:
            continue
        m = r["multitask"]["mean"]
        c = r["multitask"]["reward_curve"]["rft"]
        if not c:
            continue
        v0, v1 = curve_means(c, "validity")
        e0, e1 = curve_means(c, "validity_explained")
        k = curve_means(c, "kl")[1]
        dec = ("constrained, " if constrained else "") + decode
        lines.append(f"| {label} | {dec} | {lam} | {it} | {lr} | {steps} | {m['pretrained']:.2f} | "
                     f"{m['sft']:.2f} | **{m['rft']:.2f}** | {v0:.2f} -> {v1:.2f} | {e0:.2f} -> {e1:.2f} | {k:.2f} |")
    return "\n".join(lines)


def diagnosis_table(root):
    lines = ["| seed | model | reward decode | validity | wrong count | off by 1 / 2 / 3+ | mean CTAR | "
             "reward std | zero-variance groups | validity explains |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for seed in [0] + SEEDS:
        d = "v_relax_3e-5_300" if seed == 0 else f"s{seed}base"
        r = load(os.path.join(root, d))
        if r is None or "diagnosis" not in r:
            continue
        for model, by_decode in r["diagnosis"].items():
            for decode, x in by_decode.items():
                lines.append(f"| {seed} | {model} | {decode} | {x['validity']:.2f} | {x['wrong_count']:.2f} | "
                             f"{x['count_off_1']:.2f} / {x['count_off_2']:.2f} / {x['count_off_3_plus']:.2f} | "
                             f"{x['ctar']:.2f} | {x['reward_std']:.3f} | {x['zero_variance_groups']:.2f} | "
                             f"**{x['validity_explained']:.2f}** |")
    return "\n".join(lines)


def heldout_rows(root):
    """seed -> {method: mean success}; RFT per configuration, pretrained and SFT from the bases."""
    table = {}
    for seed in SEEDS:
        row = {}
        for suffix, _ in HELDOUT:
            r = load(os.path.join(root, f"h{seed}_{suffix}"))
            if r is None:
                continue
            m = r["multitask"]["mean"]
            row.setdefault("pretrained", m["pretrained"])
            row.setdefault("sft", m["sft"])
            if suffix == "constrained":
                row["pretrained (constrained)"] = m["pretrained"]
                row["sft (constrained)"] = m["sft"]
            row["rft: " + suffix] = m["rft"]
        table[seed] = row
    return table


def heldout_table(root):
    table = heldout_rows(root)
    methods = ["pretrained", "sft"] + ["rft: " + s for s, _ in HELDOUT] + ["pretrained (constrained)", "sft (constrained)"]
    lines = ["| method | " + " | ".join(f"seed {s}" for s in SEEDS) + " | mean ± SE | minus pretrained, mean ± SE |",
             "|---|" + "---|" * len(SEEDS) + "---|---|"]
    for method in methods:
        vals = [table[s].get(method) for s in SEEDS]
        if all(v is None for v in vals):
            continue
        have = [v for v in vals if v is not None]
        base_key = "pretrained (constrained)" if method in ("rft: constrained", "sft (constrained)") else "pretrained"
        diffs = [table[s][method] - table[s][base_key] for s in SEEDS
                 if table[s].get(method) is not None and table[s].get(base_key) is not None]
        cells = " | ".join("" if v is None else f"{v:.3f}" for v in vals)
        diff = pm(diffs) if method not in ("pretrained", "pretrained (constrained)") else ""
        lines.append(f"| {method} | {cells} | {pm(have)} | {diff} |")
    for a, b in (("rft: relaxed", "rft: strict"), ("rft: relaxed_paper", "rft: strict"),
                 ("rft: relaxed", "rft: constrained")):
        diffs = [table[s][a] - table[s][b] for s in SEEDS if a in table[s] and b in table[s]]
        if diffs:
            lines.append(f"| {a} minus {b} | " + " | ".join(
                f"{table[s][a] - table[s][b]:+.3f}" if a in table[s] and b in table[s] else "" for s in SEEDS) +
                f" | {pm(diffs)} | |")
    lines.append("")
    present = [(s, d) for s, d in HELDOUT if any(("rft: " + s) in table[seed] for seed in SEEDS)]
    lines.append("Configurations: " + "; ".join(f"`{s}`: {d}" for s, d in present) + ".")
    return "\n".join(lines)


def forgetting_table(root):
    lines = ["| method | setting | " + " | ".join(f"seed {s}: new / drop" for s in SEEDS) +
             " | new tasks, mean ± SE | base drop, mean ± SE |",
             "|---|---|" + "---|" * len(SEEDS) + "---|---|"]
    runs = {}
    bases = {}
    for seed in SEEDS:
        r = load(os.path.join(root, f"f{seed}"))
        if r is None or "forgetting" not in r:
            continue
        bases[seed] = r["forgetting"]["base"]
        for run in r["forgetting"]["runs"]:
            runs.setdefault((run["method"], run["setting"]), {})[seed] = run
    if not runs:
        return "(no forgetting runs)"
    cells = " | ".join(f"{bases[s]['new_tasks']:.2f} / base {bases[s]['base_tasks']:.2f}" if s in bases else ""
                       for s in SEEDS)
    lines.append(f"| base (SFT on the base tasks) | | {cells} | {pm([b['new_tasks'] for b in bases.values()])} | |")
    for (method, setting), by_seed in runs.items():
        cells = " | ".join(f"{by_seed[s]['new_tasks']:.2f} / {by_seed[s]['base_drop']:+.2f}" if s in by_seed else ""
                           for s in SEEDS)
        news = [x["new_tasks"] for x in by_seed.values()]
        drops = [x["base_drop"] for x in by_seed.values()]
        lines.append(f"| {method} | {setting} | {cells} | {pm(news)} | {pm(drops)} |")
    return "\n".join(lines)


def continual_table(root):
    """Continual learning: strict and relaxed RFT against SFT, validation then held-out seeds."""
    lines = ["| seeds | method | FWT | NBT | AUC |", "|---|---|---|---|---|"]
    val = {name: load(os.path.join(root, d)) for name, d in (("strict", "v_cl_strict"), ("relaxed", "v_cl_relaxed"))}
    if val["relaxed"] is not None:
        m = val["relaxed"]["methods"]
        for label, key, r in (("pretrained", "pretrained", val["relaxed"]), ("sft", "sft", val["relaxed"]),
                              ("rft: strict", "rft", val["strict"]), ("rft: relaxed", "rft", val["relaxed"])):
            if r is None:
                continue
            x = r["methods"][key]
            lines.append(f"| 0 (validation, 10 episodes) | {label} | {x['fwt']:.3f} | {x['nbt']:.3f} | {x['auc']:.3f} |")
    held = {}
    for seed in SEEDS:
        d, c = load(os.path.join(root, f"default_s{seed}")), load(os.path.join(root, f"c{seed}_relaxed"))
        if d is None or "methods" not in d:
            continue
        row = {"pretrained": d["methods"]["pretrained"], "sft": d["methods"]["sft"], "rft: strict": d["methods"]["rft"]}
        if c is not None:
            row["rft: relaxed"] = c["methods"]["rft"]
        held[seed] = row
    if held:
        seeds = sorted(held)

        def label(with_seeds):
            return ", ".join(str(s) for s in with_seeds) + " (held out, mean ± SE)"
        for method in ("pretrained", "sft", "rft: strict", "rft: relaxed"):
            with_seeds = [s for s in seeds if method in held[s]]
            if with_seeds:
                lines.append(f"| {label(with_seeds)} | {method} | " + " | ".join(
                    pm([held[s][method][k] for s in with_seeds]) for k in ("fwt", "nbt", "auc")) + " |")
        for a, b in (("rft: relaxed", "sft"), ("rft: relaxed", "rft: strict")):
            both = [s for s in seeds if a in held[s] and b in held[s]]
            if both:
                lines.append(f"| {label(both)} | {a} minus {b} | " + " | ".join(
                    pm([held[s][a][k] - held[s][b][k] for s in both]) for k in ("fwt", "nbt", "auc")) + " |")
    if len(lines) == 2:
        return "(no continual runs)"
    # Final-stage success minus the pretrained model's, per seed and task, split by whether the
    # pretrained model ever solves the task.
    gains = {}
    for seed in SEEDS:
        d, c = load(os.path.join(root, f"default_s{seed}")), load(os.path.join(root, f"c{seed}_relaxed"))
        if d is None or c is None or "methods" not in d:
            continue
        pre = d["methods"]["pretrained"]["success"][-1]
        for label, final in (("sft", d["methods"]["sft"]["success"][-1]), ("rft: strict", d["methods"]["rft"]["success"][-1]),
                             ("rft: relaxed", c["methods"]["rft"]["success"][-1])):
            for k, p0 in enumerate(pre):
                gains.setdefault((label, p0 == 0), []).append(final[k] - p0)
    if gains:
        lines += ["", "After the last stage, success minus the pretrained model's, mean over the held-out seeds' tasks:", "",
                  "| method | tasks the pretrained model never solves | the other tasks |", "|---|---|---|"]
        for label in ("sft", "rft: strict", "rft: relaxed"):
            z, o = gains.get((label, True), []), gains.get((label, False), [])
            lines.append(f"| {label} | {mean(z):+.3f} ({len(z)} seed-task pairs) | {mean(o):+.3f} ({len(o)}) |"
                         if z and o else f"| {label} | | |")
    return "\n".join(lines)


def data_table(root):
    """Data efficiency: the forgetting setting at 5, 10 (the forgetting runs) and 20 new-task demos."""
    lines = ["| demos per new task | method | setting | new tasks, mean ± SE | base drop, mean ± SE | seeds |",
             "|---|---|---|---|---|---|"]
    for demos in (5, 10, 20):
        runs = {}
        for seed in SEEDS:
            r = load(os.path.join(root, f"f{seed}" if demos == 10 else f"d{demos}_s{seed}"))
            if r is None or "forgetting" not in r:
                continue
            for run in r["forgetting"]["runs"]:
                if (run["method"], run["setting"]) in (("sft", "50 steps"), ("sft", "150 steps"), ("rft", "lr 3e-5")):
                    runs.setdefault((run["method"], run["setting"]), []).append(run)
        for (method, setting), xs in runs.items():
            lines.append(f"| {demos} | {method} | {setting} | {pm([x['new_tasks'] for x in xs])} | "
                         f"{pm([x['base_drop'] for x in xs])} | {len(xs)} |")
    if len(lines) == 2:
        return "(no data-efficiency runs)"
    return "\n".join(lines)


def suites_table(root):
    """The relaxed configuration once on each other suite (seed 1): suite_<name> runs."""
    lines = ["| suite | experiment | pretrained | SFT | RFT (relaxed) | SFT FWT / NBT / AUC | RFT FWT / NBT / AUC |",
             "|---|---|---|---|---|---|---|"]
    for suite, experiment in (("libero_object", "continual"), ("libero_goal", "continual"), ("libero_10", "continual"),
                              ("simpler_widowx", "multi-task"), ("simpler_google", "multi-task")):
        r = load(os.path.join(root, f"suite_{suite}"))
        if r is None:
            continue
        if experiment == "continual":
            m = r["methods"]
            cl = {k: f"{m[k]['fwt']:.2f} / {m[k]['nbt']:.2f} / {m[k]['auc']:.2f}" for k in ("sft", "rft")}
            lines.append(f"| {suite} | continual ({len(r['tasks'])} tasks) | {m['pretrained']['auc']:.3f} (AUC) | "
                         f"{m['sft']['auc']:.3f} (AUC) | {m['rft']['auc']:.3f} (AUC) | {cl['sft']} | {cl['rft']} |")
        else:
            m = r["multitask"]["mean"]
            lines.append(f"| {suite} | multi-task ({len(r['tasks'])} tasks) | {m['pretrained']:.3f} | {m['sft']:.3f} | "
                         f"{m['rft']:.3f} | | |")
    if len(lines) == 2:
        return "(no suite runs)"
    return "\n".join(lines)


def default_table(root):
    """The default protocol (the paper's strict reward): default_s<seed> runs. Seed 0, on which
    the study's settings were chosen, is shown; the means are over the held-out seeds only."""
    runs = {}
    for seed in [0] + SEEDS:
        r = load(os.path.join(root, f"default_s{seed}"))
        if r is not None:
            runs[seed] = r
    if not runs:
        return "(no default-protocol runs)"
    seeds = sorted(runs)
    held = [s for s in seeds if s in SEEDS]
    first = runs[seeds[0]]
    tasks = first["multitask"]["tasks"]

    def name(s):
        return "seed 0 (validation)" if s == 0 else f"seed {s}"
    over = "mean ± SE, seeds " + ", ".join(str(s) for s in held) if held else "mean ± SE"
    lines = ["Multi-task mean success per seed (20 episodes x 10 tasks), then mean ± SE over the held-out seeds:", "",
             "| method | " + " | ".join(name(s) for s in seeds) + f" | {over} |",
             "|---|" + "---|" * len(seeds) + "---|"]
    for method in first["multitask"]["mean"]:
        vals = [runs[s]["multitask"]["mean"][method] for s in seeds]
        lines.append(f"| {method} | " + " | ".join(f"{v:.3f}" for v in vals) + " | " +
                     pm([runs[s]["multitask"]["mean"][method] for s in held]) + " |")
    lines += ["", "Continual learning (FWT, NBT, AUC; lower NBT is better), per seed and mean ± SE over held-out seeds:", "",
              "| method | " + " | ".join(f"{name(s)}: FWT / NBT / AUC" for s in seeds) + " | FWT | NBT | AUC |",
              "|---|" + "---|" * (len(seeds) + 3)]
    for method in first["methods"]:
        cells = [" / ".join(f"{runs[s]['methods'][method][k]:.2f}" for k in ("fwt", "nbt", "auc")) for s in seeds]
        cells += [pm([runs[s]["methods"][method][k] for s in held]) for k in ("fwt", "nbt", "auc")]
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    lines += ["", f"{name(seeds[0]).capitalize()}, per task (S0 .. S{len(tasks) - 1} are {tasks[0]} .. {tasks[-1]}):", "",
              "| method | " + " | ".join(f"S{k}" for k in range(len(tasks))) + " | mean |",
              "|---|" + "---|" * len(tasks) + "---|"]
    for method, per in first["multitask"]["success"].items():
        lines.append(f"| {method} | " + " | ".join(f"{v:.2f}" for v in per) +
                     f" | {first['multitask']['mean'][method]:.3f} |")
    return "\n".join(lines)


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    root = sys.argv[1]
    blocks = {
        "validation": validation_table(root),
        "diagnosis": diagnosis_table(root),
        "heldout": heldout_table(root),
        "forgetting": forgetting_table(root),
        "continual": continual_table(root),
        "data": data_table(root),
        "suites": suites_table(root),
        "default": default_table(root),
    }
    if "--write" in sys.argv:
        target = sys.argv[sys.argv.index("--write") + 1]
        with open(target) as f:
            text = f.read()
        for name, table in blocks.items():
            pattern = re.compile(r"(<!-- rft-study:%s -->\n)(?:.*?\n)?(<!-- /rft-study:%s -->)" % (name, name), re.S)
            text, n = pattern.subn(lambda m: m.group(1) + table + "\n" + m.group(2), text)
            if n != 1:
                sys.exit(f"rft_study_tables: {target} has no block rft-study:{name}")
        with open(target, "w") as f:
            f.write(text)
    else:
        for name, table in blocks.items():
            print(f"## {name}\n\n{table}\n")


if __name__ == "__main__":
    main()
