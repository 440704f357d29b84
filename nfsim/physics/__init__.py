"""Physics layer: pure, vectorised functions on numpy arrays (SI units, radians). No state, no clock, no I/O."""

from .angular import angular_limits, angular_width, array_factor, azimuth_mismatch, cos_step, zeta_kappa
from .beam_gain import BeamGain, MovingBeamGain
from .channel import (
    BurstChannel,
    analog_weights,
    beamforming_gain,
    channel,
    element_distances,
    focusing_vector,
    fresnel_distances,
    hybrid_beamformer,
    lorentzian_weight,
    los_channel,
    microstrip_propagation,
    optimal_gain,
    relative_gain,
    scatterer_channel,
)
from .coherence import (
    ANGULAR,
    CoherencePlan,
    beam_coherence_time,
    circle_correlation,
    coherence_distance,
    coherence_distance_exact,
    fastest_deterioration,
    joint_correlation,
    radial_samples_bound,
    sampling_ratio,
)
from .depth import (
    a_kappa,
    attenuation_onset_elements,
    depth_limits,
    depth_limits_exact,
    focus_limit_range,
    mismatch_argument,
    range_correlation,
    range_correlation_factor,
)
from .deployment import Deployment, Site
from .dma import DMA, check_dma
from .far_field import (FarFieldGain, aperture_mask, array_centre_height, direction_cosines, far_field_gain,
                        far_field_vector, plane_point, plane_wave_weights, PlaneWaveBank)
from .phasor import phasors
from .link import dbm_to_watt, path_loss, snr_db
from .multiuser import (LORENTZIAN_MODELS, MultiuserBeamformer, UserChannels, digital_sinr, effective_channel,
                        fdma_sum_se, multiuser_sinr, single_link_snr, sinr_from_link, sum_se, time_shared_sum_se)
from .sinr_coherence import SinrCoherence, sinr_coherence, sinr_coherence_exact, sinr_field

__all__ = sorted([
    "DMA", "Deployment", "Site", "angular_limits", "angular_width", "array_factor", "azimuth_mismatch", "cos_step", "zeta_kappa",
    "BeamGain", "MovingBeamGain", "BurstChannel", "analog_weights", "beamforming_gain", "channel",
    "element_distances", "focusing_vector", "fresnel_distances", "hybrid_beamformer", "lorentzian_weight",
    "los_channel", "microstrip_propagation", "optimal_gain", "relative_gain", "scatterer_channel",
    "CoherencePlan", "beam_coherence_time", "circle_correlation", "coherence_distance", "coherence_distance_exact",
    "fastest_deterioration", "joint_correlation", "radial_samples_bound", "sampling_ratio", "a_kappa",
    "attenuation_onset_elements", "depth_limits", "depth_limits_exact", "focus_limit_range", "mismatch_argument",
    "range_correlation", "range_correlation_factor", "dbm_to_watt", "path_loss", "snr_db", "phasors",
    "FarFieldGain", "array_centre_height", "direction_cosines", "far_field_gain", "far_field_vector",
    "plane_wave_weights", "plane_point", "aperture_mask", "PlaneWaveBank",
    "LORENTZIAN_MODELS", "MultiuserBeamformer", "UserChannels", "digital_sinr", "effective_channel", "fdma_sum_se",
    "multiuser_sinr", "single_link_snr", "sinr_from_link", "sum_se", "time_shared_sum_se",
    "SinrCoherence", "sinr_coherence", "sinr_coherence_exact", "sinr_field",
])
