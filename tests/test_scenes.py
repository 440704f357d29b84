"""Ray-traced scenes (nfsim/scenes): the LLVM lookup, the placement, the trace cache, and nfsim's per-element
path responses against Sionna RT's own per-element (non-synthetic) trace.

The tests that trace need the ``rt`` extra (``pip install -e '.[rt]'``) and LLVM >= 16; they are skipped
without them, except where ``NFSIM_REQUIRE_RT=1`` (CI) makes a missing Sionna a failure.
"""

import math
import os

import numpy as np
import pytest

from nfsim import DMA
from nfsim._validate import NfsimTypeError, NfsimValueError
from nfsim.physics.channel import los_channel
from nfsim.physics.paths import PathSet, path_channel
from nfsim.scenes import Placement, TraceSettings, sionna_available, trace
from nfsim.scenes import sionna_rt

if not sionna_available():
    if os.environ.get("NFSIM_REQUIRE_RT") == "1":
        raise RuntimeError("NFSIM_REQUIRE_RT=1 but Sionna RT or its LLVM library is missing: pip install -e '.[rt]'")
    needs_rt = pytest.mark.skip(reason="Sionna RT not installed (pip install -e '.[rt]') or no LLVM >= 16")
else:
    needs_rt = pytest.mark.filterwarnings("ignore::DeprecationWarning")

# the street canyon, the BS at its origin looking down the street (+x): boresight (-sin yaw, cos yaw)
CANYON = Placement("simple_street_canyon", x=0.0, y=0.0, yaw=-math.pi / 2, ue_height=1.5)
SMALL = DMA(n_microstrips=4, n_elements=6)


def _polar(p):
    return math.hypot(p[0], p[1]), math.atan2(p[1], p[0])


def _corr(a, b):
    return abs(np.vdot(a, b)) ** 2 / (np.vdot(a, a).real * np.vdot(b, b).real)


def test_llvm_lookup_explains_itself_in_one_line(monkeypatch, tmp_path):
    monkeypatch.setenv("DRJIT_LIBLLVM_PATH", str(tmp_path / "libLLVM-19.so"))
    with pytest.raises(NfsimValueError, match="'DRJIT_LIBLLVM_PATH' must name LLVM's shared library .*no such file"):
        sionna_rt.find_llvm()
    monkeypatch.delenv("DRJIT_LIBLLVM_PATH")
    (tmp_path / "libLLVM-15.so").write_bytes(b"")  # too old: Dr.Jit's JIT crashes on it
    monkeypatch.setattr(sionna_rt, "_LLVM_DIRS", (str(tmp_path),))
    with pytest.raises(NfsimValueError, match="version 16 or newer.*apt-get install libllvm19") as info:
        sionna_rt.find_llvm()
    assert "\n" not in str(info.value)
    (tmp_path / "libLLVM-18.so").write_bytes(b"")
    (tmp_path / "libLLVM-17.so").write_bytes(b"")
    assert sionna_rt.find_llvm() == str(tmp_path / "libLLVM-18.so")  # the newest
    assert os.environ["DRJIT_LIBLLVM_PATH"] == str(tmp_path / "libLLVM-18.so")


@pytest.mark.parametrize("kwargs, match", [
    ({"scene": "atlantis"}, "'scene' must be one of simple_street_canyon"),
    ({"scene": "/nonexistent/town.xml"}, "'scene' must be an existing Mitsuba .xml file"),
    ({"scene": 3}, "'scene' must be a built-in scene's name"),
    ({"ue_height": -1.0}, "'ue_height' must be"),
    ({"yaw": float("nan")}, "'yaw' must be"),
])
def test_bad_placements_are_refused_by_name(kwargs, match):
    with pytest.raises((NfsimValueError, NfsimTypeError), match=match):
        Placement(**kwargs)


def test_placement_frames_are_inverse():
    pl = Placement("simple_street_canyon", x=3.0, y=-2.0, yaw=0.7, ue_height=1.5)
    local = np.array([[1.0, 5.0, 0.0], [-2.0, 3.0, 1.2]])
    assert np.allclose(pl.to_local(pl.to_scene(local)), local, atol=1e-12)
    boresight = pl.to_scene([0.0, 1.0, 0.0]) - pl.to_scene([0.0, 0.0, 0.0])
    assert np.allclose(boresight, [-math.sin(0.7), math.cos(0.7), 0.0])


