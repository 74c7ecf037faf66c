"""The array types flm's signatures name, in one place."""

from __future__ import annotations

from typing import Any, TypeAlias

import numpy as np
from numpy.typing import NDArray

__all__ = ["FloatArray"]

#: real arrays; any float dtype (numpy's own functions are typed as returning floating[Any])
FloatArray: TypeAlias = NDArray[np.floating[Any]]
