"""Taichi kernel launches with their arguments bound once: :class:`BoundKernel`.

Taichi's Python launch path (1.7) re-processes every argument on every call: the
template lookup of each argument, a ctypes view of each numpy array, its checks,
then one C++ call per argument. Measured on the 2-core box (``bench/launch.py``):
~65 us a launch plus ~25 us a numpy-array argument, so 0.6 ms for a kernel of 20
arrays that runs for 1-3 ms. The solvers call the same kernels on the same arrays
hundreds of times a day (the substitution of the large-strain preconditioner: 20
arguments, ~50 calls a day; the element residual and tangent: 23 arguments).

:class:`BoundKernel` makes the first call the ordinary way (Taichi compiles the
kernel and checks every argument), then keeps Taichi's launch context with the
arguments set and its compiled kernel, and launches them again; an argument that
changes between calls is set again by :meth:`BoundKernel.update` (a scalar or an
array of the same dtype and dimension). So a bound call does exactly what the
ordinary call with the same arguments does (``tests/test_bound_kernel.py`` checks
both give the same bits).

The bound path runs on the CPU only: a GPU launch copies host arrays to the device
and writes the device addresses into the launch context, which then cannot be
launched again. Anywhere else, for an argument kind it does not bind (a vector, a
struct, an ndarray with a gradient), for a kernel that returns a value, and after the
Taichi runtime was initialised again, the call is the ordinary one.
"""
from __future__ import annotations

import logging

import numpy as np

log = logging.getLogger(__name__)


def _primal(kernel):
    """The :class:`taichi.lang.kernel_impl.Kernel` behind a ``@ti.kernel`` function
    (None if Taichi's layout is not the one of 1.7)."""
    from taichi.lang.kernel_impl import Kernel

    if isinstance(kernel, Kernel):
        return kernel
    for cell in getattr(kernel, "__closure__", None) or ():
        obj = cell.cell_contents
        if isinstance(obj, Kernel) and obj.grad is not None:  # the primal holds its adjoint
            return obj
    return None


class _Unbindable(Exception):
    """An argument or a kernel the bound path does not handle: call the ordinary way."""


