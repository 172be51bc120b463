"""A seeded, composable camera model applied to clean RGB renders (notebook 05).

The thesis switched the drone's colour rule from RGB to YUV because a replacement
camera was noisier in RGB. To test that claim in simulation, a pybullet render (a
perfect, noise-free image) goes through the stages a real camera adds, in the order
they happen physically:

1. ``illumination``: the scene gets darker ("time of day"; fewer photons per pixel).
2. ``motion_blur``: while the drone yaws during the exposure the image smears along
   its horizontal axis; the smear length is yaw rate x exposure x focal length in pixels.
3. ``sensor_noise``: per-channel Gaussian noise whose variance has a constant (read)
   part and a part proportional to the signal (shot noise), optionally scaled per channel.
4. ``white_balance``: the camera's colour gains are set for the wrong light (warm or cool
   cast); applied after the noise, so the boosted channel's noise is boosted too.
5. quantisation to 8-bit.
6. ``yuv422``: the camera's YUV 4:2:2 output (two horizontally adjacent pixels share one
   U and one V sample), converted back to RGB with OpenCV (BT.601 UYVY).
7. ``jpeg``: optional lossy compression of the video stream.

Every stage has one strength in :class:`CameraNoise` where 0 (or ``False``) means off; a
stage that is off neither changes the image nor draws random numbers. All randomness
comes from the ``numpy.random.Generator`` passed to :meth:`CameraNoise.apply`, so the
same generator state gives the same image. Each stage is also a public function, so a
different pipeline can be composed from them.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from visrl.core.validation import check_bool, check_choice, check_int, check_range

#: The stages of :meth:`CameraNoise.apply`, in the order they run.
STAGES = ("illumination", "motion_blur", "sensor_noise", "white_balance", "quantise", "yuv422", "jpeg")

#: Components that :func:`preset` can switch on, and their value at strength 1. The values
#: are this project's choice of a "bad but usable" camera (reconstruction; the thesis gives
#: no numbers): read noise std 24 DN, shot noise std ~24 DN at a bright 200 DN pixel, 70% of
#: the light gone, a 25% warm cast, a 1/30 s exposure, JPEG quality 20.
PRESET_COMPONENTS = ("sensor", "illumination", "white_balance", "blur", "yuv422", "jpeg")


@dataclass(frozen=True)
class CameraNoise:
    """Strengths of the camera model's stages; every default is 0 / off (a perfect camera)."""

    read_noise: float = 0.0
    """Std of the signal-independent sensor noise, in 8-bit digital numbers (DN), [0, 64]."""
    shot_noise: float = 0.0
    """Shot-noise gain: noise variance added per DN of signal (variance = shot_noise * I), [0, 16]."""
    channel_scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    """Relative noise std of the R, G and B channels (real sensors' blue is often noisier), each [0, 4]."""
    illumination: float = 0.0
    """Fraction of the scene's light removed before the sensor (0 = the render's lighting), [0, 0.95]."""
    white_balance: float = 0.0
    """Colour cast: gains (1 + wb, 1, 1 - wb) on (R, G, B) after the sensor; > 0 warm, < 0 cool, [-0.5, 0.5]."""
    exposure_s: float = 0.0
    """Exposure time in seconds for the yaw motion blur (0 = off; blur also needs a yaw rate), [0, 0.25]."""
    yuv422: bool = False
    """Round trip through YUV 4:2:2 (OpenCV UYVY): chroma shared by pairs of columns; needs an even width."""
    jpeg_quality: int = 0
    """JPEG quality of an encode/decode round trip, 1..100; 0 = no compression."""

    def __post_init__(self) -> None:
        check_range("read_noise", self.read_noise, 0.0, 64.0)
        check_range("shot_noise", self.shot_noise, 0.0, 16.0)
        scale = self.channel_scale
        if not isinstance(scale, (tuple, list, np.ndarray)) or len(scale) != 3:
            raise ValueError(f"channel_scale must be 3 numbers (R, G, B) each in [0.0, 4.0]; got {scale!r}")
        for name, value in zip(("channel_scale[R]", "channel_scale[G]", "channel_scale[B]"), scale):
            check_range(name, value, 0.0, 4.0)
        # Frozen dataclass: normalise to a tuple of floats so equal models compare equal.
        object.__setattr__(self, "channel_scale", tuple(float(v) for v in scale))
        check_range("illumination", self.illumination, 0.0, 0.95)
        check_range("white_balance", self.white_balance, -0.5, 0.5)
        check_range("exposure_s", self.exposure_s, 0.0, 0.25)
        check_bool("yuv422", self.yuv422)
        check_int("jpeg_quality", self.jpeg_quality, min_value=0, max_value=100)

    @property
    def is_off(self) -> bool:
        """True when no stage changes an image (the output equals the input)."""
        return (
            self.read_noise == 0
            and self.shot_noise == 0
            and self.illumination == 0
            and self.white_balance == 0
            and self.exposure_s == 0
            and not self.yuv422
            and self.jpeg_quality == 0
        )

    def replace(self, **changes: Any) -> CameraNoise:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def apply(
        self,
        image: np.ndarray,
        rng: np.random.Generator | None = None,
        *,
        yaw_rate: float = 0.0,
        hfov_deg: float = 90.0,
    ) -> np.ndarray:
        """Pass an RGB uint8 image (H, W, 3) through the camera model; returns a new uint8 image.

        Parameters
        ----------
        image:
            Clean render, RGB, ``uint8``, shape (H, W, 3).
        rng:
            Source of all randomness; required when sensor noise is on.
        yaw_rate:
            The drone's yaw rate during the exposure, rad/s (sign is irrelevant: the box
            blur is symmetric).
        hfov_deg:
            Horizontal field of view of the image, to turn the yaw angle into pixels.
        """
        check_image("image", image)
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
        img = apply_illumination(img, self.illumination)
        img = apply_motion_blur(img, blur_length_px(yaw_rate, self.exposure_s, image.shape[1], hfov_deg))
        img = apply_sensor_noise(img, rng, self.read_noise, self.shot_noise, self.channel_scale)
        img = apply_white_balance(img, self.white_balance)
        out = quantise(img)
        if self.yuv422:
            out = yuv422_round_trip(out)
        if self.jpeg_quality:
            out = jpeg_round_trip(out, self.jpeg_quality)
        return out


