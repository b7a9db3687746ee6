"""Parameters of the atlas_sen module: the schema of ``modules.<name>.params``.

One frozen dataclass per sensor, nested into :class:`Params`. Units are in the key
names; every figure has a default taken from /work/shared/REFERENCE.md, and values
marked ``[est.]`` are engineering estimates (no public figure). An empty mapping gives
the defaults.

Sensor rates and link latencies are not here: they come from the scenario's ``links:``
(``ctx.output_period_ns``); a sensor whose topic is absent does not fly.

Mounts (body frame B: +x_B thrust axis, up when landed; during braking +x_B points
against the velocity). Each sensor frame is given by ``boresight_b`` (its +z axis) and
``right_b`` (a hint for its +x axis, orthogonalised against the boresight); +y completes
the right-handed frame (image rows grow along +y, columns along +x):

- AbsNav camera: boresight -z_B, the lateral axis that the GNC turns to nadir during
  braking (the braking attitude rolls the vehicle so that -z_B points down);
- RelNav camera, HDA lidar, laser altimeter, Doppler beams: around -x_B, looking down in
  approach and terminal descent;
- radar altimeter: canted 45 deg between -x_B and -z_B, so it sees the ground in braking
  and in terminal descent (Apollo landing-radar style);
- star tracker: canted 45 deg between +x_B and +z_B, so it looks away from the Moon in
  both phases.
"""

from __future__ import annotations

from dataclasses import dataclass, field

_S2 = 0.7071067811865476
SOURCES = ("model", "image")


def _check_source(source: str, where: str) -> None:
    if source not in SOURCES:
        raise ValueError(f"{where}: {source!r} is not one of {', '.join(SOURCES)}")


@dataclass(frozen=True)
class ImuParams:
    """Tactical IMU (HG1700 class). Errors per axis, 1-sigma."""

    gyro_bias_deg_ph: float = 1.0  # turn-on bias, constant over the run (vendor data)
    gyro_bias_instability_deg_ph: float = 0.1  # first-order Gauss-Markov, steady-state sigma [est.]
    gyro_bias_tau_s: float = 300.0  # its correlation time [est.]
    gyro_arw_deg_psqrth: float = 0.125  # angle random walk (vendor data)
    gyro_scale_factor_ppm: float = 150.0  # [est.]
    gyro_misalignment_urad: float = 100.0  # non-orthogonality + mount, each off-diagonal term [est.]
    gyro_quantum_rad: float = 1.0e-6  # angle-increment LSB, residual carried [est.]
    accel_bias_mg: float = 1.0  # turn-on bias (vendor data)
    accel_bias_instability_mg: float = 0.05  # Gauss-Markov sigma [est.]
    accel_bias_tau_s: float = 300.0  # [est.]
    accel_vrw_mps_psqrts: float = 3.3e-4  # velocity random walk (vendor data)
    accel_scale_factor_ppm: float = 300.0  # [est.]
    accel_misalignment_urad: float = 100.0  # [est.]
    accel_quantum_mps: float = 5.0e-5  # velocity-increment LSB, residual carried [est.]


@dataclass(frozen=True)
class StarTrackerParams:
    boresight_b: tuple[float, float, float] = (_S2, 0.0, _S2)
    right_b: tuple[float, float, float] = (_S2, 0.0, -_S2)
    sigma_cross_arcsec: float = 5.0  # white noise across the boresight, per axis (1-10 arcsec)
    sigma_about_arcsec: float = 40.0  # about the boresight [est.: several times worse]
    bias_arcsec: float = 2.0  # thermo-elastic / alignment residual, per axis, constant [est.]
    max_rate_deg_ps: float = 2.0  # no solution above this body rate [est.]
    moon_exclusion_deg: float = 20.0  # minimum angle between boresight and the lunar limb [est.]
    sun_direction_i: tuple[float, float, float] = (0.0, 0.0, 0.0)  # unit vector to the Sun in I; zero: not modelled
    sun_exclusion_deg: float = 30.0  # [est.]
    dropout_probability: float = 0.0  # random loss of a solution per sample [est.]


