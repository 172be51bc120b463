"""A seeded, composable camera model applied to clean RGB renders (notebook 05).

The thesis switched the drone's colour rule from RGB to YUV because a replacement camera was
noisier in RGB. To test that in simulation, a perfect pybullet render goes through the stages a
real camera adds, in physical order (as :meth:`CameraNoise.apply` runs them): less light on
the scene; horizontal motion blur while the drone yaws (yaw rate x exposure x focal length in
pixels); Gaussian sensor noise with a read part and a signal-proportional shot part; a
white-balance cast (after the noise, so the boosted channel's noise is boosted too); 8-bit
quantisation; the YUV 4:2:2 round trip (pairs of columns share U and V, OpenCV UYVY); JPEG.

A stage at strength 0 (or off) neither changes the image nor draws random numbers; all
randomness comes from the generator passed to :meth:`CameraNoise.apply`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from visrl.core.validation import check_bool, check_choice, check_int, check_range
from visrl.vision.encoder import check_image

#: Components that :func:`preset` can switch on, and their value at strength 1. The values
#: are this project's choice of a "bad but usable" camera (reconstruction; the thesis gives
#: no numbers): read noise std 24 DN, shot noise std ~24 DN at a bright 200 DN pixel, 70% of
#: the light gone, a 25% warm cast, a 1/30 s exposure, JPEG quality 20.
PRESET_COMPONENTS = ("sensor", "illumination", "white_balance", "blur", "yuv422", "jpeg")


@dataclass(frozen=True)
class CameraNoise:
    """Strengths of the camera model's stages; every default is 0 / off (a perfect camera)."""

    # DN: 8-bit digital numbers; the ranges are those __post_init__ checks
    read_noise: float = 0.0  # std of the signal-independent sensor noise in DN, [0, 64]
    shot_noise: float = 0.0  # shot-noise gain: variance added per DN of signal (shot_noise * I), [0, 16]
    illumination: float = 0.0  # fraction of the scene's light removed before the sensor, [0, 0.95]
    white_balance: float = 0.0  # colour cast: gains (1 + wb, 1, 1 - wb) on (R, G, B); > 0 warm, [-0.5, 0.5]
    exposure_s: float = 0.0  # exposure (s) for the yaw motion blur (0 = off; blur also needs a yaw rate), [0, 0.25]
    yuv422: bool = False  # round trip through YUV 4:2:2 (OpenCV UYVY): needs an even width
    jpeg_quality: int = 0  # JPEG quality of an encode/decode round trip, 1..100; 0 = no compression

    def __post_init__(self) -> None:
        check_range("read_noise", self.read_noise, 0.0, 64.0)
        check_range("shot_noise", self.shot_noise, 0.0, 16.0)
        check_range("illumination", self.illumination, 0.0, 0.95)
        check_range("white_balance", self.white_balance, -0.5, 0.5)
        check_range("exposure_s", self.exposure_s, 0.0, 0.25)
        check_bool("yuv422", self.yuv422)
        check_int("jpeg_quality", self.jpeg_quality, min_value=0, max_value=100)

    @property
    def is_off(self) -> bool:  # no stage changes an image (the one _PERFECT: apply asks per frame)
        return self == _PERFECT

    def replace(self, **changes: Any) -> CameraNoise:  # validated again
        return dataclasses.replace(self, **changes)

    def apply(
        self,
        image: np.ndarray,
        rng: np.random.Generator | None = None,
        *,
        yaw_rate: float = 0.0,
        hfov_deg: float = 90.0,
    ) -> np.ndarray:
        """A new uint8 image: the clean RGB ``image`` (H, W, 3) through the camera model; ``rng``: all the
        randomness (needed with sensor noise); ``yaw_rate`` [rad/s] and ``hfov_deg``: the blur length."""
        image = check_image(image, channels=(3,))
        check_range("yaw_rate", yaw_rate, -20.0, 20.0)
        check_range("hfov_deg", hfov_deg, 1.0, 179.0)
        if self.yuv422 and image.shape[1] % 2:
            raise ValueError(f"image width must be even for yuv422=True; got width {image.shape[1]}")
        needs_rng = self.read_noise > 0 or self.shot_noise > 0
        if needs_rng and not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng must be a numpy.random.Generator when sensor noise is on; got {rng!r}")
        if self.is_off:
            return image.copy()
        img = image.astype(np.float32)
        if self.illumination:
            img = img * np.float32(1.0 - self.illumination)
        img = apply_motion_blur(img, blur_length_px(yaw_rate, self.exposure_s, image.shape[1], hfov_deg))
        img = apply_sensor_noise(img, rng, self.read_noise, self.shot_noise)
        if self.white_balance:  # (R, G, B) times (1 + wb, 1, 1 - wb): a warm (> 0) or cool (< 0) cast
            img = img * np.array([1.0 + self.white_balance, 1.0, 1.0 - self.white_balance], dtype=np.float32)
        out = quantise(img)
        if self.yuv422:
            out = yuv422_round_trip(out)
        if self.jpeg_quality:
            out = jpeg_round_trip(out, self.jpeg_quality)
        return out


