"""A link in a ray-traced scene: the UE's multipath channel at every TTI, its LoS, and its beams' gains.

With ``LinkConfig.environment`` set (:class:`nfsim.scenes.Environment`), a run traces its UE's track
in the scene (positions ``spacing`` apart along it; :func:`nfsim.scenes.trace`, cached on disk) and:

* **the channel** of TTI k is the sum of the paths of the traced position nearest along the track,
  each with its exact per-element response at the UE's TTI-k position
  (:func:`nfsim.physics.paths.path_channel`): the pilot bursts see it (no drawn scatterer);
* **the LoS** is blocked where the scene occludes it (no drawn blockage process, no blockage loss:
  the reflections that remain are the channel);
* **the gain** of a beam focused at (r_hat, phi_hat) is |sum_e w_e a_e(r_hat, phi_hat)^* h_e|^2 (w the
  microstrip taper, as in the chapter's relative gain), relative to the best of the beams focused
  at the UE and at each reflected path's image source in the UE plane, on the same channel: 1 for
  the beam at the true position in free space, and below 1 where a reflection carries more than the
  LoS (a beam that beats every candidate, focused between them, reads slightly above 1);
* **the SNR** is the chapter's link budget at the UE's range times that relative gain times the
  channel's power: the best candidate's |.|^2 over the free-space LoS one's at the same position
  (1 in free space, the reflections' share where the LoS is blocked).

A track that passes through the scene's geometry is refused in one line before any trace.
"""

from __future__ import annotations

import math

import numpy as np

from ..physics.channel import element_distances, focusing_vector, los_channel
from ..physics.fmath import cos as _cos, sin as _sin, vatan2, vcos, vhypot, vsin
from ..physics.paths import image_sources, image_waves_into, weighted_correlations

__all__ = ["SceneChannel", "in_the_open"]

_CHUNK = 64  # TTIs evaluated at once: ~(64 x paths x N) complex numbers in flight


def _samples(spacing: float, r: np.ndarray, phi: np.ndarray):
    """The track's arc length per TTI, the TTIs traced (``spacing`` apart along it, and the last) and their (x, y)."""
    x, y = r * vcos(phi), r * vsin(phi)
    s = np.concatenate([[0.0], np.cumsum(vhypot(np.diff(x), np.diff(y)))])
    n_samples = int(math.floor(s[-1] / spacing + 1e-9)) + 1
    at = np.minimum(np.searchsorted(s, np.arange(n_samples) * spacing), s.size - 1)
    ttis = np.unique(np.concatenate([at, [s.size - 1]]))
    return s, ttis, np.stack([x[ttis], y[ttis]], axis=1)


def in_the_open(config, r: np.ndarray, phi: np.ndarray) -> bool:
    """Whether a track (true polar positions per TTI) stays out of the scene's geometry (the check a run's trace
    makes first; a drawn track that fails it is drawn again)."""
    from ..scenes import check_placement, crossing, is_traced

    env = config.environment
    _, _, points = _samples(env.spacing, np.asarray(r, dtype=float), np.asarray(phi, dtype=float))
    if is_traced(env.placement, config.dma, points, env.settings):  # traced, so checked, before
        return True
    check_placement(env.placement, config.dma)  # a BS inside a building: no track can help
    return crossing(env.placement, points) < 0