@dataclass(frozen=True)
class CraterCatalogueParams:
    """Synthetic catalogue: cumulative power law N(>D) = n_per_km2_at_1km (D / 1 km)^-slope."""

    n_per_km2_at_1km: float = 0.01  # mare-like density of craters larger than 1 km [est.]
    slope: float = 2.0  # cumulative slope (small-crater equilibrium, ~-2) [est.]
    diameter_min_m: float = 10.0  # smallest catalogued crater
    diameter_max_m: float = 20000.0  # largest catalogued crater
    tile_diameters: float = 96.0  # tile side, in units of the octave's smallest diameter
    position_sigma_frac: float = 0.01  # catalogue centre error per crater, fraction of D [est.]
    map_tie_near_m: float = 1.5  # map-tie 1-sigma near the site (1-2 m)
    map_tie_far_m: float = 75.0  # map-tie 1-sigma elsewhere (50-100 m)
    map_tie_near_radius_m: float = 10000.0  # Gaussian blend radius around the site [est.]


@dataclass(frozen=True)
class AbsNavParams:
    boresight_b: tuple[float, float, float] = (0.0, 0.0, -1.0)
    right_b: tuple[float, float, float] = (0.0, 1.0, 0.0)
    position_b_m: tuple[float, float, float] = (1.5, 0.0, -1.2)
    fov_deg: float = 40.0  # full field of view, square image (Altair OpNav 40-60 deg)
    resolution_px: int = 1024  # pixels per side (Altair OpNav)
    min_diameter_px: float = 8.0  # smallest apparent diameter (minor axis) detected [est.]
    max_diameter_px: float = 256.0  # larger craters are not matched [est.]
    max_emission_deg: float = 60.0  # view angle from the local vertical [est.]
    detection_probability: float = 0.9  # [est.]
    false_match_probability: float = 0.02  # per reported crater [est.]
    centroid_sigma_px: float = 0.3  # rim-fit centroid noise [est.]
    centroid_sigma_frac: float = 0.01  # extra centroid noise, fraction of the apparent diameter [est.]
    min_altitude_m: float = 3000.0  # works from orbit down to a few km
    max_altitude_m: float = 120000.0
    min_craters: int = 3
    max_craters: int = 40  # largest apparent craters kept
    catalogue: CraterCatalogueParams = field(default_factory=CraterCatalogueParams)
    source: str = "model"  # model: the performance model above | image: craters found in the rendered image

    def __post_init__(self):
        _check_source(self.source, "source")


@dataclass(frozen=True)
class RelNavParams:
    boresight_b: tuple[float, float, float] = (-1.0, 0.0, 0.0)
    right_b: tuple[float, float, float] = (0.0, 1.0, 0.0)
    position_b_m: tuple[float, float, float] = (-0.2, 0.0, 1.0)
    fov_deg: float = 60.0  # [est.]
    resolution_px: int = 1024
    n_features: int = 60  # features kept per key-frame [est.]
    min_features: int = 8  # below this the track is lost [est.]
    loss_probability: float = 0.03  # per feature per frame [est.]
    pixel_sigma_px: float = 0.5  # feature-tracking noise [est.]
    min_parallax_deg: float = 1.0  # baseline/depth angle that closes a key-frame pair [est.]
    max_keyframe_age_s: float = 10.0  # a key-frame older than this is dropped [est.]
    max_emission_deg: float = 75.0  # [est.]
    rotation_sigma_deg: float = 0.0  # error of the relative rotation given to the two-point solver
    min_altitude_m: float = 5.0  # [est.]
    max_altitude_m: float = 10000.0  # [est.]
    source: str = "model"  # model: the performance model above | image: features tracked in the rendered images

    def __post_init__(self):
        _check_source(self.source, "source")


