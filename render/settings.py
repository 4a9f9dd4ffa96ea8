"""RenderSettings: everything the `clothlab render` flags and a scene's [render] table control."""
from dataclasses import dataclass

LIGHT_CHOICES = ("sun", "point", "spot", "all")
PCF_CHOICES = (1, 9, 16)
AMBIENT_CHOICES = ("hemisphere", "constant")
ANTIALIAS_CHOICES = ("edges", "off")


@dataclass
class RenderSettings:
    """What the renderer draws and how (each field's comment below says more; docs/rendering.md the why).

    width, height: the image in pixels (16..8192). shadows, shadow_size (texels per side of each shadow map),
    pcf (1, 9 or 16 taps) and pcf_radius (texels), bias_const / bias_slope / bias_normal (the shadow bias),
    point_shadows (cube maps for point lights). normal_map: tangent-space normal mapping of the cloth (eq. 2.12).
    light: which of the scene's lights shine, "sun" (with the moon), "point", "spot" or "all". time_of_day:
    hours 0..24 for the sun, the moon and the sky. uv_scale: material tiles per cloth side. sky_reflection: the
    sphere's Fresnel sky reflection (0 = off). output: what a frame shows, "color" (the shaded image), "uv" (the
    texture coordinates as red and green), "normal" (the shading normal mapped from [-1, 1] to [0, 1]) or
    "depth" (the distance from the camera, near bright). translucency: the fraction of the diffuse light a
    two-sided surface passes to its other side (eq. 2.10b). ambient_model: "hemisphere" (sky above, ground below,
    eq. 2.10a) or "constant". antialias: "edges" (coverage samples at objects' edges) or "off".
    `thesis()` returns the same settings with the thesis's model (eq. 2.10 exactly); `validate(where)` refuses
    (RenderError naming `where` and the field) any value out of range and returns the settings.
    """
    width: int = 1280
    height: int = 720
    shadows: bool = True
    shadow_size: int = 1024        # texels per side of every shadow map (and cube face); the bench rule's pick
    pcf: int = 1                   # 1 tap, 3×3 = 9, or 16-tap Poisson disc; 1 = the bench rule's pick (assets/defaults.json)
    pcf_radius: float = 1.5        # PCF footprint radius in shadow-map texels
    normal_map: bool = True
    light: str = "all"             # which of the scene's lights: sun (+moon), point, spot, all
    time_of_day: float = 15.0      # hours, 0..24, drives sun and moon (day–night cycle)
    uv_scale: float = 4.0          # material tiles per cloth side
    bias_const: float = 0.25       # shadow bias in texels (world size of a texel)...
    bias_slope: float = 0.25       # ...plus this times (1 + PCF radius) tan(angle between N and L) (slope scaled)...
    bias_normal: float = 0.5       # ...and the receiver moved this many texels along its normal; the smallest
                                   # acne-free bias measured (docs/rendering.md "Shadow bias")
    point_shadows: bool = True     # cube-map shadows for point lights (6 extra depth passes)
    sky_reflection: float = 0.35   # Fresnel sky reflection on the sphere (fig. 2.8); 0 = off
    output: str = "color"          # debug views: color | uv | normal | depth
    translucency: float = 0.3      # fraction of the diffuse light a two-sided surface (the cloth) passes to its
                                   # other side (eq. 2.10b); 0 = the thesis's opaque cloth
    ambient_model: str = "hemisphere"   # I_A: sky above, ground below, mixed by n·up (eq. 2.10a); "constant" = the
                                   # thesis's one ambient colour (LightRig.ambient)
    antialias: str = "edges"       # 4×4 coverage samples at objects' edges (render/antialias.py); "off" = one
                                   # sample per pixel

    def thesis(self):
        """The same settings with the thesis's lighting model (eq. 2.10: constant ambient, opaque cloth) and
        no anti-aliasing."""
        from dataclasses import replace

        return replace(self, translucency=0.0, ambient_model="constant", antialias="off")

    def validate(self, where="render settings"):
        """The settings, checked: any value out of range is refused (RenderError naming `where` and the field)."""
        from .errors import RenderError

        if not (isinstance(self.width, int) and isinstance(self.height, int)) or not (
                16 <= self.width <= 8192 and 16 <= self.height <= 8192):
            raise RenderError(f"{where}: width and height must be integers in 16..8192, got {self.width}x{self.height}")
        if not isinstance(self.shadow_size, int) or not 16 <= self.shadow_size <= 8192:
            raise RenderError(f"{where}: shadow_size must be an integer in 16..8192, got {self.shadow_size!r}")
        if self.pcf not in PCF_CHOICES:
            raise RenderError(f"{where}: pcf must be 1, 9 or 16, got {self.pcf!r}")
        if self.light not in LIGHT_CHOICES:
            raise RenderError(f"{where}: light must be one of {', '.join(LIGHT_CHOICES)}, got {self.light!r}")
        if not 0.0 <= float(self.time_of_day) <= 24.0:
            raise RenderError(f"{where}: time_of_day must be in 0..24 hours, got {self.time_of_day!r}")
        if not float(self.uv_scale) > 0:
            raise RenderError(f"{where}: uv_scale must be > 0, got {self.uv_scale!r}")
        if not 0.0 <= float(self.translucency) <= 1.0:
            raise RenderError(f"{where}: translucency must be in 0..1, got {self.translucency!r}")
        if self.ambient_model not in AMBIENT_CHOICES:
            raise RenderError(f"{where}: ambient_model must be one of {', '.join(AMBIENT_CHOICES)}, "
                              f"got {self.ambient_model!r}")
        if self.antialias not in ANTIALIAS_CHOICES:
            raise RenderError(f"{where}: antialias must be one of {', '.join(ANTIALIAS_CHOICES)}, got {self.antialias!r}")
        if not 0.0 <= float(self.bias_normal) <= 16.0:
            raise RenderError(f"{where}: bias_normal must be in 0..16 texels, got {self.bias_normal!r}")
        if self.output not in ("color", "uv", "normal", "depth"):
            raise RenderError(f"{where}: output must be color, uv, normal or depth, got {self.output!r}")
        return self
