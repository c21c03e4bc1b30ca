"""BoundKernel (tcallus/bound_kernel.py): a kernel launched with its arguments bound once
gives the bits of the ordinary call, also after its arguments change."""
import numpy as np
import pytest
import taichi as ti

from tcallus import bound_kernel, runtime
from tcallus.bound_kernel import BoundKernel


@pytest.fixture(autouse=True)
def _cpu_paths():
    """Binding is the CPU backend's path: under the device emulation kernels launch the
    ordinary way (test_emulated_device.py checks that)."""
    if not runtime.on_cpu():
        pytest.skip("bound launches are the CPU backend's path (a device is emulated)")

F64 = ti.types.ndarray(dtype=ti.f64, ndim=1)
I32 = ti.types.ndarray(dtype=ti.i32, ndim=1)


@ti.kernel
def _axpy(a: F64, b: I32, c: ti.f64, k: ti.i32, shift: ti.template(), out: F64):
    for i in range(out.shape[0]):
        out[i] += ti.sin(a[i] * c) + b[i] * k + shift


@ti.kernel
def _vec(a: ti.types.ndarray(dtype=ti.math.vec2, ndim=1), out: F64):
    for i in range(out.shape[0]):
        out[i] = a[i][0] + 2.0 * a[i][1]


def _inputs(n=37, seed=0):
    rng = np.random.default_rng(seed)
    return rng.standard_normal(n), rng.integers(-5, 5, n).astype(np.int32)


@pytest.mark.parametrize("taichi_array", [False, True])
def test_bound_launches_equal_the_ordinary_call_bit_for_bit(taichi_array):
    a, b = _inputs()
    a_arg = a
    if taichi_array:  # a Taichi ndarray's slot is set again before each launch
        a_arg = ti.ndarray(ti.f64, a.size)
        a_arg.from_numpy(a)
    out_bound, out_plain = np.zeros(a.size), np.zeros(a.size)
    launch = BoundKernel(_axpy, a_arg, b, 0.7, 3, 1, out_bound)
    assert not launch.bound
    for step, (c, k) in enumerate([(0.7, 3), (0.7, 3), (1.3, -2), (2.9, 5), (2.9, 5)]):
        if step:
            launch.update(2, c)
            launch.update(3, k)
        launch()
        _axpy(a_arg, b, c, k, 1, out_plain)
        np.testing.assert_array_equal(out_bound, out_plain)
    assert launch.bound == (runtime.current_arch() == "cpu")


def test_an_updated_array_is_the_one_written():
    a, b = _inputs()
    first, second = np.zeros(a.size), np.zeros(a.size)
    launch = BoundKernel(_axpy, a, b, 0.5, 1, 0, first)
    launch()
    launch.update(5, second)  # the same dtype and dimension: set in the bound context
    launch()
    expected = np.zeros(a.size)
    _axpy(a, b, 0.5, 1, 0, expected)
    np.testing.assert_array_equal(first, expected)
    np.testing.assert_array_equal(second, expected)
    assert launch.bound == (runtime.current_arch() == "cpu")
    # another dtype: bound again by an ordinary call, still the right result
    launch.update(0, a.astype(np.float32))
    assert not launch.bound
    with pytest.raises(Exception):  # the kernel's annotation asks for float64
        launch()


def test_a_new_template_value_compiles_its_instance():
    a, b = _inputs()
    out, ref = np.zeros(a.size), np.zeros(a.size)
    launch = BoundKernel(_axpy, a, b, 0.5, 1, 0, out)
    launch()
    launch.update(4, 2)  # the template argument: another kernel instance
    assert not launch.bound
    launch()
    _axpy(a, b, 0.5, 1, 0, ref)
    _axpy(a, b, 0.5, 1, 2, ref)
    np.testing.assert_array_equal(out, ref)


def test_an_argument_it_does_not_bind_takes_the_ordinary_call():
    a = np.arange(10.0).reshape(5, 2)
    out = np.zeros(5)
    launch = BoundKernel(_vec, a, out)
    launch()
    launch()
    assert not launch.bound  # a vector dtype
    np.testing.assert_array_equal(out, a[:, 0] + 2.0 * a[:, 1])


def test_a_new_taichi_runtime_unbinds(monkeypatch):
    a, b = _inputs()
    out, ref = np.zeros(a.size), np.zeros(a.size)
    launch = BoundKernel(_axpy, a, b, 0.5, 1, 0, out)
    launch()
    if runtime.current_arch() != "cpu":
        pytest.skip("the bound path runs on the CPU only")
    assert launch.bound
    generation = runtime.generation()
    monkeypatch.setattr(bound_kernel, "_generation", lambda: generation + 1)
    assert not launch.bound  # launched the ordinary way, then bound again
    launch()
    assert launch.bound
    _axpy(a, b, 0.5, 1, 0, ref)
    _axpy(a, b, 0.5, 1, 0, ref)
    np.testing.assert_array_equal(out, ref)


def test_launch_with_rebinds_only_what_changed():
    a, b = _inputs()
    out, ref = np.zeros(a.size), np.zeros(a.size)
    launch = BoundKernel(_axpy, a, b, 0.5, 1, 0, out)
    launch()
    other = np.zeros(a.size)
    calls = [(a, b, 0.5, 1, 0, out), (a, b, 0.9, 1, 0, out), (a, b, 0.9, 2, 0, other),
             (a, b, 0.9, 2, 3, other), (a, b, 0.9, 2, 3, other)]
    for args in calls:
        launch.launch_with(*args)
    ref_out, ref_other = np.zeros(a.size), np.zeros(a.size)
    for args in [(a, b, 0.5, 1, 0, ref_out)] + [tuple(ref_out if x is out else ref_other
                                                       if x is other else x for x in c)
                                                 for c in calls]:
        _axpy(*args)
    np.testing.assert_array_equal(out, ref_out)
    np.testing.assert_array_equal(other, ref_other)
    with pytest.raises(TypeError):
        launch.launch_with(a, b)
