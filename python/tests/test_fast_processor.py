"""lrft.FastProcessor: UniversalActionProcessor's call interface on lrft.FastTokenizer.

The reference's formulas are written here with scipy (the DCT, numpy.around-ed coefficients and
the inverse DCT), so that a round trip is checked against what the reference computes, and the
tokens against lrft.FastTokenizer itself (whose ids the tokenizer tests compare with Hugging
Face tokenizers).
"""

import json
import logging
import pickle

import numpy as np
import pytest
from scipy.fft import dct, idct

import lrft
from conftest import D, H, smooth_chunks


@pytest.fixture(scope="module")
def processor(chunks):
    return lrft.FastProcessor.fit(chunks, scale=10, vocab_size=256)


def reference_round_trip(chunk, scale):
    """What the reference's encode then decode returns for a chunk inside the alphabet."""
    coeff = np.around(dct(chunk, axis=0, norm="ortho") * scale)
    return idct(coeff / scale, axis=0, norm="ortho")


# --- the interface -------------------------------------------------------------------------------


def test_fit_is_a_classmethod_returning_a_processor_with_the_reference_attributes(processor, chunks):
    assert isinstance(processor, lrft.FastProcessor)
    assert processor.scale == 10.0 and isinstance(processor.scale, float)
    assert processor.vocab_size == 256
    assert processor.min_token == processor.tokenizer.min_token
    # As the reference's fit: no shape unless one is given (decode then uses the last encoded one).
    assert processor.time_horizon is None and processor.action_dim is None
    given = lrft.FastProcessor.fit(chunks, 10, 256, time_horizon=H, action_dim=D)
    assert (given.time_horizon, given.action_dim) == (H, D)


def test_tokens_equal_fast_tokenizer(processor, chunks):
    tok = lrft.FastTokenizer.fit(chunks, vocab_size=256, scale=10.0)
    assert processor.tokenizer == tok
    batch = chunks[:16]
    tokens = processor(batch)
    assert isinstance(tokens, list) and all(isinstance(t, list) for t in tokens)
    assert tokens == tok.encode_batch(batch)
    assert processor.encode(batch) == tokens
    # One H x D chunk is a batch of one, as in the reference.
    assert processor(batch[3]) == [tok.encode(batch[3])]


def test_float32_and_tensors_are_read_as_their_values(processor, chunks):
    batch = chunks[:4].astype(np.float32)
    assert processor(batch) == processor(batch.astype(np.float64))
    torch = pytest.importorskip("torch")
    assert processor(torch.from_numpy(batch)) == processor(batch)


def test_round_trip_is_the_reference_formula(processor, chunks):
    batch = chunks[:32]
    decoded = processor.decode(processor(batch))
    assert decoded.shape == (32, H, D) and decoded.dtype == np.float64
    for got, chunk in zip(decoded, batch):
        np.testing.assert_allclose(got, reference_round_trip(chunk, 10.0), atol=1e-12)
    # Within half a quantization step per coefficient of the original.
    assert np.abs(decoded - batch).max() < 0.5 * np.sqrt(H) / 10.0
    assert processor.last_valid.all() and processor.last_valid.shape == (32,)


def test_decode_takes_ids_as_the_reference_receives_them(processor, chunks):
    tokens = processor(chunks[:3])
    expected = processor.decode(tokens)
    as_arrays = [np.asarray(t, dtype=np.int64) for t in tokens]
    np.testing.assert_array_equal(processor.decode(as_arrays), expected)
    np.testing.assert_array_equal(processor.decode(tuple(tokens)), expected)
    same_length = processor(np.stack([chunks[0], chunks[0]]))
    np.testing.assert_array_equal(processor.decode(np.asarray(same_length)), processor.decode(same_length))
    assert processor.decode([], time_horizon=H, action_dim=D).shape == (0, H, D)


