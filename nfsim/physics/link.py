"""Link budget of the chapter's simulations (Sec. 5): free-space path loss and per-element SNR."""

from __future__ import annotations

import numpy as np

from .._validate import check_real
from .dma import DMA, check_dma
from .fmath import pow as _pow, vlog10, vpow

__all__ = ["path_loss", "snr_db", "dbm_to_watt"]


def dbm_to_watt(value_dbm):
    """Power in dBm -> watts: 10^((P - 30) / 10), by fdlibm's pow (:mod:`nfsim.physics.fmath`)."""
    x = (check_real("power_dbm", value_dbm) - 30.0) / 10.0
    if np.ndim(x) == 0:  # a scalar (every sweep converts two): the scalar pow, without the array loop's setup
        return np.float64(_pow(10.0, float(x)))
    return vpow(10.0, x)


def path_loss(dma: DMA, r0) -> np.ndarray:
    """PL = (lambda / (4 pi r0))^2, Sec. 5, with r0 the distance from the array centre [linear]."""
    check_dma(dma)
    r0 = check_real("r0", r0, gt=0.0)
    a = dma.wavelength / (4 * np.pi * r0)
    return a * a


def snr_db(dma: DMA, r0, *, tx_power_dbm: float = 5.0, noise_dbm: float = -94.0) -> np.ndarray:
    """SNR = P_u PL / sigma^2 in dB (Sec. 5): 23 dB at r0 = 5 m and 4 dB at 45 m with the defaults."""
    check_dma(dma)
    tx = check_real("tx_power_dbm", tx_power_dbm)
    noise = check_real("noise_dbm", noise_dbm)
    return tx - noise + 10 * vlog10(path_loss(dma, r0))