@dataclass(frozen=True)
class HdaParams:
    trigger_altitudes_m: tuple[float, ...] = (500.0, 150.0)
    boresight_b: tuple[float, float, float] = (-1.0, 0.0, 0.0)
    position_b_m: tuple[float, float, float] = (-0.2, 0.0, -1.0)
    fov_deg: float = 20.0  # full cone of the scanning lidar [est.]
    fov_margin_deg: float = 1.0  # targets kept this far inside the edge [est.]
    max_range_m: float = 1500.0  # [est.]
    divert_total_max_m: float = 120.0  # horizontal offset from the nominal site, all diverts
    divert_step_max_m: float = 120.0  # horizontal offset of one divert from the current target


@dataclass(frozen=True)
class RadarAltimeterParams:
    boresight_b: tuple[float, float, float] = (-_S2, 0.0, -_S2)
    position_b_m: tuple[float, float, float] = (0.0, 0.0, -0.5)
    beamwidth_deg: float = 20.0  # full beam; the first return is the nearest terrain in the beam [est.]
    sigma_floor_m: float = 0.5  # sigma = floor + fraction * range
    sigma_fraction: float = 0.01  # ~1 % of range [est.]
    bias_sigma_m: float = 0.0  # turn-on bias [est.]
    min_range_m: float = 2.0
    max_range_m: float = 50000.0  # [est.]
    max_incidence_deg: float = 60.0  # [est.]


@dataclass(frozen=True)
class LaserAltimeterParams:
    boresight_b: tuple[float, float, float] = (-1.0, 0.0, 0.0)
    position_b_m: tuple[float, float, float] = (-0.2, 0.3, 0.0)
    beamwidth_deg: float = 0.0  # pencil beam
    sigma_floor_m: float = 0.3  # 0.3 m + 0.1 % of range [est.]
    sigma_fraction: float = 0.001
    bias_sigma_m: float = 0.0  # [est.]
    min_range_m: float = 0.5
    max_range_m: float = 15000.0  # [est.]
    max_incidence_deg: float = 45.0  # [est.]


def _beams() -> tuple[tuple[float, float, float], ...]:
    import math

    c, s = math.cos(math.radians(20.0)), math.sin(math.radians(20.0))
    return tuple((-c, s * math.cos(math.radians(a)), s * math.sin(math.radians(a))) for a in (0.0, 120.0, 240.0))


@dataclass(frozen=True)
class DopplerParams:
    beams_b: tuple[tuple[float, float, float], ...] = field(default_factory=_beams)  # 3 beams 20 deg off -x_B [est.]
    position_b_m: tuple[float, float, float] = (-0.2, 0.0, 0.3)
    sigma_mps: float = 0.03  # a few cm/s (NASA NDL)
    scale_factor_ppm: float = 500.0  # per-beam constant scale error, 1-sigma [est.]
    min_range_m: float = 2.0
    max_range_m: float = 4000.0  # NDL-class acquisition range [est.]
    max_incidence_deg: float = 60.0
    min_beams: int = 3


def _constellation() -> tuple[tuple[float, float, float, float, float, float], ...]:
    # a_km, e, i_deg, raan_deg, argp_deg, mean_anomaly_deg: 4 elliptical lunar frozen orbits, apolune over the
    # south pole (Moonlight-like) [est.]
    return tuple(
        (6142.4, 0.6, 57.7, raan, 90.0, m) for raan, m in ((0.0, 0.0), (90.0, 90.0), (180.0, 180.0), (270.0, 270.0))
    )


