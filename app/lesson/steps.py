"""The lesson's steps, in the thesis's order: one table, one idea switched on per step.

Each step names its scene, the panel values it sets on top of `BASE` (app/scene/settings_table.py names), and a
caption: a few plain sentences and the equation or figure it shows (every number is in docs/theory.md).
`clothlab lesson` walks it in the window (Right/Left) and offscreen (a video and a handout).
"""
from dataclasses import dataclass, field

# what every step starts from (the panel's values); a step changes only what it is about
BASE = {
    "paused": False, "solver": "xpbd", "iterations": 1, "substeps": 3, "bend_distance": 2, "extra_ring": False,
    "tethers": True, "pins": "scene", "holes": False, "tearing": False, "self_collision": False,
    "material": "plain", "normal_map": True, "shadows": True, "pcf": 1, "light": "sun", "day_speed": 0.0,
    "time_of_day": 15.0, "wind_strength": 0.0, "wind_direction": (0.0, 0.0, -1.0),
}
FITTED = "fitted"      # a step's material: the lesson's fitted folder (--material, else the bundled wool if fitted)


@dataclass(frozen=True)
class Step:
    """One step of the lesson: a scene, the panel values that switch its idea on, and what the caption says."""
    title: str
    scene: str                  # hang | drape | tear (assets/scenes/NAME.toml)
    cites: str                  # the equation / figure / section of docs/theory.md the step shows
    caption: str                # what to look at, in a few plain sentences ({dt}, {stable_dt} are filled in)
    try_this: str               # what to try in the window's panel
    settings: dict = field(default_factory=dict)    # panel values over BASE
    slow_motion: bool = False   # played so slowly that the blow-up comes `Lesson.blow_up_after_s` into the step
    drag: str = ""              # offscreen: a scripted drag, "particle" or "side" (in the window: the mouse)
    view: str = "off"           # the teaching view (app/window/teaching_view.py): particles, links, stretch
    compare: dict = field(default_factory=dict)     # split screen: the right half's values over the step's
    labels: tuple = ()          # split screen: what the left and the right half show
    board: str = ""             # "fit": the step shows the fit's photographs and maps (app/lesson/fit_board.py)


