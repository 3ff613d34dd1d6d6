"""Constraints: parts of a request that the solvers honour, whatever the method and objective.

- ``pins.py``: frames that must be keys (``--keep``, ``--holds keep``): a segment boundary
  every solver keeps; methods that cannot hold pins run on the stretches between them;
- ``contacts.py``: ``--contacts keep``, planted feet kept planted: the slide joins an objective
  that combines by sum (near-optimal's windows), else keys are added where feet slide;
- ``budgets.py``: ``--max-error``, the fewest keys within an error budget: a search over counts
  that reuses what one count's keys measured (``budget_figures.py``: each played piece once).

**Adding a constraint** is one module that takes the request's value and either hands the
solvers something they keep (pins) or wraps the selection at a count (``api.extract`` composes
them in that order: pins, then contacts, then the budget's search over counts).
"""
