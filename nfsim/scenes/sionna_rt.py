"""Sionna RT's path solver behind :func:`trace`, with the LLVM lookup and the on-disk trace cache.

Sionna RT (Mitsuba 3 and Dr.Jit) is imported only when a trace is computed, so nfsim and its default
commands run without it.
"""

from __future__ import annotations

import glob
import hashlib
import json
import math
import os
import re
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._validate import NfsimTypeError, NfsimValueError, as_float_array, check_int, check_scalar, short_repr
from ..physics.dma import DMA, check_dma
from ..physics.paths import PathSet, reflection_planes

__all__ = ["Placement", "TraceSettings", "ScenePaths", "Environment", "SCENE_NAMES", "find_llvm", "sionna_available",
           "trace", "trace_cache_dir", "crossing", "is_traced", "check_placement"]

# Sionna RT 2.x's built-in scenes (sionna.rt.scene.<name>); any Mitsuba XML file is accepted too
SCENE_NAMES = ("simple_street_canyon", "simple_street_canyon_with_cars", "etoile", "munich", "florence",
               "san_francisco", "simple_reflector", "double_reflector", "triple_reflector", "floor_wall", "box",
               "box_one_screen", "box_two_screens", "simple_wedge")

SPEED_OF_LIGHT = 299_792_458.0  # m/s, Sionna RT's constant: the carrier is c / lambda
_FORMAT = 2  # the cache files' layout and how nfsim derives them from the solver: a new one is a new key
_LLVM_MIN = 16
_LLVM_DIRS = ("/usr/lib/x86_64-linux-gnu", "/usr/lib/aarch64-linux-gnu", "/usr/lib64", "/usr/lib", "/usr/local/lib",
              "/opt/homebrew/opt/llvm/lib", "/usr/local/opt/llvm/lib")
_SPECULAR, _NONE = 1, 0


def _llvm_version(path: str) -> int:
    m = re.search(r"libLLVM[-.]?(?:so\.)?(\d+)", os.path.basename(path)) or re.search(r"llvm-(\d+)", path)
    return int(m.group(1)) if m else 0


def find_llvm() -> str:
    """The LLVM shared library Dr.Jit's CPU backend will load, also set as ``DRJIT_LIBLLVM_PATH``.

    ``DRJIT_LIBLLVM_PATH`` wins when set (it must name an existing file); otherwise the newest
    ``libLLVM-<v>.so`` with v >= 16 in the usual library folders (older versions crash or are refused by
    Dr.Jit). Raises a one-line :class:`~nfsim._validate.NfsimValueError` saying how to install one.
    """
    given = os.environ.get("DRJIT_LIBLLVM_PATH")
    if given:
        if not os.path.isfile(given):
            raise NfsimValueError(f"'DRJIT_LIBLLVM_PATH' must name LLVM's shared library (got {given!r}: no such file)")
        return given
    found = []
    for folder in _LLVM_DIRS:
        found += glob.glob(os.path.join(folder, "libLLVM-*.so")) + glob.glob(os.path.join(folder, "libLLVM.so.*"))
        found += glob.glob(os.path.join(folder, "llvm-*", "lib", "libLLVM*.so*"))
        found += glob.glob(os.path.join(folder, "libLLVM.dylib"))
    usable = sorted((p for p in found if _llvm_version(p) >= _LLVM_MIN), key=_llvm_version, reverse=True)
    if not usable:
        raise NfsimValueError(f"'DRJIT_LIBLLVM_PATH' must name LLVM's shared library, version {_LLVM_MIN} or newer, "
                              f"for Sionna RT on the CPU (got none in {', '.join(_LLVM_DIRS[:3])}, ...; "
                              "Debian/Ubuntu: apt-get install libllvm19)")
    os.environ["DRJIT_LIBLLVM_PATH"] = usable[0]
    return usable[0]


def sionna_available() -> bool:
    """Whether Sionna RT is installed and its LLVM library found (no import of Sionna itself)."""
    import importlib.util

    if importlib.util.find_spec("sionna") is None or importlib.util.find_spec("sionna.rt") is None:
        return False
    try:
        find_llvm()
    except NfsimValueError:
        return False
    return True


_RT = None
_RT_LOCK = threading.Lock()


