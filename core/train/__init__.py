"""Training: recipes in ``core.train.train`` (train_vae, train_music, train_df, train_rollout,
train_ar, train_all), the VQ-PAE music encoder's trainer in ``core.train.music``, the rollout
fine-tune's own-history pool in ``core.train.rollout``, plumbing (DDP, EMA, resume, logs) in
``core.train.runtime``."""
