"""Training: recipes in ``core.train.train`` (train_vae, train_music, train_df, train_ar,
train_all), plumbing (DDP, EMA, resume, logs) in ``core.train.runtime``."""