def _rt():
    """sionna.rt, imported once, after :func:`find_llvm` (a missing package or library: one line)."""
    global _RT
    with _RT_LOCK:
        if _RT is None:
            find_llvm()
            try:
                import sionna.rt as rt
            except ImportError as exc:
                raise NfsimValueError("'scene' needs Sionna RT: pip install -e '.[rt]' "
                                      f"(got {short_repr(str(exc))})") from None
            _RT = rt
    return _RT


@dataclass(frozen=True)
class Placement:
    """Where a base station sits in a scene.

    Parameters
    ----------
    scene : str
        A built-in scene's name (:data:`SCENE_NAMES`) or the path of a Mitsuba XML scene file.
    x, y : float
        Scene coordinates [m] of the BS frame's origin: the centre of its strips, in the UE plane.
    yaw : float
        Angle [rad] from the scene's x axis to the array's axis, counter-clockwise; the boresight points
        along (-sin yaw, cos yaw) (as :class:`~nfsim.physics.deployment.Site`).
    ue_height : float
        Height [m] of the UE plane above the scene's z = 0; the elements are ``dma.element_heights`` above it.
    """

    scene: str = "simple_street_canyon"
    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    ue_height: float = 1.5

    def __post_init__(self) -> None:
        if not isinstance(self.scene, (str, os.PathLike)):
            raise NfsimTypeError("'scene' must be a built-in scene's name or an XML file's path "
                                 f"(got {short_repr(self.scene)})")
        scene = os.fspath(self.scene)
        if scene not in SCENE_NAMES and not scene.endswith(".xml"):
            raise NfsimValueError(f"'scene' must be one of {', '.join(SCENE_NAMES)} or a Mitsuba .xml file "
                                  f"(got {scene!r})")
        if scene.endswith(".xml") and not os.path.isfile(scene):
            raise NfsimValueError(f"'scene' must be an existing Mitsuba .xml file (got {scene!r}: no such file)")
        object.__setattr__(self, "scene", scene)
        for name in ("x", "y", "yaw"):
            object.__setattr__(self, name, check_scalar(name, getattr(self, name)))
        object.__setattr__(self, "ue_height", check_scalar("ue_height", self.ue_height, ge=0.0))

    def _rotation(self) -> np.ndarray:
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def to_scene(self, local) -> np.ndarray:
        """Points (..., 3) of the BS frame to scene coordinates."""
        local = np.asarray(local, dtype=float)
        return local @ self._rotation().T + np.array([self.x, self.y, self.ue_height])

    def to_local(self, world) -> np.ndarray:
        """Scene points (..., 3) to the BS frame (:meth:`to_scene`'s inverse)."""
        world = np.asarray(world, dtype=float)
        return (world - np.array([self.x, self.y, self.ue_height])) @ self._rotation()

    def turn_to_local(self, vectors) -> np.ndarray:
        """Directions (..., 3) from the scene's axes to the BS frame's (no shift)."""
        return np.asarray(vectors, dtype=float) @ self._rotation()


@dataclass(frozen=True)
class TraceSettings:
    """The path solver's settings: specular reflections up to ``max_depth`` (0: the line of sight only),
    ``samples_per_src`` rays shot from the BS, and the solver's ``seed``. Refraction, diffuse scattering
    and diffraction are off: every path is then a chain of plane mirrors, whose per-element response
    is exact (:mod:`nfsim.physics.paths`). ``threads`` is Dr.Jit's thread count during the trace: with
    one, a trace is a function of its inputs on a machine; with more, it is faster, but its parallel
    loops combine in the threads' order and the float32 results differ in their last bits from one
    trace to the next. ``chunk`` receivers are traced at once."""

    max_depth: int = 2
    samples_per_src: int = 1_000_000
    seed: int = 42
    chunk: int = 500
    threads: int = 1

    def __post_init__(self) -> None:
        object.__setattr__(self, "max_depth", check_int("max_depth", self.max_depth, ge=0, le=6))
        object.__setattr__(self, "samples_per_src", check_int("samples_per_src", self.samples_per_src, ge=1000,
                                                              le=100_000_000))
        object.__setattr__(self, "seed", check_int("seed", self.seed, ge=0, le=2**31 - 1))
        object.__setattr__(self, "chunk", check_int("chunk", self.chunk, ge=1, le=10_000))
        object.__setattr__(self, "threads", check_int("threads", self.threads, ge=1, le=1024))


