"""The array type of the numerics: NumPy's typing of a float64 array (shapes are in the docstrings)."""

from typing import TypeAlias

import numpy as np
from numpy.typing import NDArray

#: a float64 array of any shape
FloatArray: TypeAlias = NDArray[np.float64]
#: a mask of any shape
BoolArray: TypeAlias = NDArray[np.bool_]
