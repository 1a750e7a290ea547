"""``python -m omnitrack.config`` prints the generated default configuration (``make config``)."""

from . import default_yaml

print(default_yaml(), end="")
