"""matplotlib for the figures: loaded on the Agg backend (files only, no display needed),
and the robots' colours (pursuers red, evaders blue; further robots darker or lighter
shades of the same)."""

from __future__ import annotations

from types import ModuleType

from deploy.report.run_data import ReportError

PURSUER_COLOURS = ("#d62728", "#8c1010", "#f08080", "#b03060")
EVADER_COLOURS = ("#1f77b4", "#0b3d91", "#6fa8dc", "#17becf")
OBSTACLE_FACE = "#9a9a9a"
FIGURE_DPI = 120


def pyplot() -> ModuleType:
    """matplotlib.pyplot on the Agg backend, or a ReportError saying how to install it."""
    try:
        import matplotlib
    except ImportError:
        raise ReportError("matplotlib is not installed; the figures need it: pip install '.[report]' "
                          "(in the project's directory)") from None
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def robot_colours(roles: dict[str, str]) -> dict[str, str]:
    """A colour per robot name, in the order given: the n-th pursuer gets the n-th red."""
    colours, seen = {}, {"pursuer": 0, "evader": 0}
    for name, role in roles.items():
        palette = PURSUER_COLOURS if role == "pursuer" else EVADER_COLOURS
        colours[name] = palette[seen[role] % len(palette)]
        seen[role] += 1
    return colours


def save(figure, path) -> None:
    try:
        figure.savefig(path, dpi=FIGURE_DPI)
    except OSError as exc:
        raise ReportError(f"{path}: cannot write ({exc.strerror or exc})") from None
    finally:
        figure.clear()
        pyplot().close(figure)