@dataclass(frozen=True)
class ScenePaths:
    """The traced paths of M UE positions, in the BS frame (padded to P paths and D reflections).

    ``valid[m, p]`` marks the real paths; :meth:`at` gives position m's :class:`PathSet`.
    """

    positions: np.ndarray  # (M, 3) the UE positions, BS frame
    valid: np.ndarray  # (M, P) bool
    gain: np.ndarray  # (M, P) complex
    depth: np.ndarray  # (M, P) int
    normals: np.ndarray  # (M, P, D, 3)
    offsets: np.ndarray  # (M, P, D)
    length: np.ndarray  # (M, P) the traced length from the array's centre [m]

    @property
    def n_positions(self) -> int:
        return int(self.positions.shape[0])

    @property
    def los(self) -> np.ndarray:
        """(M,) whether each position sees the array's centre (False: the line of sight is blocked)."""
        return np.any(self.valid & (self.depth == 0), axis=1)

    def at(self, m: int) -> PathSet:
        """The paths of position m."""
        m = check_int("m", m, ge=0, le=self.n_positions - 1)
        keep = self.valid[m]
        return PathSet(gain=self.gain[m, keep], depth=self.depth[m, keep], normals=self.normals[m, keep],
                       offsets=self.offsets[m, keep])

    def _arrays(self) -> dict:
        return {name: getattr(self, name) for name in ("positions", "valid", "gain", "depth", "normals", "offsets",
                                                        "length")}


@dataclass(frozen=True)
class Environment:
    """A ray-traced scene as a link's propagation environment (``LinkConfig.environment``).

    Parameters
    ----------
    scene, x, y, yaw, ue_height
        The scene and the BS's place in it (:class:`Placement`). The defaults stand the BS in the middle
        of ``simple_street_canyon``'s main street, its boresight down the street (+x of the scene).
    max_depth : int
        Specular reflections per path (0: the line of sight only, still occluded by the scene).
    spacing : float
        Distance [m] along the track between traced positions. A TTI takes the paths of the traced
        position nearest along the track; each path's per-element response is then exact at the
        TTI's own position (its image source moves with the UE), so the spacing sets only where a
        path appears or vanishes and its coefficient's steps. 0.1 m is a third of the first Fresnel
        zone's radius sqrt(lambda d) at 10 m (30 GHz), below which a ray model's shadow edge means nothing.
    samples_per_src : int
        Rays the solver shoots from the BS.
    """

    scene: str = "simple_street_canyon"
    x: float = 0.0
    y: float = 0.0
    yaw: float = -math.pi / 2  # the default scene's main street runs along its x axis: look down it
    ue_height: float = 1.5
    max_depth: int = 2
    spacing: float = 0.1
    samples_per_src: int = 1_000_000

    def __post_init__(self) -> None:
        placement = Placement(self.scene, self.x, self.y, self.yaw, self.ue_height)
        settings = TraceSettings(max_depth=self.max_depth, samples_per_src=self.samples_per_src)
        for name in ("scene", "x", "y", "yaw", "ue_height"):
            object.__setattr__(self, name, getattr(placement, name))
        object.__setattr__(self, "max_depth", settings.max_depth)
        object.__setattr__(self, "samples_per_src", settings.samples_per_src)
        object.__setattr__(self, "spacing", check_scalar("spacing", self.spacing, ge=1e-3, le=10.0))

    @classmethod
    def from_dict(cls, values) -> "Environment":
        """From a mapping (a scenario file's ``[environment]`` table), unknown keys refused by name."""
        from dataclasses import fields

        from .._validate import check_keys

        if not isinstance(values, dict):
            raise NfsimTypeError(f"'environment' must be a mapping of scene settings (got {short_repr(values)})")
        check_keys("environment key", values, {f.name for f in fields(cls)})
        return cls(**values)

    def to_dict(self) -> dict:
        """The fields as plain values; ``from_dict(to_dict())`` round-trips."""
        from dataclasses import asdict

        return asdict(self)

    @property
    def placement(self) -> Placement:
        return Placement(self.scene, self.x, self.y, self.yaw, self.ue_height)

    @property
    def settings(self) -> TraceSettings:
        return TraceSettings(max_depth=self.max_depth, samples_per_src=self.samples_per_src)


