"""The embedded dance corpus: music synthesizer, choreographer, corpus writer and reader, quality checks.

- ``core.data.synth``: :func:`synthesize_track` -> :class:`Track` (audio + ground truth)
- ``core.data.moves``: the move library over beat phase
- ``core.data.choreo``: :func:`choreograph` (annotations -> Motion)
- ``core.data.songs``: recorded songs: :func:`fetch_packages` (Debian game music), :func:`find_songs`,
  :func:`load_song`
- ``core.data.music_analysis``: :func:`annotate` (offline beats, downbeats, sections, silences of a
  recording), :func:`analyze_audio` (the choreographer's annotations of one)
- ``core.data.music_import``: :func:`choreograph_file` (one audio file -> Motion), :func:`import_music`
  (songs -> corpus clips + quality report)
- ``core.data.corpus``: :func:`synth_corpus`, :func:`make_demo_set`
- ``core.data.index``: :func:`read_index`, :func:`corpus_clips` -> :class:`CorpusClip`: the one reader of a
  corpus's ``index.json``
- ``core.data.dataset``: :func:`load_corpus` and the training crops
- ``core.data.quality``: :func:`quality_report`, beat F-measure, BAS, stillness, skating
"""
