"""The built-in cases, one subpackage each. General modules never import them: the registry
loads them by these entry points, exactly as it loads a third-party case."""

#: entry points of the built-in cases (name = ``system.type``, value = module:object)
BUILTIN = {
    "mujoco_arm": "mjcbf.cases.arm:CASE",
    "magnetic_needle": "mjcbf.cases.needle:CASE",
}
