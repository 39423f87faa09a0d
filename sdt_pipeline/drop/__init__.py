"""The liquid drop, one folder: its Γ by a rotating Young–Laplace fit, from frames to report.

The modules, in the order a drop's data goes through them:

- :mod:`~sdt_pipeline.drop.edges`: a fluorescent drop's edges with its fitted shape;
- :mod:`~sdt_pipeline.drop.frame`: one frame -> one row (:func:`measure_drop_frame`), with
  :mod:`~sdt_pipeline.drop.frame_gamma` (Γ per frame), :mod:`~sdt_pipeline.drop.refine`,
  :mod:`~sdt_pipeline.drop.young_laplace` (the fit of the shape, with
  :mod:`~sdt_pipeline.drop.young_laplace_meridian` and
  :mod:`~sdt_pipeline.drop.young_laplace_start`) and :mod:`~sdt_pipeline.drop.edge_error`
  (the edge's systematic part of Γ's error);
- :mod:`~sdt_pipeline.drop.recording`: a recording -> its frame table, Γ(t) and its plateau;
- :mod:`~sdt_pipeline.drop.aggregate`: the frame tables -> one row per speed;
- :mod:`~sdt_pipeline.drop.fit`: the drop's Γ (:func:`fit_drop`), with
  :mod:`~sdt_pipeline.drop.stats`, :mod:`~sdt_pipeline.drop.mean`,
  :mod:`~sdt_pipeline.drop.checks` (Γ across speeds) and :mod:`~sdt_pipeline.drop.advice`;
- :mod:`~sdt_pipeline.drop.finish`: one drop to its result files, with
  :mod:`~sdt_pipeline.drop.overlays` and :mod:`~sdt_pipeline.drop.report`.

What both sample kinds use lives where it is (``image``, ``measure.shared``, the report's HTML
helpers); the drop's numerics are :mod:`solver.drop`'s, its synthetic data
:mod:`sdt_pipeline.synth.drop`'s. Nothing is imported here, so that a frame-stage worker that
imports one module pays for that one only.
"""
