"""Evaluation: AIST++/Bailando/Lodge/EDGE dance metrics and streaming measurements.

- ``core.eval.features``: kinetic (AIST++) and manual/geometric (fairmotion) clip features.
- ``core.eval.metrics``: FID, diversity, beat alignment (BAS), foot skating ratio (FSR), PFC.
- ``core.eval.evaluate``: ``evaluate_dirs(pred_dir, gt_dir, music_dir, protocol)`` — what ``discoforcing eval`` prints.
- ``core.eval.streaming``: reaction time, beat re-alignment and drift measurements for the live engine.

Each reference quirk that is reproduced is documented where it is reproduced (search "QUIRK").
"""
