"""The recorded songs' three splits: whole packages, disjoint, all held out of training but train."""
import numpy as np
import pytest

from core.data.music_import import split_of
from core.data.songs import (HELD_OUT_PACKAGES, PACKAGES, RECORDED_SPLITS, Song, licence_of, package_split)
from core.eval.recorded import is_song_folder, song_excerpts


def test_splits_partition_the_known_packages():
    seen = [n for names in RECORDED_SPLITS.values() for n in names]
    assert sorted(seen) == sorted(PACKAGES)  # every package in exactly one split
    assert len(seen) == len(set(seen))
    assert set(RECORDED_SPLITS["validation"]) == {"nexuiz-music", "fretsonfire-songs-muldjord"}
    assert package_split("nexuiz-music") == "validation"
    assert package_split("fretsonfire-songs-sectoid") == "test"
    assert package_split("warzone2100-music") == "train"
    with pytest.raises(ValueError, match="unknown music package"):
        package_split("no-such-music")


def test_test_split_spans_genres():
    genres = {PACKAGES[n].genre for n in RECORDED_SPLITS["test"]}
    assert len(genres) >= 4 and "unlabelled" not in genres


def test_importer_keeps_validation_and_test_out_of_training():
    for name in RECORDED_SPLITS["validation"] + RECORDED_SPLITS["test"]:
        song = Song(f"{name}__x", (), name, "GPL-2+", "x.ogg")
        assert split_of(song, HELD_OUT_PACKAGES) == "test"
    song = Song("warzone2100-music__x", (), "warzone2100-music", "GPL-2+", "x.ogg")
    assert split_of(song, HELD_OUT_PACKAGES) in ("train", "val")


def test_licence_of_quoted_permissive_texts():
    mit = "Permission is hereby granted, free of charge, to any person obtaining a copy of this software"
    bsd2 = ("Redistribution and use in source and binary forms, with or without\n modification, are permitted "
            "provided that the following conditions are met:")
    assert licence_of(mit) == "MIT"
    assert licence_of(bsd2) == "BSD-2-Clause"
    assert licence_of(bsd2 + " Neither the name of the author may be used") == "BSD-3-Clause"


def test_song_excerpts_from_a_folder(tmp_path):
    """A folder of songs (no index.json) is read straight from its files; a beatless song is left
    out with its reason, an unknown split is refused."""
    import soundfile as sf

    from core.audio import SR

    rng = np.random.default_rng(0)
    t = np.arange(int(21 * SR)) / SR  # MIN_SONG_S: shorter files are sound effects
    clicks = np.zeros_like(t)
    for b in np.arange(0.25, 21, 0.5):  # 120 bpm clicks
        i = int(b * SR)
        clicks[i:i + 200] += np.hanning(200)
    sf.write(tmp_path / "beat.wav", (0.5 * clicks + 0.01 * rng.standard_normal(len(t))).astype(np.float32), SR)
    sf.write(tmp_path / "hiss.wav", (0.1 * rng.standard_normal(len(t))).astype(np.float32), SR)
    assert is_song_folder(tmp_path)
    skipped: list = []
    ex = song_excerpts(tmp_path, "all", 8.0, skipped=skipped)
    assert [e.id.split("__")[-1] for e in ex] == ["beat"]
    assert abs(ex[0].bpm - 120) < 5 and len(ex[0].beats) >= 14
    assert [s["id"].split("__")[-1] for s in skipped] == ["hiss"]
    with pytest.raises(ValueError, match="unknown recorded split"):
        song_excerpts(tmp_path, "holdout")
