"""The parallel machinery of the DEM, beside its serial physics core.

Nothing here computes physics: it decides which thread runs which part of the core's phases
(:mod:`granflow.dem.contact`, :mod:`granflow.dem.neighbours`, :mod:`granflow.dem.integrate`)
and makes the threads meet. :mod:`.ranges` splits the disks into force ranges;
:mod:`.sync` holds the atomics, the spin barrier and the reductions; :mod:`.schedule` says
which thread runs which phase (each its range's forces, thread 0 the list build);
:mod:`.region` is the one-region driver; :mod:`.governor` chooses the thread
count of each chunk of a long run from measured speed.
"""
