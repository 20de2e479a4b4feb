"""Studies of many flights (sim layer 8.3): ``sweep`` (what a Monte Carlo study or sweep
is: its samples, values, seeds and the flight each sets up), ``study_batch`` (a chunk of
samples flown on the batch kernel) and ``run`` (a study run in chunks, in process or on
Dask, into Parquet). Within the layer ``sweep`` < ``study_batch`` < ``run``; no cycle
(docs/architecture.md, "Inside sim").
"""
