"""Contact sheet: a held-out real take, the human-move corpus, the procedural corpus and models,
side by side (front view, every half beat of eight beats). Run from the repository root:

    PYTHONPATH=. python docs/experiments/human_moves_sheet.py OUT.png REAL_DIR LABEL=CLIP.npz ...

The real take (the first of the real dance's test split, from its 20th second) is drawn on its
own motion beats (it has no music); every other row on its music's beats.
"""
import sys

from core.data.human_moves import motion_beats
from core.data.index import corpus_clips
from core.data.quality import joint_speed
from core.data.sheet import side_by_side_sheet
from core.motion.io import load_motion

out, real_dir, rest = sys.argv[1], sys.argv[2], sys.argv[3:]
take = corpus_clips(real_dir, ["test"], require_audio=False)[0]
m = load_motion(take.motion)
j = m.joints[600:]
rows = [(f"real dance (G1 Moves, held-out take {take.id}), on its own motion beats", j, motion_beats(joint_speed(j)))]
for item in rest:
    label, path = item.split("=", 1)
    c = load_motion(path)
    rows.append((label, c.joints, c.beats))
side_by_side_sheet(rows, out)
print(out)