@dataclass(frozen=True)
class LcnsParams:
    satellites: tuple[tuple[float, float, float, float, float, float], ...] = field(default_factory=_constellation)
    elevation_mask_deg: float = 5.0
    sigma_range_m: float = 5.0  # receiver noise + signal-in-space [est.]
    sigma_range_rate_mps: float = 0.01  # [est.]
    ephemeris_sigma_m: float = 5.0  # broadcast position error, constant per satellite [est.]
    clock_bias_sigma_s: float = 1.0e-6  # initial receiver clock bias [est.]
    clock_drift_sigma: float = 1.0e-9  # initial drift [s/s] [est.]
    clock_bias_psd_s2ps: float = 1.0e-19  # white frequency noise, h0/2 (TCXO) [est.]
    clock_drift_psd_ps: float = 4.0e-19  # random-walk frequency noise, 2 pi^2 h-2 [est.]
    min_satellites: int = 1


@dataclass(frozen=True)
class CameraRenderParams:
    """Rendered camera images (atlas_sen.render): surface model, illumination, exposure.

    ``modules.<sen>.params.camera``: both navigation cameras (the AbsNav crater camera and
    the RelNav VO camera, with their own mounts and fields of view) take images with these
    figures. The Sun is given at the landing site (elevation above its horizon, azimuth from
    north toward east); the renderer itself takes a Sun direction in M
    (``atlas_sen.render.camera.sun_direction_M``).
    """

    render: bool = False  # publish the images of both cameras (their links default to on)
    resolution_px: int = 512  # pixels per side of the rendered (square) image
    sun_elevation_deg: float = 10.0  # at the landing site [est.: a polar site sees 0-7 deg]
    # from north toward east, at the landing site: the nominal descent flies east (it starts 22 deg
    # west of the site), so a Sun in the west is behind the vehicle and lights the ground it flies
    # over (10 deg above the site's horizon, 32 deg at the start), as the Apollo descents had it
    sun_azimuth_deg: float = 270.0
    albedo: float = 0.12  # Lommel-Seeliger albedo (lunar normal albedo 0.07-0.2)
    white_reflectance: float = 0.06  # reflectance I that maps to 255 (fixed exposure): half the albedo
    crater_depth_ratio: float = 0.2  # rim-to-floor depth / D of fresh simple craters (Pike 1977: 0.196)
    crater_rim_ratio: float = 0.04  # rim height above the surroundings / D (Pike 1977: 0.036)
    ejecta_reach_radii: float = 3.0  # the rim flank ~ (r/R)^-3 (Melosh 1989) tapers to zero here
    crater_min_cells: float = 2.0  # smallest crater drawn, in grid cells
    relief_amplitude_m: float = 0.02  # fine relief: amplitude of the octave of 1 m wavelength [est.]
    relief_hurst: float = 0.8  # amplitude ~ wavelength^H (lunar mare H ~ 0.8-0.95, Rosenburg et al. 2011)
    relief_max_wavelength_m: float = 1024.0  # longest relief octave (craters are the larger relief)
    grid_cells_per_gsd: float = 1.0  # grid cells per ground sample distance at the footprint centre
    grid_max_side: float = 1.5  # grid side at most this many image sides (beyond it: the bare sphere)
    shadow_margin: float = 0.08  # the grid extends toward the Sun by up to this fraction of its side


