"""What the on-the-fly step operators share (:mod:`.axisym_operator`, :mod:`.hex8_operator`):
the numpy-level product around their device kernel."""
import numpy as np


class OnTheFlyOperator:
    """Subclasses set ``n``, ``serial``, ``_host`` (a CPU arch: numpy arrays are the
    kernel's memory), ``x`` / ``y`` (device vectors of n + 1) and ``_xe`` (a host vector of
    n + 1, its last entry 0), and define ``apply_device(x, y, block)``."""

    def matvec(self, x: np.ndarray, block: str = "full") -> np.ndarray:
        """A x, or the block ``block`` of it ("full", "u" K u, "p" -C p, "coupling" -Q p;
        numpy in and out: on the CPU the kernel reads and writes the numpy arrays in
        place, elsewhere they are copied to the device and back)."""
        xe = self._xe
        xe[:-1] = x
        ye = np.empty(self.n + 1)
        if self.serial or self._host:
            self.apply_device(xe, ye, block)
        else:
            self.x.from_numpy(xe)
            self.apply_device(self.x, self.y, block)
            ye = self.y.to_numpy()
        return ye[:self.n]
