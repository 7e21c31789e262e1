"""One process-wide lock for building CasADi expressions, functions and solvers.

CasADi evaluates functions safely from several threads, but building symbolic expressions in
two threads at once crashes the process (a segmentation fault, seen with casadi 3.8.2 when the
service set up the three runs of a comparison group together). Whatever builds symbols holds
this lock; evaluating and solving do not, so runs still step in parallel.
"""

import threading

SYMBOLIC_LOCK = threading.RLock()
