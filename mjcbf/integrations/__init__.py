"""Bridges to the tools users already run their robots with (each an optional extra).

- :mod:`mjcbf.integrations.mink`: the singularity barrier as a mink ``Limit`` for
  ``mink.solve_ik`` (``pip install 'mjcbf[mink]'``).
- :mod:`mjcbf.integrations.gymnasium`: a wrapper that filters a Gymnasium MuJoCo
  environment's torque actions with the torque-level barriers (``pip install
  'mjcbf[gymnasium]'``).
"""
