"""One process-wide lock for building CasADi expressions, functions and solvers.

CasADi evaluates functions safely from several threads, but building symbolic expressions in
two threads at once crashes the process (a segmentation fault, seen with casadi 3.8.2 when the
service set up the three runs of a comparison group together). A run holds this lock while it
sets itself up (``idopt.engine.Run``), and so does each piece built later, on first need;
evaluating and solving do not, so runs still step in parallel. Code that builds models or
problems in threads of its own, outside a run, takes the lock too.
"""

import threading

SYMBOLIC_LOCK = threading.RLock()
