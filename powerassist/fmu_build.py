"""Build the project's FMUs from their C sources (FMI 2.0, Model Exchange and Co-Simulation).

A model folder holds ``modelDescription.xml``, ``model.h`` and ``model.c``; the FMI functions
come from ``fmus/framework/fmi2_framework.c``. :func:`build_fmu` lays out a source FMU, compiles
the platform binary with ``fmpy.build.build_platform_binary`` (cmake and a C compiler), and zips
the result. Binaries are built, never committed.
"""

from __future__ import annotations

import shutil
import tempfile
import zipfile
from pathlib import Path

FRAMEWORK = Path(__file__).resolve().parent.parent / "fmus" / "framework" / "fmi2_framework.c"

#: Where built FMUs are cached (never committed; see .gitignore).
FMU_CACHE = Path(__file__).resolve().parent.parent / "build" / "fmus"


def model_source(name: str) -> Path:
    """The source folder of one of the project's FMUs (``fmus/NAME``)."""
    here = Path(__file__).resolve().parent.parent / "fmus" / name
    if (here / "modelDescription.xml").exists():
        return here
    from importlib.resources import files

    return Path(str(files("powerassist.fmus") / name))


def ensure_fmu(name: str, cache: Path | None = None) -> Path:
    """The binary FMU of the project's model ``name``, built on first use (or when sources change)."""
    src = model_source(name)
    out = Path(cache or FMU_CACHE) / f"{name}.fmu"
    newest = max(f.stat().st_mtime for f in [*src.iterdir(), _framework_source()] if f.is_file())
    if not out.exists() or out.stat().st_mtime < newest:
        build_fmu(src, out)
    return out


def _framework_source() -> Path:
    if FRAMEWORK.exists():
        return FRAMEWORK
    from importlib.resources import files

    return Path(str(files("powerassist.fmus") / "framework" / "fmi2_framework.c"))


def build_fmu(model_dir: Path, out_path: Path) -> Path:
    """Compile ``model_dir`` into the binary FMU ``out_path`` (returned).

    Raises
    ------
    FileNotFoundError
        If the model folder lacks ``modelDescription.xml``, ``model.c`` or ``model.h``.
    RuntimeError
        If the compiler fails (the message names the model and the step).
    """
    from fmpy.build import build_platform_binary

    model_dir, out_path = Path(model_dir), Path(out_path)
    for name in ("modelDescription.xml", "model.c", "model.h"):
        if not (model_dir / name).exists():
            raise FileNotFoundError(f"build_fmu: {model_dir} has no {name}")
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "fmu"
        (root / "sources").mkdir(parents=True)
        shutil.copy(model_dir / "modelDescription.xml", root / "modelDescription.xml")
        for name in ("model.c", "model.h"):
            shutil.copy(model_dir / name, root / "sources" / name)
        shutil.copy(_framework_source(), root / "sources" / "fmi2_framework.c")
        (Path(tmp) / "build").mkdir()
        try:
            build_platform_binary(root, build_dir=Path(tmp) / "build")
        except Exception as err:  # subprocess errors from cmake or the compiler
            raise RuntimeError(f"build_fmu: compiling {model_dir.name} failed: {err}") from err
        out_path.parent.mkdir(parents=True, exist_ok=True)
        with zipfile.ZipFile(out_path, "w", zipfile.ZIP_DEFLATED) as zf:
            for f in sorted(root.rglob("*")):
                if f.is_file():
                    zf.write(f, f.relative_to(root).as_posix())
    return out_path


#: The project's own FMU models (folders of ``fmus/``).
PROJECT_FMUS = ("door", "two_link_arm")


def main(argv=None) -> int:
    """``python -m powerassist.fmu_build``: build every project FMU into ``build/fmus``."""
    for name in PROJECT_FMUS:
        path = ensure_fmu(name)
        print(f"built {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
