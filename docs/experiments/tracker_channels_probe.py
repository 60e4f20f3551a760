"""Would the causal beat tracker's phase and tempo, as channels of c_t, let the music encoder
hear recorded beats? The rhythm probe (``core.audio.probe``) on four encoders, fitted on the
synthesized train split and scored on the synthesized test split and on the held-out recorded
songs (docs/experiments/recorded_music.md), and on the synthesized test tracks scored against
librosa's offline beats (the recorded songs' reference) as well as the synthesizer's exact beats:
the shipped VQ-PAE, the librosa baseline, the
tracker's three channels alone, and the VQ-PAE with them appended. No denoiser is trained here:
this asks only what a linear map can read from each c_t.

The tracker channels of frame t are read when the audio up to frame t has been heard (lag 0,
the audio head, where c_t is computed): cos and sin of 2 pi times its beat phase of frame t
(``BeatTracker.phase_at``, extrapolated past the last beat it has placed) and log2 of its running
tempo over 120 bpm. The tempo readout of an encoder with tracker channels is that tempo.

    PYTHONPATH=. python docs/experiments/tracker_channels_probe.py OUT.json [SYNTH_CORPUS] [RECORDED_CORPUS] [NAME=DIR ...]

(defaults data/synth and data/corpus, whose split recorded_test holds the held-out songs).
``NAME=DIR`` adds a VQ-PAE checkpoint (one trained with ``tracker_input``, say); with
``ONLY_EXTRA=1`` in the environment only those are probed.
"""
import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from core.audio import HOP
from core.audio.beat_tracker import track_channels
from core.audio.encoder import make_encoder
from core.audio.probe import _split_rows, score_rows
from core.eval.recorded import _excerpt_corpus, middle_excerpts, song_tempo


def tracker_channels(audio: np.ndarray) -> np.ndarray:
    """(T, 3): cos, sin of the tracker's beat phase of frame t at the audio head, log2(bpm / 120)."""
    return track_channels(audio).T[: len(audio) // HOP]


class WithTracker:
    """An encoder's offline features with the tracker's channels appended (or those alone)."""

    def __init__(self, base=None) -> None:
        self.base = base
        self.name = (getattr(base, "name", "encoder") + " + tracker") if base is not None else "tracker alone"

    def encode_offline(self, audio: np.ndarray) -> np.ndarray:
        tc = tracker_channels(audio)
        if self.base is None:
            return tc
        f = np.asarray(self.base.encode_offline(audio), np.float64)
        n = min(len(f), len(tc))
        return np.hstack([f[:n], tc[:n]])

    def tempo_readout(self, feats: np.ndarray) -> np.ndarray:
        return 120.0 * 2.0 ** np.asarray(feats)[:, -1]


def main() -> None:
    out_path = Path(sys.argv[1])
    synth = Path(sys.argv[2] if len(sys.argv) > 2 else "data/synth")
    recorded = Path(sys.argv[3] if len(sys.argv) > 3 else "data/corpus")
    test_ex = middle_excerpts(recorded, "recorded_test", 30.0)
    # the synthesized test tracks with librosa's offline beats of each (20 s from the middle), the
    # reference the recorded songs are scored against, beside the synthesizer's exact beats
    synth_ex = middle_excerpts(synth, "test", 20.0, source=None)
    from core.model.bundle import DEFAULT_CHECKPOINT_DIR

    vq = make_encoder("vqpae", DEFAULT_CHECKPOINT_DIR)
    encoders = {"VQ-PAE (shipped)": vq, "librosa baseline": make_encoder("librosa", None),
                "tracker alone": WithTracker(None), "VQ-PAE + tracker": WithTracker(vq)}
    for arg in sys.argv[4:]:  # NAME=DIR: a further VQ-PAE checkpoint (e.g. one with tracker_input)
        name, ck = arg.split("=", 1)
        encoders[name] = make_encoder("vqpae", ck)
    only = [a.split("=", 1)[0] for a in sys.argv[4:]]
    if only and os.environ.get("ONLY_EXTRA"):
        encoders = {k: v for k, v in encoders.items() if k in only}
    res = {"command": "PYTHONPATH=. python docs/experiments/tracker_channels_probe.py " + " ".join(sys.argv[1:]),
           "songs": len(test_ex), "rows": {}}
    with tempfile.TemporaryDirectory() as tmp:
        root = _excerpt_corpus({"test": test_ex, "val": synth_ex}, Path(tmp))
        for name, enc in encoders.items():
            tr, te, rec = (_split_rows(enc, synth, ("train",)), _split_rows(enc, synth, ("test",)),
                           _split_rows(enc, root, ("test",)))
            row = {"synth_test": score_rows(enc, tr, te), "recorded": score_rows(enc, tr, rec),
                   "synth_test_librosa_beats": score_rows(enc, tr, _split_rows(enc, root, ("val",))),
                   "song_tempo": song_tempo(enc, test_ex)}
            row["phase_err_ratio"] = row["recorded"]["phase_err"] / row["synth_test"]["phase_err"]
            res["rows"][name] = row
            st = row["song_tempo"]
            print(f"{name:20s} phase err synth {row['synth_test']['phase_err']:.3f} recorded "
                  f"{row['recorded']['phase_err']:.3f} ratio {row['phase_err_ratio']:.2f} | synth against librosa's beats "
                  f"{row['synth_test_librosa_beats']['phase_err']:.3f} | songs tempo within 4 % "
                  f"{st['within_4pct']:.2f} octave {st['octave']:.2f} other {st['other']:.2f}", flush=True)
    out_path.write_text(json.dumps(res, indent=1, default=float))


if __name__ == "__main__":
    main()