def test_decode_shape_in_the_reference_order(chunks):
    p = lrft.FastProcessor.fit(chunks, scale=10, vocab_size=256)
    with pytest.raises(ValueError, match="time_horizon and action_dim"):
        p.decode([[1, 2]])
    # The last shape encoded ...
    short = chunks[:2, :6]
    tokens = p(short)
    assert (p.called_time_horizon, p.called_action_dim) == (6, D)
    assert p.decode(tokens).shape == (2, 6, D)
    # ... an explicit one, remembered for the next call ...
    full = p(chunks[:2])
    assert p.decode(full, time_horizon=H, action_dim=D).shape == (2, H, D)
    assert (p.time_horizon, p.action_dim) == (H, D)
    p(short)
    assert p.decode(full).shape == (2, H, D)
    # ... and the constructor's (from the tokenizer's processor_config.json by default).
    q = lrft.FastProcessor(p.tokenizer)
    assert (q.time_horizon, q.action_dim) == (H, D)
    assert q.decode(full).shape == (2, H, D)


# --- what decode does with ids that do not decode ------------------------------------------------


def test_zeros_mode_is_the_reference_zero_chunk_and_logs(processor, chunks, caplog):
    tokens = processor(chunks[:3])
    bad = [tokens[0], tokens[1][:-2], tokens[2]]
    with caplog.at_level(logging.WARNING, logger="lrft"):
        out = processor.decode(bad, time_horizon=H, action_dim=D)
    np.testing.assert_array_equal(processor.last_valid, [True, False, True])
    assert out.shape == (3, H, D)
    np.testing.assert_array_equal(out[1], np.zeros((H, D)))
    np.testing.assert_array_equal(out[[0, 2]], processor.decode([tokens[0], tokens[2]]))
    assert "tokens[1]" in caplog.text and "zero chunk" in caplog.text


def test_raise_mode_names_the_list_and_the_reason(processor, chunks):
    tokens = processor(chunks[:3])
    bad = [tokens[0], tokens[1][:-2], [processor.vocab_size + 3]]
    with pytest.raises(lrft.DecodeError, match=r"tokens\[1\]") as info:
        processor.decode(bad, time_horizon=H, action_dim=D, on_error="raise")
    assert info.value.code == "wrong_count"
    strict = lrft.FastProcessor(processor.tokenizer, mode="strict", on_error="raise")
    with pytest.raises(lrft.DecodeError) as info:
        strict.decode([tokens[0], [processor.vocab_size + 3]])
    assert info.value.code == "id_out_of_range"
    # A processor's settings are the defaults of each call; a call may override them.
    out = strict.decode(bad, on_error="zeros")
    assert not out[1].any() and not out[2].any()
    assert list(strict.last_valid) == [True, False, False]


def test_modes_are_lrft_decode_modes(processor, chunks):
    ids = processor(chunks[:1])[0]
    outside = ids + [processor.vocab_size + 5]
    # The reference (Hugging Face's decode) skips an id outside the vocabulary ...
    ref = processor.decode([outside], time_horizon=H, action_dim=D, mode="reference", on_error="raise")
    np.testing.assert_array_equal(ref, processor.decode([ids]))
    # ... lrft's strict check does not.
    with pytest.raises(lrft.DecodeError) as info:
        processor.decode([outside], mode="strict", on_error="raise")
    assert info.value.code == "id_out_of_range"
    # pad_or_truncate decodes the ids of a chunk one row short (too few coefficients, padded);
    # the reference returns its zero chunk for them.
    short = processor(chunks[:1, : H - 1])[0]
    assert not processor.decode([short], time_horizon=H, action_dim=D).any()
    assert not processor.last_valid[0]
    padded = processor.decode([short], mode="pad_or_truncate", on_error="raise")
    assert processor.last_valid[0] and padded.any()


# --- save_pretrained / from_pretrained -----------------------------------------------------------


