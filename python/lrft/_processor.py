"""lrft.FastProcessor: the call interface of Physical Intelligence's UniversalActionProcessor
(the FAST tokenizer of physical-intelligence/fast) on lrft's FastTokenizer.

Code written against the reference works by changing the import: ``processor(chunks)`` returns
one token list per chunk, ``processor.decode(tokens, time_horizon=, action_dim=)`` returns a
batch of chunks, ``FastProcessor.fit(...)`` returns a fitted processor and
``save_pretrained`` / ``from_pretrained`` write and read a local Hugging Face directory. What
the reference does with a chunk that does not decode (a zero chunk and a printed message) is the
mode ``on_error="zeros"`` (the default, logged through the ``lrft`` logger); ``on_error="raise"``
raises ``lrft.DecodeError`` instead, and ``mode="strict"`` applies lrft's strict format check.
"""

import collections.abc as _abc
import json
import logging
import math
import os
from typing import Any, Optional, Union

import numpy as np

from .lrft import DecodeError, FastTokenizer  # type: ignore[import]  # the extension (typed in __init__.pyi)

_LOG = logging.getLogger("lrft")
_MODES = ("reference", "strict", "pad_or_truncate", "prefix_rows")
_ON_ERROR = ("zeros", "raise")


def _type_name(obj: Any) -> str:
    return type(obj).__name__


def _check_choice(value: Any, name: str, choices: _abc.Sequence[str]) -> str:
    if not isinstance(value, str):
        raise TypeError(f"{name} must be one of {', '.join(map(repr, choices))}, got {_type_name(value)}")
    if value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, choices))}, got {value!r}")
    return value


def _check_size(value: Any, name: str) -> Optional[int]:
    """None, or a positive int (not a bool); a numpy integer is taken as an int."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be a positive int or None, got {_type_name(value)}")
    if value <= 0:
        raise ValueError(f"{name} must be positive, got {int(value)}")
    return int(value)


def _float_array(obj: Any, name: str) -> np.ndarray:
    """obj as a numpy array of dtype float64 or float32 without reinterpreting it: a numpy array,
    an object with __array__ (a CPU torch tensor) or a buffer. Lists are refused, as elsewhere
    in lrft."""
    if isinstance(obj, np.ndarray):
        a = obj
    else:
        readable = hasattr(obj, "__array__")
        if not readable and not isinstance(obj, (list, tuple, str, bytes)):
            try:
                memoryview(obj)
                readable = True
            except TypeError:
                readable = False
        if not readable:
            raise TypeError(
                f"{name} must be a float64 or float32 array (numpy, a CPU tensor or a buffer), got {_type_name(obj)}"
            )
        try:
            a = np.asarray(obj)
        except Exception as e:  # a tensor that requires grad, on a GPU, ...
            raise TypeError(f"{name} cannot be read as a numpy array ({e}); pass a CPU array (tensor.detach().cpu())") from e
    if a.dtype not in (np.float64, np.float32):
        raise TypeError(f"{name} must have dtype float64 or float32, got {a.dtype}")
    return a


def _index_text(name: str, index: _abc.Sequence[int]) -> str:
    return name + "".join(f"[{int(i)}]" for i in index)


def _as_chunks(action_chunk: Any, name: str) -> np.ndarray:
    """A C-contiguous N x H x D float64 copy or view of one H x D chunk or a batch of them."""
    a = _float_array(action_chunk, name)
    if a.ndim not in (2, 3):
        raise ValueError(
            f"{name} must have 2 (time x action_dim) or 3 (batch x time x action_dim) dimensions, got shape {a.shape}"
        )
    if 0 in a.shape:
        raise ValueError(f"{name} is empty (shape {a.shape})")
    finite = np.isfinite(a)
    if not finite.all():
        where = tuple(np.argwhere(~finite)[0])
        raise ValueError(f"{_index_text(name, where)} = {a[where]} is not finite")
    if a.ndim == 2:
        a = a[None]
    return np.ascontiguousarray(a, dtype=np.float64)


def _renamed(error: Exception, old: str, new: str) -> Exception:
    """The same kind of exception with its message's leading argument name replaced."""
    text = str(error)
    if text.startswith(old):
        text = new + text[len(old):]
    else:
        text = f"{new}: {text}"
    out = type(error)(text)
    if hasattr(error, "code"):
        out.code = error.code  # type: ignore[attr-defined]
    return out


