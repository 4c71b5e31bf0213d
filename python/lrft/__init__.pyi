"""Type stubs of the extension module lrft (python/src/*.cpp); docs/python.md describes the API."""

from collections.abc import Callable, Mapping, Sequence
from os import PathLike
from typing import Any, ClassVar, Literal, Optional, TypeVar, Union, overload

import numpy as np
import numpy.typing as npt

__version__: str

_Path = Union[str, PathLike[str]]
_Shape = Union[tuple[int, int], Sequence[int]]
_Ids = Union[Sequence[int], npt.ArrayLike]
_Completion = Union[str, Sequence[int], Sequence[Mapping[str, Any]], npt.ArrayLike]
_Target = Union[str, Sequence[int], Sequence[Sequence[float]], npt.ArrayLike]
_DecodeMode = Literal["strict", "reference", "pad_or_truncate", "prefix_rows"]
_Component = Literal["total", "fcr", "qacr", "ctar"]
_TargetKind = Literal["auto", "ids", "lm_ids", "actions", "text"]
_CtarAgainst = Literal["actions", "decoded"]
_FloatArray = npt.NDArray[np.floating[Any]]
_OnError = Literal["zeros", "raise"]
_ScoresT = TypeVar("_ScoresT", bound=npt.NDArray[np.floating[Any]])

class FileError(OSError, ValueError):
    file: str
    field: str

class DecodeError(ValueError):
    code: str

class FormatCheck:
    @property
    def ok(self) -> bool: ...
    @property
    def code(self) -> Optional[str]: ...
    @property
    def message(self) -> str: ...
    def __bool__(self) -> bool: ...

class FastTokenizer:
    @staticmethod
    def load(directory: _Path) -> FastTokenizer: ...
    def save(self, directory: _Path) -> None: ...
    @staticmethod
    def fit(
        chunks: npt.ArrayLike,
        *,
        vocab_size: int = 1024,
        scale: Union[float, Sequence[float]] = 10.0,
        min_frequency: int = 2,
        initial_alphabet: Literal["range", "none"] = "range",
        max_token_length: Optional[int] = 10000,
        alphabet_margin: int = 0,
        threads: int = 0,
    ) -> FastTokenizer: ...
    @property
    def shape(self) -> Optional[tuple[int, int]]: ...
    @property
    def vocab_size(self) -> int: ...
    @property
    def scale(self) -> list[float]: ...
    @property
    def min_token(self) -> int: ...
    @property
    def max_token(self) -> Optional[int]: ...
    def encode(self, chunk: npt.ArrayLike) -> list[int]: ...
    def encode_batch(self, chunks: npt.ArrayLike, *, threads: int = 0) -> list[list[int]]: ...
    def decode(self, ids: _Ids, shape: Optional[_Shape] = None, *, mode: _DecodeMode = "strict") -> npt.NDArray[np.float64]: ...
    def decode_batch(
        self,
        ids: Union[Sequence[_Ids], npt.ArrayLike],
        shape: Optional[_Shape] = None,
        *,
        mode: _DecodeMode = "strict",
        threads: int = 0,
        pad_id: Optional[int] = None,
        mask: Optional[npt.ArrayLike] = None,
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.bool_]]: ...
    def check(self, ids: _Ids, shape: Optional[_Shape] = None, *, mode: _DecodeMode = "strict") -> FormatCheck: ...
    def __eq__(self, other: object) -> bool: ...
    def __hash__(self) -> int: ...

class LmMap:
    def __init__(self) -> None: ...
    @staticmethod
    def identity() -> LmMap: ...
    @staticmethod
    def offset(offset: int) -> LmMap: ...
    @staticmethod
    def from_end(vocab_size: int, skip: int = 128) -> LmMap: ...
    @staticmethod
    def table(table: _Ids) -> LmMap: ...
    @property
    def kind(self) -> Literal["identity", "offset", "from_end", "table"]: ...
    def to_action(self, lm_id: int, action_vocab: int) -> Optional[int]: ...
    def to_lm(self, action_id: int) -> int: ...
    def to_dict(self) -> Any: ...
    def __eq__(self, other: object) -> bool: ...
    def __hash__(self) -> int: ...

class ProcessRewardOptions:
    def __init__(self, **settings: Any) -> None: ...
    @staticmethod
    def load(file: _Path) -> ProcessRewardOptions: ...
    def replace(self, **settings: Any) -> ProcessRewardOptions: ...
    def to_dict(self) -> dict[str, Any]: ...
    @property
    def alpha(self) -> float: ...
    @property
    def beta(self) -> float: ...
    @property
    def omega(self) -> float: ...
    @property
    def lambda_(self) -> float: ...
    @property
    def pose_dims(self) -> Optional[list[int]]: ...
    @property
    def gripper_dims(self) -> Optional[list[int]]: ...
    @property
    def gripper_threshold(self) -> float: ...
    @property
    def lm_map(self) -> LmMap: ...
    @property
    def eos_id(self) -> Optional[int]: ...
    @property
    def strict_utf8(self) -> bool: ...
    @property
    def decode(self) -> Literal["strict", "pad_or_truncate"]: ...
    def __eq__(self, other: object) -> bool: ...
    def __hash__(self) -> int: ...

