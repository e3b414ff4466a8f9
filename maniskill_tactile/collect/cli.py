"""Hydra entry points: ``python -m maniskill_tactile.collect ...`` and ``python -m maniskill_tactile.collect.merge``."""

from __future__ import annotations

import sys
from typing import Any

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.experimental.callback import Callback
from omegaconf import DictConfig, read_write

from maniskill_tactile import CONFIG_DIR

from .pipeline import check_config, collect

# absolute: under `python -m` Hydra would resolve a relative path as a Python module
CONFIG_PATH = str(CONFIG_DIR)
_stage: str | None = None  # the merge entry point's stage, set before Hydra composes the config


class CheckFirst(Callback):
    """``hydra.callbacks.check_first`` of collect.yaml: checks every value (`check_config`) before Hydra makes the
    run's log folder under ``out``, so a bad value leaves no folder behind and ends in one line naming the key.
    A multirun is checked per job, by `collect` (the sweep's own values are not known before its jobs)."""

    def on_run_start(self, config: DictConfig, **kwargs: Any) -> None:
        HydraConfig.instance().set_config(config)  # out's default reads ${hydra:runtime.choices.objects}
        if _stage is not None:
            with read_write(config):
                config.stage = _stage
        try:
            check_config(config)
        except ValueError as e:
            sys.exit(f"error: {e}")


def _argv_flags() -> None:
    # `--repair` reads better than `repair=true` on a command line; Hydra only knows key=value overrides
    sys.argv = ["repair=true" if a == "--repair" else a for a in sys.argv]


@hydra.main(config_path=CONFIG_PATH, config_name="collect", version_base=None)
def _main(cfg: DictConfig) -> None:
    collect(cfg)


@hydra.main(config_path=CONFIG_PATH, config_name="collect", version_base=None)
def _merge(cfg: DictConfig) -> None:
    cfg.stage = "merge"
    collect(cfg)


def main() -> None:
    _argv_flags()
    _main()


def merge_main() -> None:
    global _stage
    _stage = "merge"
    _argv_flags()
    _merge()
