"""Generic tools every layer uses, with no knowledge of the twin: YAML with source lines (for
file:line errors) and the toolchain that compiles and caches native code."""
