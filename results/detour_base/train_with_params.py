"""``python -m train`` with the detour base law's :class:`asv_gym.detour.DetourParams` changed.

``EnvSettings`` has no field for the detour's geometry (``residual_base: detour`` always
builds ``DetourParams()``), so this launcher replaces the default geometry of the residual
base law in this process (DummyVecEnv: every env and the evaluation env are in it) and then
runs ``train.cli.main`` with the remaining arguments. The geometry is recorded in the
metadata's command string only through this launcher's own command line.

    python results/detour_base/train_with_params.py margin=20 -- \
        --hyperparams-file train/hyperparams/ppo_detour.yml --seed 0 --log-dir runs/x
"""

from __future__ import annotations

import math
import sys
from dataclasses import replace


def patch(settings: list[str]) -> object:
    """Make ``detour=True`` mean ``DetourParams(**settings)`` (lead in deg)."""
    import asv_gym.residual as residual
    from asv_gym.detour import Detour, DetourParams

    kw = {}
    for kv in settings:
        k, v = kv.split("=")
        kw[k] = math.radians(float(v)) if k == "lead" else float(v)
    params = replace(DetourParams(), **kw)
    orig = residual._detour

    def _detour(detour):
        if detour is True:
            return Detour(params)
        return orig(detour)

    residual._detour = _detour
    return params


def main() -> int:
    """Patch, then train."""
    argv = sys.argv[1:]
    cut = argv.index("--")
    params = patch(argv[:cut])
    import logging

    from train.cli import main as train_main

    logging.getLogger(__name__).warning("detour base law geometry: %s", params)
    return train_main(argv[cut + 1 :])


if __name__ == "__main__":
    sys.exit(main())
