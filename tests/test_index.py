"""The one reader of a corpus's index.json: clips with resolved paths, clear errors."""
from __future__ import annotations

import json

import pytest

from core.data.index import CorpusClip, corpus_clips, read_index


def _corpus(root, clips):
    root.mkdir(parents=True, exist_ok=True)
    (root / "index.json").write_text(json.dumps({"version": 1, "fps": 30, "source": "synth", "clips": clips}))
    return root


def test_clips_resolve_paths_keep_the_entry_and_filter_by_split(tmp_path):
    (tmp_path / "c" / "audio").mkdir(parents=True)
    (tmp_path / "c" / "audio" / "a.wav").write_bytes(b"")
    elsewhere = tmp_path / "b.wav"
    elsewhere.write_bytes(b"")
    d = _corpus(tmp_path / "c", [
        {"id": "a", "split": "test", "motion": "motion/a.npz", "audio": "audio/a.wav", "style": "house", "bpm": 120},
        {"id": "b", "split": "test", "motion": "motion/b.npz", "audio": str(elsewhere), "seconds": 4.5},
        {"id": "m", "split": "train", "motion": "motion/m.npz"},  # no split default, no audio
    ])
    a, b = corpus_clips(d, "test")
    assert a == CorpusClip("a", "test", d / "motion/a.npz", d / "audio/a.wav", "house", 0.0)
    assert a.entry["bpm"] == 120 and b.audio == elsewhere and b.seconds == 4.5
    assert [c.id for c in corpus_clips(d, None, require_audio=False)] == ["a", "b", "m"]
    assert [c.id for c in corpus_clips(d, ["train", "test"])] == ["a", "b"]  # the motion-only clip needs no music
    with pytest.raises(ValueError, match=r"none of the 1 clips in split \['train'\] has audio"):
        corpus_clips(d, "train")


def test_a_missing_audio_file_is_an_error_only_where_the_music_is_needed(tmp_path):
    d = _corpus(tmp_path / "c", [{"id": "a", "split": "test", "motion": "motion/a.npz", "audio": "audio/gone.wav"}])
    with pytest.raises(FileNotFoundError, match=r"audio file .*gone.wav of clip 'a' is missing"):
        corpus_clips(d, "test")
    assert corpus_clips(d, "test", require_audio=False)[0].audio == d / "audio/gone.wav"


def test_bad_corpora_are_clear_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such corpus directory"):
        read_index(tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="no index.json"):
        corpus_clips(tmp_path / "empty")
    (tmp_path / "empty" / "index.json").write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        read_index(tmp_path / "empty")
    d = _corpus(tmp_path / "c", [{"split": "test", "motion": "motion/a.npz"}])
    with pytest.raises(ValueError, match="lacks 'id' or 'motion'"):
        corpus_clips(d, "test", require_audio=False)
    with pytest.raises(ValueError, match=r"no clips in split \['val'\] \(splits present: \['test'\]\)"):
        corpus_clips(d, "val")
