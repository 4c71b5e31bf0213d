#!/usr/bin/env python3
"""Writes the hand-made seeds of every fuzz target into fuzz/corpus/<target>/ (valid and broken
inputs, a few hundred bytes each). The corpora also hold inputs the fuzzers found (named
found-*), which this script leaves as they are. Run from anywhere: python3 fuzz/make_corpus.py
"""
import json
import os
import struct

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "corpus")


def fnv1a64_hex(data: bytes) -> str:
    h = 14695981039346656037
    for b in data:
        h ^= b
        h = (h * 1099511628211) & 0xFFFFFFFFFFFFFFFF
    return "%016x" % h


def write(target, name, data):
    folder = os.path.join(ROOT, target)
    os.makedirs(folder, exist_ok=True)
    if isinstance(data, str):
        data = data.encode()
    with open(os.path.join(folder, name), "wb") as f:
        f.write(data)


def ids16(ids):
    return b"".join(struct.pack("<H", i % 0x10000) for i in ids)


# Token ids: mode, horizon - 1, dim - 1, then 16-bit ids (id + 4 is the value read).
for mode in range(4):
    write("decode_fuzzer", "mode%d-6x3.bin" % mode, bytes([mode, 5, 2]) + ids16(range(4, 40)))
write("decode_fuzzer", "short.bin", bytes([0, 0, 0]) + ids16([4]))
write("decode_fuzzer", "extreme.bin", bytes([1, 3, 1]) + ids16([0xFFFF, 0xFFFE, 0xFFFD, 1, 2, 3, 4]))
write("decode_fuzzer", "empty.bin", bytes([2, 1, 1]))

# LM maps: kind byte (low 2 bits: identity, offset, from_end, table; high bits: raw values,
# explicit skip, a wide vocabulary, an eos), parameters, then the completion.
write("lm_map_fuzzer", "identity.bin", bytes([0x00, 10]) + ids16([1, 5, 9, 13, 17]))
write("lm_map_fuzzer", "nora.bin", bytes([0x01, 0, 50]) + ids16([4, 8, 12, 400, 2]))
write("lm_map_fuzzer", "pi0fast.bin", bytes([0x02, 0, 100]) + ids16([1, 5, 9, 3]))
write("lm_map_fuzzer", "from_end_raw.bin",
      bytes([0xC2]) + struct.pack("<II", 1000, 999) + bytes([7]) + ids16([1, 2, 3]))
write("lm_map_fuzzer", "table.bin", bytes([0x03, 4, 10, 20, 30, 40, 8]) + ids16([32, 72, 112]))
write("lm_map_fuzzer", "table_dup.bin", bytes([0x03, 3, 10, 10, 30, 8]) + ids16([32]))
write("lm_map_fuzzer", "offset_max_eos.bin",
      bytes([0xB1]) + struct.pack("<I", 0x7FFFFFF0) + struct.pack("<I", 5000) +
      struct.pack("<I", 7) + ids16([0, 4, 8]))

# The process reward: option flags, more flags, option values, shape, target ids, completions.
write("process_reward_fuzzer", "default.bin", bytes([0, 0, 5, 2, 18]) + ids16(range(4, 60)))
write("process_reward_fuzzer", "relaxed.bin", bytes([0x20, 0x02, 3, 5, 2, 10]) + ids16(range(4, 80)))
write("process_reward_fuzzer", "nan_options.bin", bytes([0x1F, 0, 0, 0, 0, 0, 0, 5, 2, 4]) + ids16(range(10)))
write("process_reward_fuzzer", "chunk_target.bin",
      bytes([0, 0x10, 1, 1, 3]) + bytes([4, 0, 0x40] * 4) + ids16(range(4, 30)))
write("process_reward_fuzzer", "chunk_nan.bin", bytes([0, 0x10, 1, 1, 0]) + bytes([0, 1, 2, 4, 0, 0x40]))
write("process_reward_fuzzer", "dims.bin", bytes([0x01, 0x0D, 0x80, 2, 0, 1, 3, 5, 3, 8]) + ids16(range(4, 50)))

