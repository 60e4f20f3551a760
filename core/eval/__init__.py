"""Evaluation: AIST++/Bailando/Lodge/EDGE dance metrics and streaming measurements.

- ``core.eval.features``: kinetic (AIST++) and manual/geometric (fairmotion) clip features.
- ``core.eval.metrics``: FID, diversity, beat alignment (BAS), foot skating ratio (FSR), PFC.
- ``core.eval.evaluate``: ``evaluate_dirs(pred_dir, gt_dir, music_dir, protocol, flat_columns)`` — what ``discoforcing eval`` prints.
- ``core.eval.streaming``: reaction time, beat re-alignment and drift measurements for the live engine.
- ``core.eval.protocol``: the streaming protocol (``generate_split``: the live engine on a corpus split,
  GT beats copied; the GT side and tick times); ``core.eval.tracks`` (a clip's music and GT) and
  ``core.eval.engines`` (the engine on a virtual clock) serve it.
- ``core.eval.responsiveness``: mute / resume / tempo switch; ``core.eval.long_horizon``: per-block drift.
- ``core.eval.ablations``: the paper's ablation rows on the streaming protocol (encoder, guidance, window,
  extra checkpoints, the AR baseline via ``ARStream``, GT ceiling and shuffled-music floor).
- ``core.eval.report``: ``discoforcing eval report``: runs the sections and writes README.md, results.json and
  figures, through ``report_tables`` (Markdown), ``report_figures`` (PNG), ``report_paper`` (the paper's numbers
  and the comparison paragraph) and ``report_readme`` (the README).

Each reference quirk that is reproduced is documented where it is reproduced (search "QUIRK").
"""