def test_save_and_load(processor, chunks, tmp_path):
    p = lrft.FastProcessor.fit(chunks, scale=10, vocab_size=256, time_horizon=H, action_dim=D)
    p.save_pretrained(tmp_path / "fast")
    files = sorted(f.name for f in (tmp_path / "fast").iterdir())
    assert "tokenizer.json" in files and "processor_config.json" in files
    config = json.loads((tmp_path / "fast" / "processor_config.json").read_text())
    # No claim of code the directory does not hold: AutoProcessor's auto_map is left out.
    assert "auto_map" not in config
    assert not any(f.endswith(".py") for f in files)
    assert config["time_horizon"] == H and config["action_dim"] == D
    assert config["processor_class"] == "UniversalActionProcessor"
    q = lrft.FastProcessor.from_pretrained(str(tmp_path / "fast"), trust_remote_code=True)
    assert q == p and q.tokenizer == p.tokenizer
    assert q(chunks[:8]) == p(chunks[:8])
    assert lrft.FastTokenizer.load(tmp_path / "fast") == p.tokenizer
    # A directory written by FastTokenizer.save (or downloaded) loads too, settings overridable.
    processor.tokenizer.save(tmp_path / "tok")
    r = lrft.FastProcessor.from_pretrained(tmp_path / "tok", on_error="raise", mode="strict")
    assert (r.mode, r.on_error) == ("strict", "raise")
    # Without a shape, the saved config says null (as the reference writes it).
    lrft.FastProcessor.fit(chunks, scale=10, vocab_size=256).save_pretrained(tmp_path / "noshape")
    config = json.loads((tmp_path / "noshape" / "processor_config.json").read_text())
    assert config["time_horizon"] is None and config["action_dim"] is None
    assert lrft.FastProcessor.from_pretrained(tmp_path / "noshape").time_horizon is None


def test_from_pretrained_reads_local_directories_only(tmp_path):
    with pytest.raises(FileNotFoundError, match="local directory"):
        lrft.FastProcessor.from_pretrained("physical-intelligence/fast")
    (tmp_path / "empty").mkdir()
    with pytest.raises(lrft.FileError):
        lrft.FastProcessor.from_pretrained(tmp_path / "empty")
    with pytest.raises(TypeError, match="pretrained_model_name_or_path"):
        lrft.FastProcessor.from_pretrained(3)
    with pytest.raises(NotImplementedError):
        lrft.FastProcessor.fit(smooth_chunks(50), vocab_size=256).save_pretrained(tmp_path / "x", push_to_hub=True)


def test_pickles_to_an_equal_processor(processor, chunks):
    copy = pickle.loads(pickle.dumps(processor))
    assert copy == processor and copy is not processor
    assert copy(chunks[:4]) == processor(chunks[:4])


def test_fit_takes_a_list_of_chunks_and_lrft_settings(chunks):
    from_list = lrft.FastProcessor.fit(list(chunks), scale=10, vocab_size=256)
    assert from_list.tokenizer == lrft.FastTokenizer.fit(chunks, vocab_size=256, scale=10.0)
    per_dim = lrft.FastProcessor.fit(chunks, scale=[10.0, 10.0, 20.0, 5.0], vocab_size=256)
    assert per_dim.scale == [10.0, 10.0, 20.0, 5.0]
    assert per_dim(chunks[:4]) == per_dim.tokenizer.encode_batch(chunks[:4])
    wider = lrft.FastProcessor.fit(chunks, scale=10, vocab_size=256, alphabet_margin=2)
    assert wider.min_token == from_list.min_token - 2


# --- bad input -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "value, error, text",
    [
        (np.zeros((2, H, D), dtype=np.int64), TypeError, "action_chunk must have dtype float64 or float32"),
        ([[0.0] * D] * H, TypeError, "action_chunk must be a float64 or float32 array"),
        (None, TypeError, "action_chunk"),
        ("chunk", TypeError, "action_chunk"),
        (np.zeros(D), ValueError, "action_chunk must have 2"),
        (np.zeros((1, 1, H, D)), ValueError, "action_chunk must have 2"),
        (np.zeros((0, H, D)), ValueError, "action_chunk is empty"),
        (np.zeros((2, 0, D)), ValueError, "action_chunk is empty"),
    ],
)
def test_bad_chunks_raise_naming_the_argument(processor, value, error, text):
    with pytest.raises(error, match=text):
        processor(value)


def test_non_finite_actions_name_the_position(processor, chunks):
    batch = chunks[:3].copy()
    batch[2, 5, 1] = np.nan
    with pytest.raises(ValueError, match=r"action_chunk\[2\]\[5\]\[1\] = nan is not finite"):
        processor(batch)
    one = chunks[0].copy()
    one[3, 0] = np.inf
    with pytest.raises(ValueError, match=r"action_chunk\[3\]\[0\] = inf is not finite"):
        processor(one)