@pytest.mark.parametrize("kwargs, match", [
    ({"max_depth": 7}, "'max_depth' must be"), ({"samples_per_src": 10}, "'samples_per_src' must be"),
    ({"chunk": 0}, "'chunk' must be"),
])
def test_bad_trace_settings_are_refused_by_name(kwargs, match):
    with pytest.raises(NfsimValueError, match=match):
        TraceSettings(**kwargs)


@pytest.mark.parametrize("positions, match", [
    (np.zeros((3, 4)), "'positions' must have shape"), (np.full((2, 2), np.nan), "'positions' must be finite"),
])
def test_bad_positions_are_refused_before_any_trace(positions, match):
    with pytest.raises(NfsimValueError, match=match):
        trace(CANYON, SMALL, positions, cache=False)


@needs_rt
def test_per_element_paths_match_sionnas_per_element_trace():
    """LoS and one reflection, nfsim's image sources from one synthetic trace against Sionna RT's trace of every
    element (synthetic_array=False): |corr|^2 >= 0.9999 and the same power within 0.1 %."""
    rt = sionna_rt._rt()
    world = np.array([[6.0, 1.0, 1.5], [12.0, -3.0, 1.5], [25.0, 4.0, 1.5]])
    local = CANYON.to_local(world)
    ours = trace(CANYON, SMALL, local, TraceSettings(max_depth=1), cache=False)

    scene = rt.load_scene(rt.scene.simple_street_canyon, merge_shapes=True)
    scene.frequency = sionna_rt.SPEED_OF_LIGHT / SMALL.wavelength
    scene.tx_array = rt.PlanarArray(num_rows=SMALL.n_elements, num_cols=SMALL.n_microstrips,
                                    vertical_spacing=SMALL.element_spacing / SMALL.wavelength,
                                    horizontal_spacing=SMALL.microstrip_spacing / SMALL.wavelength,
                                    pattern="iso", polarization="V")
    scene.rx_array = rt.PlanarArray(num_rows=1, num_cols=1, pattern="iso", polarization="V")
    centre = CANYON.to_scene([0.0, 0.0, float(np.mean(SMALL.element_heights))])
    yaw = CANYON.yaw + math.pi / 2  # Sionna's boresight is its device's local x axis
    scene.add(rt.Transmitter("bs", position=[float(v) for v in centre], orientation=[yaw, 0.0, 0.0]))
    for i, p in enumerate(world):
        scene.add(rt.Receiver(f"ue{i}", position=[float(v) for v in p]))
    paths = rt.PathSolver()(scene, max_depth=1, synthetic_array=False, los=True, specular_reflection=True,
                            diffuse_reflection=False, refraction=False)
    a = np.asarray(paths.a[0], float) + 1j * np.asarray(paths.a[1], float)  # (rx, 1, tx, element, path)
    tau = np.asarray(paths.tau, float)
    valid = np.asarray(paths.valid)
    kinds = np.asarray(paths.interactions)[0]  # depth 1: (rx, 1, tx, element, path)
    # Sionna's elements, matched to nfsim's by position
    c, s = math.cos(yaw), math.sin(yaw)
    offsets = np.asarray(scene.tx_array.positions(scene.wavelength), float)  # (3, N)
    theirs_pos = (np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ offsets).T + centre
    ours_pos = CANYON.to_scene(SMALL.element_positions)
    gap = np.linalg.norm(ours_pos[:, None] - theirs_pos[None], axis=-1)
    match = gap.argmin(axis=1)
    assert gap.min(axis=1).max() < 1e-6 and len(set(match)) == SMALL.n_total
    f = float(np.asarray(scene.frequency).ravel()[0])
    for m in range(world.shape[0]):
        ps = ours.at(m)
        assert ps.has_los and np.any(ps.depth == 1)
        for want_los in (True, False):
            sel = valid[m, 0, 0] & ((kinds[m, 0, 0] == 0) == want_los)
            theirs = np.sum(np.where(sel, a[m, 0, 0] * np.exp(-2j * np.pi * f * tau[m, 0, 0]), 0), axis=-1)[match]
            keep = (ps.depth == 0) == want_los
            part = PathSet(gain=ps.gain[keep], depth=ps.depth[keep], normals=ps.normals[keep],
                           offsets=ps.offsets[keep])
            h = path_channel(SMALL, *_polar(local[m]), part)
            assert _corr(theirs, h) >= 0.9999, (m, want_los, _corr(theirs, h))
            assert abs(np.linalg.norm(h) / np.linalg.norm(theirs) - 1.0) < 1e-3


