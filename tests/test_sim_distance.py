"""The compiled distance search's entry points take the named structures' arrays in the
order of their fields (DistanceQuery passes ``*geometry, *scratch``)."""

import inspect

from cdslm_gym.sim import _distance_kernels as k


def test_kernel_entry_arguments_follow_the_named_structures():
    fields = list(k.Geometry._fields) + list(k.Scratch._fields)
    for kernel, head in ((k.candidates, ["xpos", "xmat", "rows", "cutoff"]),
                         (k.nearest, ["fn", "model", "data", "xpos", "xmat", "rows",
                                      "distmax", "hint"]),
                         (k.nearest_two, ["fn", "model", "data", "xpos", "xmat", "rows_a",
                                          "rows_b", "distmax", "hints"])):
        params = list(inspect.signature(kernel.py_func).parameters)
        assert params == head + fields, kernel.py_func.__name__
