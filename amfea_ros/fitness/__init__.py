"""What an episode is worth to the search: the paper's return, or a score that pays for progress
(:mod:`.progress`). Both are read from what every Metaworld task reports each step, never from a task's name."""

from .progress import ProgressScore

__all__ = ["ProgressScore"]