class ProcessReward:
    def __init__(self, tokenizer: FastTokenizer, options: Optional[ProcessRewardOptions] = None, **settings: Any) -> None: ...
    @property
    def options(self) -> ProcessRewardOptions: ...
    @property
    def tokenizer(self) -> FastTokenizer: ...
    @property
    def pad_id(self) -> Optional[int]: ...
    @property
    def trailing_eos(self) -> bool: ...
    def score_batch(
        self,
        targets: Union[Sequence[_Target], npt.ArrayLike],
        completions: Union[Sequence[_Completion], npt.ArrayLike],
        shape: Optional[_Shape] = None,
        *,
        target_kind: _TargetKind = "auto",
        ctar_against: _CtarAgainst = "actions",
        strict_text: bool = True,
        threads: int = 0,
        mask: Optional[npt.ArrayLike] = None,
    ) -> dict[str, Any]: ...
    def score(
        self,
        target: _Target,
        completion: _Completion,
        shape: Optional[_Shape] = None,
        *,
        target_kind: _TargetKind = "auto",
        ctar_against: _CtarAgainst = "actions",
        strict_text: bool = True,
    ) -> dict[str, Any]: ...
    def __eq__(self, other: object) -> bool: ...

class TrlReward:
    __name__: str
    def __init__(
        self,
        tokenizer: FastTokenizer,
        options: Optional[ProcessRewardOptions] = None,
        *,
        target_column: Optional[str] = None,
        shape: Optional[_Shape] = None,
        component: _Component = "total",
        name: str = "",
        use_completion_ids: bool = False,
        strict_text: bool = True,
        ctar_against: _CtarAgainst = "actions",
        target_kind: _TargetKind = "auto",
        threads: int = 1,
        log_terms: bool = True,
        **settings: Any,
    ) -> None: ...
    def __call__(self, *args: Any, **kwargs: Any) -> list[Optional[float]]: ...
    def __getattr__(self, attr: str) -> Any: ...
    @property
    def last(self) -> Optional[dict[str, Any]]: ...
    @property
    def options(self) -> ProcessRewardOptions: ...
    @property
    def tokenizer(self) -> FastTokenizer: ...
    def __eq__(self, other: object) -> bool: ...

class VerlReward:
    def __init__(
        self,
        tokenizer: FastTokenizer,
        options: Optional[ProcessRewardOptions] = None,
        *,
        shape: Optional[_Shape] = None,
        component: _Component = "total",
        return_dict: bool = False,
        strict_text: bool = True,
        ctar_against: _CtarAgainst = "actions",
        target_kind: _TargetKind = "auto",
        threads: int = 1,
        **settings: Any,
    ) -> None: ...
    def compute_score(
        self, data_source: Any, solution_str: _Completion, ground_truth: _Target, extra_info: Any = None, **kwargs: Any
    ) -> Union[float, dict[str, Any]]: ...
    def __call__(
        self, data_source: Any, solution_str: _Completion, ground_truth: _Target, extra_info: Any = None, **kwargs: Any
    ) -> Union[float, dict[str, Any]]: ...
    def compute_score_batch(
        self,
        data_sources: Any,
        solution_strs: Union[Sequence[_Completion], npt.ArrayLike],
        ground_truths: Union[Sequence[_Target], npt.ArrayLike],
        extra_infos: Any = None,
        **kwargs: Any,
    ) -> list[Union[float, dict[str, Any]]]: ...
    @property
    def options(self) -> ProcessRewardOptions: ...
    @property
    def tokenizer(self) -> FastTokenizer: ...
    def __eq__(self, other: object) -> bool: ...

class FastLogitsProcessor:
    def __init__(
        self,
        tokenizer: FastTokenizer,
        *,
        time_horizon: Optional[int] = None,
        action_dim: Optional[int] = None,
        lm_map: Optional[LmMap] = None,
        eos_id: Optional[int] = None,
        max_new_tokens: Optional[int] = None,
    ) -> None: ...
    def __call__(self, input_ids: npt.ArrayLike, scores: _ScoresT) -> _ScoresT: ...
    def reset(self) -> None: ...
    def allowed(self, completion: _Ids) -> npt.NDArray[np.bool_]: ...
    @property
    def prompt_length(self) -> Optional[int]: ...
    @property
    def min_tokens(self) -> int: ...