def test_tensor_that_requires_grad_is_refused_with_the_fix(processor, chunks):
    torch = pytest.importorskip("torch")
    t = torch.from_numpy(chunks[:2].copy()).requires_grad_()
    with pytest.raises(TypeError, match="detach"):
        processor(t)


@pytest.mark.parametrize(
    "tokens, error, text",
    [
        ([1, 2, 3], TypeError, r"tokens\[0\] is an int"),
        (np.arange(5), ValueError, "for one chunk pass"),
        (np.zeros((2, 3)), TypeError, "dtype float64"),
        (np.zeros((2, 3, 4), dtype=np.int64), ValueError, "2-D"),
        ([[1, 2], [3, "x"]], TypeError, r"tokens\[1\]\[1\]"),
        ([[1, 2], [3, 2**40]], ValueError, r"tokens\[1\]\[1\]"),
        ([[1, 2], np.array([1.5])], TypeError, r"tokens\[1\]"),
        ("1 2 3", TypeError, "tokens"),
        (None, TypeError, "tokens"),
    ],
)
def test_bad_tokens_raise_naming_the_argument(processor, tokens, error, text):
    with pytest.raises(error, match=text):
        processor.decode(tokens, time_horizon=H, action_dim=D)


@pytest.mark.parametrize(
    "kwargs, error, text",
    [
        ({"time_horizon": 0}, ValueError, "time_horizon must be positive"),
        ({"action_dim": -1}, ValueError, "action_dim must be positive"),
        ({"time_horizon": True}, TypeError, "time_horizon"),
        ({"action_dim": 2.0}, TypeError, "action_dim"),
        ({"on_error": "print"}, ValueError, "on_error must be one of"),
        ({"mode": "lenient"}, ValueError, "mode must be one of"),
        ({"mode": 1}, TypeError, "mode"),
    ],
)
def test_bad_settings_raise_naming_them(processor, chunks, kwargs, error, text):
    tokens = processor(chunks[:1])
    with pytest.raises(error, match=text):
        processor.decode(tokens, **kwargs)
    with pytest.raises(error, match=text):
        lrft.FastProcessor(processor.tokenizer, **kwargs)


def test_bad_constructor_and_fit_arguments(processor, chunks):
    with pytest.raises(TypeError, match="tokenizer must be an lrft.FastTokenizer"):
        lrft.FastProcessor("fast/")
    with pytest.raises(ValueError, match="threads"):
        lrft.FastProcessor(processor.tokenizer, threads=-1)
    with pytest.raises(ValueError, match=r"action_data\[1\] has shape"):
        lrft.FastProcessor.fit([chunks[0], chunks[1][:5]], vocab_size=256)
    with pytest.raises(ValueError, match="action_data is empty"):
        lrft.FastProcessor.fit([], vocab_size=256)
    with pytest.raises(TypeError, match=r"action_data\[0\] must have dtype"):
        lrft.FastProcessor.fit([np.zeros((H, D), dtype=np.int32)], vocab_size=256)
    with pytest.raises(ValueError, match="action_data must be an N x H x D"):
        lrft.FastProcessor.fit(chunks[0], vocab_size=256)
    bad = chunks[:50].copy()
    bad[7, 1, 2] = np.nan
    with pytest.raises(ValueError, match=r"action_data\[7\]\[1\]\[2\]"):
        lrft.FastProcessor.fit(bad, vocab_size=256)
    with pytest.raises(TypeError, match="scale"):
        lrft.FastProcessor.fit(chunks, scale="10", vocab_size=256)
    with pytest.raises(TypeError, match="vocab_size"):
        lrft.FastProcessor.fit(chunks, vocab_size=256.0)
    with pytest.raises(ValueError):
        lrft.FastProcessor.fit(chunks, vocab_size=4)  # smaller than the alphabet
    with pytest.raises(ValueError, match="per-dimension scales"):
        lrft.FastProcessor(lrft.FastTokenizer.fit(chunks, vocab_size=256, scale=[10.0] * D), action_dim=D + 1)