class SceneChannel:
    """One UE's multipath channel along its track (module docstring).

    Parameters
    ----------
    config : LinkConfig
        The link (its ``dma`` and ``environment``).
    r, phi : ndarray
        The UE's true polar position at every TTI (the BS frame).
    """

    def __init__(self, config, r: np.ndarray, phi: np.ndarray) -> None:
        from ..scenes import trace

        env = config.environment
        self.dma, self.env = config.dma, env
        self.r, self.phi = np.asarray(r, dtype=float), np.asarray(phi, dtype=float)
        s, ttis, points = _samples(env.spacing, self.r, self.phi)
        self.paths = trace(env.placement, self.dma, points, env.settings, track=True)
        # TTI -> the traced position nearest along the track
        self.sample = np.clip(np.searchsorted(s[ttis], s, side="left"), 0, ttis.size - 1)
        before = np.maximum(self.sample - 1, 0)
        nearer = np.abs(s[ttis][before] - s) <= np.abs(s[ttis][self.sample] - s)
        self.sample = np.where(nearer, before, self.sample)
        self.los = self.paths.los[self.sample]
        self._sets = [self.paths.at(m) for m in range(self.paths.n_positions)]
        self._best = np.full(self.r.size, np.nan)  # the reference |.|^2 per TTI, filled on demand
        self._free = np.full(self.r.size, np.nan)
        self._weights = self.dma.amplitude_taper
        self._positions = np.ascontiguousarray(self.dma.element_positions)

    # -- the channel --------------------------------------------------------------------------------
    def channel(self, k: int) -> np.ndarray:
        """The per-element channel of TTI k (the pilot bursts'): the very numbers the gains are computed on."""
        return self._channels(np.array([k]))[0]

    def blockage_intervals(self) -> list[tuple[int, int]]:
        """The [start, end) TTIs in which the scene occludes the LoS, sorted."""
        blocked = ~self.los
        edges = np.flatnonzero(np.diff(np.concatenate([[0], blocked.astype(np.int8), [0]])))
        return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])]

    # -- gains ----------------------------------------------------------------------------------------
    def _channels(self, ttis: np.ndarray) -> np.ndarray:
        """The channels of TTIs that share one traced position, (T, N): path_channel at each TTI's position."""
        paths = self._sets[int(self.sample[ttis[0]])]
        r, phi = self.r[ttis], self.phi[ttis]
        h = np.zeros((ttis.size, self.dma.n_total), complex)
        los = paths.depth == 0
        if los.any():
            h += np.sum(paths.gain[los]) * los_channel(self.dma, r, phi)
        refl = ~los
        if refl.any():
            image_waves_into(self._images(ttis, paths), paths.gain[refl], self._positions, self.dma.wavelength, h)
        return h

    def _images(self, ttis: np.ndarray, paths) -> np.ndarray:
        """Each reflected path's image source for the UE at each TTI, (T, P', 3)."""
        refl = paths.depth > 0
        ue = np.stack([self.r[ttis] * vcos(self.phi[ttis]), self.r[ttis] * vsin(self.phi[ttis]),
                       np.zeros(ttis.size)], axis=1)
        return image_sources(ue, paths.normals[refl], paths.offsets[refl], paths.depth[refl])

    def _correlations(self, h: np.ndarray, r_f: np.ndarray, phi_f: np.ndarray) -> np.ndarray:
        """|sum_e w_e a_e(f)^* h_e|^2 of channels (T, N) against foci (T, C) -> (T, C)."""
        return weighted_correlations(h, focusing_vector(self.dma, r_f, phi_f), self._weights)  # (T, C)

    def _reference(self, ttis: np.ndarray, h: np.ndarray) -> None:
        """The best candidate's |.|^2 and the free-space LoS one's for TTIs sharing one traced position."""
        paths = self._sets[int(self.sample[ttis[0]])]
        r, phi = self.r[ttis], self.phi[ttis]
        rc, pc = r[:, None], phi[:, None]
        if np.any(paths.depth > 0):
            img = self._images(ttis, paths)
            front = img[0, :, 1] > 0  # a path's image stays on its side of the array along a short stretch
            rc = np.concatenate([rc, vhypot(img[:, front, 0], img[:, front, 1])], axis=1)
            pc = np.concatenate([pc, vatan2(img[:, front, 1], img[:, front, 0])], axis=1)
        self._best[ttis] = np.max(self._correlations(h, rc, pc), axis=1)
        d = element_distances(self.dma, r, phi)
        # |sum_e w_e lambda / (4 pi d_e)|^2: the correlation of unit phasors with the free-space amplitudes
        amp = (self.dma.wavelength / (4 * np.pi * d)).astype(complex)
        self._free[ttis] = weighted_correlations(amp, np.ones((1, d.shape[1]), complex), self._weights)[:, 0]

    def _groups(self, ttis: np.ndarray):
        """``ttis`` split into runs that share one traced position, at most _CHUNK long."""
        cuts = np.flatnonzero(np.diff(self.sample[ttis])) + 1
        for part in np.split(np.arange(ttis.size), cuts):
            for start in range(0, part.size, _CHUNK):
                yield part[start:start + _CHUNK]

    def _referenced(self, ttis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The channels of TTIs sharing one traced position, with their references filled; and the references."""
        h = self._channels(ttis)
        todo = ~np.isfinite(self._best[ttis])
        if todo.any():
            self._reference(ttis[todo], h[todo])
        return h, self._best[ttis]

    @staticmethod
    def _relative(g: np.ndarray, best: np.ndarray) -> np.ndarray:
        return np.where(best > 0, g / np.where(best > 0, best, 1.0), 0.0)

    def gains(self, ttis: np.ndarray, r_hat: np.ndarray, phi_hat: np.ndarray) -> np.ndarray:
        """The relative gains of the beams focused at (r_hat, phi_hat)[i] in TTIs ``ttis[i]`` (module docstring)."""
        ttis = np.asarray(ttis, dtype=np.int64)
        r_hat, phi_hat = np.asarray(r_hat, dtype=float), np.asarray(phi_hat, dtype=float)
        out = np.empty(ttis.size)
        for part in self._groups(ttis):
            h, best = self._referenced(ttis[part])
            out[part] = self._relative(self._correlations(h, r_hat[part, None], phi_hat[part, None])[:, 0], best)
        return out

    def vector_gains(self, ttis: np.ndarray, beams: np.ndarray) -> np.ndarray:
        """The relative gains |sum_e w_e b_e^* h_e|^2 / reference of beam vectors ``beams`` (B, N) (e.g. NR's
        plane waves: the far-field steering vector on the active elements), in every TTI of ``ttis``: (T, B)."""
        ttis = np.asarray(ttis, dtype=np.int64)
        beams = np.atleast_2d(beams)
        out = np.empty((ttis.size, beams.shape[0]))
        for part in self._groups(ttis):
            h, best = self._referenced(ttis[part])
            out[part] = self._relative(weighted_correlations(h, beams, self._weights), best[:, None])
        return out

    def power_at(self, k: int) -> float:
        """The channel's power of TTI k (:meth:`channel_power`'s entry)."""
        if not math.isfinite(self._best[k]):
            ttis = np.array([k])
            self._reference(ttis, self._channels(ttis))
        return float(self._best[k] / self._free[k])

    def summary(self, slots: dict, gain: np.ndarray, kappa: float, tti: float) -> dict:
        """What multipath did to a run (the summary's scene columns).

        ``los_fraction``: the share of TTIs with the LoS clear; ``mean_gain_blocked``: the mean gain
        while it is blocked (NaN without blockage); ``reflection_lock_share``: of the estimation slots,
        the share whose estimate lies nearer a reflection's image source than the UE (in 3-D, so a ground
        reflection's image, below the UE, locks nothing)
        (NaN without estimations); ``n_blockages``; ``reacquired_share``: the share of blockages after
        whose start the gain is back at kappa or above before the run ends (NaN without blockage);
        ``mean_reacquire_s``: the mean time that took, over those (NaN without).
        """
        los = self.los
        blocked = ~los
        est = np.asarray(slots["trigger"]) != "initial"
        locks = []
        for k, r_hat, phi_hat in zip(np.asarray(slots["tti"])[est], np.asarray(slots["r_hat_m"])[est],
                                     np.asarray(slots["phi_hat_rad"])[est]):
            k = int(k)
            paths = self._sets[int(self.sample[k])]
            # in 3-D: a ground reflection's image lies below the UE, not beside it, and locks nothing
            p_hat = np.array([r_hat * float(_cos(phi_hat)), r_hat * float(_sin(phi_hat)), 0.0])
            ue = np.array([self.r[k] * float(_cos(self.phi[k])), self.r[k] * float(_sin(self.phi[k])), 0.0])
            lock = False
            if np.any(paths.depth > 0):
                img = self._images(np.array([k]), paths)[0]
                gap = img - p_hat
                to_ue = ue - p_hat
                lock = bool(np.min(gap[:, 0] ** 2 + gap[:, 1] ** 2 + gap[:, 2] ** 2)
                            < to_ue[0] ** 2 + to_ue[1] ** 2 + to_ue[2] ** 2)
            locks.append(lock)
        waits = []
        intervals = self.blockage_intervals()
        for start, _ in intervals:
            good = np.flatnonzero(gain[start:] >= kappa)
            if good.size:
                waits.append(good[0] * tti)
        return {"los_fraction": float(los.mean()),
                "mean_gain_blocked": float(gain[blocked].mean()) if blocked.any() else float("nan"),
                "reflection_lock_share": float(np.mean(locks)) if locks else float("nan"),
                "n_blockages": len(intervals),
                "reacquired_share": len(waits) / len(intervals) if intervals else float("nan"),
                "mean_reacquire_s": float(np.mean(waits)) if waits else float("nan")}

    def channel_power(self) -> np.ndarray:
        """Per TTI, the best candidate beam's |.|^2 over the free-space LoS one's at the UE (module docstring)."""
        missing = np.flatnonzero(~np.isfinite(self._best))
        for part in self._groups(missing):
            k = missing[part]
            self._reference(k, self._channels(k))
        return self._best / self._free
