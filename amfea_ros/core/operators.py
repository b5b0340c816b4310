"""Variation operators of Section IV-B: layer-wise SBX and polynomial mutation over a gene box.

All functions are pure: they take the random generator explicitly and never modify their inputs.
"""

from __future__ import annotations

import numpy as np

SBX_VARIANTS = ("authors", "independent", "textbook")


def sbx_spread(rng: np.random.Generator, shape: tuple[int, ...], eta: float) -> np.ndarray:
    """The SBX spread factor c (Deb & Agrawal's beta) for distribution index ``eta``.

    With u ~ U[0,1): c = (2u)^(1/(eta+1)) for u <= 0.5, else (2(1-u))^(-1/(eta+1)). Both branches are
    (1 - |1 - 2u|)^(±1/(eta+1)) with the sign of 1 - 2u, which is computed here branch-free and in place (masked
    numpy loops are several times slower); this is the array-heavy part of a generation.
    """
    a = rng.random(shape, dtype=np.float32)
    a *= np.float32(-2.0)
    a += np.float32(1.0)  # a = 1 - 2u, exact in float32
    exponent = np.copysign(np.float32(1.0 / (eta + 1.0)), a)  # u <= 0.5: +1/(eta+1); u > 0.5: -1/(eta+1)
    np.abs(a, out=a)
    np.subtract(np.float32(1.0), a, out=a)
    return np.power(a, exponent, out=a)


def sbx(
    rng: np.random.Generator,
    a: np.ndarray,
    b: np.ndarray,
    *,
    eta: float,
    bounds: tuple[float, float],
    variant: str = "authors",
) -> tuple[np.ndarray, np.ndarray]:
    """Simulated binary crossover of parent blocks ``a`` and ``b`` (same shape, e.g. ``(pairs, genes)``).

    Returns ``(child_a, child_b)``: ``child_a`` stands in ``a``'s place, ``child_b`` in ``b``'s.

    ``variant="authors"`` (the default; the operator of the authors' code and of MFEA): every gene is blended with
    one spread factor ``c`` per gene for both children, ``child_a = 0.5*((1+c)a + (1-c)b)`` and
    ``child_b = 0.5*((1-c)a + (1+c)b)``, so before clipping ``child_a + child_b = a + b``.
    ``variant="independent"``: every gene is blended as above but each child draws its own spread factor (the
    children are then not symmetric about the parents' mean).
    ``variant="textbook"``: each gene is crossed with probability 0.5 using one spread factor for both children,
    and the two values are swapped with probability 0.5.
    Children are clipped to ``bounds``.
    """
    a = np.asarray(a, dtype=np.float32)
    b = np.asarray(b, dtype=np.float32)
    if a.shape != b.shape:
        raise ValueError(f"parents must have the same shape, got {a.shape} and {b.shape}")
    mid, half = a + b, a - b
    mid *= np.float32(0.5)
    half *= np.float32(0.5)
    if variant == "authors":
        spread = sbx_spread(rng, a.shape, eta)
        spread *= half
        child_a, child_b = mid + spread, mid
        child_b -= spread
    elif variant == "independent":
        child_a = sbx_spread(rng, a.shape, eta)
        child_a *= half
        child_a += mid
        child_b = sbx_spread(rng, a.shape, eta)
        child_b *= half
        np.subtract(mid, child_b, out=child_b)
    elif variant == "textbook":
        spread = sbx_spread(rng, a.shape, eta) * half
        crossed = rng.random(a.shape, dtype=np.float32) < 0.5
        swap = rng.random(a.shape, dtype=np.float32) < 0.5
        child_a = np.where(crossed, mid + spread, a)
        child_b = np.where(crossed, mid - spread, b)
        child_a, child_b = np.where(swap & crossed, child_b, child_a), np.where(swap & crossed, child_a, child_b)
    else:
        raise ValueError(f"unknown SBX variant {variant!r}; expected one of {SBX_VARIANTS}")
    lo, hi = np.float32(bounds[0]), np.float32(bounds[1])
    return np.clip(child_a, lo, hi, out=child_a), np.clip(child_b, lo, hi, out=child_b)


def polynomial_mutation(
    rng: np.random.Generator,
    x: np.ndarray,
    *,
    eta: float,
    prob: float,
    bounds: tuple[float, float],
) -> np.ndarray:
    """Bounded polynomial mutation (the MFEA form) of a copy of ``x`` (1-D), each gene with probability ``prob``.

    For a selected gene with u ~ U(0,1): if u < 0.5, ``delta = (2u)^(1/(eta+1)) - 1`` and ``x + delta*(x - low)``;
    otherwise ``delta = 1 - (2(1-u))^(1/(eta+1))`` and ``x + delta*(high - x)``. Which genes are selected is drawn as
    a binomial count over distinct uniform positions, the same distribution as one Bernoulli(prob) per gene.
    """
    out = np.array(x, dtype=np.float32)
    n = rng.binomial(out.size, prob)
    if n == 0:
        return out
    where = rng.choice(out.size, size=n, replace=False)
    u = rng.random(n)
    p = out[where].astype(np.float64)
    lo, hi = bounds
    inv = 1.0 / (eta + 1.0)
    low = u < 0.5
    delta = np.where(low, np.power(2.0 * u, inv) - 1.0, 1.0 - np.power(2.0 * (1.0 - u), inv))
    out[where] = np.clip(np.where(low, p + delta * (p - lo), p + delta * (hi - p)), lo, hi)
    return out