# NORA's <robot_action_k> text: a first byte, even for text, odd for a recipe of steps (a byte
# each: step % 6 picks a token with a 32-bit k, a small k with leading zeros, a digit string,
# whitespace, other text, a cut-off or malformed token; step >> 3 a length).
action_texts = {
    "tokens.txt": b"<robot_action_12><robot_action_7><robot_action_0>",
    "spaces_junk.txt": b" <robot_action_1> and then\n<robot_action_2>x \t",
    "overflow.txt": b"<robot_action_2147483647><robot_action_2147483648>x<robot_action_99999999999>"
                    b"<robot_action_000000000000012>",
    "cut_off.txt": b"<robot_action_3><robot_action_<robot_action_4><robot_action_12",
    "malformed.txt": b"<robot_action_><robot_action_ 1><robot_action_-1><ROBOT_ACTION_1><<robot_action_5>>",
    "non_ascii.bin": b"<robot_action_1>\xc2\xa0<robot_action_2>\xff\x00<robot_action_\xd9\xa3>",
}
for name, text in action_texts.items():
    write("action_text_fuzzer", name, b"\x00" + text)
write("action_text_fuzzer", "recipe.bin",
      bytes([0x01, 0x00, 0x80, 0, 0, 0, 0x09, 7, 0x03, 0x0c, 1, 0x04, 0x41, 0x42, 0x05, 5, 9, 0x02, 1, 2,
             3, 0x10, 0x1a] + list(range(10)) + [0x0d, 0x03, 0x00, 0x7f, 0xff, 0xff, 0xff]))

# tokenizer.json.
bl = {"type": "ByteLevel", "add_prefix_space": False, "trim_offsets": True, "use_regex": True}
model = {"type": "BPE", "dropout": None, "unk_token": None, "continuing_subword_prefix": None,
         "end_of_word_suffix": None, "fuse_unk": False, "byte_fallback": False,
         "ignore_merges": False, "vocab": {"a": 0, "b": 1, "ab": 2, "\u0120": 3},
         "merges": [["a", "b"], "\u0120 a"]}
tokenizer_json = json.dumps({"version": "1.0", "truncation": None, "padding": None,
                             "added_tokens": [], "normalizer": None, "pre_tokenizer": bl,
                             "post_processor": None, "decoder": bl, "model": model})
write("tokenizer_json_fuzzer", "valid.json", tokenizer_json)
# the scanner's cases (tokenizer/hf_tokenizer_json.hpp): keys sorted as lrft writes them (the
# merges before the vocabulary) in raw UTF-8; escapes of every kind, a surrogate pair, a
# "#version" line
write("tokenizer_json_fuzzer", "sorted_raw.json",
      json.dumps(json.loads(tokenizer_json), sort_keys=True, ensure_ascii=False, indent=2))
escapes = dict(model, vocab={"a": 0, "b": 1, "ab": 2, '"': 3, "\\": 4, "\U0001F600": 5, 'a"': 6,
                             "/\b\f\n\r\t": 7},
               merges=["#version: 0.2", "a b", ["a", '"']])
write("tokenizer_json_fuzzer", "escapes.json", json.dumps(
    {"pre_tokenizer": bl, "decoder": bl, "model": escapes}).replace("/", "\\/", 1))
write("tokenizer_json_fuzzer", "sequence.json", json.dumps(
    {"pre_tokenizer": {"type": "Sequence", "pretokenizers": [bl]}, "decoder": bl,
     "model": {"type": "BPE", "unk_token": "a", "fuse_unk": True, "vocab": {"a": 0, "b": 1},
               "merges": []}}))
write("tokenizer_json_fuzzer", "broken.json",
      '{"model":{"type":"BPE","vocab":{"a":0,"a":1},"merges":["a b c"]}}')
write("tokenizer_json_fuzzer", "truncated.json", '[1,2,{"x":')
write("tokenizer_json_fuzzer", "bytes.bin", b"\x01\x02\x03")

