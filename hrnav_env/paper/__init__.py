"""Reproduction of Palm & Lilienthal (2024): Tables 1-3 and Figures 8-14 from the library.

``python -m hrnav_env.paper --out DIR`` (console script ``hrnav-paper``) regenerates every
table and figure of the paper's Section 6 and writes a Markdown report that puts the
paper's numbers, ours and their difference side by side.

* :mod:`.scenario` -- the static and the moving scenario as data;
* :mod:`.reference` -- the numbers printed in the paper;
* :mod:`.tables` -- Tables 1-3 computed with :mod:`hrnav_env.core` (numpy only);
* :mod:`.figures` -- Figures 8-14 (matplotlib, object-oriented API, no display needed);
* :mod:`.report` -- the Markdown / JSON report and the command line.
"""