def _token_rows(tokens: Any) -> list:
    """The id sequences of `tokens`: a list or tuple of id lists (or 1-D integer arrays), or a
    2-D integer array (one row per chunk)."""
    if isinstance(tokens, (list, tuple)):
        rows = list(tokens)
        for i, row in enumerate(rows):
            if isinstance(row, (int, np.integer)):
                raise TypeError(
                    f"tokens must be a list of token-id lists, one per chunk; tokens[{i}] is an int "
                    "(for one chunk pass [ids])"
                )
        return rows
    if isinstance(tokens, (str, bytes)) or not (isinstance(tokens, np.ndarray) or hasattr(tokens, "__array__")):
        raise TypeError(f"tokens must be a list of token-id lists or a 2-D integer array, got {_type_name(tokens)}")
    a = np.asarray(tokens)
    if a.dtype.kind not in "iu":
        raise TypeError(f"tokens must hold integer token ids, got an array of dtype {a.dtype}")
    if a.ndim != 2:
        raise ValueError(
            f"tokens must be a 2-D integer array (one row per chunk), got {a.ndim} dimension(s)"
            + ("; for one chunk pass [ids]" if a.ndim == 1 else "")
        )
    return [np.ascontiguousarray(row) for row in a]


class FastProcessor:
    """The FAST action tokenizer with UniversalActionProcessor's interface, on lrft.FastTokenizer.

    FastProcessor(tokenizer, *, time_horizon=None, action_dim=None, mode="reference",
    on_error="zeros", threads=1). time_horizon and action_dim default to the tokenizer's shape
    (processor_config.json); decode() takes them per call too and, as the reference, remembers
    the last chunk shape it encoded or decoded. mode is the decode mode of lrft.FastTokenizer
    ('reference' accepts exactly what the reference decodes; 'strict', 'pad_or_truncate',
    'prefix_rows'); on_error says what decode() does with token lists that do not decode:
    'zeros' (the reference's zero chunk, with a warning on the 'lrft' logger) or 'raise'
    (lrft.DecodeError naming the list).
    """

    def __init__(
        self,
        tokenizer: FastTokenizer,
        *,
        time_horizon: Optional[int] = None,
        action_dim: Optional[int] = None,
        mode: str = "reference",
        on_error: str = "zeros",
        threads: int = 1,
    ) -> None:
        if not isinstance(tokenizer, FastTokenizer):
            raise TypeError(f"tokenizer must be an lrft.FastTokenizer, got {_type_name(tokenizer)}")
        self.tokenizer = tokenizer
        shape = tokenizer.shape
        horizon = _check_size(time_horizon, "time_horizon")
        dim = _check_size(action_dim, "action_dim")
        if horizon is None and shape is not None:
            horizon = shape[0]
        if dim is None and shape is not None:
            dim = shape[1]
        if dim is not None and len(tokenizer.scale) > 1 and dim != len(tokenizer.scale):
            raise ValueError(f"action_dim {dim} does not match the tokenizer's {len(tokenizer.scale)} per-dimension scales")
        self.mode = _check_choice(mode, "mode", _MODES)
        self.on_error = _check_choice(on_error, "on_error", _ON_ERROR)
        if isinstance(threads, bool) or not isinstance(threads, int) or threads < 0:
            raise ValueError(f"threads must be an int >= 0 (0: all cores), got {threads!r}")
        self.threads = threads
        # As the reference: the shape decode() uses, in order of priority, is decode's arguments,
        # these (set by the constructor and by each decode), and the last shape encoded.
        self.time_horizon: Optional[int] = horizon
        self.action_dim: Optional[int] = dim
        self.called_time_horizon: Optional[int] = horizon
        self.called_action_dim: Optional[int] = dim
        self.last_valid: Optional[np.ndarray] = None

    # --- the tokenizer's settings, under the reference's names ---------------------------------

    @property
    def scale(self) -> Union[float, list]:
        """The quantization scale: a float, or a list with one per dimension (lrft only)."""
        s = self.tokenizer.scale
        return s[0] if len(s) == 1 else list(s)

    @property
    def vocab_size(self) -> int:
        """The number of token ids."""
        return self.tokenizer.vocab_size

    @property
    def min_token(self) -> int:
        """The smallest quantized DCT coefficient (the offset of the alphabet)."""
        return self.tokenizer.min_token

    # --- encode and decode -----------------------------------------------------------------------

    def __call__(self, action_chunk: Any) -> list:
        """Encodes a batch of chunks (N x H x D, or one H x D chunk as a batch of one) into one
        list of token ids per chunk. float64 or float32; NaN, infinities, other dtypes and shapes
        raise (ValueError / TypeError naming action_chunk and the position)."""
        chunks = _as_chunks(action_chunk, "action_chunk")
        try:
            tokens = self.tokenizer.encode_batch(chunks, threads=self.threads)
        except ValueError as e:
            raise _renamed(e, "chunks", "action_chunk") from None
        self.called_time_horizon = int(chunks.shape[1])
        self.called_action_dim = int(chunks.shape[2])
        return tokens

    def encode(self, action_chunk: Any) -> list:
        """The same as calling the processor."""
        return self(action_chunk)

    def decode(
        self,
        tokens: Any,
        *,
        time_horizon: Optional[int] = None,
        action_dim: Optional[int] = None,
        mode: Optional[str] = None,
        on_error: Optional[str] = None,
    ) -> np.ndarray:
        """Decodes token lists (one per chunk) into an N x H x D float64 array.

        time_horizon / action_dim: the chunk shape; default, as the reference, the shape last
        given to decode, or the constructor's, or the last one encoded. mode and on_error
        default to the processor's. With on_error='zeros' a list that does not decode gives a
        zero chunk and a warning on the 'lrft' logger; with 'raise', lrft.DecodeError (whose
        .code is the reason) naming the first such list. self.last_valid holds which of the
        lists of the last call decoded.
        """
        horizon = _check_size(time_horizon, "time_horizon") or self.time_horizon or self.called_time_horizon
        dim = _check_size(action_dim, "action_dim") or self.action_dim or self.called_action_dim
        if horizon is None or dim is None:
            raise ValueError(
                "decode: the chunk shape is unknown: pass time_horizon and action_dim, or encode a chunk first"
            )
        mode = self.mode if mode is None else _check_choice(mode, "mode", _MODES)
        on_error = self.on_error if on_error is None else _check_choice(on_error, "on_error", _ON_ERROR)
        rows = _token_rows(tokens)
        self.time_horizon = self.called_time_horizon = horizon
        self.action_dim = self.called_action_dim = dim
        shape = (horizon, dim)
        if not rows:
            self.last_valid = np.zeros(0, dtype=bool)
            return np.zeros((0, horizon, dim))
        try:
            chunks, valid = self.tokenizer.decode_batch(rows, shape, mode=mode, threads=self.threads)
        except (TypeError, ValueError) as e:
            raise _renamed(e, "ids", "tokens") from None
        self.last_valid = valid
        if valid.all():
            return chunks
        bad = np.flatnonzero(~valid)
        first = int(bad[0])
        check = self.tokenizer.check(rows[first], shape, mode=mode)
        reason = f"tokens[{first}] does not decode to a {horizon} x {dim} chunk ({check.code}: {check.message})"
        if on_error == "raise":
            error = DecodeError(reason)
            error.code = check.code  # type: ignore[attr-defined]
            raise error
        _LOG.warning(
            "FastProcessor.decode: %d of %d token lists do not decode; they are zero chunks: %s%s",
            len(bad),
            len(rows),
            reason,
            "" if len(bad) == 1 else f" (and tokens{[int(i) for i in bad[1:8]]}{', ...' if len(bad) > 8 else ''})",
        )
        return chunks

    # --- fit, save and load ----------------------------------------------------------------------

    @classmethod
    def fit(
        cls,
        action_data: Any,
        scale: Union[float, _abc.Sequence[float]] = 10,
        vocab_size: int = 1024,
        *,
        time_horizon: Optional[int] = None,
        action_dim: Optional[int] = None,
        min_frequency: int = 2,
        alphabet_margin: int = 0,
        mode: str = "reference",
        on_error: str = "zeros",
        threads: int = 0,
    ) -> "FastProcessor":
        """Fits the tokenizer to chunks as the reference's fit: action_data is an N x H x D float
        array or a list of H x D arrays (of one shape: lrft fits chunks of one shape). scale: a
        float, or (lrft only) one per dimension; alphabet_margin widens the alphabet by that many
        coefficients on each side (0, the reference's). Returns a fitted FastProcessor."""
        if isinstance(action_data, (list, tuple)):
            if not action_data:
                raise ValueError("action_data is empty")
            arrays = [_float_array(a, f"action_data[{i}]") for i, a in enumerate(action_data)]
            for i, a in enumerate(arrays):
                if a.ndim != 2:
                    raise ValueError(f"action_data[{i}] must be a time x action_dim array, got shape {a.shape}")
                if a.shape != arrays[0].shape:
                    raise ValueError(
                        f"action_data[{i}] has shape {a.shape}, action_data[0] {arrays[0].shape}: "
                        "lrft fits chunks of one shape"
                    )
            data = np.stack([np.asarray(a, dtype=np.float64) for a in arrays])
        else:
            data = _float_array(action_data, "action_data")
            if data.ndim != 3:
                raise ValueError(f"action_data must be an N x H x D array or a list of H x D arrays, got shape {data.shape}")
        data = _as_chunks(data, "action_data")
        if isinstance(scale, (list, tuple, np.ndarray)):
            scale_arg: Union[float, list] = [float(s) for s in scale]
        elif isinstance(scale, (int, float, np.floating, np.integer)) and not isinstance(scale, bool):
            scale_arg = float(scale)
        else:
            raise TypeError(f"scale must be a float or a sequence of floats, got {_type_name(scale)}")
        if isinstance(vocab_size, bool) or not isinstance(vocab_size, (int, np.integer)):
            raise TypeError(f"vocab_size must be an int, got {_type_name(vocab_size)}")
        tokenizer = FastTokenizer.fit(
            data,
            vocab_size=int(vocab_size),
            scale=scale_arg,
            min_frequency=min_frequency,
            alphabet_margin=alphabet_margin,
            threads=threads,
        )
        processor = cls(tokenizer, mode=mode, on_error=on_error)
        # As the reference: the shape is what fit was given (None: the shape of the chunks
        # encoded last), not the fitting data's.
        processor.time_horizon = processor.called_time_horizon = _check_size(time_horizon, "time_horizon")
        processor.action_dim = processor.called_action_dim = _check_size(action_dim, "action_dim")
        return processor

    def save_pretrained(self, save_directory: Union[str, "os.PathLike[str]"], push_to_hub: bool = False) -> None:
        """Writes the processor as a Hugging Face directory (tokenizer.json, processor_config.json,
        tokenizer_config.json, special_tokens_map.json) that lrft.FastProcessor.from_pretrained,
        lrft.FastTokenizer.load and Hugging Face tokenizers read. It holds no Python code and so
        claims none: processor_config.json has no auto_map, and AutoProcessor cannot load it
        without the reference's processing_action_tokenizer.py (see docs/python.md)."""
        if push_to_hub:
            raise NotImplementedError("FastProcessor.save_pretrained writes a local directory only (push_to_hub=False)")
        if not isinstance(save_directory, (str, os.PathLike)):
            raise TypeError(f"save_directory must be a str or a path, got {_type_name(save_directory)}")
        os.makedirs(save_directory, exist_ok=True)
        self.tokenizer.save(save_directory)
        config_file = os.path.join(save_directory, "processor_config.json")
        with open(config_file, encoding="utf-8") as f:
            config = json.load(f)
        config["time_horizon"] = self.time_horizon
        config["action_dim"] = self.action_dim
        with open(config_file, "w", encoding="utf-8") as f:
            json.dump(config, f, indent=2, sort_keys=True)
            f.write("\n")

    @classmethod
    def from_pretrained(
        cls,
        pretrained_model_name_or_path: Union[str, "os.PathLike[str]"],
        *,
        trust_remote_code: Optional[bool] = None,
        time_horizon: Optional[int] = None,
        action_dim: Optional[int] = None,
        mode: str = "reference",
        on_error: str = "zeros",
        threads: int = 1,
    ) -> "FastProcessor":
        """Loads a local FAST directory (physical-intelligence/fast or FAST+ downloaded, or one that
        save_pretrained or FastTokenizer.save wrote). trust_remote_code is accepted for code
        written against AutoProcessor and ignored: no code from the directory is run."""
        del trust_remote_code
        if not isinstance(pretrained_model_name_or_path, (str, os.PathLike)):
            raise TypeError(
                f"pretrained_model_name_or_path must be a str or a path, got {_type_name(pretrained_model_name_or_path)}"
            )
        if not os.path.isdir(pretrained_model_name_or_path):
            raise FileNotFoundError(
                f"FastProcessor.from_pretrained reads a local directory; {os.fspath(pretrained_model_name_or_path)!r} "
                "is none (download a hub repository first, e.g. huggingface_hub.snapshot_download)"
            )
        tokenizer = FastTokenizer.load(pretrained_model_name_or_path)
        return cls(
            tokenizer, time_horizon=time_horizon, action_dim=action_dim, mode=mode, on_error=on_error, threads=threads
        )

    # --- Python protocols ------------------------------------------------------------------------

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, FastProcessor):
            return NotImplemented
        return (
            self.tokenizer == other.tokenizer
            and self.time_horizon == other.time_horizon
            and self.action_dim == other.action_dim
            and self.mode == other.mode
            and self.on_error == other.on_error
        )

    __hash__ = None  # type: ignore[assignment]  # mutable (the remembered shape)

    def __repr__(self) -> str:
        scale = self.scale
        scale_text = f"{scale:g}" if isinstance(scale, float) and math.isfinite(scale) else repr(scale)
        return (
            f"FastProcessor(vocab_size={self.vocab_size}, scale={scale_text}, min_token={self.min_token}, "
            f"time_horizon={self.time_horizon}, action_dim={self.action_dim}, mode={self.mode!r}, "
            f"on_error={self.on_error!r})"
        )
