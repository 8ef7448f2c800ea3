"""Layer 6, tooling over the library: the ``cdslm-gym`` CLI, ``reproduce`` (the paper's
Sect. 4), the course gallery, figures, YAML env configs and benchmarks."""
