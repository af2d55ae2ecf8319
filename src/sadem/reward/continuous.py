"""Eq. 5: the continuous success rate over stiffness, and its discrete ablation.

Pure NumPy functions of their arguments (no simulator, no state), evaluated on whole
batches at once. ``k_s`` is in whatever unit the thresholds ``k_low`` / ``k_high`` use
(the simulator's N/m); success rates are in ``[0, 1]``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import expit

from sadem.core.types import check_unit_interval, finite_scalar, float_array, scalar_or_array

__all__ = ["success_rate", "success_rate_discrete"]

KappaDistance = Literal["raw", "normalized"]


# --------------------------------------------------------------------------- Eq. 5


def _stiffness_inputs(
    k_s: ArrayLike, s_flip: ArrayLike, s_poke: ArrayLike, k_low: ArrayLike, k_high: ArrayLike
) -> list[NDArray[np.float64]]:
    """Validated, broadcast ``(k_s, s_flip, s_poke, k_low, k_high)`` of Eq. 5."""
    k, sf, sp, kl, kh = np.broadcast_arrays(
        float_array("k_s", k_s),
        float_array("s_flip", s_flip),
        float_array("s_poke", s_poke),
        float_array("k_low", k_low),
        float_array("k_high", k_high),
    )
    if (k < 0.0).any():
        raise ValueError(f"k_s must be >= 0, got {k[k < 0.0].ravel()[:5].tolist()}")
    if not (np.isfinite(kl).all() and np.isfinite(kh).all()):
        raise ValueError(f"k_low and k_high must be finite, got {k_low!r}, {k_high!r}")
    if (kl >= kh).any():
        bad = np.flatnonzero((kl >= kh).ravel())[0]
        raise ValueError(
            f"k_low must be < k_high, got k_low={kl.ravel()[bad]} >= k_high={kh.ravel()[bad]}"
        )
    check_unit_interval("s_flip", sf)
    check_unit_interval("s_poke", sp)
    return [k, sf, sp, kl, kh]


# --------------------------------------------------------------------------- Eq. 5


def success_rate(
    k_s: ArrayLike,
    s_flip: ArrayLike,
    s_poke: ArrayLike,
    k_low: ArrayLike,
    k_high: ArrayLike,
    kappa_base: float = 0.9,
    kappa_adj: float = 0.2,
    kappa_max: float = 0.5,
    sigma_mod: float = 10.0,
    sigma_norm: float = 0.5,
    *,
    kappa_distance: KappaDistance = "raw",
) -> float | NDArray[np.float64]:
    """Continuous success rate S of Eq. 5, blending the flip and poke maps by stiffness.

    ::

        S = S_flip                                    if k_s <  k_l
            kappa * (S_flip + f * (S_poke - S_flip))  if k_l <= k_s < k_h
            S_poke                                    if k_s >= k_h
        kappa = kappa_base + kappa_adj * min(|k_s - (k_l + k_h) / 2|, kappa_max)
        f     = sigmoid(sigma_mod * ((k_s - k_l) / (k_h - k_l) - sigma_norm))

    Defaults are Table 1's constants. All array arguments broadcast together (any shapes
    NumPy can broadcast, e.g. ``k_s`` of shape ``(B,)`` with maps of shape ``(B,)`` or
    scalar thresholds); the result has the broadcast shape, or is a ``float`` when every
    argument is a scalar.

    Args:
        k_s: stiffness coefficient, ``>= 0``; ``inf`` is allowed and means rigid.
        s_flip: success rate of the flip strategy, in ``[0, 1]``.
        s_poke: success rate of the poke strategy, in ``[0, 1]``.
        k_low: lower transition threshold k_l (finite, below ``k_high``).
        k_high: upper transition threshold k_h (finite).
        kappa_distance: how ``|k_s - mid|`` inside kappa is measured (see below).

    Ambiguity in the printed formula, and the choice made:
        kappa uses ``|k_s - (k_l + k_h)/2|`` in raw stiffness units, capped at
        ``kappa_max = 0.5``. In raw units the cap is unit-dependent: with thresholds
        hundreds of N/m apart, ``|k_s - mid|`` exceeds 0.5 everywhere except within
        0.5 N/m of the midpoint, so kappa is 1.0 almost everywhere and the "polarizing" dip
        is invisible. Measured in normalized units ``u = (k_s - k_l)/(k_h - k_l)`` (the
        same normalization that f uses), ``|u - 1/2|`` spans exactly ``[0, 0.5]`` over the
        transition region, so Table 1's ``kappa_max = 0.5`` is precisely its half-width:
        kappa falls from 1.0 at both thresholds to ``kappa_base = 0.9`` at the midpoint,
        and S is continuous at k_l and k_h up to the sigmoid tail
        ``sigmoid(-5) ~ 0.0067``. That reading matches the text ("kappa adjusts the
        extrema ... to bias the reward transition towards a single strategy") and makes
        the constants unit-free, so it is offered as ``kappa_distance="normalized"``.
        The default, ``"raw"``, is the formula exactly as printed.

    Range:
        The result is not clipped. For inputs in ``[0, 1]`` it stays in ``[0, 1]``
        whenever ``kappa_base + kappa_adj * kappa_max <= 1`` (true for Table 1: 1.0),
        since the transition value is kappa times a convex combination of the two rates.

    Raises:
        ValueError: NaN anywhere, ``k_s < 0``, ``k_low >= k_high``, non-finite
            thresholds or constants, rates outside ``[0, 1]``, ``sigma_mod <= 0``,
            negative kappa constants, or an unknown ``kappa_distance``.
    """
    k, sf, sp, kl, kh = _stiffness_inputs(k_s, s_flip, s_poke, k_low, k_high)
    kappa_base = finite_scalar("kappa_base", kappa_base)
    kappa_adj = finite_scalar("kappa_adj", kappa_adj)
    kappa_max = finite_scalar("kappa_max", kappa_max)
    sigma_mod = finite_scalar("sigma_mod", sigma_mod)
    sigma_norm = finite_scalar("sigma_norm", sigma_norm)
    for name, value in (
        ("kappa_base", kappa_base),
        ("kappa_adj", kappa_adj),
        ("kappa_max", kappa_max),
    ):
        if value < 0.0:
            raise ValueError(f"{name} must be >= 0, got {value}")
    if sigma_mod <= 0.0:
        raise ValueError(f"sigma_mod must be > 0, got {sigma_mod}")

    u = (k - kl) / (kh - kl)
    distances: dict[str, Callable[[], NDArray[np.float64]]] = {
        "raw": lambda: np.abs(k - 0.5 * (kl + kh)),
        "normalized": lambda: np.abs(u - 0.5),
    }
    if kappa_distance not in distances:
        raise ValueError(
            f"kappa_distance must be one of {sorted(distances)}, got {kappa_distance!r}"
        )
    kappa = kappa_base + kappa_adj * np.minimum(distances[kappa_distance](), kappa_max)
    # k_s = inf (rigid) gives u = inf and expit(inf) = 1: finite, no warning; the poke
    # branch is selected for it below anyway.
    f = expit(sigma_mod * (u - sigma_norm))
    transition = kappa * (sf + f * (sp - sf))
    result = np.where(k < kl, sf, np.where(k < kh, transition, sp))
    return scalar_or_array(result)


def success_rate_discrete(
    k_s: ArrayLike,
    s_flip: ArrayLike,
    s_poke: ArrayLike,
    k_low: ArrayLike,
    k_high: ArrayLike,
) -> float | NDArray[np.float64]:
    """The ablation "with discrete rewards": no transition region between the strategies.

    ``S = S_flip if k_s < (k_l + k_h)/2 else S_poke``. The paper only says the rates are
    "directly switched" with no transition region; the midpoint of the transition
    thresholds is used as the switch because it is where Eq. 5's sigmoid is centred
    (``sigma_norm = 0.5``), so both variants prefer the same strategy on each side of
    it. ``k_s`` equal to the midpoint takes the poke rate, as Eq. 5 does at ``k_h``
    (upper bound inclusive). Same broadcasting, validation and return type as
    :func:`success_rate`.
    """
    k, sf, sp, kl, kh = _stiffness_inputs(k_s, s_flip, s_poke, k_low, k_high)
    result = np.where(k < 0.5 * (kl + kh), sf, sp)
    return scalar_or_array(result)