# processor_config.json (and the same text as tokenizer_config.json).
processor = {"action_dim": 3, "min_token": -40, "processor_class": "UniversalActionProcessor",
             "scale": 10.0, "time_horizon": 6, "vocab_size": 400}
write("processor_config_fuzzer", "valid.json", json.dumps(processor))
write("processor_config_fuzzer", "per_dim.json",
      json.dumps(dict(processor, scale=[10.0, 20.0, 5.0], max_token=60)))
write("processor_config_fuzzer", "fast_plus.json",
      json.dumps({"scale": 10, "min_token": -354, "vocab_size": 2048, "time_horizon": None,
                  "action_dim": None, "auto_map": {"AutoProcessor": "x.y"}}))
write("processor_config_fuzzer", "zero_scale.json", json.dumps(dict(processor, scale=0)))
write("processor_config_fuzzer", "bad_max.json", json.dumps(dict(processor, max_token=-100)))
write("processor_config_fuzzer", "tokenizer_config.json",
      json.dumps({"scale": 1, "clean_up_tokenization_spaces": True}))
write("processor_config_fuzzer", "not_object.json", "[10.0]")

# A whole tokenizer directory: flags, then the files separated by NUL bytes.
byte_level = {}
n = 0
for b in list(range(ord("!"), ord("~") + 1)) + list(range(0xA1, 0xAD)) + list(range(0xAE, 0x100)):
    byte_level[b] = chr(b)
for b in range(256):
    if b not in byte_level:
        byte_level[b] = chr(256 + n)
        n += 1
vocab = {}
for c in range(81):
    text = "".join(byte_level[x] for x in chr(c).encode())
    vocab[text] = len(vocab)
fast_tok = json.dumps({"version": "1.0", "added_tokens": [], "normalizer": None,
                       "pre_tokenizer": bl, "post_processor": None, "decoder": bl,
                       "model": dict(model, vocab=vocab, merges=[])})
files = [json.dumps(processor), fast_tok, json.dumps({"clean_up_tokenization_spaces": False}), "{}"]
write("hf_directory_fuzzer", "valid.bin", b"\x0c" + b"\0".join(f.encode() for f in files))
write("hf_directory_fuzzer", "required_only.bin", b"\x00" + b"\0".join(f.encode() for f in files[:2]))
write("hf_directory_fuzzer", "no_processor.bin", b"\x40" + b"\0".join(f.encode() for f in files[:2]))
write("hf_directory_fuzzer", "bad_special.bin",
      b"\x08" + b"\0".join(f.encode() for f in files[:3] + ["[1]"]))
write("hf_directory_fuzzer", "per_dim_mismatch.bin",
      b"\x00" + json.dumps(dict(processor, scale=[1.0, 2.0])).encode() + b"\0" + fast_tok.encode())


