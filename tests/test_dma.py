import numpy as np
import pytest

import nfsim


def test_chapter_defaults(dma):
    assert (dma.n_microstrips, dma.n_elements, dma.n_total) == (10, 200, 2000)
    assert dma.wavelength == 0.01 and dma.element_spacing == 0.005 == dma.microstrip_spacing
    assert dma.height == 1.0 and dma.attenuation == 0.0
    # NOTES.md: "the aperture is about 0.996 m tall and 4.5 cm wide"
    assert dma.aperture == pytest.approx(np.hypot(0.995, 0.045))
    assert round(dma.aperture, 3) == 0.996 and dma.width == pytest.approx(0.045)
    assert dma.rayleigh_distance == pytest.approx(2 * dma.aperture**2 / 0.01)
    assert dma.fresnel_distance == pytest.approx(0.62 * np.sqrt(dma.aperture**3 / 0.01))
    # NOTES.md: r_appr is about 14.7 m with the defaults
    assert dma.approx_range == pytest.approx(14.7, abs=0.05)
    assert dma.microstrip_wavenumber == pytest.approx(2 * np.pi / 0.01 * np.sqrt(2.2))


def test_element_positions_follow_the_convention(dma):
    pos = dma.element_positions
    assert pos.shape == (2000, 3)
    i, n = 3, 17
    np.testing.assert_allclose(pos[i * 200 + n], [(i - 4.5) * 0.005, 0.0, n * 0.005 + 1.0])
    np.testing.assert_allclose(dma.feed_distance[i * 200 + n], n * 0.005)
    assert np.all(pos[:, 1] == 0)


def test_r0_conversion_round_trip_and_erratum(dma):
    r = np.array([1.0, 5.0, 44.9])
    r0 = dma.r0_from_r(r)
    # NOTES.md erratum: r0 = sqrt(r^2 + (z0 + 0.5 (Ne-1) d_e)^2)
    np.testing.assert_allclose(r0, np.sqrt(r**2 + (1.0 + 0.5 * 199 * 0.005) ** 2))
    np.testing.assert_allclose(dma.r_from_r0(r0), r)
    assert dma.approx_distance == pytest.approx(float(dma.r0_from_r(dma.approx_range)))


def test_centred_array_has_its_centre_in_the_ue_plane(dma):
    c = dma.centred()
    assert c.height == pytest.approx(-0.4975)
    assert c.centre_offset == pytest.approx(0.0)
    assert float(c.r0_from_r(7.0)) == pytest.approx(7.0)


def test_frozen_and_from_dict(dma):
    with pytest.raises(AttributeError):
        dma.n_elements = 3
    assert nfsim.DMA.from_dict({"n_elements": 100}).n_elements == 100
    with pytest.raises(TypeError, match="unknown DMA field 'n_element'"):
        nfsim.DMA.from_dict({"n_element": 100})


@pytest.mark.parametrize(
    "kwargs, field, rule, value",
    [
        ({"n_elements": 0}, "n_elements", ">= 2", "0"),
        ({"n_microstrips": 0}, "n_microstrips", ">= 1", "0"),
        ({"element_spacing": -0.001}, "element_spacing", "> 0", "-0.001"),
        ({"microstrip_spacing": 0.0}, "microstrip_spacing", "> 0", "0.0"),
        ({"wavelength": float("nan")}, "wavelength", "not NaN", "nan"),
        ({"height": float("inf")}, "height", "finite", "inf"),
        ({"attenuation": -1.0}, "attenuation", ">= 0", "-1.0"),
        ({"relative_permittivity": 0.5}, "relative_permittivity", ">= 1", "0.5"),
    ],
)
def test_bad_dma_values_name_field_rule_and_value(kwargs, field, rule, value):
    with pytest.raises(ValueError) as err:
        nfsim.DMA(**kwargs)
    msg = str(err.value)
    assert f"'{field}'" in msg and rule in msg and value in msg


@pytest.mark.parametrize("kwargs", [{"n_elements": 2.5}, {"n_elements": True}, {"wavelength": "1cm"}])
def test_wrong_types_raise_type_error(kwargs):
    with pytest.raises(TypeError):
        nfsim.DMA(**kwargs)
