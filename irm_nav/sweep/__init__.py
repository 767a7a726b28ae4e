"""The sweep: a grid of cells (a method x scene x reward mode x list values, with its seeds)
trained and tested, and the report of Table 1. `python -m experiments.sweep` runs it.

    plan      the grid: SweepConfig, Cell, plan() groups cells into programs
    program   one program: compile, train its vmapped runs, test them; reference policies' cells
    store     the cells on disk (results/<NAME>/cells/), what is done, the report files
    local     runs the programs here, one after another, the next compiling meanwhile
    ray       runs them as tasks on a Ray cluster
    report    tables and figures from the saved cells
"""
