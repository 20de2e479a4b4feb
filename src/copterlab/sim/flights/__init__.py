"""Missions flown on the closed loop (sim layer 8.2): ``flight`` (compile a mission, fly
it in chunks, judge its requirements), ``endurance`` (hover until the battery reserve),
``preflight`` (a flight's inputs checked against each other before anything is flown)
and ``matrix`` (the flight matrix and each cell's expected exit status). They import the
loop and the analyses below them (docs/architecture.md, "Inside sim").
"""