# .npy files.
def npy(descr, shape, payload, version=(1, 0), fortran=False):
    shape_text = "(" + ", ".join(str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
    header = "{'descr': '%s', 'fortran_order': %s, 'shape': %s, }" % (
        descr, "True" if fortran else "False", shape_text)
    size_bytes = 2 if version[0] == 1 else 4
    pad = (64 - (6 + 2 + size_bytes + len(header) + 1) % 64) % 64
    header = header + " " * pad + "\n"
    fmt = "<H" if size_bytes == 2 else "<I"
    return b"\x93NUMPY" + bytes(version) + struct.pack(fmt, len(header)) + header.encode() + payload


write("npy_fuzzer", "f8_2x3.npy", npy("<f8", (2, 3), struct.pack("<6d", 0.5, -1, 2, 1e300, -0.0, 3)))
write("npy_fuzzer", "f4_3.npy", npy("<f4", (3,), struct.pack("<3f", 1.5, float("nan"), float("inf"))))
write("npy_fuzzer", "i8_v2.npy", npy("<i8", (2, 1), struct.pack("<2q", -7, 1 << 60), version=(2, 0)))
write("npy_fuzzer", "bool_v3.npy", npy("|b1", (2, 2), b"\x00\x01\x01\x00", version=(3, 0)))
write("npy_fuzzer", "u1_scalar.npy", npy("|u1", (), b"\xff"))
write("npy_fuzzer", "fortran.npy", npy("<f8", (1,), struct.pack("<d", 1), fortran=True))
write("npy_fuzzer", "truncated.npy", npy("<f8", (4,), struct.pack("<d", 1)))
write("npy_fuzzer", "big_endian.npy", npy(">f8", (1,), struct.pack(">d", 1)))
write("npy_fuzzer", "bad_magic.npy", b"\x93NUMPZ\x01\x00")

# reward.json (first byte even) and grpo.json (odd).
write("options_json_fuzzer", "reward_default.json", b"\x00{}")
write("options_json_fuzzer", "reward_nora.json", b"\x00" + json.dumps(
    {"alpha": 5, "beta": 0.8, "omega": 0.7, "lambda": 0.1, "lm_map": {"offset": 151665},
     "eos_id": 151643, "decode": "pad_or_truncate", "gripper_threshold": 0.5}).encode())
write("options_json_fuzzer", "reward_pi0.json", b"\x00" + json.dumps(
    {"lm_map": {"from_end": 257152, "skip": 128}, "pose_dims": [0, 1], "gripper_dims": [2],
     "strict_utf8": False}).encode())
write("options_json_fuzzer", "reward_table.json", b"\x00" + json.dumps(
    {"lm_map": {"table": [5, 9, 7]}, "beta": 2}).encode())
write("options_json_fuzzer", "reward_unknown.json", b"\x00" + b'{"alfa": 1, "lm_map": {"x": 1}}')
write("options_json_fuzzer", "grpo_default.json", b"\x01{}")
write("options_json_fuzzer", "grpo_full.json", b"\x01" + json.dumps(
    {"std": "population", "adv_eps": 1e-6, "scale": "batch", "clip_low": 0.2, "clip_high": 0.28,
     "kl_coef": 0.04, "kl": "low_var_kl", "loss_type": "dapo", "max_len": 64,
     "importance": "sequence", "clip_ratio_c": 3, "log_ratio_clamp": 20}).encode())
write("options_json_fuzzer", "grpo_bad.json", b"\x01" + b'{"kl": "k9", "clip_low": -1}')

# The command line: first byte % 5 picks score, encode, decode, grpo, metrics.
write("cli_jsonl_fuzzer", "score_ids.jsonl", b"\x00" + (
    '{"pred": [1, 2, 3], "target": [1, 2, 3], "horizon": 6, "dim": 3}\n'
    '{"pred": [], "target": [4, 5], "horizon": 6, "dim": 3}\n').encode())
write("cli_jsonl_fuzzer", "score_actions.jsonl", b"\x80" + (
    '{"pred": [7, 8, 9, 10], "target_actions": [[0.1, -0.2, 0.3], [0.0, 0.5, -0.5]]}\n'
    '\n{"pred": [1], "target_actions": [[1e400]]}\n').encode())
write("cli_jsonl_fuzzer", "encode.jsonl", b"\x01" + (
    '{"actions": [[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]]}\n{"actions": [[0.0]]}\n'
    '{"actions": "x"}\n').encode())
write("cli_jsonl_fuzzer", "decode_strict.jsonl", b"\x2a" + (
    '{"ids": [1, 2, 3, 4]}\n{"ids": [-1, 99999999999]}\n{"ids": []}\n').encode())
write("cli_jsonl_fuzzer", "decode_reference.jsonl", b"\x4c" + b'{"ids": [300, 5, 6, 7]}\n')
write("cli_jsonl_fuzzer", "grpo.json", b"\x03" + json.dumps(
    {"rewards": [1.0, 0.0, 0.5, 0.2], "group": [0, 0, 1, 1],
     "logp": [[-1.0, -2.0], [-0.5, -0.1], [-3.0, -1.0], [-0.2, -0.2]],
     "mask": [[1, 1], [1, 0], [1, 1], [0, 1]]}).encode())
write("cli_jsonl_fuzzer", "grpo_bad.json", b"\x03" + b'{"rewards": [1], "group": [0], "logp": [[1, 2], 3]}')
write("cli_jsonl_fuzzer", "metrics.json", b"\x04" + json.dumps(
    {"success": [[0.5, None, None], [0.4, 0.6, None], [0.3, 0.5, 0.9]]}).encode())
write("cli_jsonl_fuzzer", "metrics_bad.json", b"\x04" + b'{"success": [[0.5, "x"]]}')

# demos.bin: the low bit of the first byte adds the magic and checksum lines.
STATE, ACTION = 46, 7
episodes = [{"task": "reach", "robot": "panda", "instruction": "reach the red cube", "seed": 7,
             "success": True, "steps": 2},
            {"task": "push", "robot": "ur5", "instruction": "push it", "seed": 2 ** 63,
             "success": False, "steps": 0}]
payload = struct.pack("<%dd" % (2 * (STATE + ACTION)), *[i * 0.25 for i in range(2 * (STATE + ACTION))])
body = json.dumps(episodes).encode() + b"\n" + payload
write("demos_fuzzer", "valid.bin", b"\x01" + body)
write("demos_fuzzer", "whole_file.bin",
      b"\x00lrft-demos 1\nfnv1a64 " + fnv1a64_hex(body).encode() + b"\n" + body)
write("demos_fuzzer", "truncated.bin", b"\x01" + body[:-9])
write("demos_fuzzer", "bad_seed.bin", b"\x01" + json.dumps([dict(episodes[0], seed=-1)]).encode() + b"\n")
write("demos_fuzzer", "huge_steps.bin",
      b"\x01" + json.dumps([dict(episodes[0], steps=2 ** 61)]).encode() + b"\n" + payload)
write("demos_fuzzer", "bad_checksum.bin", b"\x00lrft-demos 1\nfnv1a64 0000000000000000\n" + body)

# The policy checkpoint: mode byte (0 whole file, 1 body, 2 built + new header, 3 built + edits).
write("policy_checkpoint_fuzzer", "built.bin", bytes([2, 3, 1, 1, 1, 0, 1, 1, 2, 5, 1]))
write("policy_checkpoint_fuzzer", "built_no_optimizer.bin", bytes([3, 5, 2, 2, 2, 1, 0, 2, 3, 9, 0]))
write("policy_checkpoint_fuzzer", "built_edited.bin", bytes([3, 3, 1, 1, 1, 0, 1, 1, 2, 5, 1, 0, 40, 0x7b]))
write("policy_checkpoint_fuzzer", "built_stale_sum.bin", bytes([0x83, 3, 1, 1, 1, 0, 1, 1, 2, 5, 1, 0, 9, 0x30]))
write("policy_checkpoint_fuzzer", "new_header.bin", bytes([2, 3, 1, 1, 1, 0, 1, 1, 2, 5, 1]) + json.dumps(
    {"format": "lrft-policy-checkpoint", "version": 1, "dtype": "float32",
     "config": {"action_vocab": 4, "word_vocab": 2, "state_dim": 2, "state_tokens": 1,
                "max_words": 1, "context": 5, "d_model": 4, "layers": 1, "heads": 2, "d_ff": 2,
                "init_std": 0.02, "layer_norm_eps": 1e-5},
     "parameter_count": 3, "tokenizer_fingerprint": "x", "words": ["<pad>", "<unk>"],
     "metadata": {}, "optimizer": None}).encode())
write("policy_checkpoint_fuzzer", "raw.bin", b"\x00lrft-policy-checkpoint 1\nfnv1a64 00\n{}\n")
write("policy_checkpoint_fuzzer", "body.bin", b"\x01{\"format\": \"lrft-policy-checkpoint\"}\n")
