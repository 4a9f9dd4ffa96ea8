"""Per-frame timings of the window: what the HUD shows (means over the last half second) and what
`--profile FILE.csv` writes (every frame)."""
import math


class FrameLog:
    """Per frame: wall time, simulation steps, and seconds in simulation, render, present (set_image + panel
    + show). The HUD shows the means over the last half second; --profile writes every frame to a CSV."""

    COLUMNS = ("frame", "t_s", "steps", "frame_ms", "sim_ms", "render_ms", "present_ms", "render_scale")

    def __init__(self):
        self.rows = []
        self._hud_from = 0

    def add(self, t, steps, sim_s, render_s, present_s, scale=1.0):
        self.rows.append((len(self.rows), t, steps, 1e3 * (sim_s + render_s + present_s), 1e3 * sim_s, 1e3 * render_s,
                          1e3 * present_s, float(scale)))

    def means(self, skip=0, rows=None):
        rs = (self.rows if rows is None else rows)[skip:]
        if not rs:
            return 0.0, 0.0, 0.0
        return tuple(sum(r[k] for r in rs) / len(rs) for k in (4, 5, 6))

    def hud(self, particles, stretch):
        """Two HUD lines from the frames since the last call: fps, ms per part, steps/s, particles, stretch
        (None or not finite: a blown-up cloth has no stretch to show)."""
        rs = self.rows[self._hud_from:]
        self._hud_from = len(self.rows)
        if len(rs) < 2:
            return ""
        span = max(rs[-1][1] - rs[0][1], 1e-9)
        fps = (len(rs) - 1) / span
        sim, ren, pre = self.means(rows=rs)
        steps = sum(r[2] for r in rs[1:]) / span
        scale = rs[-1][7]
        st = f"{stretch:.2f} %" if stretch is not None and math.isfinite(stretch) else "- (not finite)"
        return (f"{fps:5.1f} fps | sim {sim:4.1f} ms | render {ren:4.1f} ms | present {pre:4.1f} ms\n"
                f"{steps:4.0f} steps/s | {particles} particles | stretch {st} | scale {scale:.3g}")

    def write_csv(self, path):
        from clothlab.app.offscreen.atomic import atomic_file

        with atomic_file(path) as tmp:
            with open(tmp, "w") as f:
                f.write(",".join(self.COLUMNS) + "\n")
                for r in self.rows:
                    f.write(f"{r[0]},{r[1]:.4f},{r[2]},{r[3]:.3f},{r[4]:.3f},{r[5]:.3f},{r[6]:.3f},{r[7]:g}\n")