def crossing(placement: Placement, positions) -> int:
    """Where a polyline of UE positions (BS frame, (M, 2) or (M, 3)) enters the scene's geometry: the first j
    such that position j lies under a building (the scene's geometry straight above it: inside a closed
    building, or under a roof) or the segment from j to j + 1 passes through a face; -1 when the whole
    track is in the open."""
    rt = _rt()
    mi = rt.mi
    pts = as_float_array("positions", positions)
    if pts.ndim != 2 or pts.shape[1] not in (2, 3) or pts.shape[0] == 0:
        raise NfsimValueError(f"'positions' must have shape (M, 2) or (M, 3) with M >= 1 (got {pts.shape})")
    if pts.shape[1] == 2:
        pts = np.hstack([pts, np.zeros((pts.shape[0], 1))])
    world = placement.to_scene(pts)
    scene = _MI.get(placement)
    if scene is None:
        scene = rt.load_scene(str(_scene_file(placement.scene)), merge_shapes=True)
        _MI.clear()
        _MI[placement] = scene

    def hits(origins, directions, lengths):
        return _ray_test(mi, scene, origins, directions, lengths)

    bad = _under_geometry(scene, world)  # a roof above: inside a building
    if world.shape[0] > 1:
        step = np.diff(world, axis=0)
        length = np.linalg.norm(step, axis=1)
        keep = length > 0
        direction = np.zeros_like(step)
        direction[keep] = step[keep] / length[keep, None]
        direction[~keep] = [1.0, 0.0, 0.0]
        bad[:-1] |= hits(world[:-1], direction, np.where(keep, length, 0.0)) & keep
    return int(np.argmax(bad)) if bad.any() else -1


_MI: dict = {}