@dataclass(frozen=True)
class ImageAbsNavParams:
    """Crater detection on rendered crater-camera images and matching (atlas_sen.vision.craters).

    ``modules.<sen>.params.absnav_image``, flown with ``absnav.source: image``. The camera
    (mount, field of view, resolution) is the AbsNav camera's, given to ``ImageAbsNav`` with
    the image size. The sigma model and
    its figures: docs/IMAGES.md (``python -m atlas_sen.vision.evaluate craters``).
    """

    shadow_level: float = 0.5  # shadow: darker than this fraction of the image's median (lit ground)
    lit_level: float = 1.5  # a lit inner wall peaks above this fraction of the median
    min_shadow_area_px: int = 6  # smaller dark blobs are not examined
    min_diameter_px: float = 6.0  # smaller detections are dropped
    max_diameter_px: float = 256.0  # larger craters are neither detected nor matched
    rim_sun_half_angle_deg: float = 70.0  # rim rays within this of the Sun's image direction: shadow edge
    rim_lit_half_angle_deg: float = 60.0  # rim rays within this of the anti-Sun direction: lit-wall edge
    rim_ray_spacing_px: float = 1.0  # arc length between rim rays at the first radius guess
    max_fit_rms_px: float = 0.4  # circle fit accepted below max_fit_rms_px + max_fit_rms_frac r
    max_fit_rms_frac: float = 0.04
    max_emission_deg: float = 60.0  # catalogue craters projected for matching: emission below this
    rim_height_ratio: float = 0.04  # rim crest above the catalogue centre's sphere / D (the crater model)
    match_gate_px: float = 2.0  # gate: max(match_gate_px, match_gate_frac x apparent diameter)
    match_gate_frac: float = 0.3
    match_ratio_min: float = 0.67  # detected / projected apparent diameter
    match_ratio_max: float = 1.5
    sigma_px: float = 0.26  # centre 1-sigma per axis = sigma_px + sigma_frac D_px: fitted 0.26 px
    sigma_frac: float = 0.0  # slope -0.0008 (5104 matches, docs/IMAGES.md)
    min_altitude_m: float = 3000.0
    max_altitude_m: float = 120000.0
    min_craters: int = 3
    max_craters: int = 40  # largest detected craters kept


@dataclass(frozen=True)
class ImageVoParams:
    """Feature tracking on the RelNav camera's images and two-point VO (atlas_sen.vision.features).

    ``modules.<sen>.params.relnav_image``, flown with ``relnav.source: image``. The key-frame
    policy is RelNav's (same fields, same defaults); the tracker's figures and the sigma: docs/IMAGES.md
    (``python -m atlas_sen.vision.evaluate vo``).
    """

    n_features: int = 60  # features kept per key-frame (RelNav's)
    min_features: int = 8  # below this the track is lost
    min_parallax_deg: float = 1.0  # baseline / depth that closes a key-frame pair
    max_keyframe_age_s: float = 10.0  # a key-frame older than this is replaced
    min_altitude_m: float = 5.0
    max_altitude_m: float = 10000.0
    corner_quality: float = 0.01  # Shi-Tomasi: fraction of the best corner's minimum eigenvalue
    corner_min_distance_px: float = 12.0  # between features
    border_px: int = 16  # no feature closer to the image border
    klt_window_px: int = 21  # Lucas-Kanade window side
    klt_levels: int = 3  # pyramid levels above the image
    fb_max_px: float = 0.5  # forward-backward disagreement beyond which a track is dropped
    ransac_iterations: int = 200  # pairs tried for the two-point RANSAC
    ransac_threshold_px: float = 1.0  # epipolar distance of an inlier
    pixel_sigma_px: float = 0.16  # floor per bearing: the tracks' 0.23 px rms per axis / sqrt(2) (docs/IMAGES.md)


@dataclass(frozen=True)
class Params:
    imu: ImuParams = field(default_factory=ImuParams)
    star_tracker: StarTrackerParams = field(default_factory=StarTrackerParams)
    absnav: AbsNavParams = field(default_factory=AbsNavParams)
    relnav: RelNavParams = field(default_factory=RelNavParams)
    hda: HdaParams = field(default_factory=HdaParams)
    radar_altimeter: RadarAltimeterParams = field(default_factory=RadarAltimeterParams)
    laser_altimeter: LaserAltimeterParams = field(default_factory=LaserAltimeterParams)
    doppler: DopplerParams = field(default_factory=DopplerParams)
    lcns: LcnsParams = field(default_factory=LcnsParams)
    camera: CameraRenderParams = field(default_factory=CameraRenderParams)
    absnav_image: ImageAbsNavParams = field(default_factory=ImageAbsNavParams)
    relnav_image: ImageVoParams = field(default_factory=ImageVoParams)
