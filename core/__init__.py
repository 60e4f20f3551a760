"""DiscoForcing engine: motion, audio, data, models, sampling, the real-time loop, evaluation.

Nothing in ``core`` knows that a browser or a robot exists.
"""
