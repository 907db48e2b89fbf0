"""The project's four FMUs, built together: the bench and its load PID (:mod:`fmu_plant`) and the
paper's reference and controller (:mod:`controller.fmus`).

This is the one place that knows both packages' recipes: :mod:`fmu_plant` builds what it is
given and knows nothing of the controller above it (docs/architecture.md).
"""

from __future__ import annotations

from pathlib import Path

from controller import fmus as control_fmus
from fmu_plant import build

#: Every FMU the project ships: model identifier -> recipe.
RECIPES: dict[str, build.Recipe] = {**build.RECIPES, **control_fmus.RECIPES}


def build_all(out_dir: str | Path | None = None, force: bool = False, fmi: int = 2) -> dict[str, Path]:
    """Build ``ElectropneumaticBench.fmu``, ``LoadForcePID.fmu``, ``PaperReference.fmu`` and
    ``SlidingModeController.fmu`` into ``out_dir`` (default: ``fmus/`` under
    :func:`fmu_plant.build.build_root`, whatever the current directory) and return
    ``{model_identifier: path}``; ``fmi=3``: their FMI 3.0 twins, into ``out_dir/fmi3/``; see
    :func:`fmu_plant.build.build_fmus`."""
    return build.build_fmus(RECIPES, out_dir, force, fmi)
