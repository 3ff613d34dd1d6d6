"""Solvers: how keys are found that minimise an objective (``objectives/``).

Each works on any objective that gives it what it needs (``objectives/base.py`` lists the
members), and says so in its module docs:

- ``dynamic.py``: the exact dynamic programme (``table``; sum or max), the optimum at a count;
- ``windows.py``: near-optimal's windowed refinement (``pair_costs``; sum or max), never worse
  than where it starts;
- ``threshold.py``: a max objective's keys by bisection on the worst segment and a greedy walk
  (``reach``): exact where segments grow with their frames, the windows' start for ``worst``;
- ``shared_tangents.py``: the same windows on the hermite curve's shared-tangent objective
  (``HermiteSegmentCosts``, whose segments do not add up alone);
- ``greedy.py``: curve simplification's insertion at the worst frame (``frame_errors``);
- ``seeds.py``: where the windows start (the key density, pins, another count's keys; ``cost``);
- ``polish.py``: key moves judged by the played error itself (any interpolation, no proxy);
- ``descent.py``: a max objective's worst segment under slerp, played a segment at a time
  (``around``: a key's two segments at every place, to screen the places played).

**Adding a solver** is one module whose entry point takes an objective (and the pins it holds)
and returns sorted key frames with the ends; the methods (``methods/``) choose it.
"""
