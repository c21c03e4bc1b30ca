"""The few BLAS/LAPACK calls of the multifrontal factorisation, without the GIL.

scipy's ``scipy.linalg.blas`` / ``lapack`` wrappers hold the GIL during the
call, which serialises threads that factorise independent subtrees. The same
routines are exported as C function pointers by ``scipy.linalg.cython_blas``
and ``cython_lapack`` (a stable scipy API); calling them through ctypes
releases the GIL. Arguments are Fortran-order float64 blocks given as
(array, row, col, rows, cols): a sub-block of a Fortran-contiguous 2-D array.
"""
from __future__ import annotations

import ctypes

import numpy as np
from scipy.linalg import cython_blas, cython_lapack

_c_int_p = ctypes.POINTER(ctypes.c_int)
_c_dbl_p = ctypes.POINTER(ctypes.c_double)
_char = ctypes.c_char_p
_ptr = ctypes.c_void_p

_get_name = ctypes.pythonapi.PyCapsule_GetName
_get_name.restype = ctypes.c_char_p
_get_name.argtypes = [ctypes.py_object]
_get_ptr = ctypes.pythonapi.PyCapsule_GetPointer
_get_ptr.restype = ctypes.c_void_p
_get_ptr.argtypes = [ctypes.py_object, ctypes.c_char_p]


def _fn(module, name, argtypes):
    cap = module.__pyx_capi__[name]
    return ctypes.CFUNCTYPE(None, *argtypes)(_get_ptr(cap, _get_name(cap)))


_dpotrf = _fn(cython_lapack, "dpotrf", [_char, _c_int_p, _ptr, _c_int_p, _c_int_p])
_dtrsm = _fn(cython_blas, "dtrsm", [_char, _char, _char, _char, _c_int_p, _c_int_p, _c_dbl_p,
                                    _ptr, _c_int_p, _ptr, _c_int_p])
_dsyrk = _fn(cython_blas, "dsyrk", [_char, _char, _c_int_p, _c_int_p, _c_dbl_p, _ptr, _c_int_p,
                                    _c_dbl_p, _ptr, _c_int_p])


def _addr(a: np.ndarray, i: int, j: int) -> int:
    return a.ctypes.data + 8 * (i + j * a.shape[0])


def _check(a: np.ndarray) -> None:
    if a.dtype != np.float64 or not a.flags.f_contiguous or a.ndim != 2:
        raise TypeError("Fortran-contiguous float64 2-D array required")  # pragma: no cover


def potrf_lower(a: np.ndarray, i: int, n: int) -> int:
    """Cholesky in place of the n x n block at (i, i) (lower triangle). Returns
    LAPACK's info: 0 ok, k > 0 the leading minor of order k is not positive."""
    _check(a)
    if n == 0:
        return 0
    info = ctypes.c_int(0)
    _dpotrf(b"L", ctypes.byref(ctypes.c_int(n)), _addr(a, i, i),
            ctypes.byref(ctypes.c_int(a.shape[0])), ctypes.byref(info))
    return int(info.value)


def trsm_right_lower_t(a: np.ndarray, l0: int, n: int, b0: tuple[int, int], m: int) -> None:
    """B := B L^-T in place: L the n x n lower block at (l0, l0) of ``a``, B the
    m x n block of ``a`` at ``b0``."""
    _check(a)
    if n == 0 or m == 0:
        return
    lda = ctypes.c_int(a.shape[0])
    _dtrsm(b"R", b"L", b"T", b"N", ctypes.byref(ctypes.c_int(m)), ctypes.byref(ctypes.c_int(n)),
           ctypes.byref(ctypes.c_double(1.0)), _addr(a, l0, l0), ctypes.byref(lda),
           _addr(a, *b0), ctypes.byref(lda))


def syrk_lower(a: np.ndarray, c0: int, n: int, g0: tuple[int, int], k: int,
               alpha: float, beta: float) -> None:
    """C := alpha G G^T + beta C (lower triangle): C the n x n block at (c0, c0),
    G the n x k block at ``g0``, both in ``a``."""
    _check(a)
    if n == 0:
        return
    if k == 0:
        if beta != 1.0:
            blk = a[c0:c0 + n, c0:c0 + n]
            blk *= beta
        return
    lda = ctypes.c_int(a.shape[0])
    _dsyrk(b"L", b"N", ctypes.byref(ctypes.c_int(n)), ctypes.byref(ctypes.c_int(k)),
           ctypes.byref(ctypes.c_double(alpha)), _addr(a, *g0), ctypes.byref(lda),
           ctypes.byref(ctypes.c_double(beta)), _addr(a, c0, c0), ctypes.byref(lda))


def syrk_into(c: np.ndarray, a: np.ndarray, g0: tuple[int, int], k: int,
              alpha: float, beta: float) -> None:
    """C := alpha G G^T + beta C (lower triangle): C the whole square array ``c``, G the
    c.shape[0] x k block of ``a`` at ``g0``."""
    _check(c)
    _check(a)
    n = c.shape[0]
    if n == 0 or k == 0:
        if n and beta != 1.0:
            c *= beta
        return
    _dsyrk(b"L", b"N", ctypes.byref(ctypes.c_int(n)), ctypes.byref(ctypes.c_int(k)),
           ctypes.byref(ctypes.c_double(alpha)), _addr(a, *g0), ctypes.byref(ctypes.c_int(a.shape[0])),
           ctypes.byref(ctypes.c_double(beta)), _addr(c, 0, 0), ctypes.byref(ctypes.c_int(n)))
