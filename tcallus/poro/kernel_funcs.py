"""Small Taichi functions shared by the element kernels (:mod:`tcallus.poro.elements`,
:mod:`tcallus.poro.hex8`)."""
import taichi as ti


@ti.func
def zero_element(A: ti.template(), e: ti.i32):
    """A[e, :, :] = 0 for a (n_elements, rows, cols) ndarray."""
    for a in range(A.shape[1]):
        for b in range(A.shape[2]):
            A[e, a, b] = 0.0


@ti.func
def zero_poro_element(e: ti.i32, Ke: ti.template(), Qe: ti.template(), He: ti.template(),
                      Le: ti.template(), Me: ti.template()):
    """The five element blocks of the u-p element (K, Q, H, L, M) of element e set to 0."""
    zero_element(Ke, e)
    zero_element(Qe, e)
    zero_element(He, e)
    zero_element(Le, e)
    zero_element(Me, e)
