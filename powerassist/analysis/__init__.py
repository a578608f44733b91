"""Linearization of Drake diagrams (native or FMU) and the stability tools that use it.

- :mod:`~powerassist.analysis.linearization`: ``linearize`` (continuous, discrete or
  sampled-data diagrams as python-control ``StateSpace`` with named signals and states);
- :mod:`~powerassist.analysis.jacobians`: one system's Jacobians (AutoDiffXd, an FMU's checked
  directional derivatives, or central differences);
- :mod:`~powerassist.analysis.loops`: ``open_loop`` (the loop transfer where a connection is cut)
  and ``gain_limits`` over operating points;
- :mod:`~powerassist.analysis.stability`: ``K_max``, gain/phase and disk margins, the circle
  criterion and describing functions on any ``L``;
- :mod:`~powerassist.analysis.fmu_cosimulation`: a Co-Simulation FMU's step, linearised;
- :mod:`~powerassist.analysis.fspac_analysis`: the FSPAC stability analysis and its figures
  (``powerassist analyze fspac``, the ``fspac_stability`` study);
- :mod:`~powerassist.analysis.design`: robust stability over an uncertainty set of plants
  (``robust_gain_limit`` for any loop, ``certify``, ``certified_vg_max``) and the systematic
  VD-TG design (``design_vdtg``, ``compare_with_thesis``).
"""
