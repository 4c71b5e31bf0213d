"""lrft: FAST action tokenization, the LifeLong-RFT process reward and GRPO math on numpy arrays,
with reward functions for TRL's GRPOTrainer and verl (docs/python.md).

The package: the extension module lrft.lrft, re-exported here, the pure-Python FastProcessor
(lrft/_processor.py) and the type stubs.
"""

from .lrft import *  # noqa: F401,F403
from .lrft import __doc__, __version__  # noqa: F401
from ._processor import FastProcessor  # noqa: F401
