"""``teleop sweep``: stability and passivity maps over gains × delay × loss.

Each point of a grid (or of a random design) is one lockstep run with ``teleop sim`` semantics
(:func:`teleopnet.lockstep.run`); its metrics, the law's printed and proof-supported conditions
with their margins and an outcome go into one row of a table, and a PNG map per pair of axes
draws the outcomes against both condition boundaries.

Modules, one job each:

- :mod:`~teleopnet.sweep.axes`: ``--grid NAME=START:STOP:N[:log]`` / ``NAME=a,b,c`` and the
  designs (full grid, ``--samples N --seed S``);
- :mod:`~teleopnet.sweep.apply`: what an axis name means for a scenario and a law's gains, and
  a point applied to them;
- :mod:`~teleopnet.sweep.plan`: the sweep's identity (manifest), points, keys and seeds;
- :mod:`~teleopnet.sweep.outcome`: converged / decaying / marginal / active channel / diverged,
  from the envelope's fitted growth rate (checked on P+d's 1-DOF difference mode,
  :mod:`~teleopnet.sweep.difference_mode`, which also gives PD+d's);
- :mod:`~teleopnet.sweep.runner`: one point → one row (in a worker);
- :mod:`~teleopnet.sweep.executors`: local worker processes or a Dask cluster;
- :mod:`~teleopnet.sweep.table`: the row journal (resume) and the Parquet/CSV table;
- :mod:`~teleopnet.sweep.findings`: the conservatism / violation summary per panel;
- :mod:`~teleopnet.sweep.lines`: the conditions' exact boundaries and the difference mode's;
- :mod:`~teleopnet.sweep.labels`: axis and metric units, the fixed parameters of a map;
- :mod:`~teleopnet.sweep.maps`: the PNG maps;
- :mod:`~teleopnet.sweep.layout`: the maps' layout check (nothing clipped, nothing over data);
- :mod:`~teleopnet.sweep.studies`: the shipped studies;
- :mod:`~teleopnet.sweep.cli`: the ``teleop sweep`` command.
"""