class BoundKernel:
    """``kernel(*args)`` launched again and again with the arguments set once.

    ``args``: the kernel's positional arguments (numpy arrays and Taichi ndarrays are
    referenced, not copied: the kernel reads and writes them in place, as an ordinary call does).
    Call the object to launch; :meth:`update` replaces one argument. ``bound``: whether
    the next call takes the bound path (False before the first call).
    """

    def __init__(self, kernel, *args):
        self.kernel = kernel
        self.args = list(args)
        self._launch = None  # (program, compiled kernel, context, generation)
        self._slots: list = []  # per argument: None (template) or (kind, ctx index)
        self._ndarrays: list = []  # (ctx index, Taichi ndarray): set before each launch
        self._failed = False

    @property
    def bound(self) -> bool:
        return self._launch is not None and self._launch[3] == _generation()

    def __call__(self) -> None:
        if self.bound:
            prog, compiled, ctx, _ = self._launch
            # a launch leaves a Taichi ndarray's slot of the context unusable (the CPU
            # launcher writes the allocation's raw address over it, which the next
            # launch would take for an allocation), so those are set again each time
            for idx, value in self._ndarrays:
                ctx.set_arg_ndarray(idx, value.arr)
            prog.launch_kernel(compiled, ctx)
            return
        self.kernel(*self.args)  # compiles and checks the arguments
        if not self._failed:
            try:
                self._bind()
            except (_Unbindable, ImportError, AttributeError) as exc:  # Taichi other than 1.7
                self._failed = True
                log.debug("kernel %s launched the ordinary way: %s",
                          getattr(self.kernel, "__name__", self.kernel), exc)

    def launch_with(self, *args) -> None:
        """Launch with ``args``: those that differ from the bound ones (another object
        for an array, another value for a scalar or a template argument) are
        updated first, so a caller may pass its full argument list each time."""
        if len(args) != len(self.args):
            raise TypeError(f"{len(self.args)} arguments bound, {len(args)} given")
        for i, (new, old) in enumerate(zip(args, self.args)):
            if new is old:
                continue
            if isinstance(new, np.ndarray) or isinstance(old, np.ndarray) \
                    or type(new) is not type(old) or new != old:
                self.update(i, new)
        self()

    def update(self, index: int, value) -> None:
        """Replace argument ``index`` by ``value`` for the next calls (a scalar, or an
        array of the same dtype and dimension: set in the bound context; anything
        else: the next call binds again)."""
        old = self.args[index]
        self.args[index] = value
        if not self.bound:
            return
        slot = self._slots[index]
        ctx = self._launch[2]
        if slot is None:  # a template argument: another kernel instance
            self._launch = None
        elif slot[0] == "array":
            if (isinstance(value, np.ndarray) and isinstance(old, np.ndarray)
                    and value.dtype == old.dtype and value.ndim == old.ndim
                    and value.flags.c_contiguous):
                ctx.set_arg_external_array_with_shape(slot[1], int(value.ctypes.data),
                                                      value.nbytes, value.shape, 0)
            else:
                self._launch = None
        elif slot[0] == "ndarray":
            if (type(value) is type(old) and value.dtype == old.dtype
                    and len(value.shape) == len(old.shape) and value.grad is None):
                self._ndarrays = [(i, v) if i != slot[1] else (i, value)
                                  for i, v in self._ndarrays]
            else:
                self._launch = None
        elif slot[0] == "float":
            ctx.set_arg_float(slot[1], float(value))
        elif slot[0] == "int":
            ctx.set_arg_int(slot[1], int(value))
        else:  # pragma: no cover - the kinds above are all _bind makes
            self._launch = None

    def _bind(self) -> None:
        from taichi.lang import impl
        from taichi.lang._ndarray import Ndarray
        from taichi.lang.util import cook_dtype
        from taichi.types import ndarray_type, primitive_types, template
        from taichi.types.utils import is_signed

        from . import runtime

        if not runtime.on_cpu():
            raise _Unbindable("not on the CPU (or emulating a device)")
        primal = _primal(self.kernel)
        if primal is None or primal.return_type is not None or \
                getattr(primal, "has_print", False):
            raise _Unbindable("no plain Taichi kernel without a return value")
        if len(self.args) != len(primal.arguments):
            raise _Unbindable("arguments left to their defaults")
        key = primal.ensure_compiled(*self.args)
        t_kernel = primal.compiled_kernels[key]
        ctx = t_kernel.make_launch_context()
        slots = []
        ndarrays = []
        n_templates = 0
        for i, (value, arg) in enumerate(zip(self.args, primal.arguments)):
            anno = arg.annotation
            if isinstance(anno, template):
                n_templates += 1
                slots.append(None)
                continue
            idx = (i - n_templates,)
            if isinstance(anno, ndarray_type.NdarrayType) and isinstance(value, Ndarray):
                if value.grad is not None:
                    raise _Unbindable(f"argument {arg.name} has a gradient")
                slots.append(("ndarray", idx))
                ndarrays.append((idx, value))
            elif isinstance(anno, ndarray_type.NdarrayType):
                if not (isinstance(value, np.ndarray) and value.flags.c_contiguous):
                    raise _Unbindable(f"argument {arg.name} is not a C-contiguous numpy array")
                if anno.dtype is not None and id(anno.dtype) not in primitive_types.type_ids:
                    raise _Unbindable(f"argument {arg.name} has a vector or matrix dtype")
                ctx.set_arg_external_array_with_shape(idx, int(value.ctypes.data),
                                                      value.nbytes, value.shape, 0)
                slots.append(("array", idx))
            elif id(anno) in primitive_types.real_type_ids:
                ctx.set_arg_float(idx, float(value))
                slots.append(("float", idx))
            elif id(anno) in primitive_types.integer_type_ids:
                if not is_signed(cook_dtype(anno)):
                    raise _Unbindable(f"argument {arg.name} is unsigned")
                ctx.set_arg_int(idx, int(value))
                slots.append(("int", idx))
            else:
                raise _Unbindable(f"argument {arg.name} of kind {anno!r}")
        prog = impl.get_runtime().prog
        compiled = prog.compile_kernel(prog.config(), prog.get_device_caps(), t_kernel)
        self._slots = slots
        self._ndarrays = ndarrays
        self._launch = (prog, compiled, ctx, _generation())


def _generation() -> int:
    from . import runtime

    return runtime.generation()


class BoundLaunches:
    """The bound launches of one owner, by name: :meth:`launch` binds ``kernel(*args)``
    on its first call under a name and afterwards launches it with ``args``, rebinding
    only the arguments that changed (:meth:`BoundKernel.launch_with`)."""

    def __init__(self):
        self._launches: dict = {}

    def __getitem__(self, name) -> BoundKernel:
        return self._launches[name]

    def launch(self, name, kernel, *args) -> None:
        """kernel(*args), bound under ``name``."""
        bound = self._launches.get(name)
        if bound is None:
            bound = self._launches[name] = BoundKernel(kernel, *args)
            bound()
        else:
            bound.launch_with(*args)
