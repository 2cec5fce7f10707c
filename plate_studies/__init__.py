"""The plate's own runs on top of the generic master :mod:`cosim`.

- :mod:`plate_studies.paper_scenario`: the paper's closed loop through both FMUs and its
  figures (``python -m plate_studies.paper_scenario``), drawn by :mod:`plate_studies.figures`;
- :mod:`plate_studies.sweep`: many co-simulations on dask, one metrics row each, with
  measurement noise and load saturation applied to the exchanged values;
- :mod:`plate_studies.studies`: the parameter studies on that engine
  (``python -m plate_studies.studies all|decay|flutter|robustness|truncation``);
- :mod:`plate_studies.manifest`: what published results were made with (the built FMUs'
  parameter defaults, the commit, the package versions);
- :mod:`plate_studies.inprocess`: the FMUs' numerics in one process, without FMI;
- :mod:`plate_studies.endurance`: lifecycle, memory and long-run checks of the FMUs
  (``tests/test_endurance.py``, ``benchmarks/endurance.py``).

Nothing here is bundled in the FMUs.
"""