STEPS = [
    Step("Particles and Verlet integration", "hang", "eq. 3.14",
         "The cloth is a grid of particles. Each keeps its position and its previous one; Verlet integration moves "
         "it by their difference (slightly damped) plus gravity times dt squared. Nothing holds the cloth: it "
         "falls as one sheet and lands on the ground.",
         "Pins: top-corners, then Backspace to drop it again; view: links.",
         {"pins": "none", "solver": "gauss-seidel", "tethers": False}, view="particles"),
    Step("Rigid links, one relaxation pass", "hang", "eq. 3.2-3.4",
         "Two top corners are pinned (inverse mass 0). Every link is a rigid rod: a stretched link moves both ends "
         "back along it. With one pass over the links per step (the thesis's setting) a pull on the cloth "
         "reaches only the nearby links, which stretch: red in the heat map (blue: at rest length, red: 5 %).",
         "Left-drag the cloth; solver gauss-seidel or jacobi; iterations 1 to 16.",
         {"solver": "gauss-seidel", "iterations": 1, "tethers": False}, drag="particle", view="stretch"),
    Step("More relaxation passes", "hang", "eq. 3.4, repeated",
         "Split screen: one pass per step on the left, sixteen on the right. Each pass pulls the links closer to "
         "their rest length, so the right cloth stretches less (bluer). Iterations act on Gauss-Seidel and Jacobi "
         "only.",
         "Iterations 1 to 16 on the left half; substeps change nothing here. Grabbing is off in a split step.",
         {"solver": "gauss-seidel", "iterations": 1, "tethers": False}, view="stretch",
         compare={"iterations": 16}, labels=("1 pass", "16 passes")),
    Step("Sixteen passes, dragged", "hang", "eq. 3.4, repeated",
         "The same sixteen passes, now with a pull on the cloth. The pull moves more of the cloth and stretches "
         "it less than with one pass (step 2).",
         "Left-drag the cloth; iterations 1 to 16 and back.",
         {"solver": "gauss-seidel", "iterations": 16, "tethers": False}, drag="particle", view="stretch"),
    Step("Small steps and tethers", "hang", "eq. 3.14, eq. T.1",
         "XPBD cuts each step into substeps of one pass each (substeps act on XPBD only). Tethers keep every "
         "particle within its rest distance of the pins, so long chains no longer sag. This is the default.",
         "Left-drag the cloth; tethers off and on; substeps 1 to 16.",
         {"solver": "xpbd", "substeps": 3, "tethers": True}, drag="particle", view="stretch"),
    Step("Springs and explicit Euler", "hang", "eq. 3.1, 3.9, 3.10",
         "The classic foil: links are springs (eq. 3.1) and explicit Euler integrates them. It is stable only "
         "for dt below 2 sqrt(m / k_eff) = {stable_dt:.5f} s; the step here is {dt:.3f} s. Shown in slow "
         "motion ({slow:.2g}x), it stops at the last step before the cloth blows up. On the right, the same "
         "cloth with constraints and Verlet.",
         "Backspace restarts it, Space pauses, N steps once; the solver button on the left half.",
         {"solver": "explicit", "tethers": False}, slow_motion=True,
         compare={"solver": "xpbd"}, labels=("springs, explicit Euler", "constraints, Verlet")),
    Step("Collisions: the sphere", "drape", "eq. 3.7",
         "A cloth dropped flat onto a sphere. Any particle inside the sphere is pushed out onto its surface, with "
         "a small tolerance and friction; the edges fall past it into folds.",
         "Bend distance 2/4/6; self-collision on.",
         {}),
    Step("Bend links: distance and the extra ring", "drape", "chapter 3, bend links",
         "Bend links (orange) join particles k apart, beside the stretch (blue) and shear (green) links. With "
         "k = 6 and the extra ring (magenta) the cloth resists bending: fewer, wider folds than with k = 2.",
         "Bend distance 2, 4, 6; extra ring off and on; view: off.",
         {"bend_distance": 6, "extra_ring": True}, view="links"),
    Step("Wind", "hang", "eq. 3.5",
         "Wind pushes each particle along its normal n with w = s (n . r) n: only the part of the wind across the "
         "cloth acts, so a cloth edge-on to the wind feels nothing. The cyan arrow is the wind's direction r.",
         "Wind strength and azimuth in the panel.",
         {"wind_strength": 12.0, "wind_direction": (0.6, 0.0, -1.0)}, view="particles"),
    Step("Grabbing a whole edge", "hang", "eq. 3.4 (r = 0)",
         "A dragged particle gets inverse mass 0 and sits on the cursor. Shift + drag holds the whole edge "
         "nearest the picked particle and moves it rigidly; the links pass the motion on to the rest of the cloth.",
         "Left drag, Shift + left drag, right drag to orbit.",
         {}, drag="side"),
    Step("Pins and holes", "tear", "section 3.4",
         "A mask marks holes: particles there leave the simulation with their links, and the renderer discards "
         "those pixels in the camera and shadow passes. The top edge is pinned.",
         "Holes off and on; pins: top-corners, top-edge, corners.",
         {"holes": True, "pins": "top-edge"}),
    Step("Tearing", "tear", "section 3.4",
         "A stretch link that stretches more than its threshold breaks for good, with the bend and shear links "
         "across it. Wind on the cloth hanging by its corners tears it at the holes.",
         "Wind strength up; tearing off and on; Backspace mends it.",
         {"holes": True, "tearing": True, "tethers": False, "wind_strength": 14.0}),
    Step("Per-pixel Blinn-Phong and the lights", "drape", "eq. 2.3-2.10",
         "Every pixel is lit per light: ambient, diffuse (n . l) and a Blinn-Phong highlight, the point light "
         "faded with distance (eq. 2.4) and the spot light limited to its cone. Here sun, lantern and flashlight "
         "are on together, without shadows.",
         "Light: sun, point, spot, all.",
         {"light": "all", "shadows": False}),
    Step("The fit: photographs in, maps out", "drape", "eq. 4.14, 4.21-4.27, 4.29",
         "A fabric is photographed under 81 light directions; the first page shows four of them, its highlights "
         "and shadows moving with the light. Per texel the fit solves the 243 equations of all photographs for a "
         "normal n and an ambient a by least squares (eq. 4.21-4.27). The diffuse texture T is the mean of all "
         "photographs (eq. 4.14), the specular map what the frontal photograph keeps above that model (eq. 4.29). "
         "The second page shows the maps.",
         "clothlab fit --out DIR on a Bonn zip or a DiLiGenT folder (docs/fitting.md), then --material DIR.",
         {}, board="fit"),
    Step("A fitted BTF material", "drape", "eq. 4.14",
         "The plain texture is replaced by lighting maps fitted to the photographs of a real fabric (chapter 4): "
         "colour, ambient and specular per texel. Normal mapping is still off.",
         "Material: plain and each fitted folder.",
         {"material": FITTED, "normal_map": False, "shadows": False}),
    Step("Normal mapping", "drape", "eq. 2.11-2.13",
         "The fitted normal map tilts each pixel's normal in tangent space. The weave then catches the low sun "
         "and shows a fine relief that the flat mesh does not have.",
         "Normal mapping off and on; day speed to move the sun.",
         {"material": FITTED, "normal_map": True, "shadows": False, "time_of_day": 8.5}),
    Step("Shadow mapping, one tap", "drape", "section 2.7",
         "A shadow map renders the depth seen from the sun; a pixel farther from the sun than that depth is in "
         "shadow. The inset (top right) is that map, near dark and far light. One tap per pixel gives hard, "
         "stair-stepped shadow edges.",
         "Shadows off and on; view: off.",
         {"material": FITTED, "shadows": True, "pcf": 1}, view="shadow map"),
    Step("Soft shadows: PCF with 16 taps", "drape", "section 2.7 (PCF)",
         "Percentage-closer filtering tests 16 map texels in a disc around the pixel and lights it by the "
         "fraction that pass. The shadow's edge becomes a soft penumbra.",
         "PCF taps 1, 9, 16.",
         {"material": FITTED, "shadows": True, "pcf": 16}),
    Step("Day and night", "drape", "eq. 2.10",
         "The sun runs through the day at 3 hours per simulated second. Its direction and colour change, the "
         "shadows turn, and at night the moon lights the cloth.",
         "Day speed 0 to 4 h/s.",
         {"material": FITTED, "day_speed": 3.0, "time_of_day": 16.0}),
]