@needs_rt
def test_in_free_space_the_scene_path_is_los_channel(tmp_path):
    empty = tmp_path / "empty.xml"
    empty.write_text('<scene version="2.1.0"></scene>\n')
    pl = Placement(str(empty), x=4.0, y=-1.0, yaw=0.3, ue_height=1.5)
    local = np.array([[2.0, 5.0], [-3.0, 12.0]])
    got = trace(pl, SMALL, local, TraceSettings(max_depth=2), cache=False)
    for m in range(2):
        ps = got.at(m)
        assert ps.n_paths == 1 and ps.has_los
        assert abs(ps.gain[0] - 1.0) < 1e-5  # Sionna traces in float32
        assert np.allclose(path_channel(SMALL, *_polar(local[m]), ps), los_channel(SMALL, *_polar(local[m])),
                           rtol=1e-5, atol=0)


@needs_rt
def test_blocked_line_of_sight_is_the_scenes_not_a_draw():
    # down the street: LoS; around the corner of the first cross street: only reflections reach it
    world = np.array([[15.0, 0.0, 1.5], [-30.0, 20.0, 1.5]])
    got = trace(CANYON, SMALL, CANYON.to_local(world), TraceSettings(max_depth=2), cache=False)
    assert got.los.tolist() == [True, False]
    assert got.at(1).n_paths > 0 and not got.at(1).has_los


@needs_rt
def test_traces_are_cached_on_disk_and_a_damaged_file_is_traced_again(tmp_path, monkeypatch):
    local = CANYON.to_local(np.array([[8.0, 2.0, 1.5], [14.0, -1.0, 1.5]]))
    first = trace(CANYON, SMALL, local, TraceSettings(max_depth=1), cache=tmp_path)
    files = list(tmp_path.glob("*.npz"))
    assert len(files) == 1

    def no_solver(*args, **kwargs):
        raise AssertionError("traced again although cached")

    with monkeypatch.context() as m:
        m.setattr(sionna_rt, "_solve", no_solver)
        again = trace(CANYON, SMALL, local, TraceSettings(max_depth=1), cache=tmp_path)
    for name, value in first._arrays().items():
        assert np.array_equal(value, again._arrays()[name]), name
    # another setting or position is another key
    trace(CANYON, SMALL, local[:1], TraceSettings(max_depth=1), cache=tmp_path)
    assert len(list(tmp_path.glob("*.npz"))) == 2
    files[0].write_bytes(b"not a trace")
    healed = trace(CANYON, SMALL, local, TraceSettings(max_depth=1), cache=tmp_path)
    assert np.array_equal(healed.gain, first.gain)  # one thread: the same trace again
    assert not list(tmp_path.glob("*.tmp"))


@needs_rt
def test_a_position_no_path_reaches_has_an_empty_path_set_and_counts_as_inside():
    from nfsim.scenes import crossing

    inside = CANYON.to_local(np.array([[10.0, 30.0, 1.5], [11.0, 30.0, 1.5]]))  # in a building block
    got = trace(CANYON, SMALL, inside, TraceSettings(max_depth=2), cache=False)
    assert got.at(0).n_paths == 0 and not got.los.any()
    assert crossing(CANYON, inside) == 0  # under the building's roof: inside, though no wall is crossed
    street = CANYON.to_local(np.array([[5.0, 0.0, 1.5], [15.0, 2.0, 1.5], [25.0, -3.0, 1.5]]))
    assert crossing(CANYON, street) == -1
    across = CANYON.to_local(np.array([[5.0, 0.0, 1.5], [10.0, 5.0, 1.5], [10.0, 20.0, 1.5]]))
    assert crossing(CANYON, across) == 1  # the segment through the wall
