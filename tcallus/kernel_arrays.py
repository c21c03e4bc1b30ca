"""Arrays for Taichi kernel arguments that cost no copies on the CPU.

On the CPU backend Taichi passes a numpy array to a kernel by pointer (the kernel
reads and writes the host memory itself), so a numpy array needs none of the
``from_numpy`` / ``to_numpy`` copies of a ``ti.ndarray`` (each a kernel launch: measured
0.3-1.6 ms for the (elements, 8, 8) blocks of the default 2D grid, ~12 ms a small-strain
day in 17 copies). On a GPU backend a numpy argument would be copied to the device and
back at every launch, so there the arrays are Taichi ndarrays on the device.

:func:`kernel_array` makes one; :func:`fill` writes host values into it and
:func:`host` reads it back (a copy only where it lives on the device, or when asked).
"""
from __future__ import annotations

import numpy as np

from .runtime import on_cpu

_TI_DTYPES = {np.dtype(np.float64): "f64", np.dtype(np.float32): "f32",
              np.dtype(np.int32): "i32", np.dtype(np.int64): "i64"}
_NP_DTYPES = {v: k for k, v in _TI_DTYPES.items()}


def kernel_array(shape, dtype=np.float64):
    """A zeroed array of ``shape`` for kernel arguments: numpy on the CPU, a Taichi
    ndarray on a GPU backend (an empty one stays numpy there: Taichi makes no ndarray
    of size 0, and an empty host argument copies nothing)."""
    dtype = np.dtype(dtype)
    if on_cpu() or int(np.prod(shape, dtype=np.int64)) == 0:
        return np.zeros(shape, dtype=dtype)
    import taichi as ti

    return ti.ndarray(getattr(ti, _TI_DTYPES[dtype]), shape)


def fill(arr, values) -> None:
    """arr = ``values`` (broadcast on the host; a copy to the device otherwise)."""
    if isinstance(arr, np.ndarray):
        arr[...] = values
    else:
        arr.from_numpy(np.ascontiguousarray(values, dtype=_numpy_dtype(arr)))


def host(arr, copy: bool = False) -> np.ndarray:
    """The values of ``arr`` as a numpy array: ``arr`` itself on the host unless ``copy``
    (then a copy the next kernel launch does not overwrite); a copy from the device."""
    if isinstance(arr, np.ndarray):
        return arr.copy() if copy else arr
    return arr.to_numpy()


def _numpy_dtype(arr) -> np.dtype:
    name = str(arr.dtype).rsplit(".", 1)[-1]
    return _NP_DTYPES.get(name, np.dtype(np.float64))
