# The playback unit's variables (fmu_sources/variable_file.py).
variables:
  - name: file
    causality: parameter
    variability: fixed
    type: String
    start: ""
    description: >-
      CSV table: a time column (s) and the columns <signal>[1..6]; empty: the packaged one (the
      Figure 16 run's tau_m_ref)
  - name: signal
    causality: parameter
    variability: fixed
    type: String
    start: tau_m_ref
    description: base name of the six columns played back
  - name: interpolation
    causality: parameter
    variability: fixed
    type: Enumeration
    items: [hold, linear]
    declared_type: Interpolation
    start: hold
    description: hold (last sample at or before t) or linear
  - name: tau_m_ref
    size: 6
    causality: output
    unit: N.m
    description: >-
      the played-back motor torque command at t (the controller's output of the same name)