def check_image(name: str, image: Any) -> np.ndarray:
    """An RGB image: ``numpy`` array, dtype ``uint8``, shape (H, W, 3) with H, W >= 1."""
    if not isinstance(image, np.ndarray):
        raise ValueError(f"{name} must be a numpy uint8 array of shape (H, W, 3); got {type(image).__name__}")
    if image.dtype != np.uint8:
        raise ValueError(f"{name} must have dtype uint8; got {image.dtype}")
    if image.ndim != 3 or image.shape[2] != 3 or image.shape[0] < 1 or image.shape[1] < 1:
        raise ValueError(f"{name} must have shape (H, W, 3); got {image.shape}")
    return image


def apply_illumination(img: np.ndarray, illumination: float) -> np.ndarray:
    """Scale a float image by ``1 - illumination`` (less light on the scene)."""
    if illumination == 0:
        return img
    return img * np.float32(1.0 - illumination)


def blur_length_px(yaw_rate: float, exposure_s: float, width: int, hfov_deg: float) -> float:
    """Horizontal smear in pixels: yaw angle during the exposure x focal length in pixels.

    At the image centre a rotation by a small angle d moves the scene by f * d pixels
    with f = (W / 2) / tan(hfov / 2); the centre's value is used for the whole image.
    """
    focal_px = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
    return abs(yaw_rate) * exposure_s * focal_px


def box_kernel(length_px: float) -> np.ndarray:
    """A 1-D box of (fractional) length ``length_px``, centred, summing to 1.

    Each tap gets the overlap of its pixel [k - 1/2, k + 1/2] with [-L/2, L/2], so the
    kernel grows smoothly with L; below one pixel it is the identity.
    """
    if length_px <= 1.0:
        return np.ones(1, dtype=np.float32)
    half = int(math.ceil(length_px / 2.0 - 0.5))
    k = np.arange(-half, half + 1, dtype=np.float64)
    lo = np.maximum(k - 0.5, -length_px / 2.0)
    hi = np.minimum(k + 0.5, length_px / 2.0)
    w = np.clip(hi - lo, 0.0, None)
    return (w / w.sum()).astype(np.float32)


