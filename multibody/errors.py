"""The project's error types, one small hierarchy for every layer (``multibody`` is the lowest, so they live here).

Every one is a ``ValueError``, so code that catches ``ValueError`` keeps working; the command line maps each kind to
its own exit status (``studies.cli``).
"""

from __future__ import annotations


class HydroidError(ValueError):
    """Anything this project refuses or cannot do, with a message that names the problem."""


class InputError(HydroidError):
    """Bad input from the user: an argument, a study file, a result file."""


class FMUError(HydroidError):
    """An actuator FMU that cannot be loaded, lacks what the co-simulation needs, or fails while it runs."""


class StoreError(HydroidError):
    """A results store (a study's ``units/``) or a published report that cannot be read or written."""
