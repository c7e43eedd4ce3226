"""What a plot needs of a long series: the part in view, at most two points per pixel column.

:class:`Series` is an append-only series with ascending x (time, cycle number) that keeps, as
rows arrive, the minimum and maximum of every block of ``BLOCK`` samples. A view of n samples
then costs O(n / BLOCK + width) instead of O(n): the in-view slice is found by bisection (clip
to the view) and each pixel column gets its minimum and maximum (peak-preserving: a snap, a
spike or a dropout one sample wide still shows). Nothing is copied per frame but the output.
"""

from __future__ import annotations

import numpy as np

BLOCK = 64


class Growing:
    """An append-only float64 array whose capacity doubles (amortised O(1) appends);
    :meth:`view` is the filled part, without a copy."""

    def __init__(self, capacity: int = 1024) -> None:
        self._a = np.empty(capacity)
        self.n = 0

    def extend(self, x) -> None:
        x = np.asarray(x, float).ravel()
        need = self.n + x.size
        if need > self._a.size:
            bigger = np.empty(max(need, 2 * self._a.size))
            bigger[:self.n] = self._a[:self.n]
            self._a = bigger
        self._a[self.n:need] = x
        self.n = need

    def view(self) -> np.ndarray:
        return self._a[:self.n]

    def __len__(self) -> int:
        return self.n


class Series:
    """Ascending x with its y, for plotting long records (see the module docstring)."""

    def __init__(self) -> None:
        self.x = Growing()
        self.y = Growing()
        self._bmin = Growing(64)
        self._bmax = Growing(64)

    def __len__(self) -> int:
        return self.x.n

    def extend(self, x, y) -> None:
        """Append rows: x ascending and not before the last, y finite."""
        self.x.extend(x)
        self.y.extend(y)
        done = self._bmin.n * BLOCK
        whole = (self.y.n // BLOCK) * BLOCK
        if whole > done:
            blocks = self.y.view()[done:whole].reshape(-1, BLOCK)
            self._bmin.extend(blocks.min(axis=1))
            self._bmax.extend(blocks.max(axis=1))

    def extent(self) -> tuple[float, float] | None:
        if not self.x.n:
            return None
        x = self.x.view()
        return float(x[0]), float(x[-1])

    def view(self, x0: float, x1: float, width: int) -> tuple[np.ndarray, np.ndarray]:
        """The samples with x in [x0, x1] (and one beyond each side, so the line reaches the
        edge), or, when that is more than ``2 * width``, about ``width`` columns, each as its
        minimum and maximum at the column's first x."""
        x, y = self.x.view(), self.y.view()
        i0 = max(int(np.searchsorted(x, x0, "left")) - 1, 0)
        i1 = min(int(np.searchsorted(x, x1, "right")) + 1, x.size)
        n = i1 - i0
        width = max(int(width), 1)
        if n <= 2 * width:
            return x[i0:i1], y[i0:i1]
        k = -(-n // width)  # samples per column
        if k >= 4 * BLOCK:
            starts, lo, hi = self._columns_from_blocks(i0, i1, k)
        else:
            starts = np.arange(i0, i1, k)
            lo, hi = _columns(y[i0:i1], k)
        out_x = np.repeat(x[starts], 2)
        out_y = np.empty(out_x.size)
        out_y[0::2] = lo
        out_y[1::2] = hi
        return out_x, out_y

    def _columns_from_blocks(self, i0: int, i1: int, k: int):
        """(first sample index, minimum, maximum) of each column, from the block summaries;
        the part-blocks at each end from the samples themselves."""
        y = self.y.view()
        kb = max(-(-k // BLOCK), 1)  # blocks per column, rounded up: at most width columns
        b0 = -(-i0 // BLOCK)  # first whole block
        b1 = max(min(i1 // BLOCK, self._bmin.n), b0)
        lo, hi = _columns(self._bmin.view()[b0:b1], kb, self._bmax.view()[b0:b1])
        starts = b0 * BLOCK + BLOCK * kb * np.arange(lo.size)
        head, tail = y[i0:b0 * BLOCK], y[b1 * BLOCK:i1]
        if head.size:
            starts = np.concatenate([[i0], starts])
            lo, hi = np.concatenate([[head.min()], lo]), np.concatenate([[head.max()], hi])
        if tail.size:
            starts = np.concatenate([starts, [b1 * BLOCK]])
            lo, hi = np.concatenate([lo, [tail.min()]]), np.concatenate([hi, [tail.max()]])
        return starts, lo, hi


def _columns(lo_src: np.ndarray, k: int, hi_src: np.ndarray | None = None):
    """Minimum of ``lo_src`` and maximum of ``hi_src`` (default the same) over runs of k."""
    hi_src = lo_src if hi_src is None else hi_src
    n = lo_src.size
    m = n // k
    lo = lo_src[:m * k].reshape(m, k).min(axis=1) if m else np.empty(0)
    hi = hi_src[:m * k].reshape(m, k).max(axis=1) if m else np.empty(0)
    if n > m * k:
        lo = np.append(lo, lo_src[m * k:].min())
        hi = np.append(hi, hi_src[m * k:].max())
    return lo, hi


def peak_decimate(x: np.ndarray, y: np.ndarray, width: int) -> tuple[np.ndarray, np.ndarray]:
    """The reference: columns of the whole (x, y) as minimum and maximum, computed from the
    samples (what :meth:`Series.view` must equal, up to where column edges fall)."""
    n = x.size
    k = -(-n // max(int(width), 1))
    lo, hi = _columns(y, k)
    xs = np.repeat(x[::k][:lo.size], 2)
    ys = np.empty(xs.size)
    ys[0::2], ys[1::2] = lo, hi
    return xs, ys
