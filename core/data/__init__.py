"""The embedded dance corpus: music synthesizer, choreographer, corpus writer, quality checks.

- ``core.data.synth``: :func:`synthesize_track` -> :class:`Track` (audio + ground truth)
- ``core.data.moves``: the move library over beat phase
- ``core.data.choreo``: :func:`choreograph` (annotations -> Motion), :func:`analyze_audio`,
  :func:`choreograph_file`
- ``core.data.corpus``: :func:`synth_corpus`, :func:`make_demo_set`
- ``core.data.quality``: :func:`quality_report`, beat F-measure, BAS, stillness, skating
"""
