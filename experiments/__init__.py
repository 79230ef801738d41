"""The paper's experiments (I, the preliminary sweep, II) and their aggregation, composed from
the engine, planners and exploration loop; run through ``spcoae exp1``, ``prelim``, ``exp2``."""