class FastProcessor:
    tokenizer: FastTokenizer
    mode: _DecodeMode
    on_error: _OnError
    threads: int
    time_horizon: Optional[int]
    action_dim: Optional[int]
    called_time_horizon: Optional[int]
    called_action_dim: Optional[int]
    last_valid: Optional[npt.NDArray[np.bool_]]
    def __init__(
        self,
        tokenizer: FastTokenizer,
        *,
        time_horizon: Optional[int] = None,
        action_dim: Optional[int] = None,
        mode: _DecodeMode = "reference",
        on_error: _OnError = "zeros",
        threads: int = 1,
    ) -> None: ...
    @property
    def scale(self) -> Union[float, list[float]]: ...
    @property
    def vocab_size(self) -> int: ...
    @property
    def min_token(self) -> int: ...
    def __call__(self, action_chunk: npt.ArrayLike) -> list[list[int]]: ...
    def encode(self, action_chunk: npt.ArrayLike) -> list[list[int]]: ...
    def decode(
        self,
        tokens: Union[Sequence[_Ids], npt.ArrayLike],
        *,
        time_horizon: Optional[int] = None,
        action_dim: Optional[int] = None,
        mode: Optional[_DecodeMode] = None,
        on_error: Optional[_OnError] = None,
    ) -> npt.NDArray[np.float64]: ...
    @classmethod
    def fit(
        cls,
        action_data: Union[npt.ArrayLike, Sequence[npt.ArrayLike]],
        scale: Union[float, Sequence[float]] = 10,
        vocab_size: int = 1024,
        *,
        time_horizon: Optional[int] = None,
        action_dim: Optional[int] = None,
        min_frequency: int = 2,
        alphabet_margin: int = 0,
        mode: _DecodeMode = "reference",
        on_error: _OnError = "zeros",
        threads: int = 0,
    ) -> FastProcessor: ...
    def save_pretrained(self, save_directory: _Path, push_to_hub: bool = False) -> None: ...
    @classmethod
    def from_pretrained(
        cls,
        pretrained_model_name_or_path: _Path,
        *,
        trust_remote_code: Optional[bool] = None,
        time_horizon: Optional[int] = None,
        action_dim: Optional[int] = None,
        mode: _DecodeMode = "reference",
        on_error: _OnError = "zeros",
        threads: int = 1,
    ) -> FastProcessor: ...
    def __eq__(self, other: object) -> bool: ...
    __hash__: ClassVar[None]  # type: ignore[assignment]

def format_check(
    tokenizer: FastTokenizer,
    completion: _Completion,
    shape: Optional[_Shape] = None,
    *,
    lm_map: Optional[LmMap] = None,
    eos_id: Optional[int] = None,
    mode: _DecodeMode = "strict",
    strict_text: bool = True,
    pad_id: Optional[int] = None,
    trailing_eos: bool = True,
) -> FormatCheck: ...
def format_check_batch(
    tokenizer: FastTokenizer,
    completions: Union[Sequence[_Completion], npt.ArrayLike],
    shape: Optional[_Shape] = None,
    *,
    lm_map: Optional[LmMap] = None,
    eos_id: Optional[int] = None,
    mode: _DecodeMode = "strict",
    strict_text: bool = True,
    threads: int = 0,
    pad_id: Optional[int] = None,
    trailing_eos: bool = True,
    mask: Optional[npt.ArrayLike] = None,
) -> tuple[npt.NDArray[np.bool_], list[Optional[str]]]: ...

class GrpoOptions:
    def __init__(self, **settings: Any) -> None: ...
    @staticmethod
    def load(file: _Path) -> GrpoOptions: ...
    def replace(self, **settings: Any) -> GrpoOptions: ...
    def to_dict(self) -> dict[str, Any]: ...
    @property
    def std(self) -> Literal["sample", "population"]: ...
    @property
    def adv_eps(self) -> float: ...
    @property
    def scale(self) -> Literal["group", "batch", "none"]: ...
    @property
    def clip_low(self) -> float: ...
    @property
    def clip_high(self) -> float: ...
    @property
    def kl_coef(self) -> float: ...
    @property
    def kl(self) -> Literal["k1", "k2", "k3", "low_var_kl", "abs"]: ...
    @property
    def loss_type(self) -> Literal["grpo", "bnpo", "dr_grpo", "dapo"]: ...
    @property
    def max_len(self) -> Optional[int]: ...
    @property
    def importance(self) -> Literal["token", "sequence_sum", "sequence_mean"]: ...
    @property
    def clip_ratio_c(self) -> Optional[float]: ...
    @property
    def log_ratio_clamp(self) -> Optional[float]: ...
    def __eq__(self, other: object) -> bool: ...
    def __hash__(self) -> int: ...

def group_advantages(
    rewards: npt.ArrayLike,
    group_size: Optional[int] = None,
    *,
    group_ids: Optional[Union[Sequence[Union[int, str]], npt.ArrayLike]] = None,
    options: Optional[GrpoOptions] = None,
    **settings: Any,
) -> _FloatArray: ...
def grpo_loss(
    logp: npt.ArrayLike,
    old_logp: npt.ArrayLike,
    mask: npt.ArrayLike,
    advantages: npt.ArrayLike,
    ref_logp: Optional[npt.ArrayLike] = None,
    *,
    options: Optional[GrpoOptions] = None,
    num_items_in_batch: Optional[float] = None,
    with_grad: bool = True,
    **settings: Any,
) -> dict[str, Any]: ...
