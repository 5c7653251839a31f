"""Counter-based normal random numbers for the compiled kernels.

Every random number of a simulation is a pure function of a *key*
``(seed, path, j, node)`` and a small *stream* number, never of a generator
state. A 64-bit key is built by chaining the SplitMix64 finalizer (a bijection
on 64-bit words; Steele, Lea & Flood 2014) over the key fields; uniform words
are the finalizer applied to ``key + stream * golden gamma``. Normals come
from the ziggurat method with 128 layers in Doornik's (2005) ZIGNOR form, whose
rare rejections draw further words from the same key. Consequences:

* independent streams per path, whatever the number of threads and the order
  in which paths are computed;
* the Brownian increment of any dyadic sub-interval of a step is available
  without storing anything, which is what Brownian-bridge refinement needs:
  a refined and an unrefined run read the same numbers for the same nodes.

References
----------
G. L. Steele, D. Lea, C. H. Flood, "Fast splittable pseudorandom number
generators", OOPSLA 2014. J. K. Salmon et al., "Parallel random numbers: as
easy as 1, 2, 3", SC 2011 (counter-based generators). J. A. Doornik, "An
improved ziggurat method to generate normal random samples", 2005.
G. Marsaglia, W. W. Tsang, "The ziggurat method for generating random
variables", J. Stat. Softw. 5 (2000).
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import njit

__all__ = ["seed_key", "node_key", "child_key", "normal", "normals"]

_U = np.uint64
_GOLDEN = _U(0x9E3779B97F4A7C15)
_M1 = _U(0xBF58476D1CE4E5B9)
_M2 = _U(0x94D049BB133111EB)
_S30 = _U(30)
_S27 = _U(27)
_S31 = _U(31)
_S11 = _U(11)
_ONE = _U(1)
_LOW7 = _U(0x7F)
_DOMAIN = _U(0x6E616E6F66622D31)  # "nanofb-1": separates nanofb keys from other uses
_TWO53 = 2.0**-53


def _zig_tables() -> tuple[np.ndarray, np.ndarray]:
    c, r, v = 128, 3.442619855899, 9.91256303526217e-3
    x = np.zeros(c + 1)
    f = math.exp(-0.5 * r * r)
    x[0] = v / f
    x[1] = r
    for i in range(2, c):
        x[i] = math.sqrt(-2.0 * math.log(v / x[i - 1] + f))
        f = math.exp(-0.5 * x[i] * x[i])
    x[c] = 0.0
    ratio = x[1:] / x[:-1]
    return x, ratio


_ZX, _ZR = _zig_tables()
_ZR_TAIL = 3.442619855899


@njit(cache=True, inline="always", error_model="numpy")
def _mix(z):
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@njit(cache=True, error_model="numpy")
def seed_key(seed):
    """Key of a seed (``seed`` is a non-negative int)."""
    return _mix(_mix(_U(seed) ^ _DOMAIN) + _GOLDEN)


@njit(cache=True, error_model="numpy")
def node_key(skey, path, j, node):
    """Key of ``(path, j, node)`` under a seed key: three chained mixes."""
    return child_key(child_key(child_key(skey, path), j), node)


@njit(cache=True, inline="always", error_model="numpy")
def child_key(key, field):
    """One link of the chain of :func:`node_key`: ``child_key(child_key(child_key(s, p), j), n)``
    is ``node_key(s, p, j, n)``, so the kernel computes the path and root-step prefixes once."""
    return _mix(key + (_U(field) + _ONE) * _GOLDEN)


@njit(cache=True, inline="always", error_model="numpy")
def _word(key, counter):
    return _mix(key + _U(counter) * _GOLDEN)


@njit(cache=True, inline="always", error_model="numpy")
def _unit(word):
    """Uniform in (0, 1) from the top 53 bits."""
    return (np.float64(word >> _S11) + 0.5) * _TWO53


@njit(cache=True, error_model="numpy")
def normal(key, stream):
    """Standard normal number ``stream`` (0 <= stream < 2**20) of ``key``."""
    c = stream * 64 + 1
    while True:
        w = _word(key, c)
        c += 1
        u = 2.0 * _unit(w) - 1.0
        i = np.int64(w & _LOW7)
        if abs(u) < _ZR[i]:
            return u * _ZX[i]
        if i == 0:
            # tail beyond R (Marsaglia 1964)
            while True:
                xt = math.log(_unit(_word(key, c))) / _ZR_TAIL
                yt = math.log(_unit(_word(key, c + 1)))
                c += 2
                if -2.0 * yt >= xt * xt:
                    return xt - _ZR_TAIL if u < 0.0 else _ZR_TAIL - xt
        xv = u * _ZX[i]
        f0 = math.exp(-0.5 * (_ZX[i] * _ZX[i] - xv * xv))
        f1 = math.exp(-0.5 * (_ZX[i + 1] * _ZX[i + 1] - xv * xv))
        if f1 + _unit(_word(key, c)) * (f0 - f1) < 1.0:
            return xv
        c += 1


@njit(cache=True, error_model="numpy")
def _normals(seed, paths, js, nodes, stream):
    out = np.empty(paths.shape[0])
    sk = seed_key(seed)
    for i in range(paths.shape[0]):
        out[i] = normal(node_key(sk, paths[i], js[i], nodes[i]), stream)
    return out


def normals(seed: int, path, j, node, stream: int = 0) -> np.ndarray:
    """Vectorized access to the kernel's normals (for tests and inspection).

    Parameters
    ----------
    seed : int
        Non-negative seed.
    path, j, node : array_like of int
        Key fields, broadcast together.
    stream : int
        Stream number of the key.

    Returns
    -------
    numpy.ndarray
        Standard normal numbers, one per broadcast key.
    """
    p, jj, nd = np.broadcast_arrays(np.asarray(path), np.asarray(j), np.asarray(node))
    shape = p.shape
    return _normals(
        int(seed),
        p.ravel().astype(np.int64),
        jj.ravel().astype(np.int64),
        nd.ravel().astype(np.int64),
        int(stream),
    ).reshape(shape)