def apply_motion_blur(img: np.ndarray, length_px: float) -> np.ndarray:
    """Horizontal box blur of ``length_px`` pixels (edges replicated); identity below 1 px."""
    kernel = box_kernel(length_px)
    if kernel.size == 1:
        return img
    return cv2.filter2D(img, -1, kernel.reshape(1, -1), borderType=cv2.BORDER_REPLICATE)


def apply_sensor_noise(
    img: np.ndarray,
    rng: np.random.Generator | None,
    read_noise: float,
    shot_noise: float,
    channel_scale: tuple[float, float, float] = (1.0, 1.0, 1.0),
) -> np.ndarray:
    """Add N(0, channel_scale^2 (read^2 + shot * I)) noise independently to every pixel and channel.

    Shot noise is Poisson in photo-electrons; in DN its variance is proportional to the
    signal, and for the signal levels of an 8-bit image the Gaussian approximation is
    close. One standard-normal draw per value, shape (H, W, 3), float32.
    """
    if read_noise == 0 and shot_noise == 0:
        return img
    z = rng.standard_normal(img.shape, dtype=np.float32)
    if shot_noise > 0:
        # in place: sigma = sqrt(read^2 + shot * max(I, 0)); the signal is never negative
        # here (illumination and blur keep it >= 0), the max only guards other pipelines
        sigma = np.maximum(img, 0.0)
        sigma *= np.float32(shot_noise)
        sigma += np.float32(read_noise**2)
        np.sqrt(sigma, out=sigma)
        z *= sigma
    else:
        z *= np.float32(read_noise)
    if tuple(channel_scale) != (1.0, 1.0, 1.0):
        z *= np.asarray(channel_scale, dtype=np.float32)
    z += img
    return z


def apply_white_balance(img: np.ndarray, white_balance: float) -> np.ndarray:
    """Multiply (R, G, B) by (1 + wb, 1, 1 - wb): a warm (> 0) or cool (< 0) cast."""
    if white_balance == 0:
        return img
    gains = np.array([1.0 + white_balance, 1.0, 1.0 - white_balance], dtype=np.float32)
    return img * gains


def quantise(img: np.ndarray) -> np.ndarray:
    """Round to the nearest integer and clip to 0..255, as the camera's 8-bit output."""
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def yuv422_round_trip(image: np.ndarray) -> np.ndarray:
    """RGB -> YUV 4:2:2 (UYVY, BT.601) -> RGB with OpenCV; the width must be even."""
    check_image("image", image)
    if image.shape[1] % 2:
        raise ValueError(f"image width must be even for YUV 4:2:2; got width {image.shape[1]}")
    packed = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2YUV_UYVY)
    return cv2.cvtColor(packed, cv2.COLOR_YUV2RGB_UYVY)


