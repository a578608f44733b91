"""Small helpers shared by the studies' ``plot`` functions (headless matplotlib)."""

from __future__ import annotations

from pathlib import Path


def pyplot():
    """``matplotlib.pyplot`` on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save(fig, out_dir: Path, name: str, dpi: int = 100) -> str:
    """Write ``fig`` to ``out_dir/name`` as PNG, close it, and return ``name``.

    Beside it go the plotted data and the caption (``NAME.csv``, ``NAME.json``; see
    :mod:`powerassist.core.figure_data`), which the report links. Each file is written
    atomically: a full disk leaves no truncated PNG behind (one line names the file).
    """
    import io

    import matplotlib.pyplot as plt

    from powerassist.core.atomic import atomic_write_bytes
    from powerassist.core.figure_data import write_figure_data

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    fmt = Path(name).suffix.lstrip(".").lower() or None
    fig.savefig(buf, dpi=dpi, format=fmt)
    atomic_write_bytes(out_dir / name, buf.getvalue())
    write_figure_data(fig, out_dir / name)
    plt.close(fig)
    return name