def _ray_test(mi, scene, origins: np.ndarray, directions: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Whether each ray (origin, unit direction, length) hits the scene's geometry."""
    o = origins.astype(np.float32)
    d = directions.astype(np.float32)
    ray = mi.Ray3f(mi.Point3f(o[:, 0], o[:, 1], o[:, 2]), mi.Vector3f(d[:, 0], d[:, 1], d[:, 2]))
    ray.maxt = mi.Float(lengths.astype(np.float32))
    return np.asarray(scene.mi_scene.ray_test(ray))


def _under_geometry(scene, world: np.ndarray) -> np.ndarray:
    """Whether each scene point has the scene's geometry straight above it (inside a building, or under a roof)."""
    up = np.tile([0.0, 0.0, 1.0], (world.shape[0], 1))
    return _ray_test(_rt().mi, scene, world, up, np.full(world.shape[0], 1e4))


def check_placement(placement: Placement, dma: DMA) -> None:
    """The BS's array must stand in the open: neither its lowest nor its highest element under the geometry."""
    rt = _rt()
    scene = _MI.get(placement)
    if scene is None:
        scene = rt.load_scene(str(_scene_file(placement.scene)), merge_shapes=True)
        _MI.clear()
        _MI[placement] = scene
    ends = placement.to_scene([[0.0, 0.0, float(dma.element_heights[0])], [0.0, 0.0, float(dma.element_heights[-1])]])
    inside = _under_geometry(scene, ends)
    if inside.any():
        p = ends[int(np.argmax(inside))]
        raise NfsimValueError(f"'environment' must stand the BS in the open: its array at scene ({p[0]:.2f}, "
                              f"{p[1]:.2f}, {p[2]:.2f}) m is inside {os.path.basename(placement.scene)}'s geometry "
                              "(move x, y)")


def trace_cache_dir() -> Path:
    """Where traces are cached: ``$NFSIM_TRACE_CACHE``, else ``$XDG_CACHE_HOME/nfsim/traces`` (~/.cache)."""
    given = os.environ.get("NFSIM_TRACE_CACHE")
    if given:
        return Path(given)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "nfsim" / "traces"


def _scene_file(scene: str) -> Path:
    """The scene's XML file; a built-in's is found beside sionna.rt without importing it (a cached trace
    needs no Sionna, whose import takes seconds)."""
    if scene.endswith(".xml"):
        return Path(scene)
    import importlib.util

    spec = importlib.util.find_spec("sionna")  # a top-level package's spec imports nothing
    if spec is None or not spec.submodule_search_locations:
        return Path(getattr(_rt().scene, scene))  # refuses in one line: Sionna RT is missing
    path = Path(list(spec.submodule_search_locations)[0]) / "rt" / "scenes" / scene / f"{scene}.xml"
    return path if path.is_file() else Path(getattr(_rt().scene, scene))


def _scene_digest(scene: str) -> str:
    """A hash of the scene's XML and every file beside it (its meshes), so an edited scene is a new key."""
    path = _scene_file(scene)
    h = hashlib.sha256()
    for f in sorted(p for p in path.parent.rglob("*") if p.is_file()):
        h.update(str(f.relative_to(path.parent)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def _versions() -> dict:
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for pkg in ("sionna-rt", "mitsuba", "drjit"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:  # pragma: no cover - _rt() imported them
            out[pkg] = None
    return out


def _key(placement: Placement, dma: DMA, positions: np.ndarray, settings: TraceSettings) -> str:
    desc = {"format": _FORMAT, "scene": os.path.basename(placement.scene), "digest": _scene_digest(placement.scene),
            "versions": _versions(), "placement": [placement.x, placement.y, placement.yaw, placement.ue_height],
            "wavelength": dma.wavelength, "centre": float(np.mean(dma.element_heights)),
            "settings": [settings.max_depth, settings.samples_per_src, settings.seed, settings.threads]}
    h = hashlib.sha256(json.dumps(desc, sort_keys=True).encode())
    h.update(np.ascontiguousarray(positions, dtype=np.float64).tobytes())
    return h.hexdigest()[:32]


_SCENES: dict = {}


def _scene(placement: Placement, dma: DMA):
    """The loaded scene with its one-antenna arrays and the BS transmitter at the array's centre (one per process)."""
    rt = _rt()
    key = (placement, dma.wavelength, float(np.mean(dma.element_heights)))
    if key not in _SCENES:
        scene = rt.load_scene(str(_scene_file(placement.scene)), merge_shapes=True)
        try:
            scene.frequency = SPEED_OF_LIGHT / dma.wavelength
        except ValueError as exc:  # e.g. an ITU material Sionna RT defines only below some frequency
            name = os.path.basename(placement.scene)
            ghz = SPEED_OF_LIGHT / dma.wavelength / 1e9
            raise NfsimValueError(f"'dma.wavelength' must give a carrier the materials of {name} are defined at "
                                  f"(got {dma.wavelength!r} m, {ghz:.4g} GHz: {short_repr(str(exc), 160)})") from None
        scene.tx_array = rt.PlanarArray(num_rows=1, num_cols=1, pattern="iso", polarization="V")
        scene.rx_array = rt.PlanarArray(num_rows=1, num_cols=1, pattern="iso", polarization="V")
        centre = placement.to_scene([0.0, 0.0, float(np.mean(dma.element_heights))])
        scene.add(rt.Transmitter("bs", position=[float(v) for v in centre]))
        _SCENES.clear()  # one scene a process: they hold the ray tracer's buffers
        _SCENES[key] = scene
    return _SCENES[key]


def _solve(placement: Placement, dma: DMA, world: np.ndarray, settings: TraceSettings) -> dict:
    """Trace every position (scene coordinates, (M, 3)) in chunks; the raw arrays, padded."""
    rt = _rt()
    scene = _scene(placement, dma)
    solver = rt.PathSolver()
    centre = placement.to_scene([0.0, 0.0, float(np.mean(dma.element_heights))])
    rows = []
    threads = rt.dr.thread_count()
    rt.dr.set_thread_count(settings.threads)
    try:
        for start in range(0, world.shape[0], settings.chunk):
            rows += _solve_chunk(rt, scene, solver, placement, centre, world[start:start + settings.chunk], settings,
                                 dma.wavelength)
    finally:
        rt.dr.set_thread_count(threads)
    return rows


def _solve_chunk(rt, scene, solver, placement, centre, block, settings, wavelength) -> list:
    """One solver call for the receivers at ``block`` (scene coordinates); their paths."""
    names = [f"ue{i}" for i in range(block.shape[0])]
    for name in list(scene.receivers):
        scene.remove(name)
    for name, p in zip(names, block):
        scene.add(rt.Receiver(name, position=[float(v) for v in p]))
    scene.targets = _targets(rt, block)
    paths = solver(scene, max_depth=settings.max_depth, max_num_paths_per_src=1_000_000,
                   samples_per_src=settings.samples_per_src, synthetic_array=True, los=True,
                   specular_reflection=settings.max_depth > 0, diffuse_reflection=False, refraction=False,
                   diffraction=False, seed=settings.seed)
    a_re, a_im = paths.a
    m = block.shape[0]
    n_paths = int(np.shape(np.asarray(a_re))[-1])  # 0 where no path reaches any receiver of the chunk
    a = (np.asarray(a_re, dtype=np.float64) + 1j * np.asarray(a_im, dtype=np.float64)).reshape(m, n_paths)
    tau = np.asarray(paths.tau, dtype=np.float64).reshape(m, n_paths)
    valid = np.asarray(paths.valid).reshape(m, n_paths)
    depth = max(settings.max_depth, 1)
    inter = np.asarray(paths.interactions).reshape(-1, m, n_paths) if n_paths else np.zeros((depth, m, 0), np.int64)
    verts = (np.asarray(paths.vertices, dtype=np.float64).reshape(-1, m, n_paths, 3) if n_paths
             else np.zeros((depth, m, 0, 3)))
    rows = []
    for m in range(block.shape[0]):
        rows.append(_paths_of(placement, centre, block[m], a[m], tau[m], valid[m], inter[:, m], verts[:, m],
                              wavelength))
    return rows


def _targets(rt, block: np.ndarray):
    """Scene.targets for one-antenna receivers at ``block``'s positions, built at once: Sionna's own builds
    them one device at a time (~9 ms a receiver, more than the trace itself)."""
    mi, dr = rt.mi, rt.dr

    def targets(synthetic_array: bool, return_velocities: bool):
        n = block.shape[0]
        f32 = block.astype(np.float32)
        positions = mi.Point3f(f32[:, 0], f32[:, 1], f32[:, 2])
        zeros = dr.zeros(mi.Point3f, n)
        rel = dr.zeros(mi.Point3f, n) if synthetic_array else None  # one antenna at each receiver's position
        velocities = dr.zeros(mi.Vector3f, n) if return_velocities else None
        return positions, zeros, rel, velocities

    return targets


def _paths_of(placement, centre, ue_world, a, tau, valid, inter, verts, wavelength):
    """One position's paths: (gain, depth, normals (P, D, 3), offsets (P, D), length), BS frame."""
    out = []
    for p in np.flatnonzero(valid):
        kinds = inter[:, p]
        depth = int(np.sum(kinds != _NONE))
        if np.any((kinds != _NONE) & (kinds != _SPECULAR)) or np.any(kinds[depth:] != _NONE):
            continue  # pragma: no cover - the solver runs with specular reflections only
        length = float(tau[p]) * SPEED_OF_LIGHT
        # Sionna's coefficient carries the free-space loss lambda / (4 pi L) but not the phase of L
        gain = complex(a[p]) * (4 * math.pi * length / wavelength)
        if depth:
            n, c = reflection_planes(centre, verts[:depth, p], ue_world)
            n_local = placement.turn_to_local(n)
            c_local = c - n @ np.array([placement.x, placement.y, placement.ue_height])
        else:
            n_local, c_local = np.zeros((0, 3)), np.zeros(0)
        out.append((gain, depth, n_local, c_local, length))
    return out


def _pad(rows: list, positions_local: np.ndarray, max_depth: int) -> ScenePaths:
    m = len(rows)
    p = max([len(r) for r in rows] + [1])
    d = max(max_depth, 1)
    valid = np.zeros((m, p), bool)
    gain = np.zeros((m, p), complex)
    depth = np.zeros((m, p), np.int64)
    normals = np.zeros((m, p, d, 3))
    offsets = np.zeros((m, p, d))
    length = np.zeros((m, p))
    for i, row in enumerate(rows):
        for j, (g, k, n, c, ln) in enumerate(row):
            valid[i, j], gain[i, j], depth[i, j], length[i, j] = True, g, k, ln
            normals[i, j, :k], offsets[i, j, :k] = n, c
    return ScenePaths(positions=positions_local, valid=valid, gain=gain, depth=depth, normals=normals,
                      offsets=offsets, length=length)


def _cache_file(placement: Placement, dma: DMA, pts: np.ndarray, settings: TraceSettings, cache) -> Path | None:
    if cache is False:
        return None
    folder = trace_cache_dir() if cache is True else Path(cache)
    return folder / f"{_key(placement, dma, pts, settings)}.npz"


def _points3(positions) -> np.ndarray:
    pts = as_float_array("positions", positions)
    if pts.ndim != 2 or pts.shape[1] not in (2, 3) or pts.shape[0] == 0:
        raise NfsimValueError(f"'positions' must have shape (M, 2) or (M, 3) with M >= 1 (got {pts.shape})")
    if not np.isfinite(pts).all():
        raise NfsimValueError("'positions' must be finite (got a non-finite entry)")
    if pts.shape[1] == 2:
        pts = np.hstack([pts, np.zeros((pts.shape[0], 1))])
    return pts


def is_traced(placement: Placement, dma: DMA, positions, settings: TraceSettings, *, cache=True) -> bool:
    """Whether :func:`trace` of these arguments would be read from the cache (no Sionna needed to ask)."""
    file = _cache_file(placement, dma, _points3(positions), settings, cache)
    return file is not None and file.is_file()


def _load(path: Path) -> ScenePaths | None:
    try:
        with np.load(path) as f:
            return ScenePaths(**{k: f[k] for k in f.files})
    except (OSError, ValueError, KeyError, TypeError):  # a damaged cache file is traced again
        return None


def _save(path: Path, paths: ScenePaths) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.name}.{os.getpid()}.{threading.get_ident()}.tmp")
    with open(tmp, "wb") as f:
        np.savez(f, **paths._arrays())
    os.replace(tmp, path)  # atomic: a reader sees the whole file or none


def trace(placement: Placement, dma: DMA | None, positions, settings: TraceSettings | None = None, *,
          cache: bool | str | os.PathLike = True, track: bool = False) -> ScenePaths:
    """The paths from the BS to UE positions in a scene (Sionna RT, one antenna per end).

    Parameters
    ----------
    placement : Placement
        The scene and where the BS sits in it.
    dma : DMA, optional
        The array (its wavelength sets the carrier, its centre is the trace's transmitter; default: the chapter's).
    positions : array_like, shape (M, 2) or (M, 3)
        UE positions in the BS frame [m]: (x, y) in the UE plane, or (x, y, z) with z its height above it.
    settings : TraceSettings, optional
        The solver's settings.
    cache : bool or path
        True: the trace cache of :func:`trace_cache_dir`; a folder: that one; False: no cache.
    track : bool
        The positions are a UE's track, in order: one that passes through the scene's geometry between
        two of them (:func:`crossing`) is refused in one line before it is traced.

    Returns
    -------
    ScenePaths
        Every position's paths in the BS frame; the per-element channel of position m is
        ``path_channel(dma, r, phi, result.at(m))`` (:mod:`nfsim.physics.paths`).
    """
    if not isinstance(placement, Placement):
        raise NfsimTypeError(f"'placement' must be a Placement (got {type(placement).__name__})")
    dma = DMA() if dma is None else dma
    check_dma(dma)
    settings = TraceSettings() if settings is None else settings
    if not isinstance(settings, TraceSettings):
        raise NfsimTypeError(f"'settings' must be a TraceSettings (got {type(settings).__name__})")
    pts = _points3(positions)
    file = _cache_file(placement, dma, pts, settings, cache)
    if file is not None and file.is_file():
        hit = _load(file)
        if hit is not None:
            return hit
    check_placement(placement, dma)
    if track:
        hit = crossing(placement, pts)
        if hit >= 0:
            a = pts[hit]
            raise NfsimValueError(
                f"'environment' must leave the UE's track in the open: it enters {os.path.basename(placement.scene)}'s "
                f"geometry at ({a[0]:.2f}, {a[1]:.2f}) m of the BS frame, traced position {hit} of {pts.shape[0]} "
                "(move the BS or the track)")
    rows = _solve(placement, dma, placement.to_scene(pts), settings)
    result = _pad(rows, pts, settings.max_depth)
    if file is not None:
        _save(file, result)
    return result