_PERFECT = CameraNoise()


def blur_length_px(yaw_rate: float, exposure_s: float, width: int, hfov_deg: float) -> float:
    """Horizontal smear [px]: yaw angle during the exposure x focal length (W / 2) / tan(hfov / 2) in
    pixels, the image centre's value (a small rotation d moves the scene there by f d) for the whole image."""
    focal_px = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
    return abs(yaw_rate) * exposure_s * focal_px


def box_kernel(length_px: float) -> np.ndarray:
    """A centred 1-D box of (fractional) length L summing to 1: each tap the overlap of its pixel
    [k - 1/2, k + 1/2] with [-L/2, L/2], so it grows smoothly with L; below one pixel the identity."""
    if length_px <= 1.0:
        return np.ones(1, dtype=np.float32)
    half = int(math.ceil(length_px / 2.0 - 0.5))
    k = np.arange(-half, half + 1, dtype=np.float64)
    lo = np.maximum(k - 0.5, -length_px / 2.0)
    hi = np.minimum(k + 0.5, length_px / 2.0)
    w = np.clip(hi - lo, 0.0, None)
    return (w / w.sum()).astype(np.float32)


def apply_motion_blur(img: np.ndarray, length_px: float) -> np.ndarray:  # horizontal box, edges replicated
    kernel = box_kernel(length_px)
    if kernel.size == 1:
        return img
    return cv2.filter2D(img, -1, kernel.reshape(1, -1), borderType=cv2.BORDER_REPLICATE)


def apply_sensor_noise(img: np.ndarray, rng: np.random.Generator | None, read_noise: float, shot_noise: float):
    """N(0, read^2 + shot * I) noise, one float32 standard normal per value: shot noise
    is Poisson in photo-electrons, in DN its variance is proportional to the signal, and at an 8-bit
    image's levels the Gaussian approximation is close."""
    if read_noise == 0 and shot_noise == 0:
        return img
    z = rng.standard_normal(img.shape, dtype=np.float32)
    if shot_noise > 0:  # the max only guards other pipelines: illumination and blur keep I >= 0
        z *= np.sqrt(np.float32(read_noise**2) + np.float32(shot_noise) * np.maximum(img, 0.0))
    else:
        z *= np.float32(read_noise)
    z += img
    return z


def quantise(img: np.ndarray) -> np.ndarray:  # the camera's 8-bit output
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def yuv422_round_trip(image: np.ndarray) -> np.ndarray:  # RGB -> YUV 4:2:2 (UYVY, BT.601) -> RGB, even width
    packed = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2YUV_UYVY)
    return cv2.cvtColor(packed, cv2.COLOR_YUV2RGB_UYVY)


