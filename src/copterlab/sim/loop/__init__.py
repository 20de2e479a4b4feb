"""The compiled closed loop and its runners (sim layer 8.0, the lowest of sim).

The stages and ``run_steps`` (``stages``), the packed layouts and the bundle
(``layout``), the typed argument bundles (``loopargs``), the sensor suite and estimator
in the loop (``sensing``), the open loop (``core``), one vehicle's setup and chunked run
(``closed_loop``), a mission's start and events (``start``), the batch (``batch``,
``batch_plan``, ``batch_patch``), the parameter-path registry the batch patches by
(``paths``) and the cold-compile order (``prewarm``). Nothing here imports the
analyses, flights or studies above it (docs/architecture.md, "Inside sim").
"""
