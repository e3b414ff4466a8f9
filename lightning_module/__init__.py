"""Grasp-stability learning: a Lightning DataModule over collected shards, a ResNet-18 fusion model per modality
set, the Hydra trainer (``python -m lightning_module.train``), the ablation report and an inference wrapper.

Import the pieces from their modules (``lightning_module.predictor.GraspStabilityPredictor``,
``lightning_module.train.train``); this file stays import-free so light tools (the report) stay light.
"""
