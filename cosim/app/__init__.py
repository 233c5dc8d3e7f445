"""The application: every ``cosim`` command and what only they use (sweeps, verify, bench,
plots, export, the paper's tables, the monolithic reference), with the shipped scenarios,
sweeps and Foxglove layout as package data. It sits on top of the physics (``cosim``), the
units (``fmu_sources``) and the master (``master``); nothing below imports it."""
