"""Render settings: one dataclass shared by the scene, the composition and the encoder."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

RGB = tuple[float, float, float]


@dataclass
class RenderConfig:
    """Everything that decides how a stimulus looks and is encoded.

    Sizes are pixels, lengths metres, angles degrees, colours display (sRGB) values in [0, 1]
    (the renderer lights in linear light and encodes sRGB on output).

    The layout sizes left ``None`` follow one rule, whoever builds the config (``b2f render``,
    ``b2f study build``'s ``[render]`` table, the Python API): they scale with the side,
    ``min(width, height) / 512`` times their 512-px value; the inset is
    ``inset_fraction`` (34.4 %) of the side, 176 px at 512 and 118 px at 344.
    """

    # layout: each side is ``width x height``; the composed frame is ``2 * width x height``
    width: int = 512
    height: int = 512
    inset_size: int | None = None  # face close-up, square, pixels (None: inset_fraction of the side)
    inset_margin: int | None = None  # gap between the inset and the side's top-right corner (10 at 512)
    inset_border: int | None = None  # (3 at 512)
    label_size: int | None = None  # height of the "A"/"B" label box (44 at 512)
    divider: int | None = None  # dark line between the two sides (4 at 512)
    fps: int = 30
    inset_fraction: float = 176 / 512

    # main camera: fixed heading per pair, follows the root on the ground plane every frame
    camera_yfov_deg: float = 30.0
    camera_distance: float = 4.4
    camera_height: float = 1.05  # above the floor
    camera_target_height: float = 0.92  # look-at point above the floor
    camera_lateral: float = 0.22  # body shown left of centre, clear of the inset
    # face close-up (render/closeup.py): in front of the face from the head joint's own
    # orientation, smoothed over inset_smooth_frames (Gaussian sigma, frames); "body": along the
    # body's heading (the earlier camera)
    # the body camera fits the clip's whole motion (every frame's joints, raised hands included)
    # into the side below the label band and left of the inset ("fixed": the earlier fixed distance)
    camera_fit: str = "motion"
    inset_yfov_deg: float = 22.0
    inset_distance: float = 0.85  # used when inset_head_fraction is 0
    inset_head_fraction: float = 0.70  # the head's height over the inset's height (sets the distance)
    inset_head_only: bool = True  # the close-up camera sees the head alone (hands never cross the face)
    inset_follow: str = "head"
    inset_smooth_frames: float = 2.0

    # image quality: "msaa" (multisampled framebuffer, aa_samples per pixel), "ssaa" (aa_samples
    # per pixel: rendered sqrt(aa_samples) times larger per axis, area-filtered in linear light), "none"
    antialias: str = "msaa"
    aa_samples: int = 4
    contact_shadow: float = 0.75  # darkness of the soft contact shadow under the body and feet (0: none)

    # look
    background: RGB = (0.83, 0.86, 0.90)
    floor: RGB = (0.70, 0.72, 0.75)
    inset_background: RGB = (0.74, 0.79, 0.86)
    skin: RGB = (0.95, 0.74, 0.62)
    shirt: RGB = (0.22, 0.44, 0.70)
    trousers: RGB = (0.24, 0.26, 0.33)
    shoes: RGB = (0.16, 0.14, 0.13)
    hair: RGB = (0.28, 0.18, 0.11)
    # three-point rig (per vertex, linear light): key above camera-left, fill camera-right, rim behind
    key_light: float = 0.80
    fill_light: float = 0.30
    rim_light: float = 0.45
    ambient: float = 0.38
    normal_maps: bool = True  # glTF normalTexture: those parts lit per pixel with the mapped normal
    # share of a character's triangles the full-body view draws up to 512-px sides, more above
    # (at most all; 1: all): llvmpipe pays per triangle, and a 15k-triangle figure 400 px tall
    # has 2 px per triangle (render.lod); the face close-up draws them all
    body_triangles: float = 0.5

    # encoding (libx264)
    crf: int = 17  # keeps the face close-up sharp (bench/render_h264_quality.py: 20 blurred the eyes)
    preset: str = "veryfast"
    # one x264 thread: ffmpeg already runs beside the renderer, and a second thread cost 0.5-2 ms
    # more CPU per frame (1024x512, veryfast) when the render workers fill the cores
    encode_threads: int = 1
    ffmpeg: str | None = None  # ffmpeg binary; None: system ffmpeg, else imageio-ffmpeg's

    # real SMPL-X mesh instead of the procedural avatar (a user's model file, .npz)
    smplx_model: Path | None = None
    # a glTF 2.0 / GLB / VRM character instead of the procedural avatar (render/character/),
    # with an optional mapping TOML (default: <character>.mapping.toml beside it, if present)
    character: Path | None = None
    character_mapping: Path | None = None

    def __post_init__(self) -> None:
        if min(self.width, self.height) <= 0:
            raise ValueError(f"RenderConfig: width and height must be positive, got {self.width}x{self.height}")
        k = min(self.width, self.height) / 512
        if self.inset_size is None:
            self.inset_size = max(2, 2 * round(self.inset_fraction * min(self.width, self.height) / 2))
        for name, at_512, low in (("inset_margin", 10, 1), ("inset_border", 3, 1), ("label_size", 44, 8)):
            if getattr(self, name) is None:
                setattr(self, name, max(low, round(at_512 * k)))
        if self.divider is None:
            self.divider = max(2, 2 * round(4 * k / 2))
        if self.antialias not in ("msaa", "ssaa", "none"):
            raise ValueError(f"RenderConfig.antialias must be 'msaa', 'ssaa' or 'none', got {self.antialias!r}")
        if not 0.0 < self.body_triangles <= 1.0:
            raise ValueError(f"RenderConfig.body_triangles must be in (0, 1], got {self.body_triangles}")
        if self.aa_samples < 1:
            raise ValueError(f"RenderConfig.aa_samples must be >= 1, got {self.aa_samples}")
        if self.camera_fit not in ("motion", "fixed"):
            raise ValueError(f"RenderConfig.camera_fit must be 'motion' or 'fixed', got {self.camera_fit!r}")
        for name in ("width", "height", "inset_size"):
            value = getattr(self, name)
            if value <= 0 or value % 2:
                raise ValueError(f"RenderConfig.{name} must be a positive even number, got {value}")
        if self.inset_size + 2 * self.inset_margin > min(self.width, self.height):
            raise ValueError(f"RenderConfig.inset_size {self.inset_size} does not fit a {self.width}x{self.height} side")
        if self.inset_follow not in ("head", "body"):
            raise ValueError(f"RenderConfig.inset_follow must be 'head' or 'body', got {self.inset_follow!r}")
        if self.character is not None and self.smplx_model is not None:
            raise ValueError("RenderConfig: give character or smplx_model, not both")
        if self.fps <= 0:
            raise ValueError(f"RenderConfig.fps must be positive, got {self.fps}")

    @classmethod
    def for_size(cls, width: int, height: int, **overrides) -> RenderConfig:
        """A ``width x height`` config (the inset, margins and label scale by the class's one rule)."""
        return cls(width=width, height=height, **overrides)

    @property
    def body_view_keep(self) -> float:
        """Share of a character's triangles the body view draws at this size: ``body_triangles``
        up to 512-px sides, more in proportion to the smaller side above (at most 1). Never less
        at smaller sizes: below about 0.4, skin under the hair and the clothes starts to show
        through at rpm_visemes.glb's cuffs and hairline."""
        return min(1.0, self.body_triangles * max(1.0, min(self.width, self.height) / 512))

    @property
    def label_band(self) -> int:
        """Height of the band at the top of each side that holds the label (the figure stays below)."""
        return self.label_size + 2 * self.inset_margin

    def figure_box(self) -> tuple[int, int, int, int]:
        """``(x0, y0, x1, y1)`` of one side the body camera fits the motion into: below the label
        band, left of the inset column."""
        m = self.inset_margin
        return m, self.label_band, self.inset_box()[0] - m, self.height - m

    @property
    def frame_size(self) -> tuple[int, int]:
        """``(width, height)`` of the composed side-by-side frame."""
        return 2 * self.width, self.height

    def inset_box(self) -> tuple[int, int, int, int]:
        """``(x0, y0, x1, y1)`` of the inset (border included) inside one side."""
        x1 = self.width - self.inset_margin
        y0 = self.inset_margin
        return x1 - self.inset_size, y0, x1, y0 + self.inset_size
