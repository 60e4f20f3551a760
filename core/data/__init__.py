"""The embedded dance corpus: music synthesizer, choreographer, corpus writer and reader, quality checks.

- ``core.data.synth``: :func:`synthesize_track` -> :class:`Track` (audio + ground truth)
- ``core.data.moves``: the move library over beat phase
- ``core.data.choreo``: :func:`choreograph` (annotations -> Motion), :func:`analyze_audio`,
  :func:`choreograph_file`
- ``core.data.corpus``: :func:`synth_corpus`, :func:`make_demo_set`
- ``core.data.index``: :func:`read_index`, :func:`corpus_clips` -> :class:`CorpusClip`: the one reader of a
  corpus's ``index.json``
- ``core.data.dataset``: :func:`load_corpus` and the training crops
- ``core.data.quality``: :func:`quality_report`, beat F-measure, BAS, stillness, skating
"""
