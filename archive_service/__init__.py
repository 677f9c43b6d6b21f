"""Archive role: MAP-Elites grid and fitness priority queue, with persistence."""

from .base import Archive
from .clustering import KMeansResult, kmeans
from .elite import ORIGINS, Elite, Origin
from .grid import GridArchive
from .persistence import FORMAT, MIGRATIONS, SCHEMA_VERSION, load_archive, save_archive
from .priority import PriorityArchive
from .stats import ArchiveStats

__all__ = [
    "FORMAT",
    "MIGRATIONS",
    "ORIGINS",
    "SCHEMA_VERSION",
    "Archive",
    "ArchiveStats",
    "Elite",
    "GridArchive",
    "KMeansResult",
    "Origin",
    "PriorityArchive",
    "kmeans",
    "load_archive",
    "save_archive",
]
