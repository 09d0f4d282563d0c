"""The built-in cases, one subpackage each: the arm (``system.type: mujoco_arm``) and the
needle (``magnetic_needle``). The scenario layer loads them by name
(``mjcbf.scenario.registry.BUILTIN``), exactly as it loads a third-party case."""