def jpeg_round_trip(image: np.ndarray, quality: int) -> np.ndarray:
    """Encode as JPEG at ``quality`` (1..100) and decode again; RGB in, RGB out."""
    check_image("image", image)
    check_int("quality", quality, min_value=1, max_value=100)
    ok, buf = cv2.imencode(".jpg", np.ascontiguousarray(image[:, :, ::-1]), [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:  # pragma: no cover - OpenCV only fails on invalid input, which check_image rules out
        raise RuntimeError("OpenCV failed to JPEG-encode the image")
    return cv2.imdecode(buf, cv2.IMREAD_COLOR)[:, :, ::-1].copy()


def preset(strength: float, components: tuple[str, ...] | list[str] | str = PRESET_COMPONENTS) -> CameraNoise:
    """A camera model with the listed components at ``strength`` in [0, 1] (0 = perfect camera).

    Strength scales each component linearly from off to its value at strength 1 (see
    ``PRESET_COMPONENTS``); ``yuv422`` is on for any strength > 0 and JPEG quality falls
    from 95 at strength 0+ to 20 at strength 1. Used for the noise grid of notebook 05.
    """
    check_range("strength", strength, 0.0, 1.0)
    if isinstance(components, str):
        components = (components,)
    if len(components) == 0:
        raise ValueError(f"components must list one or more of {', '.join(PRESET_COMPONENTS)}; got {components!r}")
    for c in components:
        check_choice("components", c, PRESET_COMPONENTS)
    s = float(strength)
    on = s > 0
    kw: dict[str, Any] = {}
    if "sensor" in components:
        kw.update(read_noise=24.0 * s, shot_noise=3.0 * s)
    if "illumination" in components:
        kw["illumination"] = 0.70 * s
    if "white_balance" in components:
        kw["white_balance"] = 0.25 * s
    if "blur" in components:
        kw["exposure_s"] = (1.0 / 30.0) * s
    if "yuv422" in components:
        kw["yuv422"] = on
    if "jpeg" in components and on:
        kw["jpeg_quality"] = int(round(95 - 75 * s))
    return CameraNoise(**kw)


# -- noise-model variants (notebook 07's ablations; the pipeline above is unchanged) ------------------


def _yuv_matrices() -> tuple[np.ndarray, np.ndarray]:
    """OpenCV's full-range BT.601 RGB -> YUV matrix (offset 128 on U and V) and its inverse."""
    # OpenCV: U = (B - Y) * 0.564 + 128, V = (R - Y) * 0.713 + 128
    m = np.array(
        [
            [0.299, 0.587, 0.114],
            [-0.299 * 0.564, -0.587 * 0.564, (1 - 0.114) * 0.564],
            [(1 - 0.299) * 0.713, -0.587 * 0.713, -0.114 * 0.713],
        ],
        dtype=np.float32,
    )
    return m, np.linalg.inv(m).astype(np.float32)


def apply_yuv_noise(
    img: np.ndarray,
    rng: np.random.Generator,
    read_noise: float,
    shot_noise: float,
    luma: bool = True,
    chroma: bool = True,
) -> np.ndarray:
    """Sensor noise added in YUV instead of RGB: N(0, read^2 + shot * Y) on Y and/or on U and V.

    ``img`` is float RGB (H, W, 3); returns float RGB. ``luma`` / ``chroma`` switch the noise of
    Y and of (U, V); the variance follows the pixel's luma. Draws one standard normal per value
    (H, W, 3) whatever the switches, so variants with the same generator state are paired.
    """
    fwd, inv = _yuv_matrices()
    yuv = img @ fwd.T
    z = rng.standard_normal(img.shape, dtype=np.float32)
    sigma = np.sqrt(np.float32(read_noise**2) + np.float32(shot_noise) * np.maximum(yuv[..., :1], 0.0))
    z *= sigma
    if not luma:
        z[..., 0] = 0.0
    if not chroma:
        z[..., 1:] = 0.0
    return (yuv + z) @ inv.T


def apply_bayer_noise(img: np.ndarray, rng: np.random.Generator, read_noise: float, shot_noise: float) -> np.ndarray:
    """Sensor noise on a Bayer (RGGB) mosaic, then demosaiced (OpenCV bilinear): noise in the sensor's own space.

    ``img`` float RGB (H, W, 3) with even H and W; returns float RGB (8-bit values). One
    standard normal per photosite.
    """
    h, w = img.shape[:2]
    if h % 2 or w % 2:
        raise ValueError(f"image height and width must be even for a Bayer mosaic; got {h} x {w}")
    mosaic = np.empty((h, w), dtype=np.float32)
    mosaic[0::2, 0::2] = img[0::2, 0::2, 0]
    mosaic[0::2, 1::2] = img[0::2, 1::2, 1]
    mosaic[1::2, 0::2] = img[1::2, 0::2, 1]
    mosaic[1::2, 1::2] = img[1::2, 1::2, 2]
    z = rng.standard_normal(mosaic.shape, dtype=np.float32)
    mosaic += z * np.sqrt(np.float32(read_noise**2) + np.float32(shot_noise) * np.maximum(mosaic, 0.0))
    raw = np.clip(np.rint(mosaic), 0, 255).astype(np.uint8)
    # OpenCV names Bayer patterns by the second row's first two pixels: RGGB is "BayerBG"
    return cv2.cvtColor(raw, cv2.COLOR_BayerBG2RGB).astype(np.float32)


def chroma_denoise(image: np.ndarray, ksize: int = 5) -> np.ndarray:
    """An ISP-like chroma denoise: U and V smoothed with a ``ksize`` box filter, Y kept (uint8 RGB in and out)."""
    check_image("image", image)
    check_int("ksize", ksize, min_value=1, max_value=31)
    yuv = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2YUV)
    for c in (1, 2):
        yuv[..., c] = cv2.blur(yuv[..., c], (ksize, ksize), borderType=cv2.BORDER_REPLICATE)
    return cv2.cvtColor(yuv, cv2.COLOR_YUV2RGB)
