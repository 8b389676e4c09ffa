"""wbc's speed benchmark: per-step cost of every backend next to a peer, and throughput.

Run everything with ``python -m benchmarks --out reports/bench`` (``make bench``). Modules:

* :mod:`benchmarks.cases` - the timed robot states (two_feet, one_foot);
* :mod:`benchmarks.steps` - per-step timing of every backend, interleaved with the peer;
* :mod:`benchmarks.peer` - the PlaCo peer (own virtual environment, subprocess);
  :mod:`benchmarks.placo_peer` is the script it runs there;
* :mod:`benchmarks.throughput` - closed-loop simulated seconds per wall second;
* :mod:`benchmarks.scaling` - the 23-joint vs 32-joint table;
* :mod:`benchmarks.report` - the generated README and the targets;
* :mod:`benchmarks.files` - atomic CSV and text output.

See ``docs/bench.md``.
"""
