"""Sub-commands of the ``kornia-selc`` command line, one module each (see :mod:`kornia_selc.cli`)."""