def jpeg_round_trip(image: np.ndarray, quality: int) -> np.ndarray:  # RGB in, RGB out
    ok, buf = cv2.imencode(".jpg", np.ascontiguousarray(image[:, :, ::-1]), [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:  # pragma: no cover - OpenCV only fails on invalid input, which apply's checks rule out
        raise RuntimeError("OpenCV failed to JPEG-encode the image")
    return cv2.imdecode(buf, cv2.IMREAD_COLOR)[:, :, ::-1].copy()


def preset(strength: float, components: tuple[str, ...] | list[str] | str = PRESET_COMPONENTS) -> CameraNoise:
    """A camera model with the listed components at ``strength`` in [0, 1] (0 = perfect camera), the
    noise grid of notebook 05: each component scales linearly from off to its value at strength 1,
    ``yuv422`` is on for any strength > 0 and JPEG quality falls from 95 at 0+ to 20 at 1."""
    check_range("strength", strength, 0.0, 1.0)
    components = (components,) if isinstance(components, str) else tuple(components)
    if not components:
        raise ValueError(f"components must list one or more of {', '.join(PRESET_COMPONENTS)}; got {components!r}")
    for c in components:
        check_choice("components", c, PRESET_COMPONENTS)
    s = float(strength)
    fields = {
        "sensor": {"read_noise": 24.0 * s, "shot_noise": 3.0 * s},
        "illumination": {"illumination": 0.70 * s},
        "white_balance": {"white_balance": 0.25 * s},
        "blur": {"exposure_s": (1.0 / 30.0) * s},
        "yuv422": {"yuv422": s > 0},
        "jpeg": {"jpeg_quality": int(round(95 - 75 * s)) if s > 0 else 0},
    }
    return CameraNoise(**{k: v for c in components for k, v in fields[c].items()})


# -- noise-model variants (notebook 07's ablations; the pipeline above is unchanged) ------------------


# OpenCV's full-range BT.601 RGB -> YUV, U = (B - Y) * 0.564 + 128 and V = (R - Y) * 0.713 + 128 (offsets left out)
_RGB_TO_YUV = np.array(
    [
        [0.299, 0.587, 0.114],
        [-0.299 * 0.564, -0.587 * 0.564, (1 - 0.114) * 0.564],
        [(1 - 0.299) * 0.713, -0.587 * 0.713, -0.114 * 0.713],
    ],
    dtype=np.float32,
)
_YUV_TO_RGB = np.linalg.inv(_RGB_TO_YUV).astype(np.float32)


def apply_yuv_noise(
    img: np.ndarray,
    rng: np.random.Generator,
    read_noise: float,
    shot_noise: float,
    luma: bool = True,
    chroma: bool = True,
) -> np.ndarray:
    """Sensor noise added in YUV instead of RGB, float RGB (H, W, 3) in and out: N(0, read^2 + shot * Y)
    on Y (``luma``) and/or on U and V (``chroma``). One standard normal per value whatever the
    switches, so variants with the same generator state are paired."""
    yuv = img @ _RGB_TO_YUV.T
    z = rng.standard_normal(img.shape, dtype=np.float32)
    sigma = np.sqrt(np.float32(read_noise**2) + np.float32(shot_noise) * np.maximum(yuv[..., :1], 0.0))
    z *= sigma
    if not luma:
        z[..., 0] = 0.0
    if not chroma:
        z[..., 1:] = 0.0
    return (yuv + z) @ _YUV_TO_RGB.T


def apply_bayer_noise(img: np.ndarray, rng: np.random.Generator, read_noise: float, shot_noise: float) -> np.ndarray:
    """Sensor noise in the sensor's own space: on a Bayer (RGGB) mosaic of the float RGB ``img`` (even H
    and W), one standard normal per photosite, then demosaiced (OpenCV bilinear) to float RGB."""
    h, w = img.shape[:2]
    if h % 2 or w % 2:
        raise ValueError(f"image height and width must be even for a Bayer mosaic; got {h} x {w}")
    mosaic = np.empty((h, w), dtype=np.float32)
    for (r, c), channel in zip(((0, 0), (0, 1), (1, 0), (1, 1)), (0, 1, 1, 2)):
        mosaic[r::2, c::2] = img[r::2, c::2, channel]
    z = rng.standard_normal(mosaic.shape, dtype=np.float32)
    mosaic += z * np.sqrt(np.float32(read_noise**2) + np.float32(shot_noise) * np.maximum(mosaic, 0.0))
    raw = quantise(mosaic)
    # OpenCV names Bayer patterns by the second row's first two pixels: RGGB is "BayerBG"
    return cv2.cvtColor(raw, cv2.COLOR_BayerBG2RGB).astype(np.float32)


def chroma_denoise(image: np.ndarray, ksize: int = 5) -> np.ndarray:
    """An ISP-like chroma denoise: U and V smoothed with a ``ksize`` box filter, Y kept (uint8 RGB in and out)."""
    check_image(image, channels=(3,))
    check_int("ksize", ksize, min_value=1, max_value=31)
    yuv = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2YUV)
    for c in (1, 2):
        yuv[..., c] = cv2.blur(yuv[..., c], (ksize, ksize), borderType=cv2.BORDER_REPLICATE)
    return cv2.cvtColor(yuv, cv2.COLOR_YUV2RGB)
