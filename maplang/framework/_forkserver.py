"""Imported only by the multiprocessing fork server (its ``preload``): the fork server then
dies with the process that started it, even one killed with SIGKILL (Linux
``PR_SET_PDEATHSIG``); the sample workers it forks watch that process too (see executors).
"""

from .executors import die_with_parent

die_with_parent()
