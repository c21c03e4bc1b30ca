"""What the on-the-fly step operators share (:mod:`.axisym_operator`, :mod:`.hex8_operator`):
the numpy-level product around their device kernel."""
import numpy as np

from ..bound_kernel import BoundLaunches


class OnTheFlyOperator:
    """Subclasses set ``n``, ``serial``, ``_host`` (a CPU arch: numpy arrays are the
    kernel's memory), ``x`` / ``y`` (device vectors of n + 1) and ``_xe`` (a host vector of
    n + 1, its last entry 0), and define ``step_call(x, y, block)``: (kernel, arguments)
    of the product y = A x."""

    def apply_device(self, x, y, block: str = "full") -> None:
        """y = A x on device vectors of n + 1 entries (``block``: "full", or "u" K u,
        "p" -C p, "coupling" -Q p, the other rows 0)."""
        kernel, args = self.step_call(x, y, block)
        kernel(*args)

    def matvec(self, x: np.ndarray, block: str = "full") -> np.ndarray:
        """A x, or the block ``block`` of it ("full", "u" K u, "p" -C p, "coupling" -Q p;
        numpy in and out: on the CPU the kernel reads and writes the numpy arrays in
        place, its arguments bound once per block (:mod:`tcallus.bound_kernel`: ~0.3 ms
        of Taichi's argument handling a product); elsewhere they are copied to the device
        and back)."""
        xe = self._xe
        xe[:-1] = x
        if self.serial or self._host:
            if getattr(self, "_ye", None) is None:  # the bound launches' output buffer
                self._ye = np.empty(self.n + 1)
                self._launches = BoundLaunches()
            ye = self._ye
            kernel, args = self.step_call(xe, ye, block)
            self._launches.launch(block, kernel, *args)
            return ye[:self.n].copy()
        self.x.from_numpy(xe)
        self.apply_device(self.x, self.y, block)
        return self.y.to_numpy()[:self.n]
