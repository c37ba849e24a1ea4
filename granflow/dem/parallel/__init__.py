"""The parallel machinery of the DEM, beside its serial physics core.

Nothing here computes physics: it decides which thread runs which part of the core's phases
(:mod:`granflow.dem.contact`, :mod:`granflow.dem.neighbours`, :mod:`granflow.dem.integrate`)
and makes the threads meet. :mod:`.ranges` splits the disks into force ranges;
:mod:`.sync` holds the atomics, the spin barrier and the reductions; :mod:`.steal` lets a
waiting thread take blocks of another range's contact law; :mod:`.build` runs the list build
on all threads; :mod:`.region` is the one-region driver; :mod:`.governor` chooses the thread
count of each chunk of a long run from measured speed.
"""
