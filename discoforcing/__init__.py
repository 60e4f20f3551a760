"""The ``discoforcing`` command line: a thin layer over ``core``, ``robot`` and ``studio``."""
