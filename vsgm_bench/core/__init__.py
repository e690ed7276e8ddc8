"""The ground floor: what every layer of the project may import, and which imports nothing else of
it (a test holds that true): atomic files and locks (``files``), worker pools (``workers``), runtime
settings (``runtime``), a free local port (``net``) and the registries that agents and perception
sources are added to by import (``registry``)."""
